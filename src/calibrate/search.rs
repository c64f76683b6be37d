//! The search: a global stage (Latin hypercube over the bounds) and a local
//! refinement (cross-entropy method: sample around the elite, refit the
//! sampling distribution, repeat), both evaluating a whole population at once
//! (rayon over candidates), a Levenberg-Marquardt polish (Nelder-Mead where it crawls)
//! (least_squares.rs), then a Gauss-Newton covariance at the optimum.

use super::least_squares::{levenberg_marquardt, levenberg_marquardt_near, levenberg_marquardt_towards, Minimum};
use super::objective::{Candidate, Fit, Problem};
use super::space::{Budget, Family};
use crate::engine::Backend;
use rand::{Rng, SeedableRng};
use rayon::prelude::*;
use serde::Serialize;

/// Nelder-Mead in the unit cube (clamped), from `u0` with initial step `step`.
/// Returns (best point, its value, evaluations).
pub fn nelder_mead(f: &(dyn Fn(&[f64]) -> f64 + Sync), u0: &[f64], step: f64, max_evals: usize) -> (Vec<f64>, f64, usize) {
    let d = u0.len();
    let clamp = |v: Vec<f64>| v.into_iter().map(|x| x.clamp(0.0, 1.0)).collect::<Vec<f64>>();
    let mut simplex: Vec<Vec<f64>> = vec![u0.to_vec()];
    for k in 0..d {
        let mut v = u0.to_vec();
        v[k] = if v[k] + step <= 1.0 { v[k] + step } else { v[k] - step };
        simplex.push(v);
    }
    let mut vals: Vec<f64> = simplex.iter().map(|v| f(v)).collect();
    let mut n = d + 1;
    while n < max_evals {
        let mut order: Vec<usize> = (0..=d).collect();
        order.sort_by(|&a, &b| vals[a].partial_cmp(&vals[b]).unwrap_or(std::cmp::Ordering::Equal));
        simplex = order.iter().map(|&i| simplex[i].clone()).collect();
        vals = order.iter().map(|&i| vals[i]).collect();
        let centroid: Vec<f64> = (0..d).map(|k| simplex[..d].iter().map(|v| v[k]).sum::<f64>() / d as f64).collect();
        let along = |t: f64| clamp((0..d).map(|k| centroid[k] + t * (simplex[d][k] - centroid[k])).collect());
        let xr = along(-1.0);
        let fr = f(&xr);
        n += 1;
        if fr < vals[0] {
            let xe = along(-2.0);
            let fe = f(&xe);
            n += 1;
            if fe < fr {
                simplex[d] = xe;
                vals[d] = fe;
            } else {
                simplex[d] = xr;
                vals[d] = fr;
            }
        } else if fr < vals[d - 1] {
            simplex[d] = xr;
            vals[d] = fr;
        } else {
            let xc = along(0.5);
            let fc = f(&xc);
            n += 1;
            if fc < vals[d] {
                simplex[d] = xc;
                vals[d] = fc;
            } else {
                for i in 1..=d {
                    simplex[i] = clamp((0..d).map(|k| simplex[0][k] + 0.5 * (simplex[i][k] - simplex[0][k])).collect());
                    vals[i] = f(&simplex[i]);
                }
                n += d;
            }
        }
    }
    let b = (0..=d).min_by(|&a, &c| vals[a].partial_cmp(&vals[c]).unwrap_or(std::cmp::Ordering::Equal)).unwrap();
    (simplex[b].clone(), vals[b], n)
}

/// Nelder-Mead's initial step in unit coordinates (its simplex's size).
pub const SIMPLEX_STEP: f64 = 0.02;

/// Up to `n` starting points, in the order given (best first), without those
/// closer than SIMPLEX_STEP in every coordinate to one kept before them: a
/// descent (or walk) from there ends where the earlier one's does (the last
/// cross-entropy round samples with an sd floor of 0.02 x 0.7^11, about
/// 4e-4, at the default 12 rounds, so its elite usually gives one start
/// where six descents cost six times one).
pub fn distinct_starts(points: impl Iterator<Item = Vec<f64>>, n: usize) -> Vec<Vec<f64>> {
    let mut kept: Vec<Vec<f64>> = vec![];
    for u in points {
        if kept.len() >= n {
            break;
        }
        if !kept.iter().any(|k| within_a_step(k, &u)) {
            kept.push(u);
        }
    }
    kept
}

