//! The soil observer (docs/sensing.md "Soil observer"): from the unit's
//! accelerometer over a window after event start, two features that carry the
//! soil's signature, and from them, by least squares fitted on the tuning part
//! of a sensing study, an estimate of ln of the critical sled speed (the map
//! over soil classes at the instance's soil is the target) and of the soil
//! itself, each with its residual standard deviation as the uncertainty.

use super::map_lookup::ARM_SENTINEL_MPS;
use super::map_lookup::{Lookup, SoilClass, SoilMap};
use anyhow::{ensure, Result};
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

/// A fitted observer, as the tuned detector file keeps it.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ObserverFit {
    /// The window the features are averaged over, from event start [s].
    pub window_s: f64,
    /// The largest yaw of the map [deg]: beyond it the detector never arms.
    pub yaw_max_deg: f64,
    /// ln v_crit [ln m/s] = c0 + c_sink sink + c_shear shear + c_yaw |psi_hat| [deg]:
    /// the four coefficients in that order.
    pub ln_v_crit: [f64; 4],
    /// Residual standard deviation of ln v_crit on the fitted instances [-].
    pub sigma: f64,
    /// The soil estimate: per ln c_S, ln d_S, ln mu_SN, (c0, c_sink, c_shear).
    pub soil: [[f64; 3]; 3],
    /// Residual standard deviations of ln c_S, ln d_S, ln mu_SN [-].
    pub soil_sigma: [f64; 3],
    /// Soil trips the fit used ...
    pub n_fit: usize,
    /// ... and the range of their sinkage feature [m/s^2] (the observer's
    /// domain: a soft-soil trip like those it was fitted on).
    pub sink_range: [f64; 2],
}

/// One fitted instance: features (sinkage, shear) [m/s^2], observed yaw
/// [deg], the map's critical sled speed at its soil [m/s] and its soil.
#[derive(Clone, Copy, Debug)]
pub struct FitSample {
    pub features: [f64; 2],
    pub yaw_hat_deg: f64,
    pub v_crit_mps: f64,
    pub soil: SoilClass,
}

/// The map's critical sled speed as a fit target: a threshold as it is,
/// "rolls at the lowest speed" as the map's lowest threshold, no threshold as
/// `censor_mps` (the map study's highest searched speed: it rolls, if at
/// all, above it).
pub fn target_v_crit(map: &SoilMap, soil: &SoilClass, yaw_deg: f64, censor_mps: f64) -> f64 {
    match map.lookup(soil, yaw_deg.abs().min(map.yaw_max_deg())) {
        Lookup::Threshold(v) => v.min(censor_mps),
        Lookup::AlwaysArms => map.maps.iter().flat_map(|m| m.rows.iter().filter_map(|r| r.2)).fold(censor_mps, f64::min),
        Lookup::NeverArms => censor_mps,
    }
}

/// The fit sample of one instance: a soil trip of the soil grid that outlasted the window.
pub fn fit_sample(map: &SoilMap, censor_mps: f64, c: &super::ensemble::Condition, features: Option<[f64; 2]>) -> Option<FitSample> {
    let soil = SoilClass { c_s_npm: c.c_s_npm?, d_s_nspm: c.d_s_nspm?, mu_sn: c.mu_sn? };
    Some(FitSample {
        features: features?,
        yaw_hat_deg: c.yaw_hat_deg,
        v_crit_mps: target_v_crit(map, &soil, c.yaw_hat_deg, censor_mps),
        soil,
    })
}

fn least_squares(x: &DMatrix<f64>, y: &DVector<f64>) -> Result<(DVector<f64>, f64)> {
    let svd = x.clone().svd(true, true);
    let beta = svd.solve(y, 1e-12).map_err(|e| anyhow::anyhow!("observer fit: {e}"))?;
    let r = y - x * &beta;
    let dof = (x.nrows() as f64 - x.ncols() as f64).max(1.0);
    Ok((beta, (r.norm_squared() / dof).sqrt()))
}

