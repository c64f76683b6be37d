//! The study file (`studies/*.toml`): vehicle, models, grid axes, the
//! sled-speed search, integration settings, output folder. Parse and validate;
//! errors name the file, line and field.

use crate::io::{soil::default_soil, DataError, SoilFile, VehicleFile};
use crate::simulation::soil_trip::{Integration, ModelKind};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct StudyFile {
    pub name: String,
    #[serde(default)]
    pub description: String,
    /// A vehicle name known to rollmap or a path (relative to the study file).
    pub vehicle: String,
    pub models: Vec<ModelKind>,
    /// Output folder (relative to the working directory); `--out` overrides.
    #[serde(default)]
    pub out: Option<String>,
    pub axes: Axes,
    pub search: Search,
    #[serde(default)]
    pub integration: IntegrationSpec,
    /// `soil = "PATH"` (a soil file, e.g. a calibration's soil.toml, relative
    /// to the study file: the base soil, effects included; a soil axis given
    /// overrides its value) or a `[soil]` table (the default soil's settings).
    #[serde(default)]
    pub soil: SoilRef,
    /// `posterior = "CALIBRATION_OUT"` (a `rollmap calibrate --out` folder,
    /// relative to the study file): each cell's P(rollover) over the
    /// calibration's posterior and its critical speed's quantiles, over sled
    /// speed (the search range) and yaw; no soil axes.
    #[serde(default)]
    pub posterior: Option<String>,
    #[serde(default)]
    pub plot: PlotSpec,
    /// The maneuver of every cell: `soil_trip` (the default and, for a
    /// threshold map, the only one; step-steer studies are `rollmap
    /// steady-state` files with their own `[maneuver]` section).
    #[serde(default)]
    pub maneuver: Option<String>,
}

/// An axis: a list of values, or `{ from, to, steps, spacing = "linear" | "log" }`.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(untagged)]
pub enum Axis {
    List(Vec<f64>),
    Range {
        from: f64,
        to: f64,
        steps: usize,
        #[serde(default)]
        spacing: Spacing,
    },
}

#[derive(Clone, Copy, Debug, Default, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum Spacing {
    #[default]
    Linear,
    Log,
}

#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Axes {
    /// The soil axes may be left out when the study names a soil file (its value is then the one value).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub c_s_npm: Option<Axis>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub d_s_nspm: Option<Axis>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mu_sn: Option<Axis>,
    pub yaw_deg: Axis,
}

#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Search {
    pub speed_min_mps: f64,
    pub speed_max_mps: f64,
    pub resolution_mps: f64,
    /// Speeds of the coarse ladder (from min to max) that detects cells with no
    /// rollover in range, rollover at the lowest speed, or a non-monotone response.
    #[serde(default = "default_ladder")]
    pub ladder_steps: usize,
}

fn default_ladder() -> usize {
    12
}

#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct IntegrationSpec {
    #[serde(default = "d_dt")]
    pub dt_s: f64,
    #[serde(default = "d_t_end")]
    pub t_end_s: f64,
    #[serde(default = "d_phi")]
    pub phi_roll_deg: f64,
}
fn d_dt() -> f64 {
    Integration::default().dt_s
}
fn d_t_end() -> f64 {
    Integration::default().t_end_s
}
fn d_phi() -> f64 {
    Integration::default().phi_roll_deg
}
impl Default for IntegrationSpec {
    fn default() -> Self {
        IntegrationSpec { dt_s: d_dt(), t_end_s: d_t_end(), phi_roll_deg: d_phi() }
    }
}

/// The soil of a study: a soil file, or settings of the default soil.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(untagged)]
pub enum SoilRef {
    File(String),
    Table(SoilSpec),
}

impl Default for SoilRef {
    fn default() -> Self {
        SoilRef::Table(SoilSpec::default())
    }
}

#[derive(Clone, Debug, Default, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SoilSpec {
    /// Regularisation speed of the soil shear direction; default: the default soil's.
    pub v_eps_mps: Option<f64>,
}

/// Which two axes the heatmaps show (x, y); the others make one map per value combination.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PlotSpec {
    #[serde(default = "d_x")]
    pub x: AxisName,
    #[serde(default = "d_y")]
    pub y: AxisName,
}
fn d_x() -> AxisName {
    AxisName::MuSn
}
fn d_y() -> AxisName {
    AxisName::CSNpm
}
impl Default for PlotSpec {
    fn default() -> Self {
        PlotSpec { x: d_x(), y: d_y() }
    }
}

