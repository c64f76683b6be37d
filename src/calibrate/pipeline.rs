//! Calibration as a pipeline of named stages over one state
//! (docs/architecture.md "Calibration"):
//!
//! baseline -> nuisance -> effect search -> selection -> re-decision ->
//! posterior -> predictive checks -> model error -> adequacy
//!
//! Each stage is a function over [`State`], which carries the current
//! [`Problem`]: the alignment (trigger offsets, IMU mount) that every figure
//! computed after it refers to. A stage that changes the alignment
//! recomputes what depends on it (the re-decision re-polishes the baseline
//! on the new alignment and scores the chosen effect again), so the
//! report's "before" and "after" describe the same data.

use super::held_out::{cross_validate, fold_optima, held_out_outcomes, model_error_of};
use super::nuisance::{keep_nuisance, lm_only, mount_rounds, nuisances_again, trigger_rounds};
use super::objective::Problem;
use super::search::{calibrate, calibrate_or_stop, polish_from, within_a_step, Calibrated, StopRule};
use super::space::{families, unit_of, Budget, Family};
use super::{adequacy, posterior, rms_roll_rate, selection, systematic, Calibration, CandidateScore, Stage};
use super::{MIN_ROLL_RATE_IMPROVEMENT, MIN_SYSTEMATIC_EXPLAINED};
use crate::engine::Backend;
use serde::{Deserialize, Serialize};

/// An effect family whose global and local stages and a Levenberg-Marquardt
/// descent did not cut the baseline's chi2 by this share, its RMS
/// roll-rate error by EARLY_STOP_IMPROVEMENT, or its systematic roll-rate
/// error (the part above the gyro noise) by EARLY_STOP_EXPLAINED, is not
/// polished (when the baseline matches every outcome): acceptance asks for
/// 20 % less RMS roll-rate error (MIN_ROLL_RATE_IMPROVEMENT) and half of
/// the systematic error removed (MIN_SYSTEMATIC_EXPLAINED).
pub const EARLY_STOP_SHARE: f64 = 0.05;
/// Half of what acceptance asks.
pub const EARLY_STOP_IMPROVEMENT: f64 = 0.5 * MIN_ROLL_RATE_IMPROVEMENT;
/// Half of what acceptance asks.
pub const EARLY_STOP_EXPLAINED: f64 = 0.5 * MIN_SYSTEMATIC_EXPLAINED;

/// How long a stage took.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct StageTime {
    pub stage: String,
    pub wall_s: f64,
}

/// What the stages share: the settings, the problem as recorded and as
/// currently aligned, and the calibration as far as it has got.
pub struct State<'p, 'a> {
    pub budget: &'p Budget,
    pub seed: u64,
    pub backend: &'p Backend,
    pub families: Vec<Family>,
    /// Indices into `families` of the effect families offered.
    pub library: Vec<usize>,
    /// The data as recorded (no offsets, no mount).
    pub recorded: &'p Problem<'a>,
    /// The data as currently aligned.
    pub problem: Problem<'a>,
    /// The effect search's results, in the order of `library`.
    pub fitted: Vec<(usize, Calibrated)>,
    pub evaluations: usize,
    pub cal: Calibration,
}

impl State<'_, '_> {
    fn family(&self, name: &str) -> &Family {
        self.families.iter().find(|f| f.name == name).expect("a family of the library")
    }
}

