//! Predictive checks: each run (or each yaw) held out in turn, the model
//! calibrated on the others, and what it then gets right about the held-out
//! runs: their chi-square (cross-validation of a family), their rollover
//! outcome (and P(rollover) over the fold's posterior), their
//! speed-equivalent error (model_error.rs).

use super::objective::Problem;
use super::space::{unit_of, Budget, Family};
use super::{least_squares, model_error, posterior, predict, psis, Calibration};
use rayon::prelude::*;
use serde::Serialize;

/// Leave-one-run-out prediction error of a family: for each run, the family
/// is recalibrated (Levenberg-Marquardt from the all-runs optimum `x`) on
/// the other runs and then predicts the held-out one with the IMU biases of
/// the training runs (one sensor, one bias: solving them on the held-out run
/// itself would let its own data in, which favours the model with more
/// parameters). The start point is still the all-runs optimum; the descent
/// moves from it on the training runs alone.
pub fn cross_validate(problem: &Problem, fam: &Family, x: &[f64]) -> Option<f64> {
    if problem.runs.len() < 2 {
        return None;
    }
    let folds: Vec<f64> = problem
        .runs
        .par_iter()
        .map(|&k| {
            let (pt, u) = fold_optimum(problem, fam, x, k);
            let cand = fam.candidate(&fam.at_unit(&u));
            let train_biases = pt.fit(&cand).biases;
            problem.subset(&[k]).fit_with_biases(&cand, &train_biases).objective
        })
        .collect();
    Some(folds.iter().sum())
}

/// The fold without run `k`: its problem and the family's optimum on it
/// (unit coordinates; Levenberg-Marquardt from the all-runs optimum `x`).
pub fn fold_optimum<'a>(problem: &Problem<'a>, fam: &Family, x: &[f64], k: usize) -> (Problem<'a>, Vec<f64>) {
    fold_optimum_without(problem, fam, x, &[k])
}

