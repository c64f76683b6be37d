//! The flying-floor soil trip (docs/scenario.md): initial state, the run loop with
//! its end conditions, run outcomes, sampled traces, and the critical sled
//! speed of one cell by bisection.

use crate::physics::driver::Driver;
use crate::physics::full::{full_initial_state, full_observe, full_step, FullState};
use crate::physics::params::VehicleParams;
use crate::physics::real::Real;
use crate::physics::simplified::{simplified_initial_state, simplified_observe, simplified_step, SimplifiedState};
use crate::physics::soil::SoilParams;
use crate::physics::Observation;
use serde::Serialize;

/// Vehicle-model fidelity (docs/scenario.md "The two fidelities"): the one
/// model enum of the CLI, study files and outputs (`simplified`, `full`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ModelKind {
    /// Roll-plane model: lateral, vertical, roll of one rigid body.
    Simplified,
    /// Spatial multibody model: chassis 6 DOF, four suspended, spinning wheels.
    Full,
}

impl ModelKind {
    pub const ALL: [ModelKind; 2] = [ModelKind::Simplified, ModelKind::Full];
    pub fn name(self) -> &'static str {
        match self {
            ModelKind::Simplified => "simplified",
            ModelKind::Full => "full",
        }
    }
}

impl std::str::FromStr for ModelKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        ModelKind::ALL.into_iter().find(|m| m.name() == s).ok_or_else(|| format!("unknown model `{s}` (known: simplified, full)"))
    }
}

/// Integration and scenario settings (not physical parameters of the vehicle or soil).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Integration {
    /// Fixed step h [s].
    pub dt_s: f64,
    /// The cap [s]: a soil trip that has neither rolled over nor settled by
    /// then is `undecided` (a maneuver ends there).
    pub t_end_s: f64,
    /// Roll angle that counts as rollover [deg].
    pub phi_roll_deg: f64,
    /// Trace sampling interval [s].
    pub trace_dt_s: f64,
    /// Rest: |v| below this [m/s] ...
    pub rest_speed_mps: f64,
    /// ... and |omega| below this [rad/s] ...
    pub rest_omega_radps: f64,
    /// ... for this long [s] (also how long a run must stay settled).
    pub rest_time_s: f64,
    /// Settled: no loaded contact patch sliding sideways faster than this [m/s] ...
    pub settle_slide_mps: f64,
    /// ... |roll angle| below this [deg] ...
    pub settle_roll_deg: f64,
    /// ... and |roll rate| below this [rad/s].
    pub settle_roll_rate_radps: f64,
}

impl Default for Integration {
    fn default() -> Self {
        Integration {
            dt_s: 5e-4,
            t_end_s: 5.0,
            phi_roll_deg: 90.0,
            trace_dt_s: 1e-3,
            rest_speed_mps: 0.01,
            rest_omega_radps: 0.05,
            rest_time_s: 0.1,
            settle_slide_mps: 0.05,
            settle_roll_deg: 10.0,
            settle_roll_rate_radps: 0.1,
        }
    }
}

impl Integration {
    /// Steps of a run to t_end (the one place this is computed, for every backend).
    pub fn steps(&self) -> u32 {
        (self.t_end_s / self.dt_s).round() as u32
    }
    /// Steps between trace samples.
    pub fn trace_every(&self) -> u32 {
        ((self.trace_dt_s / self.dt_s).round() as u32).max(1)
    }
}

/// Why a run ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum EndReason {
    RolledOver,
    AtRest,
    /// No patch sliding sideways, roll angle and rate small: it will not roll over.
    Settled,
    /// Cut at the cap still moving: neither outcome can be claimed.
    Undecided,
    Diverged,
}

/// The end conditions checked after every step of a soil trip (docs/scenario.md
/// "Outcomes of one run"); the twin of scenario.wgsl `record_step`'s.
#[derive(Clone, Copy, Debug, Default)]
pub struct EndCheck {
    rest_since: Option<f64>,
    settled_since: Option<f64>,
}