#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq, Eq, Hash)]
pub enum AxisName {
    #[serde(rename = "c_s_npm")]
    CSNpm,
    #[serde(rename = "d_s_nspm")]
    DSNspm,
    #[serde(rename = "mu_sn")]
    MuSn,
    #[serde(rename = "yaw_deg")]
    YawDeg,
}

impl AxisName {
    pub const ALL: [AxisName; 4] = [AxisName::CSNpm, AxisName::DSNspm, AxisName::MuSn, AxisName::YawDeg];
    pub fn key(self) -> &'static str {
        match self {
            AxisName::CSNpm => "c_s_npm",
            AxisName::DSNspm => "d_s_nspm",
            AxisName::MuSn => "mu_sn",
            AxisName::YawDeg => "yaw_deg",
        }
    }
    pub fn label(self) -> &'static str {
        match self {
            AxisName::CSNpm => "soil stiffness c_S [N/m]",
            AxisName::DSNspm => "soil damping d_S [N s/m]",
            AxisName::MuSn => "shear number mu_SN [-]",
            AxisName::YawDeg => "yaw psi [deg]",
        }
    }
    /// The quantity's symbol and unit, for titles: `d_S = 500 N s/m`.
    pub fn symbol_unit(self) -> (&'static str, &'static str) {
        match self {
            AxisName::CSNpm => ("c_S", "N/m"),
            AxisName::DSNspm => ("d_S", "N s/m"),
            AxisName::MuSn => ("mu_SN", ""),
            AxisName::YawDeg => ("yaw", "deg"),
        }
    }
    /// `value` of this axis as a reader writes it: `d_S = 500 N s/m`, `yaw 15 deg`.
    pub fn describe(self, value: &str) -> String {
        let value = value.strip_suffix(".0").unwrap_or(value);
        match self.symbol_unit() {
            ("yaw", u) => format!("yaw {value} {u}"),
            (s, "") => format!("{s} = {value}"),
            (s, u) => format!("{s} = {value} {u}"),
        }
    }
    pub fn index(self) -> usize {
        self as usize
    }
}

impl Axis {
    pub fn values(&self) -> Vec<f64> {
        match self {
            Axis::List(v) => v.clone(),
            Axis::Range { from, to, steps, spacing } => {
                if *steps == 1 {
                    return vec![*from];
                }
                (0..*steps)
                    .map(|i| {
                        let f = i as f64 / (*steps - 1) as f64;
                        let v = match spacing {
                            Spacing::Linear => from + f * (to - from),
                            Spacing::Log => (from.ln() + f * (to.ln() - from.ln())).exp(),
                        };
                        round_significant(v, 6)
                    })
                    .collect()
            }
        }
    }
}

/// Rounds to `digits` significant digits, so that generated axis values are
/// the clean numbers a user would type (1000, not 999.9999999999998).
fn round_significant(v: f64, digits: i32) -> f64 {
    if v == 0.0 || !v.is_finite() {
        return v;
    }
    let scale = 10f64.powi(digits - 1 - v.abs().log10().floor() as i32);
    (v * scale).round() / scale
}

/// A loaded, validated study.
#[derive(Clone, Debug)]
pub struct Study {
    pub file: PathBuf,
    pub spec: StudyFile,
    pub vehicle: VehicleFile,
    pub integ: Integration,
    pub v_eps_mps: f64,
    /// The base soil: the soil file's (effects included), or the default soil's settings.
    pub base_soil: SoilFile,
    /// Axis values in the order of [`AxisName::ALL`].
    pub axes: [Vec<f64>; 4],
}

