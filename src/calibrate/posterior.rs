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
pub use super::tempering::{autocorrelation_time, tempering, Tempering};
use super::{least_squares, psis};
use crate::engine::Backend;
use rand::{Rng, SeedableRng};
use serde::Serialize;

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
    /// Where the walkers' chi2 were computed (see [`Precision`]).
    pub backend: String,
    /// The f32 residual kernel against the f64 reference near the optimum,
    /// and what was done about it (None: no GPU was offered).
    pub precision: Option<Precision>,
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

/// How far the GPU residual kernel's f32 chi2 may be trusted for the
/// posterior, measured rather than assumed: its error is not a fixed share.
/// On runs far from the rollover threshold it is negligible (the probe of
/// the nonlinear-soil example's posterior: sd 0.05 in the tempered
/// log-likelihood, its report.md); on runs that tip over inside the window the f32 trajectory leaves the f64
/// one at a slightly different time and the chi2 of nearby soils scatters
/// by 50 units (`gpu_chi2_scatter_between_nearby_soils` in
/// tests/calibration_gpu.rs). What matters is that scatter in the tempered
/// log-likelihood, (chi2_f32 - chi2_f64) / (2 s), over points where the
/// posterior lives: PRECISION_PROBE draws of the Laplace approximation are
/// evaluated by both.
#[derive(Clone, Debug, Serialize)]
pub struct Precision {
    /// Points evaluated by both backends.
    pub points: usize,
    /// The sd over them of the f32 error of the tempered log-likelihood with every run on the GPU.
    pub all_gpu_sd: f64,
    /// The same with the runs of `cpu_runs` on the CPU reference (what the sampler used).
    pub log_lik_sd: f64,
    /// The runs whose chi2 the CPU reference computed (each run's own f32
    /// error ranked, the most precise kept on the GPU; all where "f64").
    pub cpu_runs: Vec<String>,
    /// "f32" (negligible error: the GPU's chi2 as they are), "f32, reweighted
    /// in f64" (the GPU's samples, a thinned share re-evaluated in f64 and
    /// importance-reweighted by exp(-(chi2_f64 - chi2_f32) / (2 s))), or
    /// "f64" (the CPU reference throughout).
    pub decision: String,
    /// The reweighting's Pareto k-hat and effective size (where reweighted).
    pub pareto_k: Option<f64>,
    pub ess: Option<f64>,
}

/// Points of the precision probe.
pub const PRECISION_PROBE: usize = 16;
/// Below this sd of the log-likelihood's f32 error the GPU's chi2 serve as
/// they are: weights exp(error) within about 10 % of one.
pub const NEGLIGIBLE_LOG_LIK_SD: f64 = 0.1;
/// Up to this sd (at the probe) the GPU's samples are reweighted in f64;
/// above it the least precise runs go to the CPU. Log-normal weights of sd
/// sigma keep exp(-sigma^2) of the samples effective, but the chains reach
/// farther from the optimum than the probe's draws and their f32 error is
/// larger there: over the calibrations of docs/calibration.md the
/// reweighting held at probe sds of 0.42 to 0.65 (127 to 244 of 256
/// effective) and failed at 0.77 (20 effective; its chain then spent for
/// nothing).
pub const CORRECTABLE_LOG_LIK_SD: f64 = 0.7;
/// Samples re-evaluated in f64 for the reweighting (whole steps of the
/// chains, thinned evenly; the distinct draws of importance sampling).
pub const F64_CHECKED: usize = 256;

/// The largest f64 reweighting weight, in units of the mean, accepted whatever k-hat says.
pub const MAX_WEIGHT_RATIO: f64 = 4.0;

/// What to do with the f32 chi2 whose tempered log-likelihood errs by `sd`.
pub fn precision_decision(sd: f64) -> &'static str {
    if sd <= NEGLIGIBLE_LOG_LIK_SD {
        "f32"
    } else if sd <= CORRECTABLE_LOG_LIK_SD {
        "f32, reweighted in f64"
    } else {
        "f64"
    }
}