/// Whether two points (unit coordinates) are closer than SIMPLEX_STEP in
/// every coordinate: descents from them end alike, and Nelder-Mead walks
/// from them span the same first simplex.
pub fn within_a_step(a: &[f64], b: &[f64]) -> bool {
    a.iter().zip(b).all(|(x, y)| (x - y).abs() < SIMPLEX_STEP)
}

/// The best candidate of a family and its fit.
#[derive(Clone, Debug, Serialize)]
pub struct Calibrated {
    pub family: String,
    pub x: Vec<f64>,
    pub candidate: Candidate,
    pub fit: Fit,
    /// One standard deviation per parameter (Gauss-Newton), same order as the family's params.
    pub sigma: Vec<f64>,
    pub evaluations: usize,
    /// The search stopped before its polish: after the global and local
    /// stages the family was not below the chi2 it had to beat ([`calibrate_or_stop`]).
    pub stopped_early: bool,
    /// Wall time [s] of the search's phases (populations, descent, polish,
    /// outcome checks), for report.md's time per stage.
    pub phase_s: Vec<(String, f64)>,
}

/// Calibrates one family. `start` (unit coordinates) seeds the populations,
/// e.g. with the baseline optimum so that a nested family never does worse.
/// The comparison windows [s] of the stages: the global stage and the first
/// local rounds fit the early, smooth part of the runs; later rounds widen the
/// window to all of it (a continuation in time, as for any response that is
/// sensitive near a threshold).
pub const WINDOWS_S: [f64; 3] = [0.3, 0.45, f64::INFINITY];

/// Candidates of the final population whose rollover outcome is checked, at most.
const OUTCOME_CHECKS: usize = 8;

pub fn calibrate(
    problem: &Problem,
    family: &Family,
    budget: &Budget,
    seed: u64,
    start: Option<Vec<f64>>,
    ev: &Backend,
) -> anyhow::Result<Calibrated> {
    calibrate_or_stop(problem, family, budget, seed, start, ev, None)
}

/// When a family is not worth polishing: after the global and local stages
/// and a Levenberg-Marquardt descent from their best two points, its best
/// point's chi2 is not below `chi2_below`, its RMS roll-rate error (over
/// the compared window, all runs) not below `rms_roll_rate_below` [rad/s],
/// or that error's systematic part (above the gyro noise,
/// calibrate/mod.rs `systematic`) not below `systematic_below` [rad/s].
#[derive(Clone, Copy, Debug)]
pub struct StopRule {
    pub chi2_below: f64,
    pub rms_roll_rate_below: f64,
    pub systematic_below: f64,
}

