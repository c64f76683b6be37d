//! Soil descriptions: a soil file (`studies/soils/*.toml`) or a `c_s=..,d_s=..,mu_sn=..` option.

use super::error::{read_toml, Checker, DataError};
use serde::Deserialize;
use std::path::{Path, PathBuf};

#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SoilFile {
    #[serde(default)]
    pub name: String,
    #[serde(default)]
    pub description: String,
    /// Rigid ground (dry pavement): no soil deformation and no soil shear.
    #[serde(default)]
    pub rigid: bool,
    #[serde(default)]
    pub c_s_npm: f64,
    #[serde(default)]
    pub d_s_nspm: f64,
    #[serde(default)]
    pub mu_sn: f64,
    /// Regularisation speed of the shear direction (model.md S3).
    #[serde(default = "default_v_eps")]
    pub v_eps_mps: f64,
    /// Effects the baseline lacks (model.md), all off by default.
    #[serde(default)]
    pub effects: EffectsSpec,
}

/// The effects library's parameters, named as in files and `--effect NAME:param=value`.
#[derive(Clone, Copy, Debug, Deserialize, serde::Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct EffectsSpec {
    #[serde(default)]
    pub shear_kv_spm: f64,
    #[serde(default)]
    pub shear_klog: f64,
    #[serde(default = "one")]
    pub shear_v0_mps: f64,
    #[serde(default = "one")]
    pub soil_n: f64,
    #[serde(default = "zref")]
    pub soil_zref_m: f64,
    #[serde(default)]
    pub bulldoze_kb_npm2: f64,
    /// soil_plasticity: share of the largest sinkage that springs back on
    /// unloading [-]; 1 is fully elastic (off).
    #[serde(default = "one")]
    pub soil_elastic_share: f64,
    /// tire_relaxation: contact-patch stiffness c_x = c_y [N/m]; 0 is off (rigid patch).
    #[serde(default)]
    pub tire_relax_c_npm: f64,
    /// tire_relaxation: contact-patch damping d_x = d_y [N s/m].
    #[serde(default = "relax_d")]
    pub tire_relax_d_nspm: f64,
}

fn one() -> f64 {
    1.0
}
fn zref() -> f64 {
    0.01
}
fn relax_d() -> f64 {
    20.0
}

impl Default for EffectsSpec {
    fn default() -> Self {
        EffectsSpec {
            shear_kv_spm: 0.0,
            shear_klog: 0.0,
            shear_v0_mps: 1.0,
            soil_n: 1.0,
            soil_zref_m: 0.01,
            bulldoze_kb_npm2: 0.0,
            soil_elastic_share: 1.0,
            tire_relax_c_npm: 0.0,
            tire_relax_d_nspm: 20.0,
        }
    }
}

impl EffectsSpec {
    pub fn is_off(&self) -> bool {
        *self
            == EffectsSpec {
                shear_v0_mps: self.shear_v0_mps,
                soil_zref_m: self.soil_zref_m,
                tire_relax_d_nspm: self.tire_relax_d_nspm,
                ..Default::default()
            }
    }

    /// Applies `--effect NAME:param=value,...` (NAME velocity_shear, velocity_shear_log,
    /// nonlinear_soil, bulldozing).
    pub fn apply(&mut self, spec: &str) -> Result<(), String> {
        let (name, params) = spec.split_once(':').unwrap_or((spec, ""));
        let mut kv = std::collections::BTreeMap::new();
        for p in params.split(',').filter(|p| !p.trim().is_empty()) {
            let (k, v) = p.split_once('=').ok_or_else(|| format!("`{p}` is not param=value"))?;
            let v: f64 = v.trim().parse().map_err(|_| format!("`{}` is not a number", v.trim()))?;
            if !v.is_finite() {
                return Err(format!("{k} must be finite"));
            }
            kv.insert(k.trim().to_string(), v);
        }
        let mut take = |key: &str, field: &mut f64, ok: fn(f64) -> bool| -> Result<(), String> {
            if let Some(v) = kv.remove(key) {
                if !ok(v) {
                    return Err(format!("{name}: {key} = {v} is out of range"));
                }
                *field = v;
            }
            Ok(())
        };
        match name.trim() {
            "velocity_shear" => take("k_v", &mut self.shear_kv_spm, |v| v >= 0.0)?,
            "velocity_shear_log" => {
                take("k_log", &mut self.shear_klog, |v| v >= 0.0)?;
                take("v0", &mut self.shear_v0_mps, |v| v > 0.0)?;
            }
            "nonlinear_soil" => {
                take("n", &mut self.soil_n, |v| v > 0.1 && v < 5.0)?;
                take("z_ref", &mut self.soil_zref_m, |v| v > 0.0)?;
            }
            "bulldozing" => take("k_b", &mut self.bulldoze_kb_npm2, |v| v >= 0.0)?,
            "soil_plasticity" => take("elastic_share", &mut self.soil_elastic_share, |v| v > 0.0 && v <= 1.0)?,
            "tire_relaxation" => {
                take("c", &mut self.tire_relax_c_npm, |v| v >= 0.0)?;
                take("d", &mut self.tire_relax_d_nspm, |v| v > 0.0)?;
            }
            other => {
                return Err(format!(
                    "unknown effect `{other}` (known: velocity_shear, velocity_shear_log, nonlinear_soil, bulldozing, soil_plasticity, tire_relaxation)"
                ))
            }
        }
        if let Some(k) = kv.keys().next() {
            return Err(format!("{name}: unknown parameter `{k}`"));
        }
        Ok(())
    }
}

