//! The search: a global stage (Latin hypercube over the bounds) and a local
//! refinement (cross-entropy method: sample around the elite, refit the
//! sampling distribution, repeat), both evaluating a whole population at once
//! (rayon over candidates), a Nelder-Mead and a Levenberg-Marquardt polish
//! (least_squares.rs), then a Gauss-Newton covariance at the optimum.

use super::least_squares::{levenberg_marquardt, Minimum};
use super::objective::{Candidate, Fit, Problem};
use crate::engine::Backend;
use crate::io::soil::EffectsSpec;
use crate::physics::effects::{Search, EFFECTS};
use rand::{Rng, SeedableRng};
use rayon::prelude::*;
use serde::Serialize;

/// One unknown: bounds, and whether it is searched in log space. For an
/// effect's strength the searched coordinate may be the reciprocal of the
/// parameter (src/physics/effects.rs `Search`); `x` vectors hold coordinates.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct Param {
    pub name: &'static str,
    pub lo: f64,
    pub hi: f64,
    pub log: bool,
    /// The parameter value is 1 / coordinate (0: 0).
    pub reciprocal: bool,
}

impl Param {
    fn at_unit(&self, u: f64) -> f64 {
        let u = u.clamp(0.0, 1.0);
        if self.log {
            (self.lo.ln() + u * (self.hi.ln() - self.lo.ln())).exp()
        } else {
            self.lo + u * (self.hi - self.lo)
        }
    }
    fn unit_of_value(self, x: f64) -> f64 {
        if self.log {
            (x.ln() - self.lo.ln()) / (self.hi.ln() - self.lo.ln())
        } else {
            (x - self.lo) / (self.hi - self.lo)
        }
    }
    fn search(&self) -> Search {
        Search { lo: self.lo, hi: self.hi, log: self.log, reciprocal: self.reciprocal }
    }
    /// The parameter value at a searched coordinate.
    pub fn value(&self, x: f64) -> f64 {
        self.search().value(x)
    }
    /// Its standard deviation from that of the coordinate (first order).
    pub fn value_sigma(&self, x: f64, sigma: f64) -> f64 {
        sigma * self.search().slope(x)
    }
}

/// A model family: the baseline or the baseline with one effect of the library.
#[derive(Clone, Debug, Serialize)]
pub struct Family {
    /// `baseline` or an effect's name (src/physics/effects.rs).
    pub name: &'static str,
    /// The effect's family (`baseline` for the baseline).
    pub family: &'static str,
    /// In words, for the report.
    pub words: &'static str,
    pub params: Vec<Param>,
}

pub fn soil_params() -> Vec<Param> {
    let p = |name, lo, hi| Param { name, lo, hi, log: true, reciprocal: false };
    vec![p("c_s_npm", 300.0, 3.0e5), p("d_s_nspm", 10.0, 1.0e4), p("mu_sn", 1.0e-4, 1.0)]
}

/// The baseline and the effects library as calibration candidates, one free
/// parameter each (the effect's strength, searched as the table says).
pub fn families() -> Vec<Family> {
    let mut out =
        vec![Family { name: "baseline", family: "baseline", words: "the paper's soil model (no extra effect)", params: soil_params() }];
    for e in EFFECTS {
        let mut params = soil_params();
        let s = e.search;
        params.push(Param { name: e.strength().name, lo: s.lo, hi: s.hi, log: s.log, reciprocal: s.reciprocal });
        out.push(Family { name: e.name, family: e.family, words: e.words, params });
    }
    out
}

impl Family {
    /// Parameter values at unit coordinates.
    pub fn at_unit(&self, u: &[f64]) -> Vec<f64> {
        self.params.iter().zip(u).map(|(p, &v)| p.at_unit(v)).collect()
    }

    pub fn candidate(&self, x: &[f64]) -> Candidate {
        let mut e = EffectsSpec::default();
        if let Some(p) = self.params.get(3) {
            e.set(p.name, p.value(x[3]));
        }
        Candidate { c_s_npm: x[0], d_s_nspm: x[1], mu_sn: x[2], effects: e }
    }
    /// The neutral (off) value of the effect parameter, as a searched coordinate.
    pub fn neutral(&self) -> Option<f64> {
        self.params.get(3).map(|p| {
            let neutral = crate::physics::effects::effect(self.name).expect("a family is an effect of the table").strength().neutral;
            p.search().coordinate(neutral)
        })
    }
}

/// How much searching: candidates in the global stage, per local round, rounds.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct Budget {
    pub global: usize,
    pub local: usize,
    pub rounds: usize,
    /// Nelder-Mead polish on the whole window: starts and evaluations per start.
    pub polish_starts: usize,
    pub polish_evals: usize,
    /// Posterior sampling of the final family (posterior.rs): walkers and
    /// steps of the ensemble sampler (0 steps: none, Gauss-Newton sigmas only).
    pub walkers: usize,
    pub mcmc_steps: usize,
}

impl Default for Budget {
    fn default() -> Self {
        Budget { global: 600, local: 48, rounds: 12, polish_starts: 6, polish_evals: 160, walkers: 32, mcmc_steps: 60 }
    }
}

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
}

/// Calibrates one family. `start` (unit coordinates) seeds the populations,
/// e.g. with the baseline optimum so that a nested family never does worse.
/// The comparison windows [s] of the stages: the global stage and the first
/// local rounds fit the early, smooth part of the runs; later rounds widen the
/// window to all of it (a continuation in time, as for any response that is
/// sensitive near a threshold).
pub const WINDOWS_S: [f64; 3] = [0.3, 0.45, f64::INFINITY];