/// [`calibrate`], stopped when `stop` says the family is not worth it: one
/// that has not come near what the acceptance rule asks will not pass it.
/// Checked on Levenberg-Marquardt descents (on the whole window) from the
/// population's best once the short-window rounds are done (before the
/// wider windows, more than half of the populations' cost); where the
/// rounds never widen the window, before the Nelder-Mead polish (the costly
/// CPU part). (The descents first: soil_plasticity's effect, its neutral
/// value at a bound, is not found by the populations, only by the polish.)
pub fn calibrate_or_stop(
    problem: &Problem,
    family: &Family,
    budget: &Budget,
    seed: u64,
    start: Option<Vec<f64>>,
    ev: &Backend,
    stop: Option<StopRule>,
) -> anyhow::Result<Calibrated> {
    let d = family.params.len();
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let mut phase_s: Vec<(String, f64)> = vec![];
    let mut clock = std::time::Instant::now();
    let mut lap = |name: &str, phase_s: &mut Vec<(String, f64)>| {
        phase_s.push((name.to_string(), clock.elapsed().as_secs_f64()));
        clock = std::time::Instant::now();
    };
    let to_x = |u: &[f64]| family.at_unit(u);
    let stages: Vec<Problem> = WINDOWS_S.iter().map(|&w| problem.windowed(w)).collect();
    let stage_of = |round: usize| -> usize { (round * WINDOWS_S.len() / budget.rounds.max(1)).min(WINDOWS_S.len() - 1) };
    let eval_in = |k: usize, us: &[Vec<f64>]| -> anyhow::Result<Vec<f64>> {
        let cands: Vec<Candidate> = us.iter().map(|u| family.candidate(&to_x(u))).collect();
        stages[k].objectives(&cands, ev)
    };
    let eval = |us: &[Vec<f64>]| eval_in(0, us);
    // Global: a Latin hypercube.
    let n = budget.global;
    let mut cols: Vec<Vec<f64>> = (0..d)
        .map(|_| {
            let mut v: Vec<f64> = (0..n).map(|i| (i as f64 + rng.random::<f64>()) / n as f64).collect();
            for i in (1..n).rev() {
                v.swap(i, rng.random_range(0..=i));
            }
            v
        })
        .collect();
    if let Some(s) = &start {
        for (k, col) in cols.iter_mut().enumerate() {
            col[0] = s[k];
        }
    }
    let mut pop: Vec<Vec<f64>> = (0..n).map(|i| (0..d).map(|k| cols[k][i]).collect()).collect();
    let mut scores = eval(&pop)?;
    let mut evaluations = n;
    let full = WINDOWS_S.len() - 1;
    let f = |u: &[f64]| stages[full].fit(&family.candidate(&to_x(u))).objective;
    // Down the valley by Levenberg-Marquardt (whole window) from the best two
    // distinct points of `pop`: the end points and their chi2. (With a
    // target, each descent gives up once its Gauss-Newton model says the
    // target is out of reach and its steps have stalled.)
    let lm_from_best = |pop: &[Vec<f64>], scores: &[f64], evaluations: &mut usize, target: f64| -> (Vec<Vec<f64>>, Vec<f64>) {
        let mut idx: Vec<usize> = (0..pop.len()).filter(|&i| scores[i].is_finite()).collect();
        idx.sort_by(|&a, &b| scores[a].partial_cmp(&scores[b]).unwrap_or(std::cmp::Ordering::Equal));
        let starts = distinct_starts(idx.iter().map(|&i| pop[i].clone()), 2);
        let lm: Vec<Minimum> = starts.par_iter().map(|u| levenberg_marquardt_towards(&stages[full], family, u, target).0).collect();
        *evaluations += lm.iter().map(|m| m.evaluations).sum::<usize>();
        lm.into_iter().map(|m| (m.u, m.chi2)).unzip()
    };
    // Whether the best of `pop` (whole-window scores) falls short of `rule`.
    let short_of = |rule: &StopRule, pop: &[Vec<f64>], scores: &[f64], evaluations: &mut usize| -> bool {
        let bi = (0..pop.len()).filter(|&i| scores[i].is_finite()).min_by(|&a, &b| scores[a].total_cmp(&scores[b]));
        match bi {
            None => true,
            Some(i) if scores[i] >= rule.chi2_below => true,
            Some(i) => {
                let fit = stages[full].fit(&family.candidate(&to_x(&pop[i])));
                *evaluations += 1;
                let n = fit.runs.len().max(1) as f64;
                let rms = (fit.runs.iter().map(|r| r.rms_roll_rate_radps.powi(2)).sum::<f64>() / n).sqrt();
                rms.is_nan() || rms >= rule.rms_roll_rate_below || super::systematic(rms, problem.sigma[0]) >= rule.systematic_below
            }
        }
    };
    // Local: cross-entropy method around the elite.
    let elite = (budget.local / 6).max(4);
    let mut stage = 0;
    let mut stopped_early = false;
    // The early descents' end points of a family that passed that check.
    let mut passed: Option<(Vec<Vec<f64>>, Vec<f64>)> = None;
    for round in 0..budget.rounds {
        let want = stage_of(round);
        if want != stage && stage == 0 {
            if let Some(rule) = &stop {
                // Before the wider windows (most of the populations' cost):
                // a family whose descents from the short window's best do not
                // reach the rule is not worth the rest. The population itself
                // is left as it was, so that a family that goes on searches
                // exactly as it would have without the check.
                lap("short-window populations", &mut phase_s);
                let ends = lm_from_best(&pop, &scores, &mut evaluations, rule.chi2_below);
                let short = short_of(rule, &ends.0, &ends.1, &mut evaluations);
                lap("early descent", &mut phase_s);
                if short {
                    (pop, scores) = ends;
                    stopped_early = true;
                    break;
                }
                passed = Some(ends);
            }
        }
        if want != stage {
            // A wider window: the scores of the population are re-evaluated in it.
            stage = want;
            scores = eval_in(stage, &pop)?;
            evaluations += pop.len();
        }
        let mut idx: Vec<usize> = (0..pop.len()).collect();
        idx.sort_by(|&a, &b| scores[a].partial_cmp(&scores[b]).unwrap_or(std::cmp::Ordering::Equal));
        let best: Vec<Vec<f64>> = idx.iter().take(elite).map(|&i| pop[i].clone()).collect();
        let mean: Vec<f64> = (0..d).map(|k| best.iter().map(|u| u[k]).sum::<f64>() / best.len() as f64).collect();
        let floor = 0.02 * 0.7f64.powi(round as i32);
        let sd: Vec<f64> =
            (0..d).map(|k| (best.iter().map(|u| (u[k] - mean[k]).powi(2)).sum::<f64>() / best.len() as f64).sqrt().max(floor)).collect();
        let mut next: Vec<Vec<f64>> = best.clone();
        let mut next_scores: Vec<f64> = idx.iter().take(elite).map(|&i| scores[i]).collect();
        let fresh: Vec<Vec<f64>> = (0..budget.local)
            .map(|_| {
                (0..d)
                    .map(|k| {
                        let u1: f64 = rng.random::<f64>().max(1e-300);
                        let g = (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * rng.random::<f64>()).cos();
                        (mean[k] + sd[k] * g).clamp(0.0, 1.0)
                    })
                    .collect()
            })
            .collect();
        next_scores.extend(eval_in(stage, &fresh)?);
        evaluations += fresh.len();
        next.extend(fresh);
        pop = next;
        scores = next_scores;
    }
    if !stopped_early {
        if stage != full {
            scores = eval_in(full, &pop)?;
            evaluations += pop.len();
        }
        lap("populations", &mut phase_s);
        // With a chi2 to beat, Levenberg-Marquardt first (a few dozen
        // evaluations): a family still not below it is not polished further.
        // One that passed the early check is not checked again: its
        // descents' end points join the population for the polish.
        if let Some((u, sc)) = passed {
            pop.extend(u);
            scores.extend(sc);
        } else if let Some(rule) = &stop {
            let (u, sc) = lm_from_best(&pop, &scores, &mut evaluations, rule.chi2_below);
            pop.extend(u);
            scores.extend(sc);
            stopped_early = short_of(rule, &pop, &scores, &mut evaluations);
            lap("descent", &mut phase_s);
        }
    }
    if !stopped_early {
        // Final polish on the whole window: descents from the best few
        // distinct points, in parallel (polish_descents).
        let mut idx: Vec<usize> = (0..pop.len()).collect();
        idx.sort_by(|&a, &b| scores[a].partial_cmp(&scores[b]).unwrap_or(std::cmp::Ordering::Equal));
        let starts = distinct_starts(idx.iter().map(|&i| pop[i].clone()), budget.polish_starts);
        for (u, sc, n) in polish_descents(&stages[full], family, &starts, budget.polish_evals) {
            evaluations += n;
            pop.push(u);
            scores.push(sc);
        }
        lap("polish", &mut phase_s);
    }
    // The seed (for an effect: the baseline optimum with the effect off) stays
    // a candidate, so that a family that contains the baseline never ends worse.
    if let Some(s) = &start {
        pop.push(s.clone());
        scores.push(f(s));
        evaluations += 1;
    }
    // The outcome as a constraint: of the best few, the best whose simulated
    // rollover outcomes agree with the measured ones (or the fewest disagreements).
    let mut idx: Vec<usize> = (0..pop.len()).filter(|&i| scores[i].is_finite()).collect();
    idx.sort_by(|&a, &b| scores[a].partial_cmp(&scores[b]).unwrap_or(std::cmp::Ordering::Equal));
    idx.dedup_by(|a, b| pop[*a] == pop[*b]);
    if idx.is_empty() {
        idx.push(0);
    }
    // In rank order, two at a time (the runs of each in parallel too): the
    // first that matches every outcome is the choice, so the ranks after it
    // need no check (two checks instead of eight when one of the best two matches).
    let mut checked: Vec<(usize, Fit)> = vec![];
    for pair in idx[..idx.len().min(OUTCOME_CHECKS)].chunks(2) {
        checked.extend(pair.par_iter().map(|&i| (i, problem.assess(&family.candidate(&to_x(&pop[i]))))).collect::<Vec<_>>());
        if checked.iter().any(|(_, f)| Problem::outcome_mismatches(f) == 0) {
            break;
        }
    }
    evaluations += checked.len();
    let (bi, fit) = checked.into_iter().min_by_key(|(i, f)| (Problem::outcome_mismatches(f), idx.iter().position(|j| j == i))).unwrap();
    let x = to_x(&pop[bi]);
    let candidate = family.candidate(&x);
    let sigma = covariance(problem, family, &x, &fit);
    lap("outcome checks", &mut phase_s);
    Ok(Calibrated { family: family.name.to_string(), x, candidate, fit, sigma, evaluations: evaluations + d + 1, stopped_early, phase_s })
}