fn default_v_eps() -> f64 {
    0.01
}

pub fn soils_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("studies").join("soils")
}

/// The default soil: the paper's sand bed, as chosen in `studies/soils/paper-sandbed.toml`.
pub fn default_soil() -> Result<SoilFile, DataError> {
    SoilFile::load_file(&soils_dir().join("paper-sandbed.toml"))
}

impl SoilFile {
    /// A soft soil bed from its parameters (no name), as studies and calibration build them.
    pub fn bed(c_s_npm: f64, d_s_nspm: f64, mu_sn: f64, v_eps_mps: f64, effects: EffectsSpec) -> Self {
        SoilFile { name: String::new(), description: String::new(), rigid: false, c_s_npm, d_s_nspm, mu_sn, v_eps_mps, effects }
    }

    pub fn rigid() -> Self {
        SoilFile {
            name: "rigid".into(),
            description: "rigid ground".into(),
            rigid: true,
            c_s_npm: 0.0,
            d_s_nspm: 0.0,
            mu_sn: 0.0,
            v_eps_mps: default_v_eps(),
            effects: EffectsSpec::default(),
        }
    }

    pub fn load_file(file: &Path) -> Result<Self, DataError> {
        let s: SoilFile = read_toml(file)?;
        s.validate(file)?;
        Ok(s)
    }

    pub fn validate(&self, file: &Path) -> Result<(), DataError> {
        let c = Checker { file };
        c.positive("v_eps_mps", self.v_eps_mps)?;
        if self.rigid {
            return Ok(());
        }
        c.positive("c_s_npm", self.c_s_npm)?;
        c.positive("d_s_nspm", self.d_s_nspm)?;
        c.non_negative("mu_sn", self.mu_sn)?;
        let e = &self.effects;
        c.non_negative("effects.shear_kv_spm", e.shear_kv_spm)?;
        c.non_negative("effects.shear_klog", e.shear_klog)?;
        c.positive("effects.shear_v0_mps", e.shear_v0_mps)?;
        c.range("effects.soil_n", e.soil_n, 0.1, 5.0)?;
        c.positive("effects.soil_zref_m", e.soil_zref_m)?;
        c.non_negative("effects.bulldoze_kb_npm2", e.bulldoze_kb_npm2)?;
        c.rule("effects.soil_elastic_share", e.soil_elastic_share > 0.0 && e.soil_elastic_share <= 1.0, "must lie in (0, 1]")?;
        c.non_negative("effects.tire_relax_c_npm", e.tire_relax_c_npm)?;
        c.positive("effects.tire_relax_d_nspm", e.tire_relax_d_nspm)?;
        Ok(())
    }

    /// Parses the CLI form: `rigid`, a soil file, a soil name in `studies/soils/`, or
    /// `c_s=4000,d_s=500,mu_sn=0.05` (keys may also carry their unit suffixes);
    /// keys not given keep the values of `base`.
    pub fn parse_spec(spec: &str, base: &SoilFile) -> Result<Self, DataError> {
        let err = |problem: String| DataError::SoilSpec { spec: spec.to_string(), problem };
        if spec == "rigid" {
            return Ok(Self::rigid());
        }
        if !spec.contains('=') {
            let p = Path::new(spec);
            let file = if p.is_file() { p.to_path_buf() } else { soils_dir().join(format!("{spec}.toml")) };
            if !file.is_file() {
                return Err(err("neither key=value pairs, `rigid`, a soil file nor a known soil name".into()));
            }
            return Self::load_file(&file);
        }
        let mut s = base.clone();
        s.rigid = false;
        s.name = "custom".into();
        for kv in spec.split(',').filter(|p| !p.trim().is_empty()) {
            let (k, v) = kv.split_once('=').ok_or_else(|| err(format!("`{kv}` is not key=value")))?;
            let v: f64 = v.trim().parse().map_err(|_| err(format!("`{}` is not a number", v.trim())))?;
            match k.trim() {
                "c_s" | "c_s_npm" => s.c_s_npm = v,
                "d_s" | "d_s_nspm" => s.d_s_nspm = v,
                "mu_sn" => s.mu_sn = v,
                "v_eps" | "v_eps_mps" => s.v_eps_mps = v,
                other => return Err(err(format!("unknown key `{other}` (known: c_s, d_s, mu_sn, v_eps)"))),
            }
        }
        s.validate(Path::new("--soil")).map_err(|e| err(e.to_string()))?;
        Ok(s)
    }
}
