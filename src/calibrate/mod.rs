//! Closing the loop with measured data (docs/measured-data.md "close the loop"):
//! calibrate the baseline soil model to all runs of a series, trace the
//! residual to an effect of the library (recalibrate with each, select with a
//! penalty for the extra parameter), report the error before and after.
//!
//! The populations of the global stage and the local rounds are evaluated by
//! the GPU residual kernel or the CPU reference; the local polish, the
//! outcomes and the reports always use the CPU reference in f64.

pub mod adequacy;
pub mod least_squares;
pub mod mount;
pub mod objective;
pub mod posterior;
pub mod posterior_study;
pub mod predict;
pub mod report;
pub mod search;
pub mod trigger;

use crate::engine::Backend;
use objective::Problem;
use rayon::prelude::*;
use search::{calibrate, families, nelder_mead, polish_from, unit_of, Budget, Calibrated, Family};
use serde::Serialize;

/// An effect is accepted when its BIC beats the baseline's and it removes at
/// least this share of the baseline's RMS roll-rate error (so that fitting
/// noise, or a slightly better optimum of the same model, is not taken for an effect).
pub const MIN_ROLL_RATE_IMPROVEMENT: f64 = 0.20;

/// ... and it must remove at least this share of the *systematic* roll-rate
/// error, the part above the sensor noise (sqrt(rms^2 - sigma^2)): an effect
/// that leaves most of it is not the explanation, only something that bends
/// towards a model error the library does not have (measured: a series made
/// with a different tire, no effect, is 39 % "explained" by tire_relaxation).
pub const MIN_SYSTEMATIC_EXPLAINED: f64 = 0.5;

#[derive(Clone, Debug, Serialize)]
pub struct CandidateScore {
    pub effect: String,
    /// The family the effect belongs to (both velocity-shear laws are `velocity_shear`).
    pub family: String,
    pub words: String,
    pub calibrated: Calibrated,
    pub rms_roll_rate_radps: f64,
    /// BIC = chi2 + p ln N.
    pub bic: f64,
    /// BIC of the baseline minus this one (> 0: better).
    pub delta_bic: f64,
    /// Share of the baseline's RMS roll-rate error it removes.
    pub roll_rate_improvement: f64,
    /// Share of the baseline's systematic roll-rate error (above the noise) it removes.
    pub systematic_explained: f64,
    /// Leave-one-run-out cross-validation: the chi-square of every run
    /// predicted by the family calibrated on the other runs, summed (None
    /// with a single run, or when the candidate failed BIC or the improvement).
    pub cv_chi2: Option<f64>,
    /// The same for the baseline.
    pub cv_chi2_baseline: Option<f64>,
    pub accepted: bool,
}

#[derive(Clone, Debug, Serialize)]
pub struct Calibration {
    pub baseline: Calibrated,
    pub candidates: Vec<CandidateScore>,
    pub chosen: Option<usize>,
    pub noise_sigma: [f64; 6],
    /// Each series run's trigger offset [s] as estimated (trigger.rs; all 0
    /// when none paid for itself): the fit compares its samples at t - offset.
    pub time_offsets_s: Vec<f64>,
    /// The IMU's mount angles (roll, pitch, yaw [rad]) as estimated (mount.rs;
    /// 0 when they did not pay for themselves), taken out of the readings.
    pub mount_rad: [f64; 3],
    /// The tempered posterior of the final family (None with a budget of no MCMC steps),
    /// sampled on the CPU reference in f64 whatever the search's backend.
    pub posterior: Option<posterior::Posterior>,
    /// Whether the final model is adequate for the series, and why not.
    pub adequacy: adequacy::Adequacy,
    /// Leave-one-run-out outcome predictions of the baseline and of the final model.
    pub held_out_baseline: Vec<HeldOutOutcome>,
    pub held_out_final: Vec<HeldOutOutcome>,
    pub budget: Budget,
    /// Where the population objectives were computed.
    pub backend: String,
}

