//! Detector files (`studies/detectors/*.toml`): one detector, its
//! thresholds with their units, and the sweep of threshold settings a sensing
//! study evaluates at once. A tuned detector is written back in the same
//! format, without a sweep, so `rollmap sensing --series DIR --detector FILE`
//! loads it. See docs/sensing.md "Detector files".

use super::map_lookup::SoilMap;
use super::map_lookup::{PrecrashMap, SoilClass};
use super::observer::ObserverFit;
use crate::io::{error::Checker, DataError};
use crate::physics::detectors::{
    Setting, KIND_ENERGY, KIND_MAP_PRECRASH, KIND_OBSERVER_PRECRASH, KIND_PHASE_PLANE, KIND_TIME_TO_ROLLOVER, MAX_SETTINGS,
};
use crate::simulation::soil_trip::ModelKind;
use crate::study::spec::Axis;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The detector kinds (docs/sensing.md "Detectors").
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DetectorKind {
    /// gyro_x >= p0 (1 - phi_hat / phi0).
    PhasePlane,
    /// 0.5 I_e gyro_x^2 >= k m g dH(phi_hat).
    Energy,
    /// Armed at event start from the threshold map, fired on a confirming roll rate.
    MapPrecrash,
    /// The extrapolated roll angle reaches the tipping angle within the horizon.
    TimeToRollover,
    /// The combined detector: armed once the soil observer's window has
    /// passed, from its estimate of the critical speed (fitted against a map
    /// over soil classes), fired on a confirming roll rate, with a phase-plane
    /// line as the fallback.
    ObserverPrecrash,
}

impl DetectorKind {
    pub fn code(self) -> u32 {
        match self {
            DetectorKind::PhasePlane => KIND_PHASE_PLANE,
            DetectorKind::Energy => KIND_ENERGY,
            DetectorKind::MapPrecrash => KIND_MAP_PRECRASH,
            DetectorKind::TimeToRollover => KIND_TIME_TO_ROLLOVER,
            DetectorKind::ObserverPrecrash => KIND_OBSERVER_PRECRASH,
        }
    }
    /// Whether the kind arms before the roll builds up (its lead over the phase plane is reported).
    pub fn is_precrash(self) -> bool {
        matches!(self, DetectorKind::MapPrecrash | DetectorKind::ObserverPrecrash)
    }
    /// The one parameter a sweep of this kind varies.
    pub fn swept(self) -> &'static str {
        match self {
            DetectorKind::PhasePlane => "scale",
            DetectorKind::Energy => "k",
            DetectorKind::MapPrecrash => "margin_mps",
            DetectorKind::TimeToRollover => "horizon_s",
            DetectorKind::ObserverPrecrash => "margin_sd",
        }
    }
}

/// A sweep: the values of the kind's swept parameter (`scale` multiplies
/// p0 and phi0 together; the others replace the parameter).
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Sweep {
    pub parameter: String,
    pub values: Axis,
}

/// A detector file as written.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct DetectorFile {
    pub name: String,
    #[serde(default)]
    pub description: String,
    pub kind: DetectorKind,
    /// Phase plane: roll-rate threshold at phi_hat = 0 [rad/s] ...
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub p0_radps: Option<f64>,
    /// ... and the roll angle where the line reaches rate 0 [deg].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub phi0_deg: Option<f64>,
    /// Energy: factor on the potential barrier [-].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub k: Option<f64>,
    /// Map-based pre-crash: arm when |v_y_hat| >= v_crit,lat - margin [m/s] ...
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub margin_mps: Option<f64>,
    /// ... fire once armed when the roll rate reaches this [rad/s] ...
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub confirm_radps: Option<f64>,
    /// ... reading this map.csv (relative to the detector file) ...
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub map: Option<String>,
    /// ... its rows of this model ...
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub model: Option<ModelKind>,
    /// ... at the soil the unit assumes.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub soil_class: Option<SoilClass>,
    /// Time to rollover: horizon T [s].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub horizon_s: Option<f64>,
    /// Observer-armed pre-crash: arm when ln |v_y_hat| - ln v_crit,lat_hat >=
    /// margin_sd sigma (sigma: the observer's residual sd) [-] ...
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub margin_sd: Option<f64>,
    /// ... a map without a threshold at a soil means v_crit above this (the
    /// map study's highest searched speed) [m/s] ...
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub map_speed_max_mps: Option<f64>,
    /// ... and the fitted observer (written by `rollmap sensing` into the
    /// tuned file; fitted on the study's tuning part when absent). Its fallback
    /// is the phase plane of `p0_radps` and `phi0_deg`, or, in a sensing
    /// study, `fallback`: the name of the study's phase-plane detector, at the
    /// setting tuned for it (the tuned file then holds its p0 and phi0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fallback: Option<String>,
    /// ... and its soft-soil line: a phase plane (p0 [rad/s], phi0 [deg]) that
    /// fires where the observer recognised a soft-soil trip like those it was
    /// fitted on (absent: none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub soil_p0_radps: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub soil_phi0_deg: Option<f64>,
    /// ... or, in a sensing study, `soil_line`: the name of the study's
    /// phase-plane detector, at its most sensitive setting with no misuse
    /// fire among the tuning part's soft-soil trips (the tuned file then holds
    /// it as soil_p0_radps, soil_phi0_deg).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub soil_line: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub observer: Option<ObserverFit>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sweep: Option<Sweep>,
}

