//! Pareto-smoothed importance sampling (Vehtari, Simpson, Gelman, Yao &
//! Gabry, "Pareto smoothed importance sampling", JMLR 25, 2024): the largest
//! importance weights replaced by the expected order statistics of a
//! generalized Pareto distribution fitted to them, which tames the variance
//! of plain importance sampling where the weights are heavy-tailed, and
//! whose shape k-hat says whether the estimate can be trusted at all
//! (k-hat above [`k_threshold`]: the proposal does not cover the target).
//! held_out.rs uses it to turn the all-runs posterior into a fold's,
//! posterior.rs to weigh draws of the Laplace approximation.

/// The generalized Pareto distribution fitted to exceedances `x` (ascending,
/// all >= 0) by Zhang & Stephens (2009): the profile likelihood of
/// theta = -k / sigma averaged over a grid, with the weakly informative
/// prior that pulls k towards 0.5 by 10 pseudo-observations (as the loo
/// package does). Returns (k, sigma).
pub fn gpd_fit(x: &[f64]) -> (f64, f64) {
    let n = x.len();
    let prior = 3.0;
    let m = 30 + (n as f64).sqrt().floor() as usize;
    let xstar = x[((n as f64) / 4.0 + 0.5).floor() as usize - 1].max(1e-300);
    let x_max = x[n - 1].max(1e-300);
    let theta: Vec<f64> = (1..=m).map(|j| 1.0 / x_max + (1.0 - (m as f64 / (j as f64 - 0.5)).sqrt()) / prior / xstar).collect();
    // Profile log-likelihood of theta: n (ln(-theta / k) - k - 1), k = mean ln(1 - theta x).
    let k_of = |t: f64| x.iter().map(|&xi| (-t * xi).ln_1p()).sum::<f64>() / n as f64;
    let l: Vec<f64> = theta
        .iter()
        .map(|&t| {
            let k = k_of(t);
            n as f64 * ((-t / k).ln() - k - 1.0)
        })
        .collect();
    let top = l.iter().copied().filter(|v| v.is_finite()).fold(f64::NEG_INFINITY, f64::max);
    let w: Vec<f64> = l.iter().map(|&v| if v.is_finite() { (v - top).exp() } else { 0.0 }).collect();
    let wsum: f64 = w.iter().sum();
    let theta_hat: f64 = theta.iter().zip(&w).map(|(t, w)| t * w).sum::<f64>() / wsum;
    let k = k_of(theta_hat);
    let sigma = -k / theta_hat;
    let k = (k * n as f64 + 10.0 * 0.5) / (n as f64 + 10.0);
    (k, sigma)
}

/// The generalized Pareto quantile at p (location 0).
fn gpd_quantile(p: f64, k: f64, sigma: f64) -> f64 {
    if k.abs() < 1e-12 {
        -sigma * (-p).ln_1p()
    } else {
        sigma * (-k * (-p).ln_1p()).exp_m1() / k
    }
}

/// Above this k-hat the smoothed weights are not trusted for `s` samples:
/// min(1 - 1 / log10 s, 0.7) (the paper's sample-size dependent threshold).
pub fn k_threshold(s: usize) -> f64 {
    (1.0 - 1.0 / (s.max(11) as f64).log10()).min(0.7)
}

/// Smoothed log weights and the tail's Pareto shape.
#[derive(Clone, Debug)]
pub struct Smoothed {
    pub log_weights: Vec<f64>,
    /// The fitted shape; infinite where the tail was too short to fit.
    pub k_hat: f64,
}

/// Pareto-smooths `log_weights` (non-finite entries: weight 0). `r_eff` is
/// the draws' relative efficiency (effective over actual sample size, 1 for
/// independent draws): the tail holds min(0.2 S, 3 sqrt(S / r_eff)) draws.
/// The smoothed weights are truncated at the largest raw weight.
pub fn smooth(log_weights: &[f64], r_eff: f64) -> Smoothed {
    let mut lw = log_weights.to_vec();
    let finite: Vec<usize> = (0..lw.len()).filter(|&i| lw[i].is_finite()).collect();
    let s = finite.len();
    let top = finite.iter().map(|&i| lw[i]).fold(f64::NEG_INFINITY, f64::max);
    let tail = (0.2 * s as f64).min(3.0 * (s as f64 / r_eff.clamp(1e-3, 1.0)).sqrt()).ceil() as usize;
    let mut k_hat = f64::INFINITY;
    if tail >= 5 && s > tail {
        let mut ord = finite.clone();
        ord.sort_by(|&a, &b| lw[a].total_cmp(&lw[b]));
        let cut = lw[ord[s - tail - 1]] - top;
        let ids = &ord[s - tail..];
        let exceed: Vec<f64> = ids.iter().map(|&i| (lw[i] - top).exp() - cut.exp()).collect();
        if exceed.last().copied().unwrap_or(0.0) > 1e-300 {
            let (k, sigma) = gpd_fit(&exceed);
            if k.is_finite() && sigma.is_finite() && sigma > 0.0 {
                for (j, &i) in ids.iter().enumerate() {
                    let p = (j as f64 + 0.5) / tail as f64;
                    lw[i] = (gpd_quantile(p, k, sigma) + cut.exp()).ln().min(0.0) + top;
                }
            }
            k_hat = k;
        }
    }
    Smoothed { log_weights: lw, k_hat }
}

