//! One run of a sensing study (docs/sensing.md): a soil trip or an on-road
//! misuse maneuver of the full model with a simulated airbag control unit
//! riding along. At every IMU sample the unit reads its noisy, biased gyro,
//! updates its roll-angle estimate and evaluates every threshold setting of
//! every detector; what comes out is the label (rollover or misuse), the
//! deployment deadline and one fire time per setting, never a trace.
//! Mirror of shaders/sensing_run.wgsl.

use crate::physics::detectors::{
    imu_acc, imu_gyro_x, observer_update, sweep_fired_count, sweep_fires_prefix, sweep_index, tip_geometry, unit_derive, unit_update,
    Setting, UnitState, MAX_DETECTORS,
};
use crate::physics::driver::{fishhook, sine_with_dwell, smoothed_step, speed_controller, Driver};
use crate::physics::full::{full_driving_state, full_initial_state, full_observe, full_step};
use crate::physics::params::VehicleParams;
use crate::physics::real::Real;
use crate::physics::rigid_body::quat_rotate_inv;
use crate::physics::soil::SoilParams;
use crate::simulation::soil_trip::{EndCheck, EndReason, Integration};
use serde::Serialize;

/// What the vehicle does in one sensing run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Maneuver {
    /// The flying-floor soil trip (docs/scenario.md), decided by its end check.
    SoilTrip { soil: SoilParams<f64>, speed_mps: f64, yaw_rad: f64 },
    /// On dry pavement, speed held: a smoothed steering step to `steer_rad`
    /// (steering input) from `start_s` over `ramp_s`, until `t_end_s`.
    StepSteer { speed_mps: f64, steer_rad: f64, start_s: f64, ramp_s: f64, t_end_s: f64 },
    /// On dry pavement, speed held: a sine with dwell of amplitude
    /// `steer_rad` (steering input), frequency `freq_hz`, dwell `dwell_s`.
    SineWithDwell { speed_mps: f64, steer_rad: f64, start_s: f64, freq_hz: f64, dwell_s: f64, t_end_s: f64 },
    /// On dry pavement, speed held: a fishhook of amplitude `steer_rad`
    /// (steering input), ramp `ramp_s`, dwell `dwell_s`.
    Fishhook { speed_mps: f64, steer_rad: f64, start_s: f64, ramp_s: f64, dwell_s: f64, t_end_s: f64 },
}

/// Maneuver codes as the kernel reads them (`SensingParams::maneuver`).
pub const MANEUVER_SOIL_TRIP: u32 = 0;
pub const MANEUVER_STEP_STEER: u32 = 1;
pub const MANEUVER_SINE_WITH_DWELL: u32 = 2;
pub const MANEUVER_FISHHOOK: u32 = 3;

impl Maneuver {
    pub fn code(&self) -> u32 {
        match self {
            Maneuver::SoilTrip { .. } => MANEUVER_SOIL_TRIP,
            Maneuver::StepSteer { .. } => MANEUVER_STEP_STEER,
            Maneuver::SineWithDwell { .. } => MANEUVER_SINE_WITH_DWELL,
            Maneuver::Fishhook { .. } => MANEUVER_FISHHOOK,
        }
    }
    pub fn name(&self) -> &'static str {
        match self {
            Maneuver::SoilTrip { .. } => "soil_trip",
            Maneuver::StepSteer { .. } => "step_steer",
            Maneuver::SineWithDwell { .. } => "sine_with_dwell",
            Maneuver::Fishhook { .. } => "fishhook",
        }
    }
    pub fn speed_mps(&self) -> f64 {
        match *self {
            Maneuver::SoilTrip { speed_mps, .. }
            | Maneuver::StepSteer { speed_mps, .. }
            | Maneuver::SineWithDwell { speed_mps, .. }
            | Maneuver::Fishhook { speed_mps, .. } => speed_mps,
        }
    }
    /// Steps of the run: a soil trip runs to its end check or the cap, a road maneuver to its end.
    pub fn end_step(&self, integ: &Integration) -> u32 {
        match *self {
            Maneuver::SoilTrip { .. } => integ.steps(),
            Maneuver::StepSteer { t_end_s, .. } | Maneuver::SineWithDwell { t_end_s, .. } | Maneuver::Fishhook { t_end_s, .. } => {
                (t_end_s / integ.dt_s).round() as u32
            }
        }
    }
    /// Steering input (before the steering ratio) at time t of a road maneuver [rad].
    pub fn steer_input<T: Real>(&self, t: T) -> T {
        match *self {
            Maneuver::SoilTrip { .. } => T::zero(),
            Maneuver::StepSteer { steer_rad, start_s, ramp_s, .. } => {
                T::c(steer_rad) * smoothed_step(t, T::c(start_s), T::c(start_s + ramp_s))
            }
            Maneuver::SineWithDwell { steer_rad, start_s, freq_hz, dwell_s, .. } => {
                T::c(steer_rad) * sine_with_dwell(t, T::c(start_s), T::c(freq_hz), T::c(dwell_s))
            }
            Maneuver::Fishhook { steer_rad, start_s, ramp_s, dwell_s, .. } => {
                T::c(steer_rad) * fishhook(t, T::c(start_s), T::c(ramp_s), T::c(dwell_s))
            }
        }
    }
}