/// A loaded, validated detector.
#[derive(Clone, Debug)]
pub struct Detector {
    pub file: PathBuf,
    pub spec: DetectorFile,
    /// The map (map-based pre-crash only).
    pub map: Option<PrecrashMap>,
    /// The map over soil classes (observer-armed pre-crash only).
    pub soil_map: Option<SoilMap>,
}

impl Detector {
    pub fn load(file: &Path) -> Result<Self, DataError> {
        let spec: DetectorFile = crate::io::error::read_toml(file)?;
        let c = Checker { file };
        let need = |field: &str, v: Option<f64>| -> Result<f64, DataError> {
            v.ok_or_else(|| DataError::Field {
                file: file.to_path_buf(),
                field: field.into(),
                problem: format!("is required for kind {:?}", spec.kind),
            })
        };
        c.rule(
            "name",
            !spec.name.is_empty() && spec.name.chars().all(|ch| ch.is_ascii_alphanumeric() || ch == '-' || ch == '_'),
            "must be non-empty letters, digits, - or _",
        )?;
        let mut map = None;
        let mut soil_map = None;
        let map_path = |m: &Option<String>| -> Result<PathBuf, DataError> {
            let m = m.as_ref().ok_or_else(|| DataError::Field {
                file: file.to_path_buf(),
                field: "map".into(),
                problem: format!("is required for kind {:?} (a study's map.csv)", spec.kind),
            })?;
            Ok(file.parent().unwrap_or(Path::new(".")).join(m))
        };
        match spec.kind {
            DetectorKind::PhasePlane => {
                c.positive("p0_radps", need("p0_radps", spec.p0_radps)?)?;
                c.range("phi0_deg", need("phi0_deg", spec.phi0_deg)?, 1.0, 180.0)?;
            }
            DetectorKind::Energy => c.non_negative("k", need("k", spec.k)?)?,
            DetectorKind::MapPrecrash => {
                c.finite("margin_mps", need("margin_mps", spec.margin_mps)?)?;
                c.positive("confirm_radps", need("confirm_radps", spec.confirm_radps)?)?;
                let m = spec.map.as_ref().ok_or_else(|| DataError::Field {
                    file: file.to_path_buf(),
                    field: "map".into(),
                    problem: "is required for kind map_precrash (a study's map.csv)".into(),
                })?;
                let soil = spec.soil_class.ok_or_else(|| DataError::Field {
                    file: file.to_path_buf(),
                    field: "soil_class".into(),
                    problem: "is required for kind map_precrash: { c_s_npm, d_s_nspm, mu_sn } of a soil in the map".into(),
                })?;
                let path = file.parent().unwrap_or(Path::new(".")).join(m);
                let model = spec.model.unwrap_or(ModelKind::Full);
                map = Some(PrecrashMap::load(&path, model, soil).map_err(|e| DataError::Field {
                    file: file.to_path_buf(),
                    field: "map".into(),
                    problem: format!("{e:#}"),
                })?);
            }
            DetectorKind::TimeToRollover => c.positive("horizon_s", need("horizon_s", spec.horizon_s)?)?,
            DetectorKind::ObserverPrecrash => {
                c.finite("margin_sd", need("margin_sd", spec.margin_sd)?)?;
                c.positive("confirm_radps", need("confirm_radps", spec.confirm_radps)?)?;
                if spec.fallback.is_none() {
                    c.positive(
                        "p0_radps",
                        need("p0_radps", spec.p0_radps).map_err(|_| DataError::Field {
                            file: file.to_path_buf(),
                            field: "p0_radps".into(),
                            problem: "is required for kind observer_precrash without `fallback` (the fallback phase plane's p0 and phi0)"
                                .into(),
                        })?,
                    )?;
                    c.range("phi0_deg", need("phi0_deg", spec.phi0_deg)?, 1.0, 180.0)?;
                }
                c.positive("map_speed_max_mps", need("map_speed_max_mps", spec.map_speed_max_mps)?)?;
                c.rule(
                    "soil_p0_radps",
                    spec.soil_p0_radps.is_some() == spec.soil_phi0_deg.is_some(),
                    "the soft-soil line needs both soil_p0_radps and soil_phi0_deg (or neither)",
                )?;
                c.rule(
                    "soil_line",
                    !(spec.soil_line.is_some() && spec.soil_p0_radps.is_some()),
                    "give the soft-soil line as soil_line or as soil_p0_radps and soil_phi0_deg, not both",
                )?;
                if let (Some(p0), Some(phi0)) = (spec.soil_p0_radps, spec.soil_phi0_deg) {
                    c.positive("soil_p0_radps", p0)?;
                    c.range("soil_phi0_deg", phi0, 1.0, 180.0)?;
                }
                let path = map_path(&spec.map)?;
                let model = spec.model.unwrap_or(ModelKind::Full);
                soil_map = Some(SoilMap::load(&path, model).map_err(|e| DataError::Field {
                    file: file.to_path_buf(),
                    field: "map".into(),
                    problem: format!("{e:#}"),
                })?);
                if let Some(o) = &spec.observer {
                    c.positive("observer.window_s", o.window_s)?;
                    c.positive("observer.tilt_s", o.tilt_s)?;
                    c.positive("observer.censor_mps", o.censor_mps)?;
                    c.non_negative("observer.sigma", o.sigma)?;
                    for x in o.soil.iter().flatten() {
                        c.finite("observer", *x)?;
                    }
                }
            }
        }
        if let Some(s) = &spec.sweep {
            c.rule(
                "sweep.parameter",
                s.parameter == spec.kind.swept(),
                format!("a {:?} detector sweeps `{}`, not `{}`", spec.kind, spec.kind.swept(), s.parameter),
            )?;
            let v = s.values.values();
            c.rule("sweep.values", !v.is_empty() && v.len() <= MAX_SETTINGS, format!("needs 1 to {MAX_SETTINGS} values, got {}", v.len()))?;
            for x in &v {
                c.finite("sweep.values", *x)?;
            }
        }
        Ok(Detector { file: file.to_path_buf(), spec, map, soil_map })
    }

