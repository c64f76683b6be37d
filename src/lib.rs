//! rollmap: GPU ensembles of vehicle soil-trip rollover simulations with a
//! CPU reference, and rollover-threshold maps.
//!
//! Layers, each using only those above it (docs/architecture.md; checked by
//! tests/architecture.rs):
//! - [`physics`]: TMeasy, soft soil, the effects table, the two vehicle models (CPU reference);
//! - [`io`]: vehicle and soil files, model parameters from them, atomic outputs, plots;
//! - [`simulation`]: the soil trip and the step steer, run outcomes, traces;
//! - [`engine`]: batches on the GPU (WGSL kernels) or the CPU reference, one backend API;
//! - [`study`]: parameter studies, threshold maps, steady-state studies, Slurm;
//! - [`measured`]: measured series, reader and synthetic writer;
//! - [`calibrate`]: closing the loop with measured data;
//! - [`analysis`]: GPU vs CPU cross-check, tire curves.

pub mod analysis;
pub mod calibrate;
pub mod engine;
pub mod io;
pub mod measured;
pub mod physics;
pub mod sensing;
pub mod simulation;
pub mod study;