/// Calibrates the baseline and every effect family in `effects` (all when
/// empty, none for `none` or `baseline`; an unknown name is an error naming
/// the known ones).
pub fn close_the_loop(
    problem: &Problem,
    budget: &Budget,
    seed: u64,
    effects: &[String],
    ev: &Backend,
    progress: &dyn Fn(Stage),
) -> anyhow::Result<Calibration> {
    let fams = families();
    let known: Vec<&str> = fams.iter().map(|f| f.name).collect();
    for e in effects {
        anyhow::ensure!(
            known.contains(&e.as_str()) || (e == "none" && effects.len() == 1),
            "unknown effect `{e}` (known: {}; or `none` or `baseline` alone: the baseline only)",
            known[1..].join(", ")
        );
    }
    let library: Vec<usize> = (1..fams.len()).filter(|&k| effects.is_empty() || effects.iter().any(|e| e == fams[k].name)).collect();
    let total = library.len() + 2;
    let t0 = std::time::Instant::now();
    progress(Stage { done: 0, total, family: "baseline", evaluations: 0 });
    let baseline = calibrate(problem, &fams[0], budget, seed, None, ev)?;
    let mut st = State {
        budget,
        seed,
        backend: ev,
        families: fams,
        library,
        recorded: problem,
        problem: problem.clone(),
        fitted: vec![],
        evaluations: baseline.evaluations,
        cal: Calibration::new(baseline, problem, budget, ev),
    };
    st.cal.stage_times.push(StageTime { stage: "baseline".into(), wall_s: t0.elapsed().as_secs_f64() });
    type StageFn = fn(&mut State, &dyn Fn(Stage), usize) -> anyhow::Result<()>;
    let stages: [(&str, StageFn); 8] = [
        ("nuisance", nuisance),
        ("effect search", effect_search),
        ("selection", selection),
        ("re-decision", re_decision),
        ("posterior", posterior_stage),
        ("predictive checks", predictive_checks),
        ("model error", model_error),
        ("adequacy", adequacy_stage),
    ];
    for (name, stage) in stages {
        let t = std::time::Instant::now();
        progress(Stage { done: total.min(st.fitted.len() + 1), total, family: name, evaluations: st.evaluations });
        stage(&mut st, progress, total)?;
        st.cal.stage_times.push(StageTime { stage: name.into(), wall_s: t.elapsed().as_secs_f64() });
    }
    progress(Stage { done: total, total, family: "done", evaluations: st.evaluations });
    Ok(st.cal)
}

/// Trigger offsets (trigger.rs), then mount angles (mount.rs), estimated
/// with the baseline; from here on every family is fitted to the aligned runs.
fn nuisance(st: &mut State, _: &dyn Fn(Stage), _: usize) -> anyhow::Result<()> {
    let base = st.families[0].clone();
    let rounds = trigger_rounds(&st.problem, &base, &st.cal.baseline, st.budget)?;
    if let Some(p) = keep_nuisance(&st.problem, &base, &mut st.cal.baseline, st.problem.runs.len(), rounds) {
        st.problem = p;
    }
    let rounds = mount_rounds(&st.problem, &base, &st.cal.baseline, st.budget)?;
    if let Some(p) = keep_nuisance(&st.problem, &base, &mut st.cal.baseline, 3, rounds) {
        st.problem = p;
    }
    st.cal.set_alignment(&st.problem);
    Ok(())
}

/// Every effect family of the library calibrated in turn, seeded with the
/// baseline optimum (effect off), so that a nested family never does worse.
fn effect_search(st: &mut State, progress: &dyn Fn(Stage), total: usize) -> anyhow::Result<()> {
    // With every outcome matched, an effect must cut the error; one that has
    // not cut the chi2 by EARLY_STOP_SHARE, the RMS roll-rate error by
    // EARLY_STOP_IMPROVEMENT and its systematic part by EARLY_STOP_EXPLAINED
    // after the global and local stages and a descent is not polished (it
    // could not pass the acceptance rule).
    let base_rms = rms_roll_rate(&st.cal.baseline);
    let stop = (Problem::outcome_mismatches(&st.cal.baseline.fit) == 0).then_some(StopRule {
        chi2_below: st.cal.baseline.fit.objective * (1.0 - EARLY_STOP_SHARE),
        rms_roll_rate_below: base_rms * (1.0 - EARLY_STOP_IMPROVEMENT),
        systematic_below: systematic(base_rms, st.problem.sigma[0]) * (1.0 - EARLY_STOP_EXPLAINED),
    });
    for (n, &k) in st.library.iter().enumerate() {
        let fam = &st.families[k];
        progress(Stage { done: n + 1, total, family: fam.name, evaluations: st.evaluations });
        let start = unit_of(fam, &fam.with_soil(&st.cal.baseline.x, fam.neutral().expect("an effect family")));
        let c = calibrate_or_stop(&st.problem, fam, st.budget, st.seed.wrapping_add(k as u64), Some(start), st.backend, stop)?;
        st.evaluations += c.evaluations;
        st.fitted.push((k, c));
    }
    Ok(())
}