    pub fn name(&self) -> &str {
        &self.spec.name
    }

    /// The swept values, ascending and distinct, as the kernel evaluates a
    /// sweep (physics::detectors::sweep_fired_count); one, the file's own
    /// setting, when there is no sweep.
    pub fn sweep_values(&self) -> Vec<f64> {
        match &self.spec.sweep {
            Some(s) => {
                let mut v = s.values.values();
                v.sort_by(f64::total_cmp);
                v.dedup();
                v
            }
            None => vec![self.base_value()],
        }
    }

    /// The file's value of the swept parameter.
    pub fn base_value(&self) -> f64 {
        let s = &self.spec;
        match s.kind {
            DetectorKind::PhasePlane => 1.0,
            DetectorKind::Energy => s.k.unwrap_or_default(),
            DetectorKind::MapPrecrash => s.margin_mps.unwrap_or_default(),
            DetectorKind::TimeToRollover => s.horizon_s.unwrap_or_default(),
            DetectorKind::ObserverPrecrash => s.margin_sd.unwrap_or_default(),
        }
    }

    /// The fitted observer (observer-armed pre-crash, once fitted).
    pub fn observer(&self) -> Option<&ObserverFit> {
        self.spec.observer.as_ref()
    }

    /// The kernel setting of swept value `v`, for detector slot `slot`.
    /// An observer-armed detector not yet fitted never arms (its fallback still fires).
    pub fn setting(&self, slot: usize, v: f64) -> Setting<f64> {
        let s = &self.spec;
        let (a, b) = match s.kind {
            DetectorKind::PhasePlane => (v * s.p0_radps.unwrap_or_default(), v * s.phi0_deg.unwrap_or_default().to_radians()),
            DetectorKind::Energy => (v, 0.0),
            DetectorKind::MapPrecrash => (v, s.confirm_radps.unwrap_or_default()),
            DetectorKind::TimeToRollover => (v, 0.0),
            DetectorKind::ObserverPrecrash => (
                self.observer().map(|o| v * o.sigma).unwrap_or(crate::sensing::map_lookup::ARM_SENTINEL_MPS),
                s.confirm_radps.unwrap_or_default(),
            ),
        };
        let mut set = Setting::simple(s.kind.code(), slot as u32, a, b);
        if s.kind == DetectorKind::ObserverPrecrash {
            // A study's fallback detector is merged after the run (evaluate::merge_fallbacks).
            set.fallback_p0 = if s.fallback.is_some() { 1.0e9 } else { s.p0_radps.unwrap_or_default() };
            set.fallback_phi0 = if s.fallback.is_some() { 1.0e9 } else { s.phi0_deg.unwrap_or_default().to_radians() };
            // A study's soil line is merged after the run too (evaluate::evaluate).
            set.soil_p0 = s.soil_p0_radps.unwrap_or(1.0e9);
            set.soil_phi0 = s.soil_phi0_deg.map(f64::to_radians).unwrap_or(1.0e9);
            let (lo, hi) = self.observer().map(|o| o.soil_domain()).unwrap_or((1.0, -1.0));
            set.sink_lo = lo;
            set.sink_hi = hi;
        }
        set
    }