/// Gauss-Newton standard deviations at the optimum: cov = s^2 (J^T J)^-1 of
/// the weighted residual vector, by forward differences (s^2 = chi2 / (N - p)).
fn covariance(problem: &Problem, family: &Family, x: &[f64], fit: &Fit) -> Vec<f64> {
    let d = x.len();
    // The IMU residuals at the optimum's biases. (The objective's own
    // residual_vector, biases eliminated at every point and the video roll
    // included, was tried: these sigmas only seed the posterior's walkers,
    // and with chains that do not mix in the default 60 steps the other
    // starting ball moved the 10-seed coverage of c_S from 8 to 7 of 10.)
    let resid = |x: &[f64]| -> Vec<f64> {
        let sims = problem.simulate_window(&family.candidate(x));
        let mut out = vec![];
        for (&i, sim) in problem.runs.iter().zip(&sims) {
            for c in 0..6 {
                out.extend(problem.normalised_residuals(i, sim, &fit.biases, c).flatten());
            }
        }
        out
    };
    let r0 = resid(x);
    let cols: Vec<Vec<f64>> = (0..d)
        .into_par_iter()
        .map(|k| {
            let mut xp = x.to_vec();
            let step = if family.params[k].log { x[k] * 1e-3 } else { (family.params[k].hi - family.params[k].lo) * 1e-4 };
            xp[k] += step;
            let r = resid(&xp);
            if r.len() != r0.len() {
                return vec![f64::NAN; r0.len()];
            }
            r.iter().zip(&r0).map(|(a, b)| (a - b) / step).collect()
        })
        .collect();
    let jtj = nalgebra::DMatrix::from_fn(d, d, |i, j| cols[i].iter().zip(&cols[j]).map(|(a, b)| a * b).sum::<f64>());
    let s2 = fit.objective / (r0.len().saturating_sub(d).max(1)) as f64;
    match jtj.try_inverse() {
        Some(inv) => (0..d).map(|i| (s2 * inv[(i, i)]).max(0.0).sqrt()).collect(),
        None => vec![f64::NAN; d],
    }
}

