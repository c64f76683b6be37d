//! On-road verification maneuvers (paper section 5.1): the step steer on dry
//! pavement with the full model. A speed controller holds the set speed, the
//! steering input rises as a smoothed step, and the steady state is read off
//! the last part of the run.

use crate::physics::driver::{speed_controller, steer_angle, Driver};
use crate::physics::full::{full_driving_state, full_observe, full_step};
use crate::physics::params::VehicleParams;
use crate::physics::real::Real;
use crate::physics::rigid_body::quat_rotate_inv;
use crate::physics::soil::SoilParams;
use crate::simulation::soil_trip::{Integration, TraceRow};
use serde::{Deserialize, Serialize};

/// A step-steer maneuver.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StepSteer {
    /// Set speed of the speed controller and initial speed [m/s].
    pub speed_mps: f64,
    /// Steering (servo) input after the step [deg]; positive turns left.
    pub steer_deg: f64,
    /// Start of the smoothed step [s].
    #[serde(default = "d_start")]
    pub steer_start_s: f64,
    /// Duration of the smoothed step [s].
    #[serde(default = "d_ramp")]
    pub steer_ramp_s: f64,
    /// End of the run [s].
    #[serde(default = "d_end")]
    pub t_end_s: f64,
    /// Steady-state values are means over the last this-many seconds [s].
    #[serde(default = "d_window")]
    pub ss_window_s: f64,
}
pub(crate) fn d_start() -> f64 {
    1.0
}
pub(crate) fn d_ramp() -> f64 {
    0.2
}
pub(crate) fn d_end() -> f64 {
    6.0
}
pub(crate) fn d_window() -> f64 {
    1.0
}

impl StepSteer {
    pub fn new(speed_mps: f64, steer_deg: f64) -> Self {
        StepSteer { speed_mps, steer_deg, steer_start_s: d_start(), steer_ramp_s: d_ramp(), t_end_s: d_end(), ss_window_s: d_window() }
    }

    pub fn validate(&self) -> Result<(), String> {
        let ok = |c: bool, m: &str| if c { Ok(()) } else { Err(m.to_string()) };
        ok(self.speed_mps.is_finite() && self.speed_mps > 0.0 && self.speed_mps <= 30.0, "speed must lie in (0, 30] m/s")?;
        ok(self.steer_deg.is_finite() && self.steer_deg.abs() <= 60.0, "steering input must lie in [-60, 60] deg")?;
        ok(self.steer_start_s >= 0.0 && self.steer_ramp_s > 0.0, "steer start must be >= 0 and ramp > 0 s")?;
        ok(
            self.t_end_s > self.steer_start_s + self.steer_ramp_s + self.ss_window_s,
            "t_end must leave the steady-state window after the step",
        )?;
        ok(self.ss_window_s > 0.0 && self.t_end_s <= 120.0, "window must be > 0 and t_end <= 120 s")
    }
}

/// Sideslip angle beyond which the vehicle counts as spun out [deg].
pub const SPIN_SIDESLIP_DEG: f64 = 30.0;

/// Outcome of a step steer.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct SteerOutcome {
    /// Mean yaw rate (gyro z) over the steady-state window [rad/s].
    pub yaw_rate_ss_radps: f64,
    /// Mean lateral acceleration (accelerometer y, as a chassis sensor reads it) over the window [m/s^2].
    pub ay_ss_mps2: f64,
    /// Mean horizontal lateral acceleration of the CoG (ground frame, across the heading) [m/s^2].
    pub ay_ground_ss_mps2: f64,
    /// Mean forward speed over the window [m/s].
    pub speed_ss_mps: f64,
    /// Front-wheel steer angle after the step [rad].
    pub wheel_steer_rad: f64,
    pub rolled_over: bool,
    /// |sideslip| exceeded [`SPIN_SIDESLIP_DEG`].
    pub spun_out: bool,
    pub max_sideslip_deg: f64,
    pub phi_max_deg: f64,
    /// Largest deviation of the yaw rate from its mean in the window [rad/s]
    /// (CPU reference only: the GPU kernel keeps sums, not samples).
    pub yaw_rate_ripple_radps: Option<f64>,
    pub diverged: bool,
}

