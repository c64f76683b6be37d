//! The map-based pre-crash detector's knowledge: a study's map.csv read at
//! the soil class the unit assumes, as the critical sled speed over yaw, and
//! its lookup at the observed yaw (docs/sensing.md "Map-based pre-crash").

use crate::simulation::soil_trip::ModelKind;
use crate::study::outputs::read_map_csv;
use crate::study::search::Status;
use anyhow::{bail, Result};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The soil the unit assumes (a soil of the map's grid).
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SoilClass {
    pub c_s_npm: f64,
    pub d_s_nspm: f64,
    pub mu_sn: f64,
}

/// What the map says at one yaw.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Lookup {
    /// Critical sled speed [m/s] (interpolated over yaw between threshold cells).
    Threshold(f64),
    /// The nearest cell rolls over at the lowest searched speed: always arms.
    AlwaysArms,
    /// The nearest cell has no threshold (none in range, undecided, ...) or
    /// the yaw lies beyond the map: never arms.
    NeverArms,
}

/// Value of the kernel's per-instance threshold for "always" / "never armed".
pub const ARM_SENTINEL_MPS: f64 = 1.0e9;

#[derive(Clone, Debug)]
pub struct PrecrashMap {
    pub file: PathBuf,
    pub model: ModelKind,
    pub soil: SoilClass,
    /// (yaw [deg], status, v_crit [m/s]) sorted by yaw.
    pub rows: Vec<(f64, Status, Option<f64>)>,
}

fn same(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-6 * a.abs().max(b.abs()).max(1e-12)
}

impl PrecrashMap {
    pub fn load(file: &Path, model: ModelKind, soil: SoilClass) -> Result<Self> {
        let all = read_map_csv(file)?;
        let mut rows: Vec<_> = all
            .iter()
            .filter(|r| r.model == model && same(r.c_s_npm, soil.c_s_npm) && same(r.d_s_nspm, soil.d_s_nspm) && same(r.mu_sn, soil.mu_sn))
            .map(|r| (r.yaw_deg, r.status, r.v_crit_mps))
            .collect();
        if rows.is_empty() {
            let mut soils: Vec<String> =
                all.iter().filter(|r| r.model == model).map(|r| format!("({}, {}, {})", r.c_s_npm, r.d_s_nspm, r.mu_sn)).collect();
            soils.dedup();
            soils.truncate(8);
            bail!(
                "{}: no rows of model {} at soil class c_s_npm {}, d_s_nspm {}, mu_sn {} (soils there: {})",
                file.display(),
                model.name(),
                soil.c_s_npm,
                soil.d_s_nspm,
                soil.mu_sn,
                if soils.is_empty() { "none of that model".to_string() } else { soils.join(", ") }
            );
        }
        rows.sort_by(|a, b| a.0.total_cmp(&b.0));
        Ok(PrecrashMap { file: file.to_path_buf(), model, soil, rows })
    }

    fn at_row(&self, i: usize) -> Lookup {
        match self.rows[i] {
            (_, Status::Threshold | Status::NonMonotone, Some(v)) => Lookup::Threshold(v),
            (_, Status::RollsAtMin, _) => Lookup::AlwaysArms,
            _ => Lookup::NeverArms,
        }
    }

    /// The map at |yaw| `yaw_deg`: linear between two threshold cells, else the nearer cell's status.
    pub fn lookup(&self, yaw_deg: f64) -> Lookup {
        let y = yaw_deg.abs();
        let first = self.rows[0].0;
        let last = self.rows[self.rows.len() - 1].0;
        if y > last + 1e-9 {
            return Lookup::NeverArms;
        }
        if y <= first || self.rows.len() == 1 {
            return self.at_row(0);
        }
        let j = self.rows.iter().position(|r| r.0 >= y).unwrap_or(self.rows.len() - 1);
        let i = j - 1;
        let (y0, y1) = (self.rows[i].0, self.rows[j].0);
        match (self.at_row(i), self.at_row(j)) {
            (Lookup::Threshold(a), Lookup::Threshold(b)) => Lookup::Threshold(a + (b - a) * (y - y0) / (y1 - y0)),
            _ if y - y0 <= y1 - y => self.at_row(i),
            _ => self.at_row(j),
        }
    }

    /// The critical lateral (chassis y) speed at the observed yaw [m/s]: v_crit |cos psi_hat|.
    pub fn critical_lateral_speed(&self, yaw_deg: f64) -> (f64, Lookup) {
        let l = self.lookup(yaw_deg);
        let v = match l {
            Lookup::Threshold(v) => v * yaw_deg.to_radians().cos().abs(),
            Lookup::AlwaysArms => -ARM_SENTINEL_MPS,
            Lookup::NeverArms => ARM_SENTINEL_MPS,
        };
        (v, l)
    }
}