/// Normalised weights from log weights (non-finite: 0).
pub fn normalised(log_weights: &[f64]) -> Vec<f64> {
    let top = log_weights.iter().copied().filter(|v| v.is_finite()).fold(f64::NEG_INFINITY, f64::max);
    if !top.is_finite() {
        return vec![0.0; log_weights.len()];
    }
    let w: Vec<f64> = log_weights.iter().map(|&l| if l.is_finite() { (l - top).exp() } else { 0.0 }).collect();
    let sum: f64 = w.iter().sum();
    w.iter().map(|v| v / sum).collect()
}

/// Effective sample size (sum w)^2 / sum w^2 of normalised weights.
pub fn effective_size(w: &[f64]) -> f64 {
    1.0 / w.iter().map(|v| v * v).sum::<f64>().max(1e-300)
}

/// Systematic resampling: `n` indices drawn in proportion to the
/// normalised weights `w` (ascending; an index repeats as often as drawn).
pub fn systematic(w: &[f64], n: usize) -> Vec<usize> {
    let mut out = Vec::with_capacity(n);
    let (mut cum, mut i) = (0.0, 0usize);
    for j in 0..n {
        let target = (j as f64 + 0.5) / n as f64;
        while i + 1 < w.len() && cum + w[i] < target {
            cum += w[i];
            i += 1;
        }
        out.push(i);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// Draws from a known generalized Pareto distribution (by its quantile
    /// function) give back its shape and scale.
    #[test]
    fn the_fit_recovers_a_known_pareto_tail() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(3);
        for (k, sigma) in [(0.3, 2.0), (0.8, 0.5), (-0.2, 1.0)] {
            let mut x: Vec<f64> = (0..4000).map(|_| gpd_quantile(rng.random::<f64>(), k, sigma)).collect();
            x.sort_by(f64::total_cmp);
            let (kh, sh) = gpd_fit(&x);
            println!("k {k} sigma {sigma}: fitted {kh:.3} {sh:.3}");
            assert!((kh - k).abs() < 0.06, "k {k}: fitted {kh}");
            assert!((sh / sigma - 1.0).abs() < 0.1, "sigma {sigma}: fitted {sh}");
        }
    }

    /// Importance weights from a proposal narrower than the target are
    /// heavy-tailed: N(0, 1) proposing for N(0, 3^2) gives weights
    /// w = exp(4 x^2 / 9), P(W > w) = w^(-9/8), a Pareto tail of shape
    /// k = 8/9, which k-hat flags; a proposal wider than the target gives
    /// bounded weights and a small k-hat.
    #[test]
    fn k_hat_flags_a_proposal_that_does_not_cover_the_target() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(5);
        let normal = |rng: &mut rand::rngs::StdRng| {
            let u1: f64 = rng.random::<f64>().max(1e-300);
            (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * rng.random::<f64>()).cos()
        };
        let n = 4000;
        let narrow: Vec<f64> = (0..n).map(|_| normal(&mut rng)).map(|x| x * x / 2.0 - x * x / 18.0).collect();
        let wide: Vec<f64> = (0..n).map(|_| 3.0 * normal(&mut rng)).map(|x| x * x / 18.0 - x * x / 2.0).collect();
        let (kn, kw) = (smooth(&narrow, 1.0).k_hat, smooth(&wide, 1.0).k_hat);
        println!("k-hat narrow proposal {kn:.3}, wide {kw:.3}, threshold {:.3}", k_threshold(n));
        assert!(kn > k_threshold(n) && (kn - 8.0 / 9.0).abs() < 0.15, "narrow proposal: k-hat {kn}");
        assert!(kw < 0.3, "wide proposal: k-hat {kw}");
    }
}
