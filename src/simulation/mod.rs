//! The maneuvers: the flying-floor soil trip (initial state, run loop,
//! outcomes, critical-speed search), the step steer on dry pavement, and the
//! sensing run (either, with the simulated airbag control unit riding along).

pub mod sensing_run;
pub mod soil_trip;
pub mod step_steer;
