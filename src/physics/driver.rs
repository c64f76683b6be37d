//! The driver of the on-road maneuvers (docs/model.md "Full model", steering and
//! drive; paper section 5.1): a smoothed steering step and a speed controller
//! whose drive torque goes to the rear wheels through an open differential.

use super::params::VehicleParams;
use crate::physics::real::Real;

/// What the driver applies in one step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Driver<T> {
    /// Front-wheel steer angle [rad] (positive turns left).
    pub steer: T,
    /// Total drive torque at the rear axle [N m], split equally by the open differential.
    pub drive_torque: T,
}

impl<T: Real> Driver<T> {
    /// No steering, no drive (the soil trip).
    pub fn none() -> Self {
        Driver { steer: T::zero(), drive_torque: T::zero() }
    }
}

/// Smoothed step from 0 to 1 between t0 and t1 (cubic, C1 at both ends, as
/// SIMPACK's smoothed step input).
#[inline]
pub fn smoothed_step<T: Real>(t: T, t0: T, t1: T) -> T {
    if t <= t0 {
        T::zero()
    } else if t >= t1 {
        T::one()
    } else {
        let x = (t - t0) / (t1 - t0);
        x * x * (T::c(3.0) - T::c(2.0) * x)
    }
}

/// Front-wheel steer angle from the steering input through the steering ratio.
#[inline]
pub fn steer_angle<T: Real>(p: &VehicleParams<T>, input: T, t: T, t0: T, t1: T) -> T {
    input * p.steering_ratio * smoothed_step(t, t0, t1)
}

/// The sine-with-dwell steering shape (NHTSA's FMVSS 126 limit maneuver),
/// unit amplitude: sin(2 pi f (t - t0)) for three quarters of a period, held
/// at -1 for the dwell, then the last quarter period back to 0.
#[inline]
pub fn sine_with_dwell<T: Real>(t: T, t0: T, freq: T, dwell: T) -> T {
    let tau = t - t0;
    let period = T::one() / freq;
    let w = T::two_pi() * freq;
    if tau <= T::zero() || tau >= period + dwell {
        T::zero()
    } else if tau < T::c(0.75) * period {
        (w * tau).sin()
    } else if tau < T::c(0.75) * period + dwell {
        -T::one()
    } else {
        (w * (tau - dwell)).sin()
    }
}

/// The fishhook steering shape (NHTSA's rollover-resistance maneuver), unit
/// amplitude: a ramp at constant rate to +1 over `ramp`, held for `dwell`,
/// a ramp at the same rate to -1 (over 2 `ramp`), then held.
#[inline]
pub fn fishhook<T: Real>(t: T, t0: T, ramp: T, dwell: T) -> T {
    let tau = t - t0;
    if tau <= T::zero() {
        T::zero()
    } else if tau < ramp {
        tau / ramp
    } else if tau < ramp + dwell {
        T::one()
    } else if tau < T::c(3.0) * ramp + dwell {
        T::one() - (tau - ramp - dwell) / ramp
    } else {
        -T::one()
    }
}

/// PI speed controller on the forward speed: returns (drive torque, new error
/// integral). The integral only grows while the torque is not saturated
/// (anti-windup).
#[inline]
pub fn speed_controller<T: Real>(p: &VehicleParams<T>, v_set: T, v_forward: T, integral: T, h: T) -> (T, T) {
    let e = v_set - v_forward;
    let raw = p.drive_kp * e + p.drive_ki * integral;
    let torque = raw.max(-p.drive_max_torque).min(p.drive_max_torque);
    let integral = if raw.abs() < p.drive_max_torque { integral + e * h } else { integral };
    (torque, integral)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn smoothed_step_is_continuous_with_zero_slope_at_both_ends() {
        assert_eq!(smoothed_step(0.0f64, 1.0, 2.0), 0.0);
        assert_eq!(smoothed_step(3.0f64, 1.0, 2.0), 1.0);
        assert!((smoothed_step(1.5f64, 1.0, 2.0) - 0.5).abs() < 1e-12);
        let d = 1e-6;
        assert!(smoothed_step(1.0 + d, 1.0, 2.0) < 1e-10);
        assert!(1.0 - smoothed_step(2.0 - d, 1.0, 2.0) < 1e-10);
    }
}
