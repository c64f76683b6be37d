//! The pre-crash detectors' knowledge: a study's map.csv as the critical
//! sled speed over yaw at one soil class (`PrecrashMap`, the map-based
//! detector) or over soil and yaw (`SoilMap`, the observer-armed detector),
//! and their lookups (docs/sensing.md "Map-based pre-crash", "Soil observer").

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
        Self::of_rows(file, &read_map_csv(file)?, model, soil)
    }

    /// The rows of `all` (map.csv of `file`) at one soil class.
    pub fn of_rows(file: &Path, all: &[crate::study::outputs::MapRow], model: ModelKind, soil: SoilClass) -> Result<Self> {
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

/// A map over soil classes and yaw: one [`PrecrashMap`] per soil of the
/// map's grid (c_S x d_S x mu_SN), looked up between grid soils
/// multilinearly in ln of each soil parameter where all eight neighbours
/// have a threshold, else at the nearest grid soil.
#[derive(Clone, Debug)]
pub struct SoilMap {
    pub file: PathBuf,
    pub model: ModelKind,
    /// The grid's values of c_S, d_S, mu_SN, ascending.
    pub axes: [Vec<f64>; 3],
    /// Per grid soil (index (i * n_d + j) * n_mu + k): its map over yaw.
    pub maps: Vec<PrecrashMap>,
}

fn distinct(mut v: Vec<f64>) -> Vec<f64> {
    v.sort_by(f64::total_cmp);
    v.dedup_by(|a, b| same(*a, *b));
    v
}

/// Where `x` lies on `axis` in ln: (lower index, weight of the upper), clamped to the axis.
fn bracket(axis: &[f64], x: f64) -> (usize, f64) {
    if axis.len() == 1 || x <= axis[0] {
        return (0, 0.0);
    }
    let last = axis.len() - 1;
    if x >= axis[last] {
        return (last - 1, 1.0);
    }
    let i = axis.iter().rposition(|&a| a <= x).unwrap_or(0).min(last - 1);
    let w = (x.ln() - axis[i].ln()) / (axis[i + 1].ln() - axis[i].ln());
    (i, w)
}

impl SoilMap {
    pub fn load(file: &Path, model: ModelKind) -> Result<Self> {
        let all = read_map_csv(file)?;
        let rows: Vec<_> = all.iter().filter(|r| r.model == model).cloned().collect();
        if rows.is_empty() {
            bail!("{}: no rows of model {}", file.display(), model.name());
        }
        let axes = [
            distinct(rows.iter().map(|r| r.c_s_npm).collect()),
            distinct(rows.iter().map(|r| r.d_s_nspm).collect()),
            distinct(rows.iter().map(|r| r.mu_sn).collect()),
        ];
        let mut maps = vec![];
        for &c_s_npm in &axes[0] {
            for &d_s_nspm in &axes[1] {
                for &mu_sn in &axes[2] {
                    maps.push(PrecrashMap::of_rows(file, &rows, model, SoilClass { c_s_npm, d_s_nspm, mu_sn }).map_err(|e| {
                        anyhow::anyhow!("{e:#} (a map over soil classes needs every combination of its c_S, d_S and mu_SN values)")
                    })?);
                }
            }
        }
        Ok(SoilMap { file: file.to_path_buf(), model, axes, maps })
    }

    fn at(&self, i: usize, j: usize, k: usize) -> &PrecrashMap {
        &self.maps[(i * self.axes[1].len() + j) * self.axes[2].len() + k]
    }

    /// The largest yaw the map covers [deg].
    pub fn yaw_max_deg(&self) -> f64 {
        self.maps.iter().map(|m| m.rows[m.rows.len() - 1].0).fold(f64::NEG_INFINITY, f64::max)
    }

    /// The map at soil `soil` and |yaw| `yaw_deg`.
    pub fn lookup(&self, soil: &SoilClass, yaw_deg: f64) -> Lookup {
        let b = [bracket(&self.axes[0], soil.c_s_npm), bracket(&self.axes[1], soil.d_s_nspm), bracket(&self.axes[2], soil.mu_sn)];
        let idx = |ax: usize, hi: bool| (b[ax].0 + hi as usize).min(self.axes[ax].len() - 1);
        let mut v = 0.0;
        let mut all_threshold = true;
        let mut nearest = (f64::INFINITY, Lookup::NeverArms);
        for corner in 0..8usize {
            let hi = [corner & 1 == 1, corner & 2 == 2, corner & 4 == 4];
            let w: f64 = (0..3).map(|ax| if hi[ax] { b[ax].1 } else { 1.0 - b[ax].1 }).product();
            let dist: f64 = (0..3).map(|ax| if hi[ax] { 1.0 - b[ax].1 } else { b[ax].1 }).map(|d| d * d).sum();
            let l = self.at(idx(0, hi[0]), idx(1, hi[1]), idx(2, hi[2])).lookup(yaw_deg);
            if dist < nearest.0 {
                nearest = (dist, l);
            }
            match l {
                Lookup::Threshold(x) => v += w * x,
                _ if w > 0.0 => all_threshold = false,
                _ => {}
            }
        }
        if all_threshold {
            Lookup::Threshold(v)
        } else {
            nearest.1
        }
    }

    /// The critical sled speed at soil `soil` and |yaw| `yaw_deg` as a
    /// number everywhere [m/s]: multilinear in ln of each soil parameter
    /// and of the speed, a corner without a threshold counting as
    /// `censor_mps` (it rolls, if at all, above the map's searched speeds)
    /// and one that rolls at the lowest searched speed as the map's lowest
    /// threshold; thresholds above `censor_mps` count as it. Where a soil
    /// with a threshold borders one without, the speed rises smoothly
    /// towards the censor instead of jumping at the nearer corner (the
    /// observer's estimate, docs/sensing.md "Soil observer").
    pub fn censored_speed(&self, soil: &SoilClass, yaw_deg: f64, censor_mps: f64) -> f64 {
        let lowest = self.maps.iter().flat_map(|m| m.rows.iter().filter_map(|r| r.2)).fold(censor_mps, f64::min);
        let b = [bracket(&self.axes[0], soil.c_s_npm), bracket(&self.axes[1], soil.d_s_nspm), bracket(&self.axes[2], soil.mu_sn)];
        let idx = |ax: usize, hi: bool| (b[ax].0 + hi as usize).min(self.axes[ax].len() - 1);
        let mut ln_v = 0.0;
        for corner in 0..8usize {
            let hi = [corner & 1 == 1, corner & 2 == 2, corner & 4 == 4];
            let w: f64 = (0..3).map(|ax| if hi[ax] { b[ax].1 } else { 1.0 - b[ax].1 }).product();
            if w == 0.0 {
                continue;
            }
            let v = match self.at(idx(0, hi[0]), idx(1, hi[1]), idx(2, hi[2])).lookup(yaw_deg) {
                Lookup::Threshold(x) => x.min(censor_mps),
                Lookup::AlwaysArms => lowest,
                Lookup::NeverArms => censor_mps,
            };
            ln_v += w * v.ln();
        }
        ln_v.exp()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(c: f64, d: f64, mu: f64, yaw: f64, status: Status, v: Option<f64>) -> crate::study::outputs::MapRow {
        crate::study::outputs::MapRow {
            model: ModelKind::Full,
            cell: 0,
            c_s_npm: c,
            d_s_nspm: d,
            mu_sn: mu,
            yaw_deg: yaw,
            status,
            v_crit_mps: v,
            v_crit_kmh: None,
            v_below_mps: None,
            phi_max_deg: None,
            t_rollover_s: None,
            peak_roll_rate_radps: None,
            ladder: String::new(),
        }
    }

    #[test]
    fn a_soil_map_interpolates_between_thresholds_and_takes_the_nearest_status_elsewhere() {
        // v_crit = 4 + c / 1000 + d / 100 at yaw 0 and 10 (+1), except the
        // (c 2000, d 400) column at mu 0.02, which has no threshold.
        let mut rows = vec![];
        for c in [1000.0, 2000.0] {
            for d in [200.0, 400.0] {
                for mu in [0.01, 0.02] {
                    for yaw in [0.0, 10.0] {
                        let v = 4.0 + c / 1000.0 + d / 100.0 + yaw / 10.0;
                        if c == 2000.0 && d == 400.0 && mu == 0.02 {
                            rows.push(row(c, d, mu, yaw, Status::NoneInRange, None));
                        } else {
                            rows.push(row(c, d, mu, yaw, Status::Threshold, Some(v)));
                        }
                    }
                }
            }
        }
        let tmp = std::env::temp_dir().join(format!("rollmap-soilmap-{}.csv", std::process::id()));
        let mut w = csv::Writer::from_path(&tmp).unwrap();
        for r in &rows {
            w.serialize(r).unwrap();
        }
        w.flush().unwrap();
        let m = SoilMap::load(&tmp, ModelKind::Full).unwrap();
        let _ = std::fs::remove_file(&tmp);
        let soil = |c_s_npm, d_s_nspm, mu_sn| SoilClass { c_s_npm, d_s_nspm, mu_sn };
        // A grid soil: its own value.
        assert_eq!(m.lookup(&soil(1000.0, 200.0, 0.01), 0.0), Lookup::Threshold(7.0));
        // Halfway in ln c between 1000 and 2000, at d 200, mu below the grid
        // (clamped to 0.01), yaw 5: the weights 1/2, 1/2 give 4 + 1.5 + 2 + 0.5 = 8.0.
        let Lookup::Threshold(v) = m.lookup(&soil((1000.0f64 * 2000.0).sqrt(), 200.0, 0.001), 5.0) else { panic!() };
        assert!((v - 8.0).abs() < 1e-9, "{v}");
        // Near the corner without a threshold: its status.
        assert_eq!(m.lookup(&soil(1900.0, 390.0, 0.019), 0.0), Lookup::NeverArms);
        // Beyond the map's yaw: never armed.
        assert_eq!(m.lookup(&soil(1000.0, 200.0, 0.01), 12.0), Lookup::NeverArms);
        // As a number everywhere: a grid soil's own threshold; halfway in ln
        // mu towards the corner without one, the geometric mean of its
        // threshold (4 + 2 + 4 = 10) and the censor 14.
        assert!((m.censored_speed(&soil(1000.0, 200.0, 0.01), 0.0, 14.0) - 7.0).abs() < 1e-9);
        let half = m.censored_speed(&soil(2000.0, 400.0, (0.01f64 * 0.02).sqrt()), 0.0, 14.0);
        assert!((half - (10.0f64 * 14.0).sqrt()).abs() < 1e-9, "{half}");
        assert!((m.censored_speed(&soil(2000.0, 400.0, 0.02), 0.0, 14.0) - 14.0).abs() < 1e-9);
        assert_eq!(m.yaw_max_deg(), 10.0);
    }
}