/// The polish from `starts` (unit coordinates): Levenberg-Marquardt from
/// each, in parallel; where the best of them ends at its iteration limit
/// still gaining (a valley that Gauss-Newton crawls along: soil plasticity's,
/// whose loading and unloading make the residuals kinked), a Nelder-Mead walk
/// of `walk_evals` from its end, then a descent near the walk's end. The end
/// points, their chi2 and the simulations spent. (Nelder-Mead walks from
/// every start first, then a descent from the best two, cost 22 % more CPU
/// integration steps on calibration_effects' seven tests for the same
/// decisions; docs/calibration.md.)
pub fn polish_descents(problem: &Problem, family: &Family, starts: &[Vec<f64>], walk_evals: usize) -> Vec<(Vec<f64>, f64, usize)> {
    let f = |u: &[f64]| problem.fit(&family.candidate(&family.at_unit(u))).objective;
    let ends: Vec<Minimum> = starts.par_iter().map(|u0| levenberg_marquardt(problem, family, u0)).collect();
    let best = ends.iter().filter(|m| m.chi2.is_finite()).min_by(|a, b| a.chi2.total_cmp(&b.chi2)).map(|m| (m.u.clone(), m.converged));
    let mut out: Vec<(Vec<f64>, f64, usize)> = ends.into_iter().map(|m| (m.u, m.chi2, m.evaluations)).collect();
    if let Some((u0, false)) = best {
        let (u, sc, n) = nelder_mead(&f, &u0, SIMPLEX_STEP, walk_evals);
        let m = levenberg_marquardt_near(problem, family, &u);
        out.push((u, sc, n));
        out.push((m.u, m.chi2, m.evaluations));
    }
    out
}

