//! Exact (Clopper-Pearson) confidence intervals of a binomial rate: the rates
//! a sensing study reports (in time, misuse) come with them, so "0 misuse
//! fires in 1300 runs" reads as "at most 0.28 % at 95 %".

/// P(X <= k) for X ~ Binomial(n, p), summed in log space.
pub fn binomial_cdf(k: usize, n: usize, p: f64) -> f64 {
    if k >= n {
        return 1.0;
    }
    if p <= 0.0 {
        return 1.0;
    }
    if p >= 1.0 {
        return 0.0;
    }
    let (lp, lq) = (p.ln(), (1.0 - p).ln());
    let mut ln_c = 0.0; // ln C(n, i)
    let mut sum = 0.0;
    for i in 0..=k {
        if i > 0 {
            ln_c += ((n - i + 1) as f64).ln() - (i as f64).ln();
        }
        sum += (ln_c + i as f64 * lp + (n - i) as f64 * lq).exp();
    }
    sum.min(1.0)
}

/// The p in [0, 1] where the decreasing function f(p) crosses `target` (bisection).
fn solve_decreasing(f: impl Fn(f64) -> f64, target: f64) -> f64 {
    let (mut lo, mut hi) = (0.0_f64, 1.0_f64);
    for _ in 0..100 {
        let mid = 0.5 * (lo + hi);
        if f(mid) > target {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// The two-sided `level` (e.g. 0.95) Clopper-Pearson interval of k successes in n trials.
pub fn clopper_pearson(k: usize, n: usize, level: f64) -> (f64, f64) {
    if n == 0 {
        return (0.0, 1.0);
    }
    let a = 0.5 * (1.0 - level);
    // Lower: P(X >= k | p) = a, i.e. P(X <= k - 1 | p) = 1 - a; upper: P(X <= k | p) = a.
    let lo = if k == 0 { 0.0 } else { solve_decreasing(|p| binomial_cdf(k - 1, n, p), 1.0 - a) };
    let hi = if k == n { 1.0 } else { solve_decreasing(|p| binomial_cdf(k, n, p), a) };
    (lo, hi)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zero_of_n_gives_the_rule_of_three_bound() {
        // 0 of n: upper = 1 - 0.025^(1/n) exactly (about 3.69 / n).
        for n in [10, 300, 1844] {
            let (lo, hi) = clopper_pearson(0, n, 0.95);
            assert_eq!(lo, 0.0);
            let exact = 1.0 - 0.025_f64.powf(1.0 / n as f64);
            assert!((hi - exact).abs() < 1e-9, "n {n}: {hi} vs {exact}");
        }
        assert!(clopper_pearson(0, 1844, 0.95).1 <= 0.002);
        assert!(clopper_pearson(0, 1800, 0.95).1 > 0.002);
    }

    #[test]
    fn matches_tabulated_intervals() {
        // R: binom.test(5, 20)$conf.int = 0.0866 0.4910; binom.test(98, 100) = 0.9296 0.9976.
        let (lo, hi) = clopper_pearson(5, 20, 0.95);
        assert!((lo - 0.08657).abs() < 1e-4 && (hi - 0.49105).abs() < 1e-4, "{lo} {hi}");
        let (lo, hi) = clopper_pearson(98, 100, 0.95);
        assert!((lo - 0.92961).abs() < 1e-4 && (hi - 0.99757).abs() < 1e-4, "{lo} {hi}");
        assert_eq!(clopper_pearson(7, 7, 0.95).1, 1.0);
    }
}