impl EndCheck {
    /// Why the run ends after the step that ended at `t`, if it does.
    pub fn after_step<T: Real>(&mut self, integ: &Integration, t: f64, o: &Observation<T>) -> Option<EndReason> {
        let phi = o.phi.f64().abs();
        if phi >= integ.phi_roll_deg.to_radians() {
            return Some(EndReason::RolledOver);
        }
        let held = |since: &mut Option<f64>, now: bool| {
            *since = if now { since.or(Some(t)) } else { None };
            since.is_some_and(|t0| t - t0 >= integ.rest_time_s)
        };
        let resting = o.speed.f64() < integ.rest_speed_mps && o.gyro.norm().f64() < integ.rest_omega_radps;
        if held(&mut self.rest_since, resting) {
            return Some(EndReason::AtRest);
        }
        let settled = o.slide.f64() < integ.settle_slide_mps
            && phi < integ.settle_roll_deg.to_radians()
            && o.gyro.x.f64().abs() < integ.settle_roll_rate_radps;
        held(&mut self.settled_since, settled).then_some(EndReason::Settled)
    }
}

impl Outcome {
    /// Whether the run decided its outcome (rolled over, at rest or settled).
    pub fn decided(&self) -> bool {
        !matches!(self.end, EndReason::Undecided | EndReason::Diverged)
    }
}

/// Outcomes of one run (docs/scenario.md "Outcomes of one run").
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Outcome {
    pub rolled_over: bool,
    /// Roll angle of largest magnitude, signed [deg].
    pub phi_max_deg: f64,
    pub t_phi_max_s: f64,
    pub t_rollover_s: Option<f64>,
    /// Largest |gyro x| [rad/s].
    pub peak_roll_rate_radps: f64,
    /// Lateral (ground Y) travel of the CoG [m].
    pub lateral_slide_m: f64,
    pub final_speed_mps: f64,
    pub t_end_s: f64,
    pub end: EndReason,
    pub diverged: bool,
}

pub use crate::io::trace::TraceRow;

/// A model instance that can be stepped: the two fidelities behind one face.
enum ModelState<'a, T: Real> {
    Simplified(&'a VehicleParams<T>, &'a SoilParams<T>, SimplifiedState<T>),
    Full(&'a VehicleParams<T>, &'a SoilParams<T>, Box<FullState<T>>),
}

impl<T: Real> ModelState<'_, T> {
    fn step(&mut self, h: T) -> Observation<T> {
        match self {
            ModelState::Simplified(p, s, st) => {
                let r = simplified_step(p, s, st, h);
                simplified_observe(p, st, &r)
            }
            ModelState::Full(p, s, st) => {
                let r = full_step(p, s, st, &Driver::none(), h);
                full_observe(p, st, &r)
            }
        }
    }
}

/// Runs one soil trip at sled speed `speed_mps` and yaw orientation `yaw_rad`.
/// Returns the outcomes and, when `trace` is set, the sampled trace.
pub fn run_soil_trip<T: Real>(
    model: ModelKind,
    vp: &VehicleParams<T>,
    soil: &SoilParams<T>,
    speed_mps: f64,
    yaw_rad: f64,
    integ: &Integration,
    trace: bool,
) -> (Outcome, Vec<TraceRow>) {
    let (v, psi) = (T::c(speed_mps), T::c(yaw_rad));
    let mut inst = match model {
        ModelKind::Simplified => ModelState::Simplified(vp, soil, simplified_initial_state(vp, v, psi)),
        ModelKind::Full => ModelState::Full(vp, soil, Box::new(full_initial_state(vp, v, psi))),
    };
    let h = T::c(integ.dt_s);
    let n_steps = integ.steps() as usize;
    let trace_every = integ.trace_every() as usize;
    let mut rows = Vec::new();
    let mut out = Outcome {
        rolled_over: false,
        phi_max_deg: 0.0,
        t_phi_max_s: 0.0,
        t_rollover_s: None,
        peak_roll_rate_radps: 0.0,
        lateral_slide_m: 0.0,
        final_speed_mps: speed_mps,
        t_end_s: 0.0,
        end: EndReason::Undecided,
        diverged: false,
    };
    let mut check = EndCheck::default();
    let mut y0 = None;
    for k in 1..=n_steps {
        let t = k as f64 * integ.dt_s;
        let o = inst.step(h);
        out.t_end_s = t;
        if o.diverged {
            out.diverged = true;
            out.end = EndReason::Diverged;
            break;
        }
        let phi = o.phi.f64();
        let y0v = *y0.get_or_insert(0.0);
        out.lateral_slide_m = o.lateral.f64() - y0v;
        out.final_speed_mps = o.speed.f64();
        if phi.abs() > out.phi_max_deg.abs().to_radians() {
            out.phi_max_deg = phi.to_degrees();
            out.t_phi_max_s = t;
        }
        out.peak_roll_rate_radps = out.peak_roll_rate_radps.max(o.gyro.x.f64().abs());
        if trace && k % trace_every == 0 {
            rows.push(trace_row(t, &o));
        }
        if let Some(end) = check.after_step(integ, t, &o) {
            out.end = end;
            if end == EndReason::RolledOver {
                out.rolled_over = true;
                out.t_rollover_s = Some(t);
            }
            break;
        }
    }
    (out, rows)
}