impl Calibration {
    /// The final model: the chosen effect's calibration, or the baseline.
    pub fn final_calibrated(&self) -> &Calibrated {
        self.chosen.map(|i| &self.candidates[i].calibrated).unwrap_or(&self.baseline)
    }
    fn final_calibrated_mut(&mut self) -> &mut Calibrated {
        match self.chosen {
            Some(i) => &mut self.candidates[i].calibrated,
            None => &mut self.baseline,
        }
    }
}

pub fn rms_roll_rate(c: &Calibrated) -> f64 {
    let runs = &c.fit.runs;
    (runs.iter().map(|r| r.rms_roll_rate_radps.powi(2)).sum::<f64>() / runs.len().max(1) as f64).sqrt()
}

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
fn fold_optimum<'a>(problem: &Problem<'a>, fam: &Family, x: &[f64], budget: &Budget, k: usize) -> (Problem<'a>, Vec<f64>) {
    let train: Vec<usize> = problem.runs.iter().copied().filter(|&i| i != k).collect();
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
}

/// Leave-one-run-out outcome prediction of a family (`posterior`: of that family).
pub fn held_out_outcomes(
    problem: &Problem,
    fam: &Family,
    x: &[f64],
    budget: &Budget,
    post: Option<&posterior::Posterior>,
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
            let fit = held.assess(&fam.candidate(&fam.at_unit(&u)));
            let run = &problem.series.runs[k];
            let (mut p, mut ess) = (None, None);
            if let Some(post) = post {
                // The fold's own posterior (the training runs' tempered
                // likelihood, a shorter chain from the fold's optimum), then
                // the held-out run simulated for up to 50 of its samples.
                let x_fold = fam.at_unit(&u);
                let sigma = post.coordinate_sd();
                let fold_budget = Budget { walkers: 16, mcmc_steps: 30, ..*budget };
                if let Ok(fp) = posterior::sample(&pt, fam, &x_fold, &sigma, &fold_budget, k as u64) {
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
            }
        })
        .collect()
}

/// Trigger offsets (trigger.rs) for a family from `start` ([`nuisance`]);
/// None when no run's offset reaches `trigger::MIN_OFFSET_S`.
fn trigger_rounds<'a>(
    problem: &Problem<'a>,
    fam: &Family,
    start: &Calibrated,
    budget: &Budget,
) -> anyhow::Result<Option<(Problem<'a>, Calibrated)>> {
    nuisance(
        problem,
        fam,
        start,
        budget,
        trigger::ROUNDS,
        trigger::estimate_offsets,
        |p, o| p.with_time_offsets(o),
        |a, b, p| a.iter().zip(b).any(|(x, y)| (x - y).abs() > 0.5 * p.integ.dt_s),
        |o| trigger::any_offset(o),
    )
}

/// The IMU's mount angles (mount.rs) for a family from `start`; None when
/// no angle reaches `mount::MIN_ANGLE_RAD`.
fn mount_rounds<'a>(
    problem: &Problem<'a>,
    fam: &Family,
    start: &Calibrated,
    budget: &Budget,
) -> anyhow::Result<Option<(Problem<'a>, Calibrated)>> {
    nuisance(
        problem,
        fam,
        start,
        budget,
        mount::ROUNDS,
        mount::estimate_mount,
        |p, a| p.with_mount(*a),
        |a, b, _| a.iter().zip(b).any(|(x, y)| (x - y).abs() >= 0.5 * mount::MIN_ANGLE_RAD),
        mount::any_angle,
    )
}

/// The corrected problem of `rounds` (one kind of nuisance, `params`
/// parameters, found from `cal` on `problem`) when it pays for itself
/// ([`keep_if_it_pays`], in units of `cal`'s tempering); then `cal` becomes
/// its calibration.
fn keep_nuisance<'a>(
    problem: &Problem<'a>,
    fam: &Family,
    cal: &mut Calibrated,
    params: usize,
    rounds: Option<(Problem<'a>, Calibrated)>,
) -> Option<Problem<'a>> {
    let (p, c) = rounds?;
    let scale = posterior::tempering(problem, fam, &cal.x).scale;
    keep_if_it_pays(params, scale, cal, p, c)
}

