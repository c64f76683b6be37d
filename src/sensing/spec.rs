//! The sensing-study file (`studies/sensing-*.toml`): the ensemble (soil
//! trips over soil, speed and yaw; misuse maneuvers on pavement), the
//! simulated unit's errors, the detectors and their sweeps, the deadline.
//! Parse and validate; errors name the file, line and field.

use super::detector::Detector;
use crate::io::{error::Checker, soil::default_soil, DataError, VehicleFile};
use crate::simulation::sensing_run::UnitSpec;
use crate::simulation::soil_trip::Integration;
use crate::study::spec::{Axis, IntegrationSpec};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SensingFile {
    pub name: String,
    #[serde(default)]
    pub description: String,
    /// A vehicle name known to rollmap or a path (relative to the study file).
    pub vehicle: String,
    /// Output folder (relative to the working directory); `--out` overrides.
    #[serde(default)]
    pub out: Option<String>,
    /// Detector files (relative to the study file), at most four.
    pub detectors: Vec<String>,
    /// Seed of every instance's noise stream, bias and observer errors.
    #[serde(default = "d_seed")]
    pub seed: u64,
    pub soil_trips: TripAxes,
    #[serde(default)]
    pub misuse: MisuseSpec,
    #[serde(default)]
    pub unit: UnitFile,
    #[serde(default)]
    pub labels: LabelSpec,
    #[serde(default)]
    pub split: SplitSpec,
    #[serde(default)]
    pub integration: IntegrationSpec,
}

/// How the ensemble splits into the part the settings are tuned on and the
/// part every reported rate comes from (docs/sensing.md "Tuning and evaluation").
#[derive(Clone, Debug, Default, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SplitSpec {
    #[serde(default)]
    pub method: SplitMethod,
}

#[derive(Clone, Copy, Debug, Default, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum SplitMethod {
    /// Soils on a checkerboard of the soil grid (i_c + i_d + i_mu odd:
    /// evaluation), so every evaluation soil lies between tuning soils and
    /// none is tuned on; road maneuvers alternate by index. Each instance has
    /// its own noise seed, so the parts share no draw either.
    #[default]
    SoilCheckerboard,
    /// Tune and score on the whole ensemble (rates then flatter the setting).
    None,
}
fn d_seed() -> u64 {
    1
}

/// The soil trips: every combination of the axes.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TripAxes {
    pub c_s_npm: Axis,
    pub d_s_nspm: Axis,
    pub mu_sn: Axis,
    pub speed_mps: Axis,
    pub yaw_deg: Axis,
}

/// Misuse maneuvers on dry pavement (the full model with its speed controller).
#[derive(Clone, Debug, Default, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct MisuseSpec {
    #[serde(default)]
    pub step_steer: Option<StepSteerGrid>,
    #[serde(default)]
    pub sine_with_dwell: Option<SineDwellGrid>,
    #[serde(default)]
    pub fishhook: Option<FishhookGrid>,
    #[serde(default)]
    pub kerb_strike: Option<KerbStrikeGrid>,
}

/// Fishhook (NHTSA's rollover-resistance shape): ramp to the input, dwell,
/// ramp at the same rate to minus the input, hold. Defaults: full-scale
/// 720 deg/s handwheel rate and 250 ms dwell on the 1:5 model's time scale,
/// ramp 0.05 s, dwell 0.11 s. ASSUMED.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct FishhookGrid {
    pub speed_mps: Axis,
    /// Amplitude of the steering input [deg].
    pub steer_deg: Axis,
    #[serde(default = "d_start")]
    pub start_s: f64,
    #[serde(default = "d_hook_ramp")]
    pub ramp_s: f64,
    #[serde(default = "d_hook_dwell")]
    pub dwell_s: f64,
    #[serde(default = "d_road_end")]
    pub t_end_s: f64,
}
fn d_hook_ramp() -> f64 {
    0.05
}
fn d_hook_dwell() -> f64 {
    0.11
}

/// A kerb strike: the flying-floor slide onto a bed so stiff, damped and
/// shearing that it trips the vehicle like a rigid kerb at its wheels (the
/// hard-trip limit of docs/model.md; with the defaults the critical speed is
/// about 2.36 m/s at yaw 0). Meant below its critical speed: a trip-like
/// jolt that does not roll over. Labelled by its outcome like every run.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct KerbStrikeGrid {
    pub speed_mps: Axis,
    pub yaw_deg: Axis,
    #[serde(default = "d_kerb_c")]
    pub c_s_npm: f64,
    #[serde(default = "d_kerb_d")]
    pub d_s_nspm: f64,
    #[serde(default = "d_kerb_mu")]
    pub mu_sn: f64,
}
fn d_kerb_c() -> f64 {
    50000.0
}
fn d_kerb_d() -> f64 {
    2000.0
}
fn d_kerb_mu() -> f64 {
    1.0
}