/// The simulated unit of a batch (docs/sensing.md "What a detector may use").
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct UnitSpec {
    /// Integration steps per IMU sample.
    pub sample_every: u32,
    /// White noise of gyro x, 1 sigma [rad/s].
    pub gyro_noise_radps: f64,
    /// Gyro range: readings clip at +- this [rad/s].
    pub gyro_range_radps: f64,
    /// Time constant of the unit's rate filter (time to rollover) [s].
    pub rate_filter_tau_s: f64,
    /// The deployment deadline: |roll angle| reaches this [deg].
    pub deadline_roll_deg: f64,
    /// White noise of the accelerometer, 1 sigma [m/s^2].
    pub acc_noise_mps2: f64,
    /// The soil observer's window from event start [IMU samples] ...
    pub observer_window: u32,
    /// ... and the sample whose |phi_hat| is its tilt feature.
    pub observer_tilt: u32,
}

impl UnitSpec {
    /// The sample after which the observer is complete.
    pub fn observer_end(&self) -> u32 {
        self.observer_window.max(self.observer_tilt)
    }
}

/// One instance: the maneuver and this unit's own errors.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SensingInstance {
    pub maneuver: Maneuver,
    /// Seed of the instance's noise stream (physics::noise).
    pub seed: u32,
    /// The gyro's constant bias [rad/s] and the unit's estimate of it.
    pub gyro_bias_radps: f64,
    pub bias_hat_radps: f64,
    /// The accelerometer's bias left after the unit's estimate, y and z [m/s^2].
    pub acc_bias_mps2: [f64; 2],
    /// The state observer's lateral velocity at event start [m/s] (chassis y).
    pub v_y_hat_mps: f64,
    /// Per detector slot: the map's critical lateral speed at the observed
    /// yaw [m/s] (map-based pre-crash; +-1e9 for never / always armed); the
    /// observer's per-instance part of ln of the critical lateral speed
    /// (observer-armed pre-crash; 1e9: never armed).
    pub v_crit_lat_mps: [f64; MAX_DETECTORS],
}

/// How a sensing run is labelled.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Label {
    Rollover,
    /// No rollover: settled or at rest (soil trip), or the road maneuver ended upright.
    Misuse,
    /// A soil trip cut at the cap still moving: in neither rate.
    Undecided,
    Diverged,
}

impl Label {
    /// The label of a run that ended for `end` (the one mapping, CPU and GPU).
    pub fn of(end: EndReason) -> Self {
        match end {
            EndReason::RolledOver => Label::Rollover,
            EndReason::AtRest | EndReason::Settled => Label::Misuse,
            EndReason::Undecided => Label::Undecided,
            EndReason::Diverged => Label::Diverged,
        }
    }
}

/// What one sensing run returns.
#[derive(Clone, Debug, PartialEq)]
pub struct SensingOutcome {
    pub label: Label,
    pub t_end_s: f64,
    pub t_rollover_s: Option<f64>,
    /// First time |roll| reached the deadline angle [s].
    pub t_deadline_s: Option<f64>,
    pub phi_max_deg: f64,
    /// Per setting (in batch order): the first fire [s].
    pub fire_s: Vec<Option<f64>>,
    /// The soil observer's features, sinkage and shear [m/s^2] and tilt
    /// [deg], once its window and tilt sample passed.
    pub features: Option<[f64; 3]>,
}