/// Candidates of the final population whose rollover outcome is checked.
const OUTCOME_CHECKS: usize = 8;

pub fn calibrate(
    problem: &Problem,
    family: &Family,
    budget: &Budget,
    seed: u64,
    start: Option<Vec<f64>>,
    ev: &Backend,
) -> anyhow::Result<Calibrated> {
    let d = family.params.len();
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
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
    // Local: cross-entropy method around the elite.
    let elite = (budget.local / 6).max(4);
    let mut stage = 0;
    for round in 0..budget.rounds {
        let want = stage_of(round);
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
    let full = WINDOWS_S.len() - 1;
    if stage != full {
        scores = eval_in(full, &pop)?;
        evaluations += pop.len();
    }
    // Final polish on the whole window: Nelder-Mead from the best few, in parallel.
    let mut idx: Vec<usize> = (0..pop.len()).collect();
    idx.sort_by(|&a, &b| scores[a].partial_cmp(&scores[b]).unwrap_or(std::cmp::Ordering::Equal));
    let starts: Vec<Vec<f64>> = idx.iter().take(budget.polish_starts).map(|&i| pop[i].clone()).collect();
    let f = |u: &[f64]| stages[full].fit(&family.candidate(&to_x(u))).objective;
    let polished: Vec<(Vec<f64>, f64, usize)> = starts.par_iter().map(|u0| nelder_mead(&f, u0, 0.02, budget.polish_evals)).collect();
    for (u, sc, n) in polished {
        evaluations += n;
        pop.push(u);
        scores.push(sc);
    }
    // Then down the valley by Levenberg-Marquardt from the best two points.
    let mut idx: Vec<usize> = (0..pop.len()).filter(|&i| scores[i].is_finite()).collect();
    idx.sort_by(|&a, &b| scores[a].partial_cmp(&scores[b]).unwrap_or(std::cmp::Ordering::Equal));
    let lm: Vec<Minimum> =
        idx.iter().take(2).collect::<Vec<_>>().par_iter().map(|&&i| levenberg_marquardt(&stages[full], family, &pop[i])).collect();
    for m in lm {
        evaluations += m.evaluations;
        pop.push(m.u);
        scores.push(m.chi2);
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
    let checked: Vec<(usize, Fit)> =
        idx.par_iter().take(OUTCOME_CHECKS).map(|&i| (i, problem.assess(&family.candidate(&to_x(&pop[i]))))).collect::<Vec<_>>();
    evaluations += checked.len();
    let (bi, fit) = checked.into_iter().min_by_key(|(i, f)| (Problem::outcome_mismatches(f), idx.iter().position(|j| j == i))).unwrap();
    let x = to_x(&pop[bi]);
    let candidate = family.candidate(&x);
    let sigma = covariance(problem, family, &x, &fit);
    Ok(Calibrated { family: family.name.to_string(), x, candidate, fit, sigma, evaluations: evaluations + d + 1 })
}

/// Gauss-Newton standard deviations at the optimum: cov = s^2 (J^T J)^-1 of
/// the weighted residual vector, by forward differences (s^2 = chi2 / (N - p)).
fn covariance(problem: &Problem, family: &Family, x: &[f64], fit: &Fit) -> Vec<f64> {
    let d = x.len();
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

/// The unit coordinate of one parameter value (not clamped: outside [0, 1] when out of bounds).
pub fn unit_of_param(p: &Param, x: f64) -> f64 {
    p.unit_of_value(x)
}

/// Unit coordinates of a family's parameters (for seeding).
pub fn unit_of(family: &Family, x: &[f64]) -> Vec<f64> {
    family.params.iter().zip(x).map(|(p, &v)| p.unit_of_value(v).clamp(0.0, 1.0)).collect()
}

/// Refines a family's calibration by Nelder-Mead on the whole window from
/// other starting points (in unit coordinates); returns the better of the two.
pub fn polish_from(problem: &Problem, family: &Family, current: Calibrated, starts: &[Vec<f64>], budget: &Budget) -> Calibrated {
    let to_x = |u: &[f64]| family.at_unit(u);
    let f = |u: &[f64]| problem.fit(&family.candidate(&to_x(u))).objective;
    let mut results: Vec<(Vec<f64>, f64, usize)> = starts.par_iter().map(|u0| nelder_mead(&f, u0, 0.02, budget.polish_evals)).collect();
    // Then Levenberg-Marquardt from the best of them.
    if let Some(b) = results.iter().filter(|r| r.1.is_finite()).min_by(|a, b| a.1.partial_cmp(&b.1).unwrap_or(std::cmp::Ordering::Equal)) {
        let m = levenberg_marquardt(problem, family, &b.0);
        results.push((m.u, m.chi2, m.evaluations));
    }
    let mut best = current;
    for (u, score, n) in results {
        best.evaluations += n;
        let x = to_x(&u);
        let candidate = family.candidate(&x);
        let fit = problem.assess(&candidate);
        if (Problem::outcome_mismatches(&fit), score) < (Problem::outcome_mismatches(&best.fit), best.fit.objective) {
            let sigma = covariance(problem, family, &x, &fit);
            best = Calibrated { family: best.family.clone(), x, candidate, fit, sigma, evaluations: best.evaluations };
        }
    }
    best
}