#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct StepSteerGrid {
    pub speed_mps: Axis,
    /// Steering input after the step [deg] (positive turns left).
    pub steer_deg: Axis,
    #[serde(default = "d_start")]
    pub start_s: f64,
    #[serde(default = "d_ramp")]
    pub ramp_s: f64,
    #[serde(default = "d_road_end")]
    pub t_end_s: f64,
}

/// Sine with dwell (FMVSS 126 shape). Defaults: the full-scale 0.7 Hz and
/// 0.5 s dwell on the 1:5 model's time scale (times scale with sqrt(5)):
/// 1.57 Hz, 0.22 s. ASSUMED.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SineDwellGrid {
    pub speed_mps: Axis,
    /// Amplitude of the steering input [deg].
    pub steer_deg: Axis,
    #[serde(default = "d_freq")]
    pub freq_hz: f64,
    #[serde(default = "d_dwell")]
    pub dwell_s: f64,
    #[serde(default = "d_start")]
    pub start_s: f64,
    #[serde(default = "d_road_end")]
    pub t_end_s: f64,
}
fn d_start() -> f64 {
    0.5
}
fn d_ramp() -> f64 {
    0.2
}
fn d_road_end() -> f64 {
    3.0
}
fn d_freq() -> f64 {
    1.57
}
fn d_dwell() -> f64 {
    0.22
}

/// The simulated airbag control unit (docs/sensing.md "The simulated unit").
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct UnitFile {
    #[serde(default = "d_rate")]
    pub sample_rate_hz: f64,
    /// White gyro noise, 1 sigma [rad/s] (synth-series' default).
    #[serde(default = "d_noise")]
    pub gyro_noise_radps: f64,
    /// Each instance's gyro bias is drawn uniformly within +- this [rad/s].
    #[serde(default = "d_bias")]
    pub gyro_bias_radps: f64,
    /// The unit knows its bias to within +- this (uniform) [rad/s]. ASSUMED.
    #[serde(default = "d_bias_err")]
    pub bias_estimate_error_radps: f64,
    /// Gyro range [rad/s]: 300 deg/s of a full-scale unit on the model's
    /// sqrt(5)-faster time scale. ASSUMED.
    #[serde(default = "d_range")]
    pub gyro_range_radps: f64,
    /// Time constant of the rate filter of the time-to-rollover estimate [s]. ASSUMED.
    #[serde(default = "d_tau")]
    pub rate_filter_tau_s: f64,
    /// The state observer's errors at event start, 1 sigma: lateral speed
    /// [m/s] and yaw [deg]. ASSUMED.
    #[serde(default = "d_vy_err")]
    pub v_y_error_mps: f64,
    #[serde(default = "d_yaw_err")]
    pub yaw_error_deg: f64,
    /// Accelerometer white noise, 1 sigma [m/s^2] (synth-series' default) ...
    #[serde(default = "d_acc_noise")]
    pub acc_noise_mps2: f64,
    /// ... and what the unit's estimate of its constant biases misses (it
    /// zeroes them while driving before the event), drawn per instance and
    /// channel uniformly within +- this [m/s^2]. ASSUMED.
    #[serde(default = "d_acc_bias")]
    pub acc_bias_error_mps2: f64,
    /// The soil observer's window from event start [s]. ASSUMED.
    #[serde(default = "d_window")]
    pub observer_window_s: f64,
    /// When the soil observer reads |phi_hat| as its tilt feature, from
    /// event start [s]: the roll at which the bed holds the sliding vehicle
    /// (docs/sensing.md "Soil observer"). ASSUMED.
    #[serde(default = "d_tilt")]
    pub observer_tilt_s: f64,
}
fn d_tilt() -> f64 {
    0.3
}
fn d_acc_noise() -> f64 {
    0.15
}
fn d_acc_bias() -> f64 {
    0.02
}
fn d_window() -> f64 {
    0.04
}
fn d_rate() -> f64 {
    1000.0
}
fn d_noise() -> f64 {
    0.02
}
fn d_bias() -> f64 {
    0.01
}
fn d_bias_err() -> f64 {
    0.005
}
fn d_range() -> f64 {
    11.7
}
fn d_tau() -> f64 {
    0.01
}
fn d_vy_err() -> f64 {
    0.3
}
fn d_yaw_err() -> f64 {
    3.0
}
impl Default for UnitFile {
    fn default() -> Self {
        toml::from_str("").expect("every unit field has a default")
    }
}

