//! Parameter uncertainty that holds when the model is wrong: a tempered
//! likelihood sampled by an affine-invariant ensemble sampler.
//!
//! Why: the objective is a sum of squares of residuals with white-noise
//! weights. When the model is misspecified (another simulator's tire, an
//! effect the library lacks) the residuals are (a) larger than the sensor
//! noise and (b) strongly autocorrelated, and the white-noise likelihood
//! exp(-chi2/2) is then far too sharp: Gauss-Newton on it gave 0.1 % sigmas
//! for parameters that were off by large factors, because the parameters
//! trade off along ridges that a local quadratic does not see.
//!
//! What: the likelihood is tempered, exp(-chi2 / (2 s)), with
//! s = max(1, chi2_min / N) * tau, where chi2_min / N is the reduced
//! chi-square at the optimum (the residual variance in units of the noise
//! variance: a "Birge ratio" scale, as for a quasi-likelihood) and tau is the
//! integrated autocorrelation time of the normalised residuals (so N / tau
//! is the effective number of independent samples). For a correct model with
//! white noise s = 1 and this is the ordinary posterior. The posterior over
//! the unit cube of the search coordinates (a uniform prior there: uniform or
//! log-uniform in the parameters, within the search bounds) is sampled by
//! Goodman and Weare's stretch move (as emcee does), the walkers of each half
//! evaluated as one population by the residual kernel or the CPU reference.
//! A ridge is then seen as what it is: a long, correlated cloud.
//!
//! First, though, importance sampling from the Laplace approximation: where
//! the tempered posterior is near-Gaussian (a well-identified soil), draws
//! of a multivariate t around the optimum with the Gauss-Newton covariance
//! times s, weighted by posterior over proposal and Pareto-smoothed
//! (psis.rs), stand for it at a quarter of the chains' simulations; the
//! smoothed weights' k-hat says where they do not (a curved ridge, a bound),
//! and the chains run then.

use super::objective::Problem;
use super::space::{Budget, Family};
use super::{least_squares, psis};
use crate::engine::Backend;
use rand::{Rng, SeedableRng};
use serde::Serialize;

/// How the likelihood was tempered.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct Tempering {
    /// chi2 / N at the optimum.
    pub chi2_per_sample: f64,
    /// Integrated autocorrelation time of the normalised residuals [samples].
    pub tau_samples: f64,
    /// The scale s of chi2 in the tempered log-likelihood -chi2 / (2 s).
    pub scale: f64,
}

/// Samples of the posterior of one family, in its search coordinates.
#[derive(Clone, Debug, Serialize)]
pub struct Posterior {
    pub family: String,
    /// Parameter names (the effects table's names for an effect's strength).
    pub names: Vec<String>,
    /// Samples: search coordinates of the family's parameters.
    #[serde(skip)]
    pub x: Vec<Vec<f64>>,
    /// Weight of each sample (equal: the sampler's draws).
    #[serde(skip)]
    pub weight: Vec<f64>,
    /// chi2 of each sample.
    #[serde(skip)]
    pub chi2: Vec<f64>,
    /// Each sample's chi2 run by run (the problem's `runs` order; they add
    /// up to `chi2`): what leaving a run out takes away (held_out.rs).
    #[serde(skip)]
    pub run_chi2: Vec<Vec<f64>>,
    pub tempering: Tempering,
    pub walkers: usize,
    pub steps: usize,
    pub burn_in: usize,
    pub acceptance: f64,
    /// How well the chains mixed over the kept steps.
    pub mixing: Mixing,
    /// Where the walkers' chi2 were computed (GPU_MIN_SCALE).
    pub backend: String,
    /// How the samples were had: "importance" (Laplace draws, resampled by
    /// their smoothed weights) or "chains" (the ensemble sampler).
    pub method: String,
    /// The importance weights' Pareto shape (psis.rs), where tried: at most
    /// `psis::k_threshold` when `method` is "importance", above it (or too
    /// few effective draws) when the chains had to run.
    pub pareto_k: Option<f64>,
}