/// The recording's nuisance parameters decided again for the family of
/// `current`, from the data as recorded (`problem0`: no offsets, no mount):
/// the family polished there, then trigger offsets (one per run), then
/// mount angles (three), each kept only when it pays for itself.
fn nuisances_again<'a>(
    problem0: &Problem<'a>,
    fam: &Family,
    current: &Calibrated,
    budget: &Budget,
) -> anyhow::Result<(Problem<'a>, Calibrated)> {
    let mut p = problem0.clone();
    let here = Calibrated { fit: p.assess(&current.candidate), ..current.clone() };
    let mut c = polish_from(&p, fam, here, &[unit_of(fam, &current.x)], &lm_only(budget));
    let rounds = trigger_rounds(&p, fam, &c, budget)?;
    if let Some(pt) = keep_nuisance(&p, fam, &mut c, p.runs.len(), rounds) {
        p = pt;
    }
    let rounds = mount_rounds(&p, fam, &c, budget)?;
    if let Some(pm) = keep_nuisance(&p, fam, &mut c, 3, rounds) {
        p = pm;
    }
    Ok((p, c))
}

/// A polish by Levenberg-Marquardt alone (no Nelder-Mead steps): near an
/// optimum that only a small correction moved, it converges in a few
/// iterations.
fn lm_only(budget: &Budget) -> Budget {
    Budget { polish_evals: 0, ..*budget }
}

/// The aligned problem when its calibration `c` beats `baseline` by more
/// than a BIC penalty of `params` ln N and matches as many outcomes (then
/// `baseline` becomes `c`). The chi2 saved counts in units of `scale`, the
/// tempering of the fit without the nuisance (posterior.rs): under coloured
/// noise or model error, chi2 differences are inflated by it (measured: a
/// spurious 1 deg mount "paid" on a series with 30 Hz low-passed noise).
fn keep_if_it_pays<'a>(params: usize, scale: f64, baseline: &mut Calibrated, p: Problem<'a>, c: Calibrated) -> Option<Problem<'a>> {
    let penalty = params as f64 * (baseline.fit.samples.max(2) as f64).ln();
    let pays = (baseline.fit.objective - c.fit.objective) / scale.max(1.0) > penalty
        && Problem::outcome_mismatches(&c.fit) <= Problem::outcome_mismatches(&baseline.fit);
    pays.then(|| {
        *baseline = c;
        p
    })
}

/// Nuisance parameters of the recording (trigger offsets, mount angles):
/// alternates their estimate at a family's optimum and the family's
/// calibration on the data so corrected, from `start`, until the estimate
/// stays (`moved` false) or `rounds` are done. None when the first estimate
/// is not `worth` applying.
#[allow(clippy::too_many_arguments)]
fn nuisance<'a, A>(
    problem: &Problem<'a>,
    fam: &Family,
    start: &Calibrated,
    budget: &Budget,
    rounds: usize,
    estimate: impl Fn(&Problem, &objective::Candidate) -> A,
    apply: impl Fn(&Problem<'a>, &A) -> Problem<'a>,
    moved: impl Fn(&A, &A, &Problem) -> bool,
    worth: impl Fn(&A) -> bool,
) -> anyhow::Result<Option<(Problem<'a>, Calibrated)>> {
    let mut value = estimate(problem, &start.candidate);
    if !worth(&value) {
        return Ok(None);
    }
    let mut best: Option<(Problem<'a>, Calibrated)> = None;
    for round in 0..rounds {
        let p = apply(problem, &value);
        // Each round polishes from the last optimum (Nelder-Mead and
        // Levenberg-Marquardt): the correction moves the optimum along its valley.
        let prev = best.as_ref().map_or(start, |b| &b.1);
        let here = Calibrated { fit: p.assess(&prev.candidate), ..prev.clone() };
        let c = polish_from(&p, fam, here, &[unit_of(fam, &prev.x)], &lm_only(budget));
        let next = estimate(&p, &c.candidate);
        let again = moved(&next, &value, &p);
        best = Some((p, c));
        if !again || round + 1 == rounds {
            break;
        }
        value = next;
    }
    Ok(best)
}

fn bic(c: &Calibrated, p: usize) -> f64 {
    c.fit.objective + p as f64 * (c.fit.samples.max(2) as f64).ln()
}

/// Where a calibration stands: families done of all, the one now calibrated,
/// and the model evaluations so far (each one simulates every run).
pub struct Stage<'a> {
    pub done: usize,
    pub total: usize,
    pub family: &'a str,
    pub evaluations: usize,
}