#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct LabelSpec {
    /// A rollover's deployment deadline: |roll angle| reaches this [deg]. ASSUMED 40.
    #[serde(default = "d_deadline")]
    pub deadline_roll_deg: f64,
}
fn d_deadline() -> f64 {
    40.0
}
impl Default for LabelSpec {
    fn default() -> Self {
        LabelSpec { deadline_roll_deg: d_deadline() }
    }
}

/// A loaded, validated sensing study.
#[derive(Clone, Debug)]
pub struct SensingStudy {
    pub file: PathBuf,
    pub spec: SensingFile,
    pub vehicle: VehicleFile,
    pub integ: Integration,
    pub unit: UnitSpec,
    pub detectors: Vec<Detector>,
    /// v_eps of the soil trips' beds (the default soil's).
    pub v_eps_mps: f64,
}

impl SensingStudy {
    pub fn load(file: &Path) -> Result<Self, DataError> {
        let (src, spec) = crate::io::toml_source::TomlSource::read::<SensingFile>(file)?;
        let fail = |field: &str, problem: String| src.fail(field, problem);
        let here = src.folder();
        let vehicle = src.vehicle(&spec.vehicle)?;
        if spec.detectors.is_empty() || spec.detectors.len() > crate::physics::detectors::MAX_DETECTORS {
            return Err(fail("detectors", format!("needs 1 to {} detector files", crate::physics::detectors::MAX_DETECTORS)));
        }
        let mut detectors = vec![];
        for d in &spec.detectors {
            let det = Detector::load(&here.join(d)).map_err(|e| fail("detectors", e.to_string()))?;
            if detectors.iter().any(|x: &Detector| x.name() == det.name()) {
                return Err(fail("detectors", format!("two detectors are named `{}`", det.name())));
            }
            detectors.push(det);
        }
        for d in &detectors {
            // The study arms an observer-armed detector after the run
            // (evaluate::arm_observers), so its other lines must be merged
            // after the run too: both named detectors of the study.
            if d.spec.kind == super::detector::DetectorKind::ObserverPrecrash
                && (d.spec.fallback.is_none() || d.spec.soil_p0_radps.is_some() || d.spec.soil_phi0_deg.is_some())
            {
                return Err(fail(
                    "detectors",
                    format!(
                        "detector `{}`: in a sensing study an observer-armed detector names its fallback (`fallback`) and, if any, its soft-soil line (`soil_line`): phase-plane detectors of the study, not p0_radps / soil_p0_radps of its own",
                        d.name()
                    ),
                ));
            }
            for name in d.spec.soil_line.iter().chain(d.spec.fallback.iter()) {
                if !detectors.iter().any(|x| x.name() == name && x.spec.kind == super::detector::DetectorKind::PhasePlane) {
                    return Err(fail(
                        "detectors",
                        format!("detector `{}` falls back on `{name}` (fallback or soil_line), which is not a phase-plane detector of this study", d.name()),
                    ));
                }
            }
        }
        let c = Checker { file };
        let positive_axis = |key: &str, a: &Axis| -> Result<(), DataError> {
            let v = a.values();
            if v.is_empty() {
                return Err(fail(key, "has no values".into()));
            }
            for x in v {
                c.positive(key, x).map_err(|e| fail(key, e.to_string()))?;
            }
            Ok(())
        };
        let t = &spec.soil_trips;
        positive_axis("soil_trips.c_s_npm", &t.c_s_npm)?;
        positive_axis("soil_trips.d_s_nspm", &t.d_s_nspm)?;
        positive_axis("soil_trips.mu_sn", &t.mu_sn)?;
        positive_axis("soil_trips.speed_mps", &t.speed_mps)?;
        for y in t.yaw_deg.values() {
            if !(0.0..=90.0).contains(&y) {
                return Err(fail("soil_trips.yaw_deg", format!("must lie in [0, 90] deg, got {y}")));
            }
        }
        if let Some(s) = &spec.misuse.step_steer {
            positive_axis("misuse.step_steer.speed_mps", &s.speed_mps)?;
            if s.steer_deg.values().iter().any(|d| !d.is_finite() || d.abs() > 60.0) {
                return Err(fail("misuse.step_steer.steer_deg", "must lie in [-60, 60] deg".into()));
            }
            if !(s.start_s >= 0.0 && s.ramp_s > 0.0 && s.t_end_s > s.start_s + s.ramp_s && s.t_end_s <= 30.0) {
                return Err(fail("misuse.step_steer.t_end_s", "needs start_s >= 0, ramp_s > 0, start + ramp < t_end_s <= 30 s".into()));
            }
        }
        if let Some(s) = &spec.misuse.sine_with_dwell {
            positive_axis("misuse.sine_with_dwell.speed_mps", &s.speed_mps)?;
            if s.steer_deg.values().iter().any(|d| !d.is_finite() || d.abs() > 60.0) {
                return Err(fail("misuse.sine_with_dwell.steer_deg", "must lie in [-60, 60] deg".into()));
            }
            if !(s.freq_hz > 0.0 && s.dwell_s >= 0.0 && s.start_s >= 0.0) {
                return Err(fail("misuse.sine_with_dwell.freq_hz", "needs freq_hz > 0, dwell_s >= 0, start_s >= 0".into()));
            }
            if !(s.t_end_s > s.start_s + 1.0 / s.freq_hz + s.dwell_s && s.t_end_s <= 30.0) {
                return Err(fail("misuse.sine_with_dwell.t_end_s", "must leave the whole maneuver before it (and be <= 30 s)".into()));
            }
        }
        if let Some(s) = &spec.misuse.fishhook {
            positive_axis("misuse.fishhook.speed_mps", &s.speed_mps)?;
            if s.steer_deg.values().iter().any(|d| !d.is_finite() || d.abs() > 60.0) {
                return Err(fail("misuse.fishhook.steer_deg", "must lie in [-60, 60] deg".into()));
            }
            if !(s.start_s >= 0.0
                && s.ramp_s > 0.0
                && s.dwell_s >= 0.0
                && s.t_end_s > s.start_s + 3.0 * s.ramp_s + s.dwell_s
                && s.t_end_s <= 30.0)
            {
                return Err(fail(
                    "misuse.fishhook.t_end_s",
                    "needs start_s >= 0, ramp_s > 0, dwell_s >= 0 and the whole maneuver before t_end_s <= 30 s".into(),
                ));
            }
        }
        if let Some(s) = &spec.misuse.kerb_strike {
            positive_axis("misuse.kerb_strike.speed_mps", &s.speed_mps)?;
            for (k, v) in [
                ("misuse.kerb_strike.c_s_npm", s.c_s_npm),
                ("misuse.kerb_strike.d_s_nspm", s.d_s_nspm),
                ("misuse.kerb_strike.mu_sn", s.mu_sn),
            ] {
                c.positive(k, v).map_err(|e| fail(k, e.to_string()))?;
            }
            if s.yaw_deg.values().iter().any(|y| !(0.0..=90.0).contains(y)) {
                return Err(fail("misuse.kerb_strike.yaw_deg", "must lie in [0, 90] deg".into()));
            }
        }
        let i = &spec.integration;
        if !(i.dt_s > 0.0 && i.dt_s <= 0.01) {
            return Err(fail("integration.dt_s", format!("must lie in (0, 0.01] s, got {}", i.dt_s)));
        }
        if !(i.t_end_s > 0.0 && i.t_end_s <= 60.0) {
            return Err(fail("integration.t_end_s", format!("must lie in (0, 60] s, got {}", i.t_end_s)));
        }
        let integ = Integration { dt_s: i.dt_s, t_end_s: i.t_end_s, phi_roll_deg: i.phi_roll_deg, ..Default::default() };
        let u = &spec.unit;
        let every = 1.0 / (u.sample_rate_hz * integ.dt_s);
        if !(u.sample_rate_hz > 0.0 && every >= 1.0 - 1e-9 && (every - every.round()).abs() < 1e-6) {
            return Err(fail(
                "unit.sample_rate_hz",
                format!("the sample interval must be a whole number of integration steps ({} s), got {} Hz", integ.dt_s, u.sample_rate_hz),
            ));
        }
        for (k, v) in [
            ("unit.gyro_noise_radps", u.gyro_noise_radps),
            ("unit.gyro_bias_radps", u.gyro_bias_radps),
            ("unit.bias_estimate_error_radps", u.bias_estimate_error_radps),
            ("unit.v_y_error_mps", u.v_y_error_mps),
            ("unit.yaw_error_deg", u.yaw_error_deg),
            ("unit.acc_noise_mps2", u.acc_noise_mps2),
            ("unit.acc_bias_error_mps2", u.acc_bias_error_mps2),
        ] {
            c.non_negative(k, v).map_err(|e| fail(k, e.to_string()))?;
        }
        c.positive("unit.gyro_range_radps", u.gyro_range_radps).map_err(|e| fail("unit.gyro_range_radps", e.to_string()))?;
        c.positive("unit.rate_filter_tau_s", u.rate_filter_tau_s).map_err(|e| fail("unit.rate_filter_tau_s", e.to_string()))?;
        // A time of the soil observer from event start, in whole IMU samples.
        let imu_samples = |field: &str, t_s: f64| {
            let n = (t_s * u.sample_rate_hz).round();
            if n >= 1.0 && t_s <= 1.0 {
                Ok(n as u32)
            } else {
                Err(fail(field, format!("must be at least one IMU sample and at most 1 s, got {t_s} s")))
            }
        };
        let window = imu_samples("unit.observer_window_s", u.observer_window_s)?;
        let tilt = imu_samples("unit.observer_tilt_s", u.observer_tilt_s)?;
        let deadline = spec.labels.deadline_roll_deg;
        if !(deadline > 0.0 && deadline <= integ.phi_roll_deg) {
            return Err(fail("labels.deadline_roll_deg", format!("must lie in (0, {}] deg (the rollover angle)", integ.phi_roll_deg)));
        }
        let unit = UnitSpec {
            sample_every: every.round() as u32,
            gyro_noise_radps: u.gyro_noise_radps,
            gyro_range_radps: u.gyro_range_radps,
            rate_filter_tau_s: u.rate_filter_tau_s,
            deadline_roll_deg: deadline,
            acc_noise_mps2: u.acc_noise_mps2,
            observer_window: window,
            observer_tilt: tilt,
        };
        let v_eps_mps = default_soil()?.v_eps_mps;
        Ok(SensingStudy { file: file.to_path_buf(), spec, vehicle, integ, unit, detectors, v_eps_mps })
    }