/// Mixing diagnostics of an ensemble's kept steps, per parameter (search
/// coordinates): the integrated autocorrelation time of the walkers' mean
/// chain [steps] (as emcee estimates it for an ensemble), the effective
/// sample size walkers x steps / tau, and Gelman-Rubin's R-hat with each
/// walker as a chain (split in halves). The chains have mixed when the kept
/// steps are at least MIXED_TAUS autocorrelation times and R-hat is below
/// MAX_R_HAT; the report says so plainly when they have not.
#[derive(Clone, Debug, Serialize)]
pub struct Mixing {
    pub tau_steps: Vec<f64>,
    pub ess: Vec<f64>,
    pub r_hat: Vec<f64>,
    pub kept_steps: usize,
    pub mixed: bool,
}

/// Kept steps per autocorrelation time for a chain to count as mixed.
pub const MIXED_TAUS: f64 = 50.0;
/// Largest R-hat of a mixed ensemble.
pub const MAX_R_HAT: f64 = 1.1;

impl Mixing {
    /// From samples stored step by step (`walkers` per step) of `d` coordinates.
    pub fn of(xs: &[Vec<f64>], walkers: usize, d: usize) -> Mixing {
        let steps = xs.len().checked_div(walkers).unwrap_or(0);
        let chain = |k: usize, i: usize| -> Vec<f64> { (0..steps).map(|s| xs[s * walkers + k][i]).collect() };
        let mut tau_steps = vec![];
        let mut ess = vec![];
        let mut r_hat = vec![];
        #[allow(clippy::needless_range_loop)] // i indexes a coordinate of every sample
        for i in 0..d {
            let mean_chain: Vec<f64> =
                (0..steps).map(|s| (0..walkers).map(|k| xs[s * walkers + k][i]).sum::<f64>() / walkers as f64).collect();
            let tau = autocorrelation_time(&mean_chain);
            tau_steps.push(tau);
            ess.push((walkers * steps) as f64 / tau.max(1.0));
            // Split R-hat: every walker's kept chain cut in two halves.
            let half = steps / 2;
            let halves: Vec<Vec<f64>> = (0..walkers)
                .flat_map(|k| {
                    let c = chain(k, i);
                    [c[..half].to_vec(), c[half..2 * half].to_vec()]
                })
                .collect();
            r_hat.push(gelman_rubin(&halves));
        }
        let mixed = steps > 0 && tau_steps.iter().all(|&t| steps as f64 >= MIXED_TAUS * t) && r_hat.iter().all(|&r| r < MAX_R_HAT);
        Mixing { tau_steps, ess, r_hat, kept_steps: steps, mixed }
    }
}

/// Gelman-Rubin potential scale reduction of equal-length chains (NaN with
/// fewer than two chains or two samples each).
pub fn gelman_rubin(chains: &[Vec<f64>]) -> f64 {
    let m = chains.len();
    let n = chains.first().map_or(0, |c| c.len());
    if m < 2 || n < 2 {
        return f64::NAN;
    }
    let means: Vec<f64> = chains.iter().map(|c| c.iter().sum::<f64>() / n as f64).collect();
    let grand = means.iter().sum::<f64>() / m as f64;
    let b = n as f64 / (m as f64 - 1.0) * means.iter().map(|x| (x - grand).powi(2)).sum::<f64>();
    let w =
        chains.iter().zip(&means).map(|(c, mu)| c.iter().map(|x| (x - mu).powi(2)).sum::<f64>() / (n as f64 - 1.0)).sum::<f64>() / m as f64;
    if w <= 0.0 {
        return if b <= 0.0 { 1.0 } else { f64::INFINITY };
    }
    let var = (n as f64 - 1.0) / n as f64 * w + b / n as f64;
    (var / w).sqrt()
}

/// Integrated autocorrelation time of a series by Sokal's automatic window
/// (the smallest M with M >= 5 tau(M)), as emcee estimates it.
pub fn autocorrelation_time(x: &[f64]) -> f64 {
    let n = x.len();
    if n < 10 {
        return 1.0;
    }
    let mean = x.iter().sum::<f64>() / n as f64;
    let var = x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n as f64;
    if var <= 0.0 {
        return 1.0;
    }
    let rho = |k: usize| (0..n - k).map(|i| (x[i] - mean) * (x[i + k] - mean)).sum::<f64>() / (n as f64 * var);
    let mut tau = 1.0;
    for m in 1..n / 2 {
        tau += 2.0 * rho(m);
        if m as f64 >= 5.0 * tau {
            break;
        }
    }
    tau.max(1.0)
}

