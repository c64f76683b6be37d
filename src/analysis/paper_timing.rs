//! The paper's reported timing as a calibration target (docs/physics-checks.md
//! "The paper's timing"): which soil (and which setting of one effect of the
//! library) makes the full model roll over at the rollover run's speed with
//! the reported time to 90 deg, and not at the other run's speed, with its
//! largest roll angle at the reported time. The target and the search space
//! live in a file (`studies/targets/paper-timing.toml`); the runs go to a
//! backend as one batch per round.

use crate::engine::{Backend, Batch, Instance};
use crate::io::toml_source::TomlSource;
use crate::io::{SoilFile, VehicleFile};
use crate::simulation::soil_trip::{Integration, ModelKind, Outcome};
use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};
use std::path::Path;

#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RolloverRun {
    pub sled_speed_mps: f64,
    /// Time at which the roll angle reaches the rollover angle (90 deg) [s].
    pub t_roll_s: f64,
    pub tolerance_s: f64,
}

#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct NoRolloverRun {
    pub sled_speed_mps: f64,
    /// Time of the largest roll angle [s].
    pub t_peak_s: f64,
    pub tolerance_s: f64,
}

#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct SearchSpace {
    /// [lo, hi] of each soil parameter, searched on log grids.
    pub c_s_npm: [f64; 2],
    pub d_s_nspm: [f64; 2],
    pub mu_sn: [f64; 2],
    /// Grid points of (c_S, d_S, mu_SN) per round.
    pub steps: [usize; 3],
    pub rounds: usize,
    /// `none` or an effect setting `NAME:param=value,...`, each searched on its own.
    pub effects: Vec<String>,
}

#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct TimingTarget {
    pub name: String,
    pub vehicle: String,
    pub yaw_deg: f64,
    pub rollover: RolloverRun,
    pub no_rollover: NoRolloverRun,
    pub search: SearchSpace,
}

impl TimingTarget {
    pub fn load(file: &Path) -> Result<(Self, VehicleFile)> {
        let (src, t) = TomlSource::read::<TimingTarget>(file)?;
        let vehicle = src.vehicle(&t.vehicle)?;
        let s = &t.search;
        for (k, r) in [("search.c_s_npm", s.c_s_npm), ("search.d_s_nspm", s.d_s_nspm), ("search.mu_sn", s.mu_sn)] {
            if !(r[0] > 0.0 && r[1] > r[0]) {
                return Err(src.fail(k, format!("needs 0 < lo < hi, got {r:?}")).into());
            }
        }
        if s.steps.iter().any(|&n| n < 2) || s.rounds == 0 {
            return Err(src.fail("search.steps", "needs at least 2 points per axis and 1 round".into()).into());
        }
        for e in &s.effects {
            if e != "none" {
                crate::physics::effects::Effects::<f64>::default()
                    .apply(e)
                    .map_err(|m| src.fail("search.effects", format!("`{e}`: {m}")))?;
            }
        }
        Ok((t, vehicle))
    }
}

/// One soil's outcomes at the two runs and how far they are from the target.
#[derive(Clone, Debug, Serialize)]
pub struct TimingFit {
    pub effect: String,
    pub c_s_npm: f64,
    pub d_s_nspm: f64,
    pub mu_sn: f64,
    pub rollover: Outcome,
    pub no_rollover: Outcome,
    /// Both outcomes right (the first run rolls over, the second does not).
    pub outcomes_right: bool,
    /// Sum of the squared timing errors in units of their tolerances (infinite when an outcome is wrong).
    pub cost: f64,
}

impl TimingFit {
    /// The fit's soil: `base` with its parameters and effect setting.
    pub fn soil(&self, base: &SoilFile) -> Result<SoilFile> {
        soil_of(base, &self.effect, self.c_s_npm, self.d_s_nspm, self.mu_sn)
    }
}

fn soil_of(base: &SoilFile, effect: &str, c_s_npm: f64, d_s_nspm: f64, mu_sn: f64) -> Result<SoilFile> {
    let mut s = SoilFile { c_s_npm, d_s_nspm, mu_sn, ..base.clone() };
    if effect != "none" {
        s.effects.apply(effect).map_err(anyhow::Error::msg)?;
    }
    Ok(s)
}

fn log_grid(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    (0..n).map(|i| (lo.ln() + (hi.ln() - lo.ln()) * i as f64 / (n - 1) as f64).exp()).collect()
}

/// The search: per effect setting, `rounds` log grids over (c_S, d_S, mu_SN),
/// each centred on the best point of the one before with half its log
/// range; every fit of every round, best first.
pub fn search(t: &TimingTarget, vehicle: &VehicleFile, base: &SoilFile, backend: &Backend) -> Result<Vec<TimingFit>> {
    let s = &t.search;
    let integ = Integration::default();
    let yaw = t.yaw_deg.to_radians();
    let mut all = vec![];
    for effect in &s.effects {
        let mut ranges = [s.c_s_npm, s.d_s_nspm, s.mu_sn];
        for _round in 0..s.rounds {
            let axes: Vec<Vec<f64>> = (0..3).map(|k| log_grid(ranges[k][0], ranges[k][1], s.steps[k])).collect();
            let mut soils = vec![];
            for &c in &axes[0] {
                for &d in &axes[1] {
                    for &m in &axes[2] {
                        soils.push((c, d, m));
                    }
                }
            }
            let mut instances = vec![];
            for &(c, d, m) in &soils {
                let soil = soil_of(base, effect, c, d, m)?;
                instances.push(Instance::new(&soil, t.rollover.sled_speed_mps, yaw));
                instances.push(Instance::new(&soil, t.no_rollover.sled_speed_mps, yaw));
            }
            let batch = Batch { model: ModelKind::Full, vehicle: vehicle.clone(), integ, instances, trace: vec![] };
            let r = backend.soil_trips(&batch, None).context("the timing search's batch")?;
            let mut round: Vec<TimingFit> = soils
                .iter()
                .zip(r.outcomes.chunks(2))
                .map(|(&(c, d, m), o)| {
                    let (a, b) = (o[0], o[1]);
                    let right = a.rolled_over && !b.rolled_over && b.decided() && !a.diverged;
                    let cost = match (right, a.t_rollover_s) {
                        (true, Some(tr)) => {
                            ((tr - t.rollover.t_roll_s) / t.rollover.tolerance_s).powi(2)
                                + ((b.t_phi_max_s - t.no_rollover.t_peak_s) / t.no_rollover.tolerance_s).powi(2)
                        }
                        _ => f64::INFINITY,
                    };
                    TimingFit {
                        effect: effect.clone(),
                        c_s_npm: c,
                        d_s_nspm: d,
                        mu_sn: m,
                        rollover: a,
                        no_rollover: b,
                        outcomes_right: right,
                        cost,
                    }
                })
                .collect();
            round.sort_by(|x, y| x.cost.total_cmp(&y.cost));
            if let Some(best) = round.first().filter(|b| b.cost.is_finite()) {
                // Half the log range, centred on the best point, inside the first round's range.
                let centre = [best.c_s_npm, best.d_s_nspm, best.mu_sn];
                let first = [s.c_s_npm, s.d_s_nspm, s.mu_sn];
                for k in 0..3 {
                    let half = 0.25 * (ranges[k][1] / ranges[k][0]).ln();
                    ranges[k] = [(centre[k].ln() - half).exp().max(first[k][0]), (centre[k].ln() + half).exp().min(first[k][1])];
                }
            }
            all.extend(round);
        }
    }
    all.sort_by(|x, y| x.cost.total_cmp(&y.cost));
    Ok(all)
}
