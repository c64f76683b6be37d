//! The maneuvers: the flying-floor soil trip (initial state, run loop,
//! outcomes, critical-speed search) and the step steer on dry pavement.

pub mod soil_trip;
pub mod step_steer;
