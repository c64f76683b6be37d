//! Predictive checks: each run (or each yaw) held out in turn, the model
//! calibrated on the others, and what it then gets right about the held-out
//! runs: their chi-square (cross-validation of a family), their rollover
//! outcome (and P(rollover) over the fold's posterior), their
//! speed-equivalent error (model_error.rs).

use super::objective::Problem;
use super::search::nelder_mead;
use super::space::{unit_of, Budget, Family};
use super::{least_squares, model_error, posterior, predict, Calibration};
use rayon::prelude::*;
use serde::Serialize;

/// Leave-one-run-out prediction error of a family: for each run, the family
/// is recalibrated (Nelder-Mead from the all-runs optimum `x`) on the other
/// runs and then predicts the held-out one with the IMU biases of the
/// training runs (one sensor, one bias: solving them on the held-out run
/// itself would let its own data in, which favours the model with more
/// parameters). The start point is still the all-runs optimum; Nelder-Mead
/// moves from it on the training runs alone.
pub fn cross_validate(problem: &Problem, fam: &Family, x: &[f64], budget: &Budget) -> Option<f64> {
    if problem.runs.len() < 2 {
        return None;
    }
    let folds: Vec<f64> = problem
        .runs
        .par_iter()
        .map(|&k| {
            let (pt, u) = fold_optimum(problem, fam, x, budget, k);
            let cand = fam.candidate(&fam.at_unit(&u));
            let train_biases = pt.fit(&cand).biases;
            problem.subset(&[k]).fit_with_biases(&cand, &train_biases).objective
        })
        .collect();
    Some(folds.iter().sum())
}

/// The fold without run `k`: its problem and the family's optimum on it
/// (unit coordinates; Nelder-Mead from the all-runs optimum `x`).
pub fn fold_optimum<'a>(problem: &Problem<'a>, fam: &Family, x: &[f64], budget: &Budget, k: usize) -> (Problem<'a>, Vec<f64>) {
    fold_optimum_without(problem, fam, x, budget, &[k])
}

/// The fold without the runs `held`: its problem and the family's optimum on it.
pub fn fold_optimum_without<'a>(
    problem: &Problem<'a>,
    fam: &Family,
    x: &[f64],
    budget: &Budget,
    held: &[usize],
) -> (Problem<'a>, Vec<f64>) {
    let train: Vec<usize> = problem.runs.iter().copied().filter(|i| !held.contains(i)).collect();
    let pt = problem.subset(&train);
    let f = |u: &[f64]| pt.fit(&fam.candidate(&fam.at_unit(u))).objective;
    let (u, _, _) = nelder_mead(&f, &unit_of(fam, x), 0.02, budget.polish_evals);
    let u = least_squares::levenberg_marquardt(&pt, fam, &u).u;
    (pt, u)
}

/// A held-out run's rollover outcome as predicted by the model calibrated
/// on the other runs (a user trusts an effect that predicts runs it has not seen).
#[derive(Clone, Debug, Serialize)]
pub struct HeldOutOutcome {
    pub id: String,
    pub measured_rolled_over: Option<bool>,
    /// At the family's optimum on the other runs (Nelder-Mead from the all-runs optimum).
    pub predicted_rolled_over: Option<bool>,
    /// P(rollover) over the posterior of the other runs (the fold's own
    /// tempered posterior; None without a posterior).
    pub p_rollover: Option<f64>,
    /// Posterior samples of the fold behind that P.
    pub p_samples: Option<f64>,
    /// The sled-speed shift [m/s] at which the fold's model reproduces what
    /// decides the held-out run's outcome (model_error.rs: its
    /// speed-equivalent error; 0 where not computed: without a posterior, or
    /// with fewer than three runs, where the model error is in sample).
    pub speed_shift_mps: f64,
    /// That shift ended at the search's limit.
    pub shift_at_limit: bool,
    /// The shift's own noise [m/s] (model_error.rs).
    pub shift_noise_mps: f64,
}

