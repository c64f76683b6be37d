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
    /// Regularisation speed of the shear direction (docs/model.md S3).
    #[serde(default = "default_v_eps")]
    pub v_eps_mps: f64,
    /// Which velocity the soil shear opposes (docs/model.md S3): the
    /// paper's contact-point velocity (default) or the patch's sliding velocity.
    #[serde(default)]
    pub shear_velocity: ShearVelocity,
    /// Effects the baseline lacks (docs/model.md), all off by default.
    #[serde(default)]
    pub effects: EffectsSpec,
    /// A calibrated soil's demonstrated model error (written by `rollmap
    /// calibrate`; information for the reader and for studies, not physics).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub model_error: Option<SoilModelError>,
}

/// The velocity S3's soil shear opposes.
#[derive(Clone, Copy, Debug, Default, Deserialize, serde::Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum ShearVelocity {
    /// The contact point's velocity over the ground (the paper's eq. 6): a
    /// sunken wheel rolling freely meets a drag mu_S F_z, the crude stand-in
    /// for the resistance of the soil it compacts and pushes.
    #[default]
    ContactPoint,
    /// The patch's sliding (slip) velocity v_x - r_D omega, v_y: a freely
    /// rolling wheel meets no longitudinal soil force.
    Slip,
}

/// How far off in sled speed the model calibrated to this soil predicts runs
/// it has not seen (docs/calibration.md "Predictive uncertainty").
#[derive(Clone, Debug, Deserialize, serde::Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SoilModelError {
    /// Scale of the error on the critical speed [m/s].
    pub vcrit_sd_mps: f64,
    /// Its degrees of freedom (runs behind it).
    pub dof: usize,
    /// `held_out` or `in_sample`.
    #[serde(default)]
    pub kind: String,
}

/// The effects of a soil file's `[effects]` table (src/physics/effects.rs
/// names every parameter).
pub type EffectsSpec = crate::physics::effects::Effects<f64>;

fn default_v_eps() -> f64 {
    crate::physics::soil::DEFAULT_V_EPS_MPS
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
        SoilFile {
            name: String::new(),
            description: String::new(),
            rigid: false,
            c_s_npm,
            d_s_nspm,
            mu_sn,
            v_eps_mps,
            shear_velocity: ShearVelocity::ContactPoint,
            effects,
            model_error: None,
        }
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
            shear_velocity: ShearVelocity::ContactPoint,
            effects: EffectsSpec::default(),
            model_error: None,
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
        if let Some(m) = &self.model_error {
            c.non_negative("model_error.vcrit_sd_mps", m.vcrit_sd_mps)?;
        }
        if let Err((name, problem)) = self.effects.validate() {
            c.rule(&format!("effects.{name}"), false, &problem)?;
        }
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