/// The probe at `us` (unit coordinates): per point (those finite on both
/// sides) and run, the f32 error of the run's share of the tempered
/// log-likelihood, (chi2_f32 - chi2_f64) / (2 s); the points' candidates and
/// f64 objectives.
#[allow(clippy::type_complexity)]
fn probe(
    problem: &Problem,
    family: &Family,
    us: &[Vec<f64>],
    scale: f64,
    gpu: &Backend,
) -> anyhow::Result<(Vec<Vec<f64>>, Vec<super::objective::Candidate>, Vec<f64>)> {
    let cands: Vec<_> = us.iter().map(|u| family.candidate(&family.at_unit(&clamped(u)))).collect();
    let a = problem.objectives_by_run(&cands, gpu)?;
    let b = problem.objectives_by_run(&cands, &Backend::Cpu { f64: true })?;
    let (mut err, mut kept, mut total) = (vec![], vec![], vec![]);
    for ((ra, rb), c) in a.iter().zip(&b).zip(&cands) {
        if ra.iter().chain(rb).all(|v| v.is_finite()) {
            err.push(ra.iter().zip(rb).map(|(x, y)| (x - y) / (2.0 * scale)).collect());
            kept.push(*c);
            total.push(rb.iter().sum());
        }
    }
    Ok((err, kept, total))
}

/// The sample standard deviation (infinite below two values).
pub fn sd(v: &[f64]) -> f64 {
    if v.len() < 2 {
        return f64::INFINITY;
    }
    let m = v.iter().sum::<f64>() / v.len() as f64;
    (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len() - 1) as f64).sqrt()
}

/// Which runs go to the CPU reference (true) given the probe's errors
/// (points x runs): the runs in order of their own error, the most precise
/// first, kept on the GPU as long as the sum of their errors stays within
/// CORRECTABLE_LOG_LIK_SD, the split chosen that costs the fewest CPU
/// simulations: `evals` posterior evaluations of each CPU run, plus
/// `checked` of every run where the GPU's share errs by more than
/// NEGLIGIBLE_LOG_LIK_SD (the f64 reweighting).
pub fn split_runs(errors: &[Vec<f64>], evals: usize, checked: usize) -> Vec<bool> {
    let n = errors.first().map_or(0, |e| e.len());
    if errors.len() < 2 {
        return vec![true; n];
    }
    let mut order: Vec<usize> = (0..n).collect();
    let col_sd = |r: usize| sd(&errors.iter().map(|e| e[r]).collect::<Vec<_>>());
    order.sort_by(|&a, &b| col_sd(a).total_cmp(&col_sd(b)));
    let mut best = (usize::MAX, 0usize);
    for m in 0..=n {
        let s = if m == 0 { 0.0 } else { sd(&errors.iter().map(|e| order[..m].iter().map(|&r| e[r]).sum()).collect::<Vec<f64>>()) };
        if s <= CORRECTABLE_LOG_LIK_SD {
            let cost = evals * (n - m) + if s > NEGLIGIBLE_LOG_LIK_SD { checked * n } else { 0 };
            if cost <= best.0 {
                best = (cost, m);
            }
        }
    }
    let mut on_cpu = vec![true; n];
    for &r in &order[..best.1] {
        on_cpu[r] = false;
    }
    on_cpu
}

fn clamped(u: &[f64]) -> Vec<f64> {
    u.iter().map(|v| v.clamp(0.0, 1.0)).collect()
}

/// Where each run's chi2 come from: `gpu` (None: none offered) for the runs
/// not `on_cpu`, the CPU reference in f64 for the others.
struct Evaluator<'a> {
    gpu: Option<&'a Backend>,
    on_cpu: Vec<bool>,
}

impl Evaluator<'_> {
    fn cpu(n_runs: usize) -> Self {
        Evaluator { gpu: None, on_cpu: vec![true; n_runs] }
    }

    fn by_run(&self, problem: &Problem, cands: &[super::objective::Candidate]) -> anyhow::Result<Vec<Vec<f64>>> {
        match self.gpu {
            Some(g) if !self.on_cpu.iter().all(|&c| c) => problem.objectives_by_run_split(cands, g, &self.on_cpu),
            _ => problem.objectives_by_run(cands, &Backend::Cpu { f64: true }),
        }
    }

    fn name(&self, problem: &Problem) -> String {
        let cpu = Backend::Cpu { f64: true }.name();
        match self.gpu {
            Some(g) if !self.on_cpu.iter().all(|&c| c) => {
                let ids: Vec<&str> = problem
                    .runs
                    .iter()
                    .zip(&self.on_cpu)
                    .filter(|(_, &c)| c)
                    .map(|(&i, _)| problem.series.runs[i].entry.id.as_str())
                    .collect();
                if ids.is_empty() {
                    g.name()
                } else {
                    format!("{} (runs {} on {cpu})", g.name(), ids.join(", "))
                }
            }
            _ => cpu,
        }
    }
}

