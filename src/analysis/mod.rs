//! Checks over the engine: GPU vs CPU cross-check, tire characteristic sweeps.

pub mod bench;
pub mod crosscheck;
pub mod paper_timing;
pub mod roll_gradient;
pub mod tire_curves;