/// A candidate's numbers against the baseline on the same problem: the
/// tempered gain (selection.rs), the roll-rate error it removes, the
/// outcomes, and (when the rest passes) leave-one-run-out cross-validation.
fn score(
    problem: &Problem,
    base_fam: &Family,
    baseline: &Calibrated,
    base_cv: &mut Option<Option<f64>>,
    fam: &Family,
    c: Calibrated,
) -> CandidateScore {
    let t = posterior::tempering(problem, base_fam, &baseline.x);
    let base_rms = rms_roll_rate(baseline);
    let rms = rms_roll_rate(&c);
    let extra = fam.params.len() - base_fam.params.len();
    let gain = selection::tempered_gain(baseline.fit.objective, c.fit.objective, extra, baseline.fit.samples, &t);
    let improvement = 1.0 - rms / base_rms.max(1e-12);
    let excess = |r: f64| systematic(r, problem.sigma[0]);
    let explained = if excess(base_rms) > 0.0 { 1.0 - excess(rms) / excess(base_rms) } else { 0.0 };
    // Fixing a rollover outcome the baseline gets wrong is evidence in
    // itself (the paper's case: the no-rollover run); otherwise the error must fall.
    let (mis, base_mis) = (Problem::outcome_mismatches(&c.fit), Problem::outcome_mismatches(&baseline.fit));
    let passes = gain > 0.0
        && mis <= base_mis
        && ((improvement >= MIN_ROLL_RATE_IMPROVEMENT && explained >= MIN_SYSTEMATIC_EXPLAINED) || mis < base_mis);
    // Only what passes goes on to the (costlier) cross-validation, which
    // must predict held-out runs better than the baseline does.
    let (cv, cv_base) = if passes {
        let b = *base_cv.get_or_insert_with(|| cross_validate(problem, base_fam, &baseline.x));
        (cross_validate(problem, fam, &c.x), b)
    } else {
        (None, None)
    };
    let cv_ok = match (cv, cv_base) {
        (Some(a), Some(b)) => a < b,
        _ => true,
    };
    CandidateScore {
        effect: fam.name.to_string(),
        family: fam.family.to_string(),
        words: fam.words.to_string(),
        rms_roll_rate_radps: rms,
        bic: c.fit.objective + fam.params.len() as f64 * (c.fit.samples.max(2) as f64).ln(),
        delta_bic: gain,
        roll_rate_improvement: improvement,
        systematic_explained: explained,
        cv_chi2: cv,
        cv_chi2_baseline: cv_base,
        accepted: passes && cv_ok,
        calibrated: c,
    }
}

/// The baseline polished from every candidate's soil parameters (effect
/// off) first: a candidate may have found a better optimum of the soil, not
/// an effect, and only what the effect itself explains counts. Then every
/// candidate scored; of the accepted, the largest tempered gain is chosen.
fn selection(st: &mut State, _: &dyn Fn(Stage), _: usize) -> anyhow::Result<()> {
    let base_fam = st.families[0].clone();
    let soil_of = |k: usize, x: &[f64]| -> Vec<f64> {
        let f = &st.families[k];
        ["c_s_npm", "d_s_nspm", "mu_sn"].iter().map(|n| x[f.index_of(n)]).collect()
    };
    // A candidate's soil within a simplex step of the baseline optimum (a
    // family stopped early, near its seed) gets Levenberg-Marquardt only: a
    // Nelder-Mead walk from there would end where the baseline's own did
    // (search.rs `distinct_starts`); the descent takes what small gain is left.
    let here = unit_of(&base_fam, &st.cal.baseline.x);
    let (near, far): (Vec<Vec<f64>>, Vec<Vec<f64>>) =
        st.fitted.iter().map(|(k, c)| unit_of(&base_fam, &soil_of(*k, &c.x))).partition(|u| within_a_step(u, &here));
    st.cal.baseline = polish_from(&st.problem, &base_fam, st.cal.baseline.clone(), &far, st.budget);
    if !near.is_empty() {
        st.cal.baseline = polish_from(&st.problem, &base_fam, st.cal.baseline.clone(), &near, &lm_only(st.budget));
    }
    let mut base_cv = None;
    let fitted = std::mem::take(&mut st.fitted);
    for (k, c) in fitted {
        let s = score(&st.problem, &base_fam, &st.cal.baseline, &mut base_cv, &st.families[k], c);
        st.cal.candidates.push(s);
    }
    st.cal.chosen = best_accepted(&st.cal.candidates);
    Ok(())
}

fn best_accepted(candidates: &[CandidateScore]) -> Option<usize> {
    (0..candidates.len()).filter(|&i| candidates[i].accepted).max_by(|&a, &b| candidates[a].delta_bic.total_cmp(&candidates[b].delta_bic))
}