/// Samples the tempered posterior of `family` around its optimum `x`, the
/// walkers started from a Gaussian of the Gauss-Newton `sigma` widened by the
/// tempering. Where `ev` is a GPU, its f32 chi2 are first checked against the
/// f64 reference ([`Precision`]): used as they are, reweighted in f64, or
/// replaced by the CPU reference.
pub fn sample(
    problem: &Problem,
    family: &Family,
    x: &[f64],
    sigma: &[f64],
    budget: &Budget,
    seed: u64,
    ev: &Backend,
) -> anyhow::Result<Posterior> {
    sample_deciding(problem, family, x, sigma, budget, seed, ev, precision_decision)
}

/// As [`sample`], what to do with the GPU's f32 chi2 decided by `decide`
/// from the probe's sd (tests force a path with it).
#[allow(clippy::too_many_arguments)]
pub fn sample_deciding(
    problem: &Problem,
    family: &Family,
    x: &[f64],
    sigma: &[f64],
    budget: &Budget,
    seed: u64,
    ev: &Backend,
    decide: fn(f64) -> &'static str,
) -> anyhow::Result<Posterior> {
    let t = tempering(problem, family, x);
    let u0 = super::space::unit_of(family, x);
    let laplace = Laplace::at(problem, family, &u0, t.scale);
    let with = |mut p: Posterior, prec: Precision| {
        p.precision = Some(prec);
        p
    };
    let n_runs = problem.runs.len();
    let all_cpu = Evaluator::cpu(n_runs);
    if !ev.is_gpu() {
        return sample_on(problem, family, x, sigma, budget, seed, &all_cpu, t, laplace.as_ref());
    }
    let every_run = || problem.runs.iter().map(|&i| problem.series.runs[i].entry.id.clone()).collect::<Vec<_>>();
    // The probe: draws of the Laplace approximation (a stream of their own,
    // so that the sampler's draws do not depend on it).
    let probed = match &laplace {
        Some(l) => {
            let mut rng = rand::rngs::StdRng::seed_from_u64(seed ^ 0x0f32_f064);
            Some(probe(problem, family, &l.draws(PRECISION_PROBE, &mut rng).u, t.scale, ev)?)
        }
        None => None,
    };
    let Some((errors, cands, f64_total)) = probed.filter(|p| p.0.len() >= 2) else {
        let inf = f64::INFINITY;
        let prec = Precision {
            points: 0,
            all_gpu_sd: inf,
            log_lik_sd: inf,
            cpu_runs: every_run(),
            decision: "f64".into(),
            pareto_k: None,
            ess: None,
        };
        return Ok(with(sample_on(problem, family, x, sigma, budget, seed, &all_cpu, t, laplace.as_ref())?, prec));
    };
    let walkers = budget.walkers.max(2 * family.params.len() + 2);
    let on_cpu = split_runs(&errors, walkers * budget.mcmc_steps.max(2) * 5 / 4, F64_CHECKED);
    let all_gpu_sd = sd(&errors.iter().map(|e| e.iter().sum()).collect::<Vec<f64>>());
    let split = Evaluator { gpu: Some(ev), on_cpu };
    // The split's own error, measured (the runs' shares interact through the biases).
    let split_sd = if split.on_cpu.iter().all(|&c| c) {
        0.0
    } else if split.on_cpu.iter().all(|&c| !c) {
        all_gpu_sd
    } else {
        let a = split.by_run(problem, &cands)?;
        sd(&a.iter().zip(&f64_total).map(|(r, b)| (r.iter().sum::<f64>() - b) / (2.0 * t.scale)).collect::<Vec<_>>())
    };
    let cpu_runs =
        problem.runs.iter().zip(&split.on_cpu).filter(|(_, &c)| c).map(|(&i, _)| problem.series.runs[i].entry.id.clone()).collect();
    let decision = if split.on_cpu.iter().all(|&c| c) { "f64" } else { decide(split_sd) };
    let mut prec = Precision {
        points: errors.len(),
        all_gpu_sd,
        log_lik_sd: split_sd,
        cpu_runs,
        decision: decision.to_string(),
        pareto_k: None,
        ess: None,
    };
    match decision {
        "f32" => Ok(with(sample_on(problem, family, x, sigma, budget, seed, &split, t, laplace.as_ref())?, prec)),
        "f64" => {
            prec.cpu_runs = every_run();
            Ok(with(sample_on(problem, family, x, sigma, budget, seed, &all_cpu, t, laplace.as_ref())?, prec))
        }
        _ => {
            let p = sample_on(problem, family, x, sigma, budget, seed, &split, t, laplace.as_ref())?;
            match reweight_in_f64(problem, family, p, t.scale)? {
                Ok((p, k, ess)) => {
                    (prec.pareto_k, prec.ess) = (Some(k), Some(ess));
                    Ok(with(p, prec))
                }
                Err((k, ess)) => {
                    // The f32 samples do not stand for the f64 posterior: the CPU reference throughout.
                    prec.decision = "f64".into();
                    prec.cpu_runs = every_run();
                    (prec.pareto_k, prec.ess) = (Some(k).filter(|k| k.is_finite()), Some(ess));
                    Ok(with(sample_on(problem, family, x, sigma, budget, seed, &all_cpu, t, laplace.as_ref())?, prec))
                }
            }
        }
    }
}

