//! rollmap: ensembles of vehicle soil-trip rollover simulations (CPU reference
//! now, WGSL kernels to follow) and rollover-threshold maps.
//!
//! Module map (see README "Architecture"):
//! - [`data`]: vehicle and soil files, parsed and validated;
//! - [`physics`]: TMeasy, soft soil, the simplified and full vehicle models;
//! - [`scenario`]: the flying-floor soil trip, run outcomes, traces, the critical-speed search;
//! - [`tire_curves`]: tire characteristic sweeps for checking a tire data set;
//! - [`plot`]: PNG pictures.

pub mod calibrate;
pub mod crosscheck;
pub mod data;
pub mod engine;
pub mod maneuver;
pub mod measured;
pub mod output;
pub mod physics;
pub mod plot;
pub mod real;
pub mod scenario;
pub mod study;
pub mod tire_curves;