/// The tempering of a family at its optimum `x`: the reduced chi-square and
/// the autocorrelation time of the normalised residuals (the mean over runs
/// and channels, weighted by their samples).
pub fn tempering(problem: &Problem, family: &Family, x: &[f64]) -> Tempering {
    // One simulation serves the fit and the residuals.
    let sims = problem.simulate_window(&family.candidate(x));
    let fit = problem.fit_of(&sims);
    let (mut tau_sum, mut weight) = (0.0, 0.0);
    for (&i, sim) in problem.runs.iter().zip(&sims) {
        for c in 0..6 {
            let r: Vec<f64> = problem.normalised_residuals(i, sim, &fit.biases, c).flatten().collect();
            if r.len() >= 10 {
                tau_sum += autocorrelation_time(&r) * r.len() as f64;
                weight += r.len() as f64;
            }
        }
    }
    let tau = if weight > 0.0 { tau_sum / weight } else { 1.0 };
    let chi2_per_sample = fit.objective / fit.samples.max(1) as f64;
    Tempering { chi2_per_sample, tau_samples: tau, scale: chi2_per_sample.max(1.0) * tau }
}

/// Tempering scales from which the walkers' chi2 may come from the GPU
/// residual kernel (f32): its chi2 is off by about 1e-3 of some thousands,
/// a few units (tests/calibration_gpu.rs), which in the tempered
/// log-likelihood -chi2 / (2 s) is below 0.1 at s >= 20, far inside the
/// posterior's width. Below it the CPU reference in f64 computes them: at s
/// near 1 the width is a few units of chi2, as much as the f32 error.
pub const GPU_MIN_SCALE: f64 = 20.0;