/// `n` draws (search coordinates, clamped into the bounds) of the tempered
/// Laplace approximation of `family` on `problem` at its optimum `x`: what
/// the soil that `problem` calibrates is uncertain by, at d + 2 simulations.
/// None where J^T J is singular (a parameter those runs do not see).
pub fn laplace_sample(problem: &Problem, family: &Family, x: &[f64], n: usize, seed: u64) -> Option<Vec<Vec<f64>>> {
    let t = tempering(problem, family, x);
    let l = Laplace::at(problem, family, &super::space::unit_of(family, x), t.scale)?;
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed ^ 0x1a91_ace5);
    Some(l.draws(n, &mut rng).u.iter().map(|u| family.at_unit(&clamped(u))).collect())
}

/// The GPU's samples `p` reweighted to the f64 posterior: a thinned share
/// (whole steps of the chains; every draw of importance sampling) is
/// re-evaluated by the CPU reference, weighted by exp(-(chi2_f64 - chi2_f32)
/// / (2 s)), Pareto-smoothed and resampled to equal weights, with the f64
/// chi2. Err((k-hat, ESS)) where the weights cannot be trusted (k-hat above
/// the threshold, or fewer than a quarter effective).
#[allow(clippy::type_complexity)]
fn reweight_in_f64(
    problem: &Problem,
    family: &Family,
    p: Posterior,
    scale: f64,
) -> anyhow::Result<Result<(Posterior, f64, f64), (f64, f64)>> {
    let n = p.x.len();
    let kept: Vec<usize> = match n.checked_div(p.walkers) {
        Some(steps) => {
            let stride = steps.div_ceil((F64_CHECKED / p.walkers).max(1)).max(1);
            (0..n).filter(|&i| (i / p.walkers).is_multiple_of(stride)).collect()
        }
        None => (0..n).collect(),
    };
    // Each distinct sample simulated once (a rejected move, a resampled draw repeat one).
    let mut distinct: std::collections::HashMap<Vec<u64>, usize> = Default::default();
    let mut which = vec![];
    let mut firsts = vec![];
    for &i in &kept {
        let key: Vec<u64> = p.x[i].iter().map(|v| v.to_bits()).collect();
        let next = distinct.len();
        let j = *distinct.entry(key).or_insert_with(|| {
            firsts.push(i);
            next
        });
        which.push(j);
    }
    let cands: Vec<_> = firsts.iter().map(|&i| family.candidate(&p.x[i])).collect();
    let by_run = problem.objectives_by_run(&cands, &Backend::Cpu { f64: true })?;
    let chi2_64: Vec<f64> = by_run.iter().map(|r| r.iter().sum()).collect();
    // One weight per distinct sample, smoothed over the distinct ones: a
    // rejected move repeats a sample, and ties in the tail would bend the
    // Pareto fit (k-hat 0.6 to 1.1 at 200 of 256 effective, on the default
    // suite's series, before); each repeat then carries its sample's weight.
    let log_w: Vec<f64> = firsts
        .iter()
        .zip(&chi2_64)
        .map(|(&i, &c)| if c.is_finite() { -(c - p.chi2[i]) / (2.0 * scale) } else { f64::NEG_INFINITY })
        .collect();
    let sm = psis::smooth(&log_w, 1.0);
    let w_distinct = psis::normalised(&sm.log_weights);
    let w = psis::normalised(&which.iter().map(|&j| w_distinct[j].ln()).collect::<Vec<_>>());
    let ess = psis::effective_size(&w);
    let m = kept.len();
    // Trusted where the Pareto tail is light enough, or where no weight
    // exceeds MAX_WEIGHT_RATIO times the mean: weights that bounded keep the
    // estimate's variance within that factor of as many direct draws, and
    // k-hat, fitted to a tail of 10 to 20 weights on a fold chain's 50 to
    // 80 distinct samples, is then noise (it refused weights within e^0.5
    // of the median at k-hat 0.52).
    let bounded = w.iter().copied().fold(0.0, f64::max) * m as f64 <= MAX_WEIGHT_RATIO;
    if !((sm.k_hat <= psis::k_threshold(firsts.len()) || bounded) && ess >= m as f64 / 4.0) {
        return Ok(Err((sm.k_hat, ess)));
    }
    let picks = psis::systematic(&w, m);
    let pick = |k: usize| which[k];
    let out = Posterior {
        x: picks.iter().map(|&k| p.x[kept[k]].clone()).collect(),
        weight: vec![1.0 / picks.len().max(1) as f64; picks.len()],
        chi2: picks.iter().map(|&k| chi2_64[pick(k)]).collect(),
        run_chi2: picks.iter().map(|&k| by_run[pick(k)].clone()).collect(),
        ..p
    };
    Ok(Ok((out, sm.k_hat, ess)))
}