/// Runs one instance with the unit evaluating `settings` at every IMU sample.
pub fn run_sensing<T: Real>(
    vp: &VehicleParams<T>,
    inst: &SensingInstance,
    settings: &[Setting<T>],
    unit: &UnitSpec,
    integ: &Integration,
) -> SensingOutcome {
    let m = inst.maneuver;
    let (soil, mut st): (SoilParams<T>, _) = match m {
        Maneuver::SoilTrip { soil, speed_mps, yaw_rad } => (soil.cast(), full_initial_state(vp, T::c(speed_mps), T::c(yaw_rad))),
        _ => (SoilParams::rigid_road(), full_driving_state(vp, T::c(m.speed_mps()))),
    };
    let road = m.code() != MANEUVER_SOIL_TRIP;
    let h = T::c(integ.dt_s);
    let dt = T::c(integ.dt_s * unit.sample_every as f64);
    let alpha = dt / (T::c(unit.rate_filter_tau_s) + dt);
    let tip = tip_geometry(vp);
    let (bias, sigma, range, bias_hat) =
        (T::c(inst.gyro_bias_radps), T::c(unit.gyro_noise_radps), T::c(unit.gyro_range_radps), T::c(inst.bias_hat_radps));
    let v_y_hat = T::c(inst.v_y_hat_mps);
    let v_crit: [T; MAX_DETECTORS] = inst.v_crit_lat_mps.map(T::c);
    let deadline = unit.deadline_roll_deg.to_radians();
    let end_step = m.end_step(integ);
    let mut out = SensingOutcome {
        label: Label::Undecided,
        t_end_s: 0.0,
        t_rollover_s: None,
        t_deadline_s: None,
        phi_max_deg: 0.0,
        fire_s: vec![None; settings.len()],
        features: None,
    };
    let (acc_sigma, acc_by, acc_bz) = (T::c(unit.acc_noise_mps2), T::c(inst.acc_bias_mps2[0]), T::c(inst.acc_bias_mps2[1]));
    let mut u = UnitState::<T> { ln_v_y: v_y_hat.abs().ln(), ..Default::default() };
    let mut check = EndCheck::default();
    // Each detector's sweep (first setting, count; settings in slot order,
    // ascending swept value) and how many of it have fired (its firing end).
    let mut sweeps = [(0usize, 0usize); MAX_DETECTORS];
    for (j, s) in settings.iter().enumerate() {
        let e = &mut sweeps[s.slot as usize];
        if e.1 == 0 {
            e.0 = j;
        }
        e.1 += 1;
    }
    let mut fired = [0usize; MAX_DETECTORS];
    for k in 1..=end_step {
        let t = k as f64 * integ.dt_s;
        let mut drv = Driver::none();
        if road {
            let v_c = quat_rotate_inv(&st.q, &st.vel);
            let (torque, int) = speed_controller(vp, T::c(m.speed_mps()), v_c.x, st.drive_int, h);
            st.drive_int = int;
            drv = Driver { steer: m.steer_input(T::c(t - integ.dt_s)) * vp.steering_ratio, drive_torque: torque };
        }
        let r = full_step(vp, &soil, &mut st, &drv, h);
        let o = full_observe(vp, &st, &r);
        out.t_end_s = t;
        if o.diverged {
            out.label = Label::Diverged;
            break;
        }
        let phi = o.phi.f64();
        if phi.abs() > out.phi_max_deg.abs().to_radians() {
            out.phi_max_deg = phi.to_degrees();
        }
        // The end of the run as the soil trip or the road maneuver decides it.
        let end = if road {
            if phi.abs() >= integ.phi_roll_deg.to_radians() {
                Some(EndReason::RolledOver)
            } else {
                (k >= end_step).then_some(EndReason::Settled)
            }
        } else {
            check.after_step(integ, t, &o).or((k >= end_step).then_some(EndReason::Undecided))
        };
        if out.t_deadline_s.is_none() && phi.abs() >= deadline {
            out.t_deadline_s = Some(t);
        }
        if k % unit.sample_every == 0 {
            let n = k / unit.sample_every;
            let g = imu_gyro_x(o.gyro.x, bias, sigma, range, inst.seed, n);
            unit_update(&mut u, g, bias_hat, dt, alpha);
            // The accelerometer is read only while the observer's window lasts.
            if n <= unit.observer_end() {
                let (mut a_y, mut a_z) = (T::zero(), T::zero());
                if n <= unit.observer_window {
                    a_y = imu_acc(o.acc.y, acc_by, acc_sigma, inst.seed, n, 1);
                    a_z = imu_acc(o.acc.z, acc_bz, acc_sigma, inst.seed, n, 2);
                }
                observer_update(&mut u, a_y, a_z, vp.gravity, n, unit.observer_window, unit.observer_tilt);
            }
            unit_derive(&mut u, &tip);
            for (slot, &(first, n)) in sweeps.iter().enumerate() {
                if n == 0 {
                    continue;
                }
                let now = sweep_fired_count(settings, (first, n), fired[slot], &tip, v_y_hat, v_crit[slot], &u);
                let prefix = sweep_fires_prefix(settings[first].kind);
                for k in fired[slot]..now {
                    out.fire_s[sweep_index(first, n, k, prefix)] = Some(t);
                }
                fired[slot] = now;
            }
        }
        if let Some(end) = end {
            out.label = Label::of(end);
            if end == EndReason::RolledOver {
                out.t_rollover_s = Some(t);
            }
            break;
        }
    }
    if u.observed > T::c(0.5) {
        out.features = Some(u.observer_features());
    }
    out
}