/// Samples the tempered posterior of `family` around its optimum `x`, the
/// walkers started from a Gaussian of the Gauss-Newton `sigma` widened by the
/// tempering. The walkers' chi2 come from `ev` when it is a GPU and the
/// tempering scale is at least GPU_MIN_SCALE, else from the CPU reference in f64.
pub fn sample(
    problem: &Problem,
    family: &Family,
    x: &[f64],
    sigma: &[f64],
    budget: &Budget,
    seed: u64,
    ev: &Backend,
) -> anyhow::Result<Posterior> {
    let t = tempering(problem, family, x);
    let cpu = Backend::Cpu { f64: true };
    let backend = if ev.is_gpu() && t.scale >= GPU_MIN_SCALE { ev } else { &cpu };
    let d = family.params.len();
    let walkers = budget.walkers.max(2 * d + 2) & !1;
    let steps = budget.mcmc_steps.max(2);
    let burn_in = steps / 2;
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed ^ 0x5eed_9051);
    let u0 = super::space::unit_of(family, x);
    // (log posterior, chi2, chi2 run by run) of each point.
    type Scored = (f64, f64, Vec<f64>);
    let log_post = |us: &[Vec<f64>]| -> anyhow::Result<Vec<Scored>> {
        let inside: Vec<bool> = us.iter().map(|u| u.iter().all(|v| (0.0..=1.0).contains(v))).collect();
        let cands: Vec<_> = us.iter().map(|u| family.candidate(&family.at_unit(u))).collect();
        let by_run = problem.objectives_by_run(&cands, backend)?;
        Ok(by_run
            .into_iter()
            .zip(&inside)
            .map(|(r, &ok)| {
                let c: f64 = r.iter().sum();
                if ok && c.is_finite() {
                    (-c / (2.0 * t.scale), c, r)
                } else {
                    (f64::NEG_INFINITY, c, r)
                }
            })
            .collect())
    };
    // Importance sampling from the Laplace approximation, kept where the
    // smoothed weights can be trusted (k-hat) and leave a quarter of the
    // draws. A quarter of the draws first: where their k-hat is already
    // beyond PROBE_MAX_K the rest are not simulated (on the 6-run `own`
    // series of docs/calibration.md, s near 1, no Gaussian proposal covers
    // the posterior: report.md's k-hat 0.77 to 1.01 over four calibrations).
    let draws = (walkers * steps / 4).max(8 * d);
    let mut pareto_k = None;
    if let Some(l) = laplace_draws(problem, family, &u0, t.scale, draws, &mut rng) {
        let log_ratio = |sc: &[Scored], q: &[f64]| -> Vec<f64> { sc.iter().zip(q).map(|(s, q)| s.0 - q).collect() };
        let probe = draws / 4;
        let mut scored = log_post(&l.u[..probe])?;
        let k_probe = psis::smooth(&log_ratio(&scored, &l.log_q[..probe]), 1.0).k_hat;
        pareto_k = Some(k_probe).filter(|k| k.is_finite());
        if k_probe <= PROBE_MAX_K {
            scored.extend(log_post(&l.u[probe..])?);
            let sm = psis::smooth(&log_ratio(&scored, &l.log_q), 1.0);
            pareto_k = Some(sm.k_hat).filter(|k| k.is_finite());
            let w = psis::normalised(&sm.log_weights);
            let ess = psis::effective_size(&w);
            if sm.k_hat <= psis::k_threshold(draws) && ess >= draws as f64 / 4.0 {
                let picks = psis::systematic(&w, draws);
                let n = picks.len();
                let d_ess = vec![ess; d];
                return Ok(Posterior {
                    family: family.name.to_string(),
                    names: family.params.iter().map(|p| p.name.to_string()).collect(),
                    mixing: Mixing { tau_steps: vec![1.0; d], ess: d_ess, r_hat: vec![1.0; d], kept_steps: n, mixed: true },
                    backend: backend.name(),
                    method: "importance".into(),
                    pareto_k,
                    x: picks.iter().map(|&i| family.at_unit(&l.u[i])).collect(),
                    weight: vec![1.0 / n.max(1) as f64; n],
                    chi2: picks.iter().map(|&i| scored[i].1).collect(),
                    run_chi2: picks.iter().map(|&i| scored[i].2.clone()).collect(),
                    tempering: t,
                    walkers: 0,
                    steps: 0,
                    burn_in: 0,
                    acceptance: 1.0,
                });
            }
        }
    }
    // Start from the Gauss-Newton Gaussian, widened by sqrt(s); a small ball
    // where Gauss-Newton has no answer.
    let gaussian = standard_normal;
    let mut pos: Vec<Vec<f64>> = (0..walkers)
        .map(|_| {
            let xs: Vec<f64> = (0..d)
                .map(|i| {
                    let sd = sigma.get(i).copied().filter(|v| v.is_finite() && *v > 0.0).map(|v| v * t.scale.sqrt());
                    match sd {
                        Some(sd) => x[i] + sd * gaussian(&mut rng),
                        None => x[i],
                    }
                })
                .collect();
            // unit_of clamps into the cube; a coordinate that left its bounds
            // (or a log parameter pushed below 0) falls back to a small ball.
            let u: Vec<f64> = family
                .params
                .iter()
                .zip(&xs)
                .zip(&u0)
                .map(|((p, &xv), &v0)| {
                    let v = if p.log && xv <= 0.0 { f64::NAN } else { super::space::unit_of_param(p, xv) };
                    if v.is_finite() && v > 0.0 && v < 1.0 && v != v0 {
                        v
                    } else {
                        (v0 + 2e-3 * (rng.random::<f64>() - 0.5)).clamp(0.0, 1.0)
                    }
                })
                .collect();
            u
        })
        .collect();
    let mut lp = log_post(&pos)?;
    let (mut accepted, mut proposed) = (0usize, 0usize);
    let (mut xs, mut chi2s, mut run_chi2) = (vec![], vec![], vec![]);
    let a = 2.0f64; // stretch scale
    for step in 0..steps {
        for half in 0..2 {
            let (active, other): (Vec<usize>, Vec<usize>) = (0..walkers).partition(|&k| k % 2 == half);
            let mut props = vec![];
            let mut zs = vec![];
            for &k in &active {
                let j = other[rng.random_range(0..other.len())];
                let z = ((a - 1.0) * rng.random::<f64>() + 1.0).powi(2) / a;
                props.push((0..d).map(|i| pos[j][i] + z * (pos[k][i] - pos[j][i])).collect::<Vec<f64>>());
                zs.push(z);
            }
            let lq = log_post(&props)?;
            for (n, &k) in active.iter().enumerate() {
                proposed += 1;
                let log_accept = (d as f64 - 1.0) * zs[n].ln() + lq[n].0 - lp[k].0;
                if lq[n].0.is_finite() && rng.random::<f64>().ln() < log_accept {
                    pos[k] = props[n].clone();
                    lp[k] = lq[n].clone();
                    accepted += 1;
                }
            }
        }
        if step >= burn_in {
            for k in 0..walkers {
                xs.push(family.at_unit(&pos[k]));
                chi2s.push(lp[k].1);
                run_chi2.push(lp[k].2.clone());
            }
        }
    }
    let n = xs.len();
    let mixing = Mixing::of(&xs, walkers, d);
    Ok(Posterior {
        family: family.name.to_string(),
        names: family.params.iter().map(|p| p.name.to_string()).collect(),
        mixing,
        backend: backend.name(),
        method: "chains".into(),
        pareto_k,
        x: xs,
        weight: vec![1.0 / n.max(1) as f64; n],
        chi2: chi2s,
        run_chi2,
        tempering: t,
        walkers,
        steps,
        burn_in,
        acceptance: accepted as f64 / proposed.max(1) as f64,
    })
}

