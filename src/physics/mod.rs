//! The CPU reference implementation of the physics, one concept per file.
//! Generic over f32/f64 ([`real::Real`]).

pub mod chassis_contact;
pub mod detectors;
pub mod driver;
pub mod effects;
pub mod full;
pub mod implicit;
pub mod noise;
pub mod params;
pub mod real;
pub mod rigid_body;
pub mod simplified;
pub mod soil;
pub mod tmeasy;

use nalgebra::Vector3;

/// Most chassis contact points a vehicle file may list (fixed so that GPU
/// buffers have a fixed layout).
pub const MAX_CHASSIS_POINTS: usize = 16;

/// Most distinct (y, z) among a vehicle's chassis points: the simplified
/// model's outline of the body in the roll plane. Fixed, and small, so that
/// the WGSL loop over it has a constant trip count the shader compiler unrolls.
pub const MAX_PLANE_POINTS: usize = 8;

/// What the scenario reads off a model after each step.
#[derive(Clone, Copy, Debug)]
pub struct Observation<T> {
    /// Roll angle [rad].
    pub phi: T,
    /// Gyro: angular velocity in the chassis frame [rad/s].
    pub gyro: Vector3<T>,
    /// Accelerometer: specific force at the IMU, chassis frame [m/s^2].
    pub acc: Vector3<T>,
    /// Speed of the CoG [m/s].
    pub speed: T,
    /// Lateral (ground Y) position of the CoG [m].
    pub lateral: T,
    /// What tells a run still sliding from a settled one [m/s]
    /// (chassis_contact::settle_slide): the fastest of a loaded tire patch
    /// sliding across its wheel's heading, a chassis point on the ground
    /// sliding, and the CoG moving across the vehicle's heading;
    /// AIRBORNE_SLIDE_MPS when nothing touches the ground.
    pub slide: T,
    /// Non-finite state or a state outside physical bounds.
    pub diverged: bool,
}
