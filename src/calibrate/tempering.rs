//! The tempering of the likelihood: under model error the residuals are
//! neither white nor at the noise level, so chi2 counts in units of
//! s = max(chi2 / N, 1) tau (the reduced chi-square times the residuals'
//! autocorrelation time), as docs/calibration.md "Uncertainty under model
//! error" derives. The posterior, the selection rule and the descents'
//! stopping rule all read it.

use super::objective::{Problem, Simulated};
use super::space::Family;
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
    tempering_of(problem, &problem.simulate_window(&family.candidate(x)))
}

/// [`tempering`] of simulated runs (the compared window of each run of
/// `problem`, in its order): one simulation serves the fit and the residuals.
pub fn tempering_of(problem: &Problem, sims: &[Simulated]) -> Tempering {
    let fit = problem.fit_of(sims);
    let (mut tau_sum, mut weight) = (0.0, 0.0);
    for (&i, sim) in problem.runs.iter().zip(sims) {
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

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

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
}