/// A standard normal draw (Box-Muller).
fn standard_normal(rng: &mut rand::rngs::StdRng) -> f64 {
    let u1: f64 = rng.random::<f64>().max(1e-300);
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * rng.random::<f64>()).cos()
}

/// Draws of the proposal of [`sample`]'s importance sampling (unit
/// coordinates) with the log of its density there (up to a constant).
struct LaplaceDraws {
    u: Vec<Vec<f64>>,
    log_q: Vec<f64>,
}

/// The k-hat of the first quarter of the importance draws beyond which the
/// rest are not simulated: a tail that heavy is not brought below the
/// threshold (0.63 for 480 draws) by more draws of the same proposal.
const PROBE_MAX_K: f64 = 0.7;

/// Degrees of freedom of the importance proposal: a t, heavier-tailed than
/// the posterior's Gaussian approximation, so that the weights stay bounded
/// where the posterior's tails are a little wider than Gauss-Newton says.
const PROPOSAL_DOF: usize = 5;

/// `n` draws of a multivariate t (PROPOSAL_DOF) centred on `u0` with the
/// scale matrix s (J^T J)^-1 of the tempered Gauss-Newton approximation;
/// None where J^T J is singular (a parameter the data do not see).
fn laplace_draws(
    problem: &Problem,
    family: &Family,
    u0: &[f64],
    scale: f64,
    n: usize,
    rng: &mut rand::rngs::StdRng,
) -> Option<LaplaceDraws> {
    let (jtj, _) = least_squares::normal_matrix(problem, family, u0)?;
    let d = u0.len();
    let precision = jtj / scale;
    let cov = precision.clone().cholesky()?.inverse();
    let l = cov.cholesky()?.l();
    let normal = standard_normal;
    let nu = PROPOSAL_DOF as f64;
    let (mut u, mut log_q) = (vec![], vec![]);
    for _ in 0..n {
        let z = nalgebra::DVector::from_fn(d, |_, _| normal(rng));
        let chi2: f64 = (0..PROPOSAL_DOF).map(|_| normal(rng).powi(2)).sum();
        let delta = &l * z * (nu / chi2.max(1e-300)).sqrt();
        let m = (delta.transpose() * &precision * &delta)[(0, 0)];
        log_q.push(-0.5 * (nu + d as f64) * (m / nu).ln_1p());
        u.push((0..d).map(|i| u0[i] + delta[i]).collect());
    }
    Some(LaplaceDraws { u, log_q })
}

/// Summary statistics of one parameter (in parameter values, not coordinates).
#[derive(Clone, Debug, Serialize)]
pub struct ParamSummary {
    pub name: String,
    pub mean: f64,
    pub sd: f64,
    pub p05: f64,
    pub median: f64,
    pub p95: f64,
}

impl Posterior {
    /// Parameter values of sample `k` (a reciprocal coordinate turned into its value).
    pub fn values(&self, family: &Family, k: usize) -> Vec<f64> {
        family.params.iter().zip(&self.x[k]).map(|(p, &x)| p.value(x)).collect()
    }