/// Refines a family's calibration on the whole window from other starting
/// points (in unit coordinates) by [`polish_descents`]; returns the best of
/// all and `current`. With no walk budget (nuisance.rs `lm_only`: near an
/// optimum a small correction moved) one descent near the best start.
pub fn polish_from(problem: &Problem, family: &Family, current: Calibrated, starts: &[Vec<f64>], budget: &Budget) -> Calibrated {
    let to_x = |u: &[f64]| family.at_unit(u);
    let f = |u: &[f64]| problem.fit(&family.candidate(&to_x(u))).objective;
    let starts = distinct_starts(starts.iter().cloned(), starts.len());
    let mut spent = 0;
    let results: Vec<(Vec<f64>, f64, usize)> = if budget.polish_evals > 0 {
        polish_descents(problem, family, &starts, budget.polish_evals)
    } else {
        // One descent near the best start (a lone start unevaluated: the descent evaluates it).
        let from = if starts.len() > 1 {
            let scores: Vec<f64> = starts.par_iter().map(|u| f(u)).collect();
            spent += starts.len();
            (0..starts.len()).filter(|&i| scores[i].is_finite()).min_by(|&a, &b| scores[a].total_cmp(&scores[b])).map(|i| starts[i].clone())
        } else {
            starts.first().cloned()
        };
        from.map(|u0| {
            let m = levenberg_marquardt_near(problem, family, &u0);
            (m.u, m.chi2, m.evaluations)
        })
        .into_iter()
        .collect()
    };
    // The best by (outcome mismatches, chi2); its covariance computed once.
    let mut best = current;
    best.evaluations += spent;
    let mut improved = false;
    for (u, score, n) in results {
        best.evaluations += n;
        let x = to_x(&u);
        let candidate = family.candidate(&x);
        let fit = problem.assess(&candidate);
        if (Problem::outcome_mismatches(&fit), score) < (Problem::outcome_mismatches(&best.fit), best.fit.objective) {
            best = Calibrated { x, candidate, fit, stopped_early: false, ..best };
            improved = true;
        }
    }
    if improved {
        best.sigma = covariance(problem, family, &best.x, &best.fit);
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn starts_closer_than_the_simplex_step_to_a_better_one_are_dropped() {
        let pts = vec![vec![0.5, 0.5], vec![0.505, 0.49], vec![0.5, 0.53], vec![0.9, 0.1], vec![0.51, 0.52]];
        assert_eq!(distinct_starts(pts.clone().into_iter(), 6), vec![vec![0.5, 0.5], vec![0.5, 0.53], vec![0.9, 0.1]]);
        assert_eq!(distinct_starts(pts.into_iter(), 2), vec![vec![0.5, 0.5], vec![0.5, 0.53]]);
    }
}
