//! One rule for every extra parameter a calibration may add: an effect's
//! strength, a trigger offset per run, the IMU's three mount angles. The
//! chi2 it saves counts in units of the tempering scale s of the fit without
//! it (posterior.rs: under coloured noise or model error chi2 differences
//! are inflated by s; measured: a spurious 1 deg mount "paid" on a series
//! with 30 Hz low-passed noise), against a BIC penalty that counts correlated
//! samples as fewer: p ln(N / tau), N / tau being the effectively
//! independent samples.

use super::posterior::Tempering;

/// The tempered gain of `params` extra parameters: (chi2_without -
/// chi2_with) / s - params ln(N / tau). Positive: they pay for themselves.
pub fn tempered_gain(chi2_without: f64, chi2_with: f64, params: usize, samples: usize, t: &Tempering) -> f64 {
    let effective = (samples as f64 / t.tau_samples.max(1.0)).max(2.0);
    (chi2_without - chi2_with) / t.scale.max(1.0) - params as f64 * effective.ln()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn correlated_residuals_count_as_fewer_samples_and_a_large_scale_shrinks_the_gain() {
        let white = Tempering { chi2_per_sample: 1.0, tau_samples: 1.0, scale: 1.0 };
        // 1000 samples: the penalty of one parameter is ln 1000 = 6.9.
        assert!(tempered_gain(100.0, 92.0, 1, 1000, &white) > 0.0);
        assert!(tempered_gain(100.0, 94.0, 1, 1000, &white) < 0.0);
        // tau = 10: 100 effective samples, penalty ln 100 = 4.6.
        let coloured = Tempering { chi2_per_sample: 1.0, tau_samples: 10.0, scale: 10.0 };
        assert!((tempered_gain(100.0, 50.0, 1, 1000, &coloured) - (5.0 - 100f64.ln())).abs() < 1e-12);
        assert!(tempered_gain(100.0, 60.0, 1, 1000, &coloured) < 0.0, "a chi2 gain of 40 at s = 10 does not pay");
    }
}