impl ObserverFit {
    /// Least squares on the samples (at least 8).
    pub fn fit(samples: &[FitSample], window_s: f64, yaw_max_deg: f64) -> Result<Self> {
        ensure!(
            samples.len() >= 8,
            "the soil observer needs at least 8 soil trips of the tuning part that outlast its window ({window_s} s), got {}",
            samples.len()
        );
        let n = samples.len();
        let x4 = DMatrix::from_fn(n, 4, |i, j| {
            let s = &samples[i];
            [1.0, s.features[0], s.features[1], s.yaw_hat_deg.abs().min(yaw_max_deg)][j]
        });
        let y = DVector::from_fn(n, |i, _| samples[i].v_crit_mps.ln());
        let (b, sigma) = least_squares(&x4, &y)?;
        let x3 = x4.columns(0, 3).into_owned();
        let mut soil = [[0.0; 3]; 3];
        let mut soil_sigma = [0.0; 3];
        for (a, (coef, sd)) in soil.iter_mut().zip(soil_sigma.iter_mut()).enumerate() {
            let y = DVector::from_fn(n, |i, _| {
                let s = &samples[i].soil;
                [s.c_s_npm, s.d_s_nspm, s.mu_sn][a].ln()
            });
            let (b, e) = least_squares(&x3, &y)?;
            *coef = [b[0], b[1], b[2]];
            *sd = e;
        }
        let sink_range = samples.iter().fold([f64::INFINITY, f64::NEG_INFINITY], |r, s| [r[0].min(s.features[0]), r[1].max(s.features[0])]);
        Ok(ObserverFit { window_s, yaw_max_deg, ln_v_crit: [b[0], b[1], b[2], b[3]], sigma, soil, soil_sigma, n_fit: n, sink_range })
    }

    /// The per-instance part of ln of the critical lateral speed, c0 +
    /// c_yaw |psi_hat| + ln |cos psi_hat| (what the kernel adds the feature
    /// terms to); beyond the map's yaw, never armed.
    pub fn arm_ref(&self, yaw_hat_deg: f64) -> f64 {
        let y = yaw_hat_deg.abs();
        if y > self.yaw_max_deg + 1e-9 {
            return ARM_SENTINEL_MPS;
        }
        self.ln_v_crit[0] + self.ln_v_crit[3] * y + y.to_radians().cos().ln()
    }

    /// The sinkage range where the soft-soil line applies: the fitted range
    /// widened by a quarter of its width on each side [m/s^2].
    pub fn soil_domain(&self) -> (f64, f64) {
        let w = 0.25 * (self.sink_range[1] - self.sink_range[0]);
        (self.sink_range[0] - w, self.sink_range[1] + w)
    }

    /// The estimated critical sled speed [m/s] at features and observed yaw.
    pub fn v_crit_mps(&self, features: [f64; 2], yaw_hat_deg: f64) -> f64 {
        let c = &self.ln_v_crit;
        (c[0] + c[1] * features[0] + c[2] * features[1] + c[3] * yaw_hat_deg.abs().min(self.yaw_max_deg)).exp()
    }