/// The fold without the runs `held`: its problem and the family's optimum
/// on it. Taking a run or a yaw out moves the optimum a little along the
/// valley it lies in, which Gauss-Newton follows in a few iterations from
/// the all-runs optimum (a Nelder-Mead walk first, as before, gave the
/// same held-out shifts to 0.001 km/h on the 6-run series of
/// docs/calibration.md "How long a calibration takes", at 160 more
/// simulations a fold).
pub fn fold_optimum_without<'a>(problem: &Problem<'a>, fam: &Family, x: &[f64], held: &[usize]) -> (Problem<'a>, Vec<f64>) {
    let train: Vec<usize> = problem.runs.iter().copied().filter(|i| !held.contains(i)).collect();
    let pt = problem.subset(&train);
    let u = least_squares::levenberg_marquardt_near(&pt, fam, &unit_of(fam, x)).u;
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
    /// Posterior samples of the fold behind that P (effective, where reweighted).
    pub p_samples: Option<f64>,
    /// How the fold's posterior was had: "reweighted" (the all-runs
    /// posterior, [`leave_out_weights`]) or "fold chain" (its own chain).
    pub p_from: Option<String>,
    /// The Pareto shape of the fold's weights (psis.rs): above about 0.7
    /// the all-runs posterior does not stand for the fold's, and its own
    /// chain runs.
    pub pareto_k: Option<f64>,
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

/// Each run's fold optimum (the family calibrated on the other runs, in the
/// order of the problem's runs; [`fold_optimum`]).
pub fn fold_optima(problem: &Problem, fam: &Family, x: &[f64]) -> Vec<Vec<f64>> {
    problem.runs.par_iter().map(|&k| fold_optimum(problem, fam, x, k).1).collect()
}

/// Importance weights that turn the all-runs posterior into a fold's: the
/// fold's tempered likelihood is the whole one less the held-out run's
/// share, exp(-(chi2 - chi2_k) / 2s), so each sample counts exp(chi2_k / 2s)
/// (leave-one-out importance sampling, as in Vehtari, Gelman & Gabry 2017,
/// with the same tempering scale s for the fold), Pareto-smoothed (psis.rs;
/// the draws' relative efficiency from the chains' effective sample size).
pub fn leave_out_weights(post: &posterior::Posterior, run_index: usize) -> LeaveOut {
    let s = post.tempering.scale.max(1e-12);
    let lw: Vec<f64> = post
        .run_chi2
        .iter()
        .zip(&post.weight)
        .map(|(r, &pw)| r.get(run_index).copied().unwrap_or(f64::NAN) / (2.0 * s) + pw.ln())
        .collect();
    let n = post.x.len().max(1) as f64;
    let r_eff = post.mixing.ess.iter().copied().fold(f64::INFINITY, f64::min) / n;
    let sm = psis::smooth(&lw, if r_eff.is_finite() && r_eff > 0.0 { r_eff.min(1.0) } else { 1.0 });
    if !sm.log_weights.iter().any(|v| v.is_finite()) {
        return LeaveOut { weights: vec![], ess: 0.0, k_hat: f64::INFINITY, k_threshold: psis::k_threshold(post.x.len()) };
    }
    let w = psis::normalised(&sm.log_weights);
    let ess = psis::effective_size(&w);
    LeaveOut { weights: w, ess, k_hat: sm.k_hat, k_threshold: psis::k_threshold(post.x.len()) }
}

/// A fold's posterior as weights on the all-runs posterior's samples.
#[derive(Clone, Debug)]
pub struct LeaveOut {
    /// Normalised, one per sample.
    pub weights: Vec<f64>,
    /// Effective sample size (sum w)^2 / sum w^2.
    pub ess: f64,
    /// The weights' Pareto shape (psis.rs): above `k_threshold` the
    /// all-runs posterior does not cover the fold's, whatever the ESS says.
    pub k_hat: f64,
    pub k_threshold: f64,
}

impl LeaveOut {
    /// Whether the weights stand for the fold's posterior: a tail the
    /// smoothing can trust and HELD_OUT_SIMULATED effective samples.
    pub fn usable(&self) -> bool {
        self.k_hat <= self.k_threshold && self.ess >= HELD_OUT_SIMULATED as f64
    }
}

/// Samples of a weighted set simulated on a held-out run.
pub const HELD_OUT_SIMULATED: usize = 50;

/// Systematic resampling: HELD_OUT_SIMULATED draws by weight, as (sample, count).
fn resample(w: &[f64]) -> Vec<(usize, usize)> {
    let mut out: Vec<(usize, usize)> = vec![];
    for i in psis::systematic(w, HELD_OUT_SIMULATED) {
        match out.last_mut() {
            Some((k, c)) if *k == i => *c += 1,
            _ => out.push((i, 1)),
        }
    }
    out
}

/// Leave-one-run-out outcome prediction of a family from its fold optima
/// (`folds`, [`fold_optima`]; `posterior`: of that family on this problem;
/// with it and three runs or more, each held-out run's speed-equivalent
/// error too). P(rollover) of a held-out run is over the fold's posterior:
/// the all-runs posterior reweighted by [`leave_out_weights`] where their
/// Pareto shape is below the threshold and they leave an effective sample
/// of HELD_OUT_SIMULATED or more, else (one run of few carries much of the
/// data: the weights are heavy-tailed or collapse) a chain of the fold's own.
pub fn held_out_outcomes(
    problem: &Problem,
    fam: &Family,
    folds: &[Vec<f64>],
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
        .zip(folds)
        .enumerate()
        .map(|(kk, (&k, u))| {
            let held = problem.subset(&[k]);
            // The fold's training runs: all but the held-out one.
            let train: Vec<usize> = problem.runs.iter().copied().filter(|&i| i != k).collect();
            let cand = fam.candidate(&fam.at_unit(u));
            let fit = held.assess(&cand);
            let run = &problem.series.runs[k];
            let (shift, at_limit, shift_noise) = if post.is_some() && problem.runs.len() >= 3 {
                let (s, l, noise) = model_error::best_speed_shift(problem, k, &cand);
                // The shift's noise with the fold soil's own uncertainty in it.
                (s, l, noise.hypot(fold_spread(problem, fam, &train, u, k)))
            } else {
                (0.0, false, 0.0)
            };
            let (mut p, mut ess, mut p_from, mut k_hat) = (None, None, None, None);
            if let Some(post) = post {
                // The held-out run simulated for the fold posterior's samples:
                // (sample, how many draws it stands for), and the effective size.
                let lo = leave_out_weights(post, kk);
                k_hat = Some(lo.k_hat).filter(|k| k.is_finite());
                let (draws, size, from): (Vec<(Vec<f64>, usize)>, f64, String) = if lo.usable() {
                    let d = resample(&lo.weights).into_iter().map(|(i, c)| (post.x[i].clone(), c)).collect();
                    (d, lo.ess.min(HELD_OUT_SIMULATED as f64), "reweighted".to_string())
                } else {
                    // The fold's own chain (the training runs' tempered
                    // likelihood, a shorter chain from the fold's optimum).
                    let pt = problem.subset(&train);
                    let fold_budget = Budget { walkers: 16, mcmc_steps: 30, ..*budget };
                    match posterior::sample(&pt, fam, &fam.at_unit(u), &post.coordinate_sd(), &fold_budget, k as u64, ev) {
                        Ok(fp) => {
                            let stride = fp.x.len().div_ceil(HELD_OUT_SIMULATED).max(1);
                            let d: Vec<(Vec<f64>, usize)> = fp.x.iter().step_by(stride).map(|x| (x.clone(), 1)).collect();
                            let n = d.len() as f64;
                            (d, n, "fold chain".to_string())
                        }
                        Err(e) => {
                            // Said, not dropped: the fold has no P then.
                            eprintln!("held-out run {}: its fold's chain failed: {e:#}", problem.series.runs[k].entry.id);
                            (vec![], 0.0, format!("fold chain failed: {e:#}"))
                        }
                    }
                };
                let rolled: Vec<(bool, usize)> = draws
                    .par_iter()
                    .filter_map(|(x, c)| Some((held.assess(&fam.candidate(x)).runs.first()?.simulated_rolled_over?, *c)))
                    .collect();
                let n: usize = rolled.iter().map(|r| r.1).sum();
                if n > 0 {
                    p = Some(rolled.iter().filter(|r| r.0).map(|r| r.1).sum::<usize>() as f64 / n as f64);
                    ess = Some(size);
                }
                p_from = Some(from);
            }
            HeldOutOutcome {
                id: run.entry.id.clone(),
                measured_rolled_over: run.entry.rolled_over,
                predicted_rolled_over: fit.runs.first().and_then(|r| r.simulated_rolled_over),
                p_rollover: p,
                p_samples: ess,
                p_from,
                pareto_k: k_hat,
                speed_shift_mps: shift,
                shift_at_limit: at_limit,
                shift_noise_mps: shift_noise,
            }
        })
        .collect()
}

/// The spread of run `k`'s speed shift from the uncertainty of the soil
/// calibrated on the runs `train` at their optimum `u` (unit coordinates):
/// model_error::shift_spread over PARAMETER_DRAWS draws of its tempered
/// Laplace approximation; infinite where those runs do not identify it.
fn fold_spread(problem: &Problem, fam: &Family, train: &[usize], u: &[f64], k: usize) -> f64 {
    let pt = problem.subset(train);
    match posterior::laplace_sample(&pt, fam, &fam.at_unit(u), model_error::PARAMETER_DRAWS, k as u64) {
        Some(d) => model_error::shift_spread(problem, k, &d.iter().map(|x| fam.candidate(x)).collect::<Vec<_>>()),
        None => f64::INFINITY,
    }
}

/// The final model's speed-equivalent errors (model_error.rs). Per run:
/// held out (the run predicted by the model calibrated on the others) with
/// three runs or more; with one or two, in sample (the all-runs model and
/// its biases: the soil of a single training run is not identified, and its
/// held-out shifts measure that, not the model's error). With two yaws or
/// more, each yaw is also held out as a whole (the model calibrated on the
/// other yaws predicts its runs), which measures the error of carrying the
/// model to a yaw it was not calibrated at.
pub fn model_error_of(problem: &Problem, fam: &Family, o: &Calibration) -> model_error::ModelError {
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
                let (pt, u) = fold_optimum_without(problem, fam, &fin.x, &held);
                let cand = fam.candidate(&fam.at_unit(&u));
                let nearest = pt.runs.iter().map(|&i| (yaw_of(i) - yaw).abs()).fold(f64::INFINITY, f64::min);
                let train: Vec<usize> = pt.runs.clone();
                held.iter()
                    .map(|&k| {
                        let (s, l, e) = model_error::best_speed_shift(problem, k, &cand);
                        let e = e.hypot(fold_spread(problem, fam, &train, &u, k));
                        model_error::YawHeldOut { run: speed_error(k, s, l, e), yaw_distance_deg: nearest }
                    })
                    .collect()
            })
            .collect();
        me = me.with_yaw_held_out(per_yaw.into_iter().flatten().collect());
    }
    me
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calibrate::posterior::{Mixing, Posterior, Tempering};

    /// A Gaussian toy with "runs" y_k (unit noise, flat prior): `n` draws of
    /// the all-runs posterior N(mean y, 1/K) with each draw's chi2 per run.
    fn toy(y: &[f64], n: usize, seed: u64) -> (Posterior, Vec<f64>) {
        use rand::{Rng, SeedableRng};
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        let k = y.len() as f64;
        let all = y.iter().sum::<f64>() / k;
        let xs: Vec<f64> = (0..n)
            .map(|_| {
                let u1: f64 = rng.random::<f64>().max(1e-300);
                let g = (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * rng.random::<f64>()).cos();
                all + g / k.sqrt()
            })
            .collect();
        let run_chi2: Vec<Vec<f64>> = xs.iter().map(|x| y.iter().map(|yk| (yk - x) * (yk - x)).collect()).collect();
        let post = Posterior {
            family: "toy".into(),
            names: vec!["x".into()],
            x: xs.iter().map(|&x| vec![x]).collect(),
            weight: vec![1.0 / n as f64; n],
            chi2: run_chi2.iter().map(|r| r.iter().sum()).collect(),
            run_chi2,
            tempering: Tempering { chi2_per_sample: 1.0, tau_samples: 1.0, scale: 1.0 },
            walkers: 1,
            steps: n,
            burn_in: 0,
            acceptance: 1.0,
            mixing: Mixing { tau_steps: vec![1.0], ess: vec![n as f64], r_hat: vec![1.0], kept_steps: n, mixed: true },
            backend: "none".into(),
            precision: None,
            method: "chains".into(),
            pareto_k: None,
        };
        (post, xs)
    }

    fn weighted_mean_var(w: &[f64], xs: &[f64]) -> (f64, f64) {
        let mean: f64 = w.iter().zip(xs).map(|(w, x)| w * x).sum();
        (mean, w.iter().zip(xs).map(|(w, x)| w * (x - mean) * (x - mean)).sum())
    }

    /// Six runs: the all-runs posterior is N(mean y, 1/6), the one without
    /// the last (the outlying) run N(mean of the others, 1/5); reweighting
    /// draws of the first by exp(chi2_6 / 2) gives the second, with a small
    /// Pareto shape.
    #[test]
    fn reweighting_the_all_runs_posterior_gives_the_leave_one_out_posterior() {
        let y = [0.0, 0.3, -0.2, 0.5, 0.1, 1.0];
        let n = 20000;
        let (post, xs) = toy(&y, n, 7);
        let (all, loo) = (y.iter().sum::<f64>() / 6.0, y[..5].iter().sum::<f64>() / 5.0);
        let lo = leave_out_weights(&post, 5);
        let (mean, var) = weighted_mean_var(&lo.weights, &xs);
        println!(
            "without run 6: mean {mean:.4} (want {loo:.4}; all runs {all:.4}), variance {var:.4} (want 0.2), ESS {:.0} of {n}, k-hat {:.3}",
            lo.ess, lo.k_hat
        );
        assert!((mean - loo).abs() < 0.01, "reweighted mean {mean}, want {loo}");
        assert!((var - 0.2).abs() < 0.01, "reweighted variance {var}");
        assert!(lo.ess > 0.3 * n as f64 && lo.ess < n as f64, "ESS {}", lo.ess);
        assert!(lo.usable() && lo.k_hat < 0.5, "k-hat {} (threshold {})", lo.k_hat, lo.k_threshold);
    }

    /// Leaving one of two runs out, N(., 1/2) to N(y_1, 1): the weights are
    /// heavy-tailed (shape 1/2): over 100 seeds of 2000 draws the smoothed
    /// weights' mean has a mean square error about a third of plain
    /// importance sampling's (0.015 against 0.061). Leaving out a run that
    /// carries most of the data (one of two, with the other far off) the
    /// shape passes the threshold: such a fold gets its own chain.
    #[test]
    fn smoothing_cuts_the_bias_of_heavy_tailed_weights_and_flags_collapse() {
        let y = [0.0, 1.5];
        let (mut plain_err, mut smooth_err) = (0.0f64, 0.0f64);
        for seed in 0..100 {
            let (post, xs) = toy(&y, 2000, 100 + seed);
            let lw: Vec<f64> = post.run_chi2.iter().map(|r| r[1] / 2.0).collect();
            let top = lw.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let raw: Vec<f64> = lw.iter().map(|l| (l - top).exp()).collect();
            let sum: f64 = raw.iter().sum();
            let raw: Vec<f64> = raw.iter().map(|w| w / sum).collect();
            plain_err += (weighted_mean_var(&raw, &xs).0 - y[0]).powi(2) / 100.0;
            let lo = leave_out_weights(&post, 1);
            smooth_err += (weighted_mean_var(&lo.weights, &xs).0 - y[0]).powi(2) / 100.0;
        }
        println!("fold without run 2: mean square error plain {plain_err:.4}, smoothed {smooth_err:.4} (fold sd 1)");
        assert!(smooth_err < 0.6 * plain_err, "smoothed {smooth_err} against plain {plain_err}");
        let (post, _) = toy(&[0.0, 6.0], 2000, 1);
        let lo = leave_out_weights(&post, 1);
        println!("a dominant run left out: k-hat {:.3}, ESS {:.1}", lo.k_hat, lo.ess);
        assert!(!lo.usable() && lo.k_hat > lo.k_threshold, "k-hat {} ESS {}", lo.k_hat, lo.ess);
    }

    /// Systematic draws: each sample drawn in proportion to its weight.
    #[test]
    fn systematic_draws_follow_the_weights() {
        assert_eq!(resample(&[0.1, 0.0, 0.6, 0.3]), vec![(0, 5), (2, 30), (3, 15)]);
        assert_eq!(resample(&[1.0]), vec![(0, HELD_OUT_SIMULATED)]);
    }
}