    pub fn summaries(&self, family: &Family) -> Vec<ParamSummary> {
        (0..family.params.len())
            .map(|i| {
                let mut v: Vec<(f64, f64)> = (0..self.x.len()).map(|k| (self.values(family, k)[i], self.weight[k])).collect();
                let wsum: f64 = v.iter().map(|p| p.1).sum::<f64>().max(1e-300);
                let mean = v.iter().map(|p| p.0 * p.1).sum::<f64>() / wsum;
                let sd = (v.iter().map(|p| (p.0 - mean).powi(2) * p.1).sum::<f64>() / wsum).sqrt();
                v.sort_by(|a, b| a.0.partial_cmp(&b.0).unwrap_or(std::cmp::Ordering::Equal));
                let q = |p: f64| {
                    let mut acc = 0.0;
                    for (x, w) in &v {
                        acc += w / wsum;
                        if acc >= p {
                            return *x;
                        }
                    }
                    v.last().map_or(f64::NAN, |x| x.0)
                };
                ParamSummary { name: family.params[i].name.to_string(), mean, sd, p05: q(0.05), median: q(0.5), p95: q(0.95) }
            })
            .collect()
    }

    /// Correlation matrix of the search coordinates (log parameters in log space).
    pub fn correlations(&self) -> Vec<Vec<f64>> {
        let d = self.names.len();
        let n = self.x.len().max(1) as f64;
        let mean: Vec<f64> = (0..d).map(|i| self.x.iter().map(|x| x[i]).sum::<f64>() / n).collect();
        let cov = |i: usize, j: usize| self.x.iter().map(|x| (x[i] - mean[i]) * (x[j] - mean[j])).sum::<f64>() / n;
        (0..d).map(|i| (0..d).map(|j| cov(i, j) / (cov(i, i) * cov(j, j)).sqrt().max(1e-300)).collect()).collect()
    }

    /// Standard deviation of each search coordinate (what report.json's sigmas carry over).
    pub fn coordinate_sd(&self) -> Vec<f64> {
        let d = self.names.len();
        let n = self.x.len().max(1) as f64;
        (0..d)
            .map(|i| {
                let m = self.x.iter().map(|x| x[i]).sum::<f64>() / n;
                (self.x.iter().map(|x| (x[i] - m).powi(2)).sum::<f64>() / n).sqrt()
            })
            .collect()
    }

    /// The ridges in words: every pair of parameters correlated by |r| >= 0.7.
    pub fn ridges_in_words(&self) -> Vec<String> {
        let c = self.correlations();
        let mut out = vec![];
        for (i, row) in c.iter().enumerate() {
            for (j, &r) in row.iter().enumerate().skip(i + 1) {
                if r.abs() >= 0.7 {
                    out.push(format!(
                        "`{}` and `{}` trade off (correlation {r:+.2}): {}, so the data fix a combination of the two better than either alone",
                        self.names[i],
                        self.names[j],
                        if r > 0.0 { "raising both together keeps the fit" } else { "raising one and lowering the other keeps the fit" }
                    ));
                }
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn autocorrelation_time_of_white_and_of_smoothed_noise() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(3);
        let white: Vec<f64> = (0..4000).map(|_| rng.random::<f64>() - 0.5).collect();
        let tau = autocorrelation_time(&white);
        assert!((tau - 1.0).abs() < 0.3, "white noise: tau {tau}");
        // An AR(1) process x_k = a x_{k-1} + e has tau = (1 + a) / (1 - a).
        let a = 0.9;
        let mut x = vec![0.0];
        for k in 1..20000 {
            let e = rng.random::<f64>() - 0.5;
            x.push(a * x[k - 1] + e);
        }
        let tau = autocorrelation_time(&x);
        assert!((tau / 19.0 - 1.0).abs() < 0.3, "AR(1) a = 0.9: tau {tau}, want 19");
    }

    #[test]
    fn r_hat_is_one_for_chains_of_one_distribution_and_large_for_chains_apart() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(5);
        let same: Vec<Vec<f64>> = (0..8).map(|_| (0..500).map(|_| rng.random::<f64>()).collect()).collect();
        let r = gelman_rubin(&same);
        assert!((r - 1.0).abs() < 0.02, "same distribution: R-hat {r}");
        let apart: Vec<Vec<f64>> = (0..8).map(|k| (0..500).map(|_| rng.random::<f64>() + k as f64).collect()).collect();
        assert!(gelman_rubin(&apart) > 2.0);
    }
}