impl Study {
    pub fn load(file: &Path) -> Result<Self, DataError> {
        let (src, spec) = crate::io::toml_source::TomlSource::read::<StudyFile>(file)?;
        let fail = |field: &str, problem: String| src.fail(field, problem);
        let vehicle = src.vehicle(&spec.vehicle)?;
        if spec.models.is_empty() {
            return Err(fail("models", "needs at least one of \"simplified\", \"full\"".into()));
        }
        let mut models = spec.models.clone();
        models.sort();
        models.dedup();
        if models.len() != spec.models.len() {
            return Err(fail("models", "lists a model twice".into()));
        }
        let base_soil = match (&spec.soil, &spec.posterior) {
            (_, Some(dir)) => {
                // The calibration's point estimate (its soil.toml) stands for the cell's soil.
                let p = file.parent().unwrap_or(Path::new(".")).join(dir).join("soil.toml");
                SoilFile::load_file(&p).map_err(|e| fail("posterior", format!("{e} (a `rollmap calibrate --out` folder?)")))?
            }
            (SoilRef::File(f), None) => {
                let p = file.parent().unwrap_or(Path::new(".")).join(f);
                SoilFile::load_file(&p).map_err(|e| fail("soil", e.to_string()))?
            }
            (SoilRef::Table(t), None) => {
                let v_eps_mps = match t.v_eps_mps {
                    Some(v) if v > 0.0 && v.is_finite() => v,
                    Some(v) => return Err(fail("soil.v_eps_mps", format!("must be > 0, got {v}"))),
                    None => default_soil()?.v_eps_mps,
                };
                SoilFile::bed(0.0, 0.0, 0.0, v_eps_mps, Default::default())
            }
        };
        if base_soil.rigid {
            return Err(fail("soil", "a threshold map needs a soft soil, not rigid ground".into()));
        }
        if spec.posterior.is_some() {
            if spec.axes.c_s_npm.is_some() || spec.axes.d_s_nspm.is_some() || spec.axes.mu_sn.is_some() {
                return Err(fail(
                    "posterior",
                    "a posterior study takes its soil from the calibration: give no soil axes, only axes.yaw_deg".into(),
                ));
            }
            if matches!(spec.soil, SoilRef::File(_)) {
                return Err(fail("posterior", "give either `soil = ` or `posterior = `, not both".into()));
            }
        }
        let from_file = matches!(spec.soil, SoilRef::File(_)) || spec.posterior.is_some();
        let single = |v: f64| Axis::List(vec![v]);
        let soil_axis = |ax: &Option<Axis>, v: f64, key: &str| -> Result<Axis, DataError> {
            match (ax, from_file) {
                (Some(a), _) => Ok(a.clone()),
                (None, true) => Ok(single(v)),
                (None, false) => Err(fail(&format!("axes.{key}"), "is required (or name a soil file: soil = \"PATH\")".into())),
            }
        };
        let (cs_ax, ds_ax, mu_ax) = (
            soil_axis(&spec.axes.c_s_npm, base_soil.c_s_npm, "c_s_npm")?,
            soil_axis(&spec.axes.d_s_nspm, base_soil.d_s_nspm, "d_s_nspm")?,
            soil_axis(&spec.axes.mu_sn, base_soil.mu_sn, "mu_sn")?,
        );
        let axes_spec = [&cs_ax, &ds_ax, &mu_ax, &spec.axes.yaw_deg];
        let mut axes: [Vec<f64>; 4] = Default::default();
        for (k, (name, ax)) in AxisName::ALL.iter().zip(axes_spec).enumerate() {
            let field = format!("axes.{}", name.key());
            if let Axis::Range { from, to, steps, spacing } = ax {
                if *steps == 0 || *steps > 100_000 {
                    return Err(fail(&field, format!("steps must lie in [1, 100000], got {steps}")));
                }
                if !(from.is_finite() && to.is_finite()) {
                    return Err(fail(&field, "from and to must be finite".into()));
                }
                if *spacing == Spacing::Log && (*from <= 0.0 || *to <= 0.0) {
                    return Err(fail(&field, "log spacing needs from, to > 0".into()));
                }
            }
            let v = ax.values();
            if v.is_empty() {
                return Err(fail(&field, "has no values".into()));
            }
            for x in &v {
                let ok = match name {
                    AxisName::CSNpm | AxisName::DSNspm => x.is_finite() && *x > 0.0,
                    AxisName::MuSn => x.is_finite() && *x >= 0.0,
                    AxisName::YawDeg => x.is_finite() && x.abs() <= 180.0,
                };
                if !ok {
                    let want = match name {
                        AxisName::MuSn => "finite and >= 0",
                        AxisName::YawDeg => "in [-180, 180] deg",
                        _ => "finite and > 0",
                    };
                    return Err(fail(&field, format!("value {x} must be {want}")));
                }
            }
            let mut sorted = v.clone();
            sorted.sort_by(|a, b| a.partial_cmp(b).unwrap());
            if sorted.windows(2).any(|w| w[0] == w[1]) {
                return Err(fail(&field, "repeats a value".into()));
            }
            axes[k] = v;
        }
        let s = &spec.search;
        if !(s.speed_min_mps.is_finite() && s.speed_min_mps >= 0.0) {
            return Err(fail("search.speed_min_mps", format!("must be >= 0, got {}", s.speed_min_mps)));
        }
        if !(s.speed_max_mps.is_finite() && s.speed_max_mps > s.speed_min_mps && s.speed_max_mps <= 50.0) {
            return Err(fail("search.speed_max_mps", format!("must exceed speed_min_mps and be <= 50, got {}", s.speed_max_mps)));
        }
        if !(s.resolution_mps.is_finite() && s.resolution_mps > 0.0 && s.resolution_mps < s.speed_max_mps - s.speed_min_mps) {
            return Err(fail("search.resolution_mps", format!("must lie in (0, speed_max - speed_min), got {}", s.resolution_mps)));
        }
        if s.ladder_steps < 2 || s.ladder_steps > 200 {
            return Err(fail("search.ladder_steps", format!("must lie in [2, 200], got {}", s.ladder_steps)));
        }
        let i = &spec.integration;
        if !(i.dt_s > 0.0 && i.dt_s <= 0.01) {
            return Err(fail("integration.dt_s", format!("must lie in (0, 0.01] s, got {}", i.dt_s)));
        }
        if !(i.t_end_s > 0.0 && i.t_end_s <= 600.0) {
            return Err(fail("integration.t_end_s", format!("must lie in (0, 600] s, got {}", i.t_end_s)));
        }
        if !(i.phi_roll_deg > 0.0 && i.phi_roll_deg <= 180.0) {
            return Err(fail("integration.phi_roll_deg", format!("must lie in (0, 180] deg, got {}", i.phi_roll_deg)));
        }
        if let Some(m) = &spec.maneuver {
            if m != "soil_trip" {
                return Err(fail(
                    "maneuver",
                    format!("`{m}`: a rollover-threshold map is made of soil trips (`soil_trip`); for step steers write a steady-state file (studies/step-steer.toml, `rollmap steady-state`)"),
                ));
            }
        }
        if spec.plot.x == spec.plot.y {
            return Err(fail("plot.y", "must differ from plot.x".into()));
        }
        let v_eps_mps = base_soil.v_eps_mps;
        let integ = Integration { dt_s: i.dt_s, t_end_s: i.t_end_s, phi_roll_deg: i.phi_roll_deg, ..Default::default() };
        Ok(Study { file: file.to_path_buf(), spec, vehicle, integ, v_eps_mps, base_soil, axes })
    }