/// Leave-one-run-out outcome prediction of a family (`posterior`: of that
/// family; with it and three runs or more, each held-out run's
/// speed-equivalent error too).
pub fn held_out_outcomes(
    problem: &Problem,
    fam: &Family,
    x: &[f64],
    budget: &Budget,
    post: Option<&posterior::Posterior>,
    ev: &crate::engine::Backend,
) -> Vec<HeldOutOutcome> {
    if problem.runs.len() < 2 {
        return vec![];
    }
    problem
        .runs
        .par_iter()
        .map(|&k| {
            let (pt, u) = fold_optimum(problem, fam, x, budget, k);
            let held = problem.subset(&[k]);
            let cand = fam.candidate(&fam.at_unit(&u));
            let fit = held.assess(&cand);
            let run = &problem.series.runs[k];
            let (shift, at_limit, shift_noise) = if post.is_some() && problem.runs.len() >= 3 {
                model_error::best_speed_shift(problem, k, &cand)
            } else {
                (0.0, false, 0.0)
            };
            let (mut p, mut ess) = (None, None);
            if let Some(post) = post {
                // The fold's own posterior (the training runs' tempered
                // likelihood, a shorter chain from the fold's optimum), then
                // the held-out run simulated for up to 50 of its samples.
                let x_fold = fam.at_unit(&u);
                let sigma = post.coordinate_sd();
                let fold_budget = Budget { walkers: 16, mcmc_steps: 30, ..*budget };
                if let Ok(fp) = posterior::sample(&pt, fam, &x_fold, &sigma, &fold_budget, k as u64, ev) {
                    let stride = fp.x.len().div_ceil(50).max(1);
                    let rolled: Vec<bool> = (0..fp.x.len())
                        .step_by(stride)
                        .filter_map(|i| held.assess(&fam.candidate(&fp.x[i])).runs.first()?.simulated_rolled_over)
                        .collect();
                    if !rolled.is_empty() {
                        p = Some(rolled.iter().filter(|&&r| r).count() as f64 / rolled.len() as f64);
                        ess = Some(rolled.len() as f64);
                    }
                }
            }
            HeldOutOutcome {
                id: run.entry.id.clone(),
                measured_rolled_over: run.entry.rolled_over,
                predicted_rolled_over: fit.runs.first().and_then(|r| r.simulated_rolled_over),
                p_rollover: p,
                p_samples: ess,
                speed_shift_mps: shift,
                shift_at_limit: at_limit,
                shift_noise_mps: shift_noise,
            }
        })
        .collect()
}

/// The final model's speed-equivalent errors (model_error.rs). Per run:
/// held out (the run predicted by the model calibrated on the others) with
/// three runs or more; with one or two, in sample (the all-runs model and
/// its biases: the soil of a single training run is not identified, and its
/// held-out shifts measure that, not the model's error). With two yaws or
/// more, each yaw is also held out as a whole (the model calibrated on the
/// other yaws predicts its runs), which measures the error of carrying the
/// model to a yaw it was not calibrated at.
pub fn model_error_of(problem: &Problem, fam: &Family, o: &Calibration, budget: &Budget) -> model_error::ModelError {
    let speed_error = |k: usize, shift_mps: f64, at_limit: bool, noise_mps: f64| {
        let e = &problem.series.runs[k].entry;
        model_error::RunSpeedError {
            id: e.id.clone(),
            sled_speed_mps: e.sled_speed_mps,
            yaw_deg: e.yaw_deg,
            shift_mps,
            at_limit,
            noise_mps,
        }
    };
    let fin = o.final_calibrated();
    let (runs, kind) = if problem.runs.len() >= 3 && o.held_out_final.len() == problem.runs.len() {
        (
            problem
                .runs
                .iter()
                .zip(&o.held_out_final)
                .map(|(&k, h)| speed_error(k, h.speed_shift_mps, h.shift_at_limit, h.shift_noise_mps))
                .collect(),
            "held_out",
        )
    } else {
        let runs = problem
            .runs
            .par_iter()
            .map(|&k| {
                let (s, l, e) = model_error::best_speed_shift(problem, k, &fin.candidate);
                speed_error(k, s, l, e)
            })
            .collect();
        (runs, "in_sample")
    };
    let mut me = model_error::ModelError::from_runs(runs, kind);
    // Leave one yaw out.
    let yaw_of = |k: usize| problem.series.runs[k].entry.yaw_deg;
    let mut yaws: Vec<f64> = problem.runs.iter().map(|&k| yaw_of(k)).collect();
    yaws.sort_by(f64::total_cmp);
    yaws.dedup_by(|a, b| (*a - *b).abs() < predict::YAW_MATCH_DEG);
    if yaws.len() >= 2 {
        let per_yaw: Vec<Vec<model_error::YawHeldOut>> = yaws
            .par_iter()
            .map(|&yaw| {
                let held: Vec<usize> = problem.runs.iter().copied().filter(|&k| (yaw_of(k) - yaw).abs() < predict::YAW_MATCH_DEG).collect();
                let (pt, u) = fold_optimum_without(problem, fam, &fin.x, budget, &held);
                let cand = fam.candidate(&fam.at_unit(&u));
                let nearest = pt.runs.iter().map(|&i| (yaw_of(i) - yaw).abs()).fold(f64::INFINITY, f64::min);
                held.iter()
                    .map(|&k| {
                        let (s, l, e) = model_error::best_speed_shift(problem, k, &cand);
                        model_error::YawHeldOut { run: speed_error(k, s, l, e), yaw_distance_deg: nearest }
                    })
                    .collect()
            })
            .collect();
        me = me.with_yaw_held_out(per_yaw.into_iter().flatten().collect());
    }
    me
}