    /// The soil observer's window as the unit runs it [s] (whole IMU samples).
    pub fn observer_window_s(&self) -> f64 {
        self.unit.observer_window as f64 / self.spec.unit.sample_rate_hz
    }

    /// When the soil observer reads its tilt feature [s] (a whole IMU sample).
    pub fn observer_tilt_s(&self) -> f64 {
        self.unit.observer_tilt as f64 / self.spec.unit.sample_rate_hz
    }

    /// Slots of the observer-armed detectors not yet fitted.
    pub fn unfitted_observers(&self) -> Vec<usize> {
        (0..self.detectors.len())
            .filter(|&k| {
                self.detectors[k].spec.kind == super::detector::DetectorKind::ObserverPrecrash && self.detectors[k].observer().is_none()
            })
            .collect()
    }

    /// The study with observer fits (per slot; None leaves a detector as it is).
    pub fn with_observers(&self, fits: &[Option<super::observer::ObserverFit>]) -> SensingStudy {
        let mut s = self.clone();
        for (d, f) in s.detectors.iter_mut().zip(fits) {
            if let Some(f) = f {
                d.spec.observer = Some(f.clone());
            }
        }
        s
    }

    /// Every setting of every detector, in slot order, with (detector, swept value).
    pub fn settings(&self) -> Vec<(usize, f64, crate::physics::detectors::Setting<f64>)> {
        let mut out = vec![];
        for (slot, d) in self.detectors.iter().enumerate() {
            for v in d.sweep_values() {
                out.push((slot, v, d.setting(slot, v)));
            }
        }
        out
    }

    /// A fingerprint of everything that determines the events: the file, the
    /// detectors and their maps, the vehicle, rollmap's version.
    pub fn fingerprint(&self) -> String {
        use sha2::{Digest, Sha256};
        let mut h = Sha256::new();
        h.update(serde_json::to_string(&self.spec).unwrap());
        for d in &self.detectors {
            h.update(serde_json::to_string(&d.spec).unwrap());
            if let Some(m) = &d.map {
                h.update(format!("{:?}", m.rows));
            }
            if let Some(m) = &d.soil_map {
                h.update(format!("{:?}", m.maps.iter().map(|x| &x.rows).collect::<Vec<_>>()));
            }
        }
        h.update(format!("{:?}", self.vehicle));
        h.update(env!("CARGO_PKG_VERSION"));
        h.finalize().iter().take(12).map(|b| format!("{b:02x}")).collect()
    }
}