    /// The setting in words, e.g. `p0 2.40 rad/s, phi0 48.0 deg`.
    pub fn describe(&self, v: f64) -> String {
        let s = &self.spec;
        match s.kind {
            DetectorKind::PhasePlane => {
                format!(
                    "p0 {:.2} rad/s, phi0 {:.1} deg (scale {v:.3})",
                    v * s.p0_radps.unwrap_or_default(),
                    v * s.phi0_deg.unwrap_or_default()
                )
            }
            DetectorKind::Energy => format!("k {v:.3}"),
            DetectorKind::MapPrecrash => format!("margin {v:.2} m/s, confirm {:.2} rad/s", s.confirm_radps.unwrap_or_default()),
            DetectorKind::TimeToRollover => format!("horizon {v:.3} s"),
            DetectorKind::ObserverPrecrash => {
                let fallback = match &s.fallback {
                    Some(f) => format!("fallback `{f}` (tuned)"),
                    None => {
                        format!("fallback p0 {:.2} rad/s phi0 {:.1} deg", s.p0_radps.unwrap_or_default(), s.phi0_deg.unwrap_or_default())
                    }
                };
                let soil = match (s.soil_p0_radps, s.soil_phi0_deg, &s.soil_line) {
                    (Some(p0), Some(phi0), _) => format!(", soft-soil line p0 {p0:.2} rad/s phi0 {phi0:.1} deg"),
                    (_, _, Some(name)) => format!(", soft-soil line `{name}` (tuned on soft-soil trips)"),
                    _ => String::new(),
                };
                format!("margin {v:.2} sd, confirm {:.2} rad/s, {fallback}{soil}", s.confirm_radps.unwrap_or_default())
            }
        }
    }

    /// The detector file of one tuned setting: the swept value folded into the
    /// parameters, no sweep, the map referenced as `map_ref`, a study's
    /// fallback detector replaced by its tuned line `fallback_line` (p0 [rad/s], phi0 [deg]).
    pub fn tuned(&self, v: f64, map_ref: Option<String>, fallback_line: Option<(f64, f64)>, soil_line: Option<(f64, f64)>) -> DetectorFile {
        let mut f = self.spec.clone();
        f.sweep = None;
        if let Some((p0, phi0)) = soil_line {
            f.soil_line = None;
            f.soil_p0_radps = Some(p0);
            f.soil_phi0_deg = Some(phi0);
        }
        if let Some((p0, phi0)) = fallback_line {
            f.fallback = None;
            f.p0_radps = Some(p0);
            f.phi0_deg = Some(phi0);
        }
        match f.kind {
            DetectorKind::PhasePlane => {
                f.p0_radps = f.p0_radps.map(|p| p * v);
                f.phi0_deg = f.phi0_deg.map(|p| p * v);
            }
            DetectorKind::Energy => f.k = Some(v),
            DetectorKind::MapPrecrash => {
                f.margin_mps = Some(v);
                f.map = map_ref;
            }
            DetectorKind::TimeToRollover => f.horizon_s = Some(v),
            DetectorKind::ObserverPrecrash => {
                f.margin_sd = Some(v);
                f.map = map_ref;
            }
        }
        f
    }
}