    pub fn models(&self) -> Vec<ModelKind> {
        self.spec.models.clone()
    }

    /// The calibration folder of a posterior study, resolved against the study file.
    pub fn posterior_dir(&self) -> Option<PathBuf> {
        self.spec.posterior.as_ref().map(|p| self.file.parent().unwrap_or(Path::new(".")).join(p))
    }

    /// The soil of a cell: the base soil (effects included) with the cell's c_S, d_S, mu_SN.
    pub fn soil_at(&self, c_s_npm: f64, d_s_nspm: f64, mu_sn: f64) -> SoilFile {
        SoilFile { c_s_npm, d_s_nspm, mu_sn, ..self.base_soil.clone() }
    }

    /// Cells per model.
    pub fn cells_per_model(&self) -> usize {
        self.axes.iter().map(|a| a.len()).product()
    }

    /// Ladder speeds from min to max.
    pub fn ladder(&self) -> Vec<f64> {
        let s = &self.spec.search;
        let n = s.ladder_steps;
        (0..n).map(|k| s.speed_min_mps + (s.speed_max_mps - s.speed_min_mps) * k as f64 / (n - 1) as f64).collect()
    }

    /// A fingerprint of everything that determines the results: study, vehicle
    /// data, rollmap version. Shards and checkpoints of different studies are refused by it.
    pub fn fingerprint(&self) -> String {
        use sha2::{Digest, Sha256};
        let mut h = Sha256::new();
        h.update(serde_json::to_string(&self.spec.models).unwrap());
        h.update(serde_json::to_string(&self.spec.axes).unwrap());
        h.update(serde_json::to_string(&self.spec.search).unwrap());
        h.update(serde_json::to_string(&self.spec.integration).unwrap());
        h.update(self.v_eps_mps.to_le_bytes());
        for v in self.base_soil.effects.to_array() {
            h.update(v.to_le_bytes());
        }
        h.update(format!("{:?}", self.vehicle));
        h.update(env!("CARGO_PKG_VERSION"));
        h.finalize().iter().take(12).map(|b| format!("{b:02x}")).collect()
    }
}
