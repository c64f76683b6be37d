//! Model parameters in the scalar type of the physics, derived once from the
//! data files (src/io/params.rs): the static equilibrium (tire deflections, spring preloads,
//! wheel positions) and the effective masses of the implicit contact update.

use super::rigid_body::Inertia;
use super::tmeasy::TireParams;
use super::{MAX_CHASSIS_POINTS, MAX_PLANE_POINTS};
use nalgebra::Vector3;

/// Gravitational acceleration [m/s^2] (docs/scenario.md: along -Z).
pub const GRAVITY_MPS2: f64 = 9.81;

/// A point of the chassis outline in the roll plane (chassis y, z) standing
/// for `weight` chassis points.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PlanePoint<T> {
    pub y: T,
    pub z: T,
    pub weight: T,
}

/// One corner of the vehicle (index order: front-left, front-right, rear-left, rear-right).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Corner<T> {
    /// Wheel-centre x, y in the chassis frame [m].
    pub x: T,
    pub y: T,
    /// Wheel-centre z in the chassis frame at rest [m] (the suspension's design position).
    pub z0: T,
    /// Spring force at rest [N].
    pub preload: T,
    /// Static wheel load [N].
    pub load0: T,
    /// Static tire deflection [m].
    pub dz0: T,
    /// Anti-roll bar stiffness of this corner's axle as a force per travel difference [N/m].
    pub arb: T,
    /// Inverse effective masses of the chassis at the contact point along
    /// chassis x and y [1/kg], which decide where the tangential contact
    /// update is implicit (the wheel's own mobility along its guide is added
    /// per step: it turns with the body).
    pub inv_m_x: T,
    pub inv_m_y: T,
    /// Tilt of the wheel's suspension guide: chassis y travelled per unit of
    /// chassis z (outward positive on compression), y sign of the corner
    /// times h_rc / (s/2) of its axle (docs/model.md "Suspension kinematics").
    pub guide_tan: T,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VehicleParams<T> {
    /// Total mass m [kg].
    pub mass: T,
    /// Chassis (sprung) mass m - 4 m_w [kg].
    pub mass_chassis: T,
    /// Whole-vehicle inertia about the CoG [kg m^2].
    pub inertia: Inertia<T>,
    /// CoG height of the whole vehicle at rest h [m].
    pub cog_height: T,
    /// CoG height of the chassis body at rest [m].
    pub chassis_cog_height: T,
    pub track: T,
    pub wheel_base: T,
    pub wheel_mass: T,
    pub wheel_spin_inertia: T,
    pub spring: T,
    pub damper: T,
    pub bump_travel: T,
    pub rebound_travel: T,
    pub stop_stiffness: T,
    pub corners: [Corner<T>; 4],
    pub tire: TireParams<T>,
    pub contact_stiffness: T,
    pub contact_damping: T,
    pub contact_friction: T,
    pub contact_v_eps: T,
    pub contact_inv_m: T,
    pub n_points: usize,
    pub points: [Vector3<T>; MAX_CHASSIS_POINTS],
    /// The chassis outline in the roll plane for the simplified model: the
    /// points that differ only in x are one point there, of their number as
    /// weight; weight 0 past the last.
    pub plane_points: [PlanePoint<T>; MAX_PLANE_POINTS],
    pub sensor_position: Vector3<T>,
    pub gravity: T,
    /// Uniform lateral acceleration field on every mass along ground Y
    /// [m/s^2]: 0 in every scenario; the static roll-gradient check applies it
    /// (a steady lateral load without a turn, for both models alike).
    pub lateral_field: T,
    /// Front-wheel steer angle per steering input [-].
    pub steering_ratio: T,
    pub drive_max_torque: T,
    pub drive_kp: T,
    pub drive_ki: T,
}