    /// The soil estimate at the features.
    pub fn soil_estimate(&self, features: [f64; 2]) -> SoilClass {
        let e = |k: usize| (self.soil[k][0] + self.soil[k][1] * features[0] + self.soil[k][2] * features[1]).exp();
        SoilClass { c_s_npm: e(0), d_s_nspm: e(1), mu_sn: e(2) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_fit_recovers_a_linear_law_and_its_noise() {
        // ln v = 2 - 0.8 sink + 0.1 shear + 0.01 yaw; every point twice, with
        // noise +0.05 and -0.05 (so the noise is orthogonal to the regressors).
        let mut s = vec![];
        for i in 0..40 {
            let k = i / 2;
            let (sink, shear, yaw) = (0.4 + 0.02 * k as f64, 5.5 + 0.3 * ((k * 7) % 5) as f64, (k % 4) as f64 * 10.0);
            let noise = if i % 2 == 0 { 0.05 } else { -0.05 };
            let v = (2.0 - 0.8 * sink + 0.1 * shear + 0.01 * yaw + noise).exp();
            let soil = SoilClass { c_s_npm: 4000.0, d_s_nspm: (6.0 - sink).exp(), mu_sn: 0.015 };
            s.push(FitSample { features: [sink, shear], yaw_hat_deg: yaw, v_crit_mps: v, soil });
        }
        let f = ObserverFit::fit(&s, 0.04, 30.0).unwrap();
        for (got, want) in f.ln_v_crit.iter().zip([2.0, -0.8, 0.1, 0.01]) {
            assert!((got - want).abs() < 1e-9, "{:?}", f.ln_v_crit);
        }
        // Residual sd with 4 fitted coefficients: 0.05 sqrt(40 / 36).
        assert!((f.sigma - 0.05 * (40.0f64 / 36.0).sqrt()).abs() < 1e-9, "{}", f.sigma);
        // d_S = exp(6 - sink) exactly: recovered with no residual.
        let d = f.soil_estimate([0.7, 6.0]).d_s_nspm;
        assert!((d - (6.0f64 - 0.7).exp()).abs() < 1e-6, "{d}");
        assert!(f.soil_sigma[1] < 1e-9);
        assert_eq!(f.arm_ref(31.0), ARM_SENTINEL_MPS);
        assert!(ObserverFit::fit(&s[..5], 0.04, 30.0).is_err());
    }
}

/// How well a fitted observer does on the soil trips of a part of an
/// ensemble: |estimate / truth - 1| of each soil parameter and of the
/// critical speed (against the map's, censored as in the fit), median and 90th percentile.
#[derive(Clone, Debug, Serialize)]
pub struct ObserverErrors {
    pub detector: String,
    pub fit: ObserverFit,
    pub soil_trips: usize,
    /// c_S, d_S, mu_SN [-].
    pub soil_median: [f64; 3],
    pub soil_p90: [f64; 3],
    pub v_crit_median: f64,
    pub v_crit_p90: f64,
}

/// The errors of `fit` on `samples` (their soils and map targets the truth).
pub fn observer_errors(detector: &str, fit: &ObserverFit, samples: &[FitSample]) -> ObserverErrors {
    use super::evaluate::quantile;
    let rel = |a: f64, b: f64| (a / b - 1.0).abs();
    let sorted = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v
    };
    let soil: Vec<Vec<f64>> = (0..3)
        .map(|k| {
            sorted(
                samples
                    .iter()
                    .map(|s| {
                        let e = fit.soil_estimate(s.features);
                        let (est, tru) = match k {
                            0 => (e.c_s_npm, s.soil.c_s_npm),
                            1 => (e.d_s_nspm, s.soil.d_s_nspm),
                            _ => (e.mu_sn, s.soil.mu_sn),
                        };
                        rel(est, tru)
                    })
                    .collect(),
            )
        })
        .collect();
    let v = sorted(samples.iter().map(|s| rel(fit.v_crit_mps(s.features, s.yaw_hat_deg), s.v_crit_mps)).collect());
    let q = |v: &[f64], x| quantile(v, x).unwrap_or(f64::NAN);
    ObserverErrors {
        detector: detector.to_string(),
        fit: fit.clone(),
        soil_trips: samples.len(),
        soil_median: [q(&soil[0], 0.5), q(&soil[1], 0.5), q(&soil[2], 0.5)],
        soil_p90: [q(&soil[0], 0.9), q(&soil[1], 0.9), q(&soil[2], 0.9)],
        v_crit_median: q(&v, 0.5),
        v_crit_p90: q(&v, 0.9),
    }
}