/// The sampler proper, its chi2 from `ev`.
#[allow(clippy::too_many_arguments)]
fn sample_on(
    problem: &Problem,
    family: &Family,
    x: &[f64],
    sigma: &[f64],
    budget: &Budget,
    seed: u64,
    ev: &Evaluator,
    t: Tempering,
    laplace: Option<&Laplace>,
) -> anyhow::Result<Posterior> {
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
        let by_run = ev.by_run(problem, &cands)?;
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
    if let Some(l) = laplace.map(|l| l.draws(draws, &mut rng)) {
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
                    backend: ev.name(problem),
                    precision: None,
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
        backend: ev.name(problem),
        precision: None,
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

/// The tempered Gauss-Newton (Laplace) approximation at the optimum `u0`:
/// the Cholesky factor of its covariance s (J^T J)^-1 and its precision.
struct Laplace {
    u0: Vec<f64>,
    l: nalgebra::DMatrix<f64>,
    precision: nalgebra::DMatrix<f64>,
}

impl Laplace {
    /// None where J^T J is singular (a parameter the data do not see).
    fn at(problem: &Problem, family: &Family, u0: &[f64], scale: f64) -> Option<Self> {
        let (jtj, _) = least_squares::normal_matrix(problem, family, u0)?;
        let precision = jtj / scale;
        let cov = precision.clone().cholesky()?.inverse();
        let l = cov.cholesky()?.l();
        Some(Laplace { u0: u0.to_vec(), l, precision })
    }

    /// `n` draws of a multivariate t (PROPOSAL_DOF) centred on the optimum
    /// with the approximation's scale matrix.
    fn draws(&self, n: usize, rng: &mut rand::rngs::StdRng) -> LaplaceDraws {
        let d = self.u0.len();
        let normal = standard_normal;
        let nu = PROPOSAL_DOF as f64;
        let (mut u, mut log_q) = (vec![], vec![]);
        for _ in 0..n {
            let z = nalgebra::DVector::from_fn(d, |_, _| normal(rng));
            let chi2: f64 = (0..PROPOSAL_DOF).map(|_| normal(rng).powi(2)).sum();
            let delta = &self.l * z * (nu / chi2.max(1e-300)).sqrt();
            let m = (delta.transpose() * &self.precision * &delta)[(0, 0)];
            log_q.push(-0.5 * (nu + d as f64) * (m / nu).ln_1p());
            u.push((0..d).map(|i| self.u0[i] + delta[i]).collect());
        }
        LaplaceDraws { u, log_q }
    }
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

    /// The probe's errors (16 points x 3 runs) of a precise run, a fair one
    /// and one that tips over on a rounding: the last goes to the CPU; all
    /// precise, none; all imprecise, all.
    #[test]
    fn the_least_precise_runs_go_to_the_cpu() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(5);
        let errors = |sds: [f64; 3], rng: &mut rand::rngs::StdRng| -> Vec<Vec<f64>> {
            (0..16).map(|_| sds.iter().map(|s| s * standard_normal(rng)).collect()).collect()
        };
        let (evals, checked) = (2400, 256);
        assert_eq!(split_runs(&errors([0.01, 0.3, 5.0], &mut rng), evals, checked), vec![false, false, true]);
        assert_eq!(split_runs(&errors([0.01, 0.02, 0.01], &mut rng), evals, checked), vec![false, false, false]);
        assert_eq!(split_runs(&errors([3.0, 4.0, 5.0], &mut rng), evals, checked), vec![true, true, true]);
        // Where the reweighting costs more than keeping the fair run on the CPU, it stays there.
        assert_eq!(split_runs(&errors([0.01, 0.3, 5.0], &mut rng), 100, checked), vec![false, true, true]);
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