/// Calibrates the baseline and every effect family in `effects` (all when empty).
pub fn close_the_loop(
    problem: &Problem,
    budget: &Budget,
    seed: u64,
    effects: &[String],
    ev: &Backend,
    progress: &dyn Fn(Stage),
) -> anyhow::Result<Calibration> {
    let fams = families();
    let base_fam = &fams[0];
    let chosen_fams: Vec<(usize, &Family)> =
        fams.iter().enumerate().skip(1).filter(|(_, f)| effects.is_empty() || effects.iter().any(|e| e == f.name)).collect();
    let total = chosen_fams.len() + 2;
    progress(Stage { done: 0, total, family: base_fam.name, evaluations: 0 });
    let problem0 = problem;
    let mut baseline = calibrate(problem, base_fam, budget, seed, None, ev)?;
    let mut evaluations = baseline.evaluations;
    // Trigger offsets (trigger.rs), estimated with the baseline; from here on
    // every family is fitted to the aligned runs.
    let rounds = trigger_rounds(problem, base_fam, &baseline, budget)?;
    let aligned = keep_nuisance(problem, base_fam, &mut baseline, problem.runs.len(), rounds);
    let problem = aligned.as_ref().unwrap_or(problem);
    let rounds = mount_rounds(problem, base_fam, &baseline, budget)?;
    let mounted = keep_nuisance(problem, base_fam, &mut baseline, 3, rounds);
    let problem = mounted.as_ref().unwrap_or(problem);
    let mut fitted = vec![];
    for (n, &(k, fam)) in chosen_fams.iter().enumerate() {
        progress(Stage { done: n + 1, total, family: fam.name, evaluations });
        let mut start = unit_of(base_fam, &baseline.x);
        start.push(unit_of(fam, &[baseline.x[0], baseline.x[1], baseline.x[2], fam.neutral().unwrap()])[3]);
        let c = calibrate(problem, fam, budget, seed.wrapping_add(k as u64), Some(start), ev)?;
        evaluations += c.evaluations;
        fitted.push((fam, c));
    }
    progress(Stage { done: total - 1, total, family: "re-polish and cross-validation", evaluations });
    // A candidate may have found a better optimum of the soil parameters, not
    // an effect: polish the baseline from every candidate's soil parameters
    // (effect off) before anything is compared, so that only what the effect
    // itself explains counts.
    let starts: Vec<Vec<f64>> = fitted.iter().map(|(_, c)| unit_of(base_fam, &c.x[..3])).collect();
    baseline = polish_from(problem, base_fam, baseline, &starts, budget);
    let base_rms = rms_roll_rate(&baseline);
    let base_bic = bic(&baseline, base_fam.params.len());
    let mut candidates = vec![];
    let mut base_cv: Option<Option<f64>> = None;
    for (fam, c) in fitted {
        let rms = rms_roll_rate(&c);
        let b = bic(&c, fam.params.len());
        let improvement = 1.0 - rms / base_rms.max(1e-12);
        let excess = |r: f64| (r * r - problem.sigma[0] * problem.sigma[0]).max(0.0).sqrt();
        let explained = if excess(base_rms) > 0.0 { 1.0 - excess(rms) / excess(base_rms) } else { 0.0 };
        // Fixing a rollover outcome the baseline gets wrong is evidence in
        // itself (the paper's case: the no-rollover run); otherwise the error must fall.
        let (mis, base_mis) = (Problem::outcome_mismatches(&c.fit), Problem::outcome_mismatches(&baseline.fit));
        let passes = base_bic - b > 0.0
            && mis <= base_mis
            && ((improvement >= MIN_ROLL_RATE_IMPROVEMENT && explained >= MIN_SYSTEMATIC_EXPLAINED) || mis < base_mis);
        // Only what survives BIC goes on to the (costlier) cross-validation,
        // which must predict held-out runs better than the baseline does.
        let (cv, cv_base) = if passes {
            let base = *base_cv.get_or_insert_with(|| cross_validate(problem, base_fam, &baseline.x, budget));
            (cross_validate(problem, fam, &c.x, budget), base)
        } else {
            (None, None)
        };
        let cv_ok = match (cv, cv_base) {
            (Some(a), Some(b)) => a < b,
            _ => true,
        };
        candidates.push(CandidateScore {
            effect: fam.name.to_string(),
            family: fam.family.to_string(),
            words: fam.words.to_string(),
            rms_roll_rate_radps: rms,
            bic: b,
            delta_bic: base_bic - b,
            roll_rate_improvement: improvement,
            systematic_explained: explained,
            cv_chi2: cv,
            cv_chi2_baseline: cv_base,
            accepted: passes && cv_ok,
            calibrated: c,
        });
    }
    let chosen = (0..candidates.len())
        .filter(|&i| candidates[i].accepted)
        .max_by(|&a, &b| candidates[a].delta_bic.partial_cmp(&candidates[b].delta_bic).unwrap_or(std::cmp::Ordering::Equal));
    // The offsets and the mount were estimated with the baseline, which
    // lacks the effect and bends them towards it (on the bulldozing series
    // the baseline asked for 1.25 ms offsets and a 0.3 deg mount that the
    // data do not have): with an effect chosen, both are decided again from
    // scratch with it, each kept only when it pays for itself.
    let mut problem = problem;
    let redone;
    if let Some(k) = chosen {
        let fam = fams.iter().find(|f| f.name == candidates[k].effect).expect("a family of the library");
        let (p, c) = nuisances_again(problem0, fam, &candidates[k].calibrated, budget)?;
        candidates[k].rms_roll_rate_radps = rms_roll_rate(&c);
        candidates[k].calibrated = c;
        redone = p;
        problem = &redone;
    }
    let mut o = Calibration {
        baseline,
        candidates,
        chosen,
        noise_sigma: problem.sigma,
        time_offsets_s: problem.time_offsets_s.clone(),
        mount_rad: problem.mount_rad,
        posterior: None,
        adequacy: adequacy::Adequacy { adequate: true, reasons: vec![] },
        held_out_baseline: vec![],
        held_out_final: vec![],
        budget: *budget,
        backend: ev.name(),
    };
    o.adequacy = adequacy::assess(problem, &o);
    if budget.mcmc_steps > 0 {
        progress(Stage { done: total, total, family: "posterior sampling", evaluations });
        let fam_name = o.final_calibrated().family.clone();
        let fam = fams.iter().find(|f| f.name == fam_name).expect("the final family is one of the library");
        let fin = o.final_calibrated();
        let post = posterior::sample(problem, fam, &fin.x, &fin.sigma, budget, seed)?;
        // The reported sigmas are the posterior's (Gauss-Newton's white-noise
        // sigmas are far too small under model error).
        o.final_calibrated_mut().sigma = post.coordinate_sd();
        o.posterior = Some(post);
        // Predictive checks: each run's outcome predicted from the others.
        progress(Stage { done: total, total, family: "held-out outcomes", evaluations });
        o.held_out_baseline = held_out_outcomes(problem, base_fam, &o.baseline.x, budget, None);
        o.held_out_final = held_out_outcomes(problem, fam, &o.final_calibrated().x, budget, o.posterior.as_ref());
    }
    progress(Stage { done: total, total, family: "done", evaluations });
    Ok(o)
}