/// The offsets and the mount were estimated with the baseline, which lacks
/// the effect and bends them towards it (on the bulldozing series the
/// baseline asked for 1.25 ms offsets and a 0.3 deg mount that the data do
/// not have): with an effect chosen, both are decided again from scratch
/// with it, each kept only when it pays for itself. When that changed the
/// alignment, the baseline is polished again on it and the chosen effect
/// scored again there (gain, error removed, cross-validation); an effect that
/// no longer passes is dropped, and the baseline's alignment stays.
fn re_decision(st: &mut State, _: &dyn Fn(Stage), _: usize) -> anyhow::Result<()> {
    let Some(k) = st.cal.chosen else { return Ok(()) };
    let fam = st.family(&st.cal.candidates[k].effect).clone();
    let (p, c) = nuisances_again(st.recorded, &fam, &st.cal.candidates[k].calibrated, st.budget)?;
    let same = p.time_offsets_s == st.problem.time_offsets_s && p.mount_rad == st.problem.mount_rad;
    if same {
        st.cal.candidates[k].rms_roll_rate_radps = rms_roll_rate(&c);
        st.cal.candidates[k].calibrated = c;
        return Ok(());
    }
    let base_fam = st.families[0].clone();
    let b = &st.cal.baseline;
    let here = Calibrated { fit: p.assess(&b.candidate), ..b.clone() };
    let baseline = polish_from(&p, &base_fam, here, &[unit_of(&base_fam, &b.x)], &lm_only(st.budget));
    let rescored = score(&p, &base_fam, &baseline, &mut None, &fam, c);
    if rescored.accepted {
        st.cal.baseline = baseline;
        st.cal.candidates[k] = rescored;
        st.problem = p;
        st.cal.set_alignment(&st.problem);
    } else {
        st.cal.candidates[k].accepted = false;
        st.cal.chosen = None;
        st.cal.dropped_at_re_decision = Some(fam.name.to_string());
    }
    Ok(())
}

/// The tempered posterior of the final family (posterior.rs); the reported
/// sigmas become the posterior's (Gauss-Newton's white-noise sigmas are far
/// too small under model error).
fn posterior_stage(st: &mut State, _: &dyn Fn(Stage), _: usize) -> anyhow::Result<()> {
    if st.budget.mcmc_steps == 0 {
        return Ok(());
    }
    let fam = st.family(&st.cal.final_calibrated().family).clone();
    let fin = st.cal.final_calibrated();
    let post = posterior::sample(&st.problem, &fam, &fin.x, &fin.sigma, st.budget, st.seed, st.backend)?;
    st.cal.final_calibrated_mut().sigma = post.coordinate_sd();
    st.cal.posterior = Some(post);
    Ok(())
}

/// Each run's outcome predicted by the baseline and by the final model
/// calibrated on the other runs (held_out.rs).
fn predictive_checks(st: &mut State, _: &dyn Fn(Stage), _: usize) -> anyhow::Result<()> {
    if st.cal.posterior.is_none() {
        return Ok(());
    }
    let fam = st.family(&st.cal.final_calibrated().family).clone();
    let base_folds = fold_optima(&st.problem, &st.families[0], &st.cal.baseline.x);
    st.cal.held_out_baseline = held_out_outcomes(&st.problem, &st.families[0], &base_folds, st.budget, None, st.backend);
    // Without an effect the final model is the baseline: its folds are the same.
    let fin = st.cal.final_calibrated();
    let folds =
        if fin.family == st.families[0].name && fin.x == st.cal.baseline.x { base_folds } else { fold_optima(&st.problem, &fam, &fin.x) };
    st.cal.held_out_final = held_out_outcomes(&st.problem, &fam, &folds, st.budget, st.cal.posterior.as_ref(), st.backend);
    Ok(())
}

/// The final model's error in sled speed (model_error.rs).
fn model_error(st: &mut State, _: &dyn Fn(Stage), _: usize) -> anyhow::Result<()> {
    let fam = st.family(&st.cal.final_calibrated().family).clone();
    st.cal.model_error = Some(model_error_of(&st.problem, &fam, &st.cal));
    Ok(())
}

/// Whether the final model is fit for prediction (adequacy.rs).
fn adequacy_stage(st: &mut State, _: &dyn Fn(Stage), _: usize) -> anyhow::Result<()> {
    st.cal.adequacy = adequacy::assess(&st.problem, &st.cal);
    Ok(())
}