pub(crate) fn trace_row<T: Real>(t: f64, o: &Observation<T>) -> TraceRow {
    TraceRow {
        t_s: t,
        roll_deg: o.phi.f64().to_degrees(),
        gyro_x_radps: o.gyro.x.f64(),
        gyro_y_radps: o.gyro.y.f64(),
        gyro_z_radps: o.gyro.z.f64(),
        acc_x_mps2: o.acc.x.f64(),
        acc_y_mps2: o.acc.y.f64(),
        acc_z_mps2: o.acc.z.f64(),
        speed_mps: o.speed.f64(),
        lateral_m: o.lateral.f64(),
    }
}

/// Result of a critical-speed search in one cell (docs/scenario.md "The rollover-threshold map").
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
#[serde(tag = "status", rename_all = "snake_case")]
pub enum Critical {
    /// Smallest rolling speed found, within the resolution [m/s].
    Threshold {
        v_crit_mps: f64,
    },
    NoneInRange,
    RollsAtMin,
    /// A probe was cut at the cap still moving (neither rolled over nor settled).
    Undecided {
        speed_mps: f64,
    },
    Diverged {
        speed_mps: f64,
    },
}

/// Bisection for the smallest sled speed in [lo, hi] at which the vehicle
/// rolls over, to resolution `tol` (assumes a monotone response; the study
/// search adds a ladder that detects when it is not).
#[allow(clippy::too_many_arguments)]
pub fn critical_speed<T: Real>(
    model: ModelKind,
    vp: &VehicleParams<T>,
    soil: &SoilParams<T>,
    yaw_rad: f64,
    lo: f64,
    hi: f64,
    tol: f64,
    integ: &Integration,
) -> Critical {
    let run = |v: f64| -> Result<Outcome, std::convert::Infallible> { Ok(run_soil_trip(model, vp, soil, v, yaw_rad, integ, false).0) };
    match bisect_critical(lo, hi, tol, run) {
        Ok(c) => c,
    }
}

/// The bisection of [`critical_speed`] over any oracle `run(v)`, the
/// outcome at sled speed v (a backend's batch of one run, say). A diverged
/// or undecided probe ends it with that status: neither is a "no rollover".
pub fn bisect_critical<E>(lo: f64, hi: f64, tol: f64, mut run: impl FnMut(f64) -> Result<Outcome, E>) -> Result<Critical, E> {
    let mut rolls = |v: f64| -> Result<Result<bool, Critical>, E> {
        let o = run(v)?;
        Ok(if o.diverged {
            Err(Critical::Diverged { speed_mps: v })
        } else if o.rolled_over {
            Ok(true)
        } else if !o.decided() {
            Err(Critical::Undecided { speed_mps: v })
        } else {
            Ok(false)
        })
    };
    match rolls(lo)? {
        Err(c) => return Ok(c),
        Ok(true) => return Ok(Critical::RollsAtMin),
        Ok(false) => {}
    }
    match rolls(hi)? {
        Err(c) => return Ok(c),
        Ok(false) => return Ok(Critical::NoneInRange),
        Ok(true) => {}
    }
    let (mut a, mut b) = (lo, hi);
    while b - a > tol {
        let m = 0.5 * (a + b);
        match rolls(m)? {
            Err(c) => return Ok(c),
            Ok(true) => b = m,
            Ok(false) => a = m,
        }
    }
    Ok(Critical::Threshold { v_crit_mps: b })
}

/// The critical sliding velocity of a rigid vehicle tripped instantaneously at
/// its outer contact line (docs/model.md "Reference figures"):
/// v_c = sqrt(2 g (L - h) I_R / (M h^2)), L = sqrt(h^2 + (s/2)^2), I_R = I_x + M L^2.
pub fn rigid_trip_speed(mass: f64, inertia_xx: f64, cog_height: f64, track: f64, g: f64) -> f64 {
    let l = (cog_height * cog_height + 0.25 * track * track).sqrt();
    let i_r = inertia_xx + mass * l * l;
    (2.0 * g * (l - cog_height) * i_r / (mass * cog_height * cog_height)).sqrt()
}