/// Runs a step steer on rigid ground.
pub fn run_step_steer<T: Real>(vp: &VehicleParams<T>, m: &StepSteer, integ: &Integration, trace: bool) -> (SteerOutcome, Vec<TraceRow>) {
    let soil = SoilParams::rigid_road();
    let h = T::c(integ.dt_s);
    let mut st = full_driving_state(vp, T::c(m.speed_mps));
    let n = (m.t_end_s / integ.dt_s).round() as usize;
    let trace_every = ((integ.trace_dt_s / integ.dt_s).round() as usize).max(1);
    let input = T::c(m.steer_deg.to_radians());
    let (t0, t1) = (T::c(m.steer_start_s), T::c(m.steer_start_s + m.steer_ramp_s));
    let window_start = m.t_end_s - m.ss_window_s;
    let mut rows = vec![];
    let mut out = SteerOutcome {
        yaw_rate_ss_radps: 0.0,
        ay_ss_mps2: 0.0,
        ay_ground_ss_mps2: 0.0,
        speed_ss_mps: 0.0,
        wheel_steer_rad: (input * vp.steering_ratio).f64(),
        rolled_over: false,
        spun_out: false,
        max_sideslip_deg: 0.0,
        phi_max_deg: 0.0,
        yaw_rate_ripple_radps: None,
        diverged: false,
    };
    let mut window: Vec<(f64, f64, f64, f64)> = vec![];
    for k in 1..=n {
        let t = k as f64 * integ.dt_s;
        let tt = T::c(t - integ.dt_s);
        let v_c = quat_rotate_inv(&st.q, &st.vel);
        let (torque, int) = speed_controller(vp, T::c(m.speed_mps), v_c.x, st.drive_int, h);
        st.drive_int = int;
        let drv = Driver { steer: steer_angle(vp, input, tt, t0, t1), drive_torque: torque };
        let r = full_step(vp, &soil, &mut st, &drv, h);
        let o = full_observe(vp, &st, &r);
        if o.diverged {
            out.diverged = true;
            break;
        }
        let v_c = quat_rotate_inv(&st.q, &st.vel);
        let beta = v_c.y.f64().atan2(v_c.x.f64()).to_degrees();
        out.max_sideslip_deg = out.max_sideslip_deg.max(beta.abs());
        out.spun_out |= beta.abs() > SPIN_SIDESLIP_DEG;
        let phi = o.phi.f64().to_degrees();
        if phi.abs() > out.phi_max_deg.abs() {
            out.phi_max_deg = phi;
        }
        if phi.abs() >= integ.phi_roll_deg {
            out.rolled_over = true;
            break;
        }
        if t > window_start {
            let ex = crate::physics::rigid_body::quat_rotate(&st.q, &nalgebra::Vector3::x());
            let norm = (ex.x * ex.x + ex.y * ex.y).sqrt();
            let ay_ground = (r.acc.y * ex.x - r.acc.x * ex.y) / norm;
            window.push((o.gyro.z.f64(), o.acc.y.f64(), v_c.x.f64(), ay_ground.f64()));
        }
        if trace && k % trace_every == 0 {
            rows.push(crate::simulation::soil_trip::trace_row(t, &o));
        }
    }
    if !window.is_empty() {
        let n = window.len() as f64;
        out.yaw_rate_ss_radps = window.iter().map(|w| w.0).sum::<f64>() / n;
        out.ay_ss_mps2 = window.iter().map(|w| w.1).sum::<f64>() / n;
        out.speed_ss_mps = window.iter().map(|w| w.2).sum::<f64>() / n;
        out.ay_ground_ss_mps2 = window.iter().map(|w| w.3).sum::<f64>() / n;
        out.yaw_rate_ripple_radps = Some(window.iter().map(|w| (w.0 - out.yaw_rate_ss_radps).abs()).fold(0.0, f64::max));
    }
    (out, rows)
}
