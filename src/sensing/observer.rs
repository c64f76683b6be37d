//! The soil observer (docs/sensing.md "Soil observer"): from the unit's
//! accelerometer over a window after event start two features that carry the
//! soil's signature, and the roll angle at which the bed then holds the
//! sliding vehicle a third; from them, by least squares fitted on the tuning
//! part of a sensing study, an estimate of the soil (each parameter's ln
//! linear in the features) and, as the map over soil classes at that soil,
//! of the critical sled speed, each with its residual standard deviation as
//! the uncertainty.

use super::map_lookup::{SoilClass, SoilMap};
use anyhow::{ensure, Result};
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

/// A fitted observer, as the tuned detector file keeps it.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ObserverFit {
    /// The window the accelerometer features are averaged over, from event start [s] ...
    pub window_s: f64,
    /// ... and when |phi_hat| is read as the tilt feature [s].
    pub tilt_s: f64,
    /// The largest yaw of the map [deg]: beyond it the detector never arms.
    pub yaw_max_deg: f64,
    /// The map study's highest searched speed [m/s]: a soil without a
    /// threshold counts as rolling, if at all, above it.
    pub censor_mps: f64,
    /// The soil estimate: per ln c_S, ln d_S, ln mu_SN, (c0, c_sink, c_shear, c_tilt).
    pub soil: [[f64; 4]; 3],
    /// Residual standard deviations of ln c_S, ln d_S, ln mu_SN [-].
    pub soil_sigma: [f64; 3],
    /// Residual standard deviation of ln v_crit_hat (the map at the estimated
    /// soil and observed yaw) against ln v_crit (the map at the true soil),
    /// both capped at `censor_mps`, on the fitted instances [-].
    pub sigma: f64,
    /// Soil trips the fit used ...
    pub n_fit: usize,
    /// ... and the range of their sinkage feature [m/s^2] (the observer's
    /// domain: a soft-soil trip like those it was fitted on).
    pub sink_range: [f64; 2],
}

/// The observer's features: sinkage and shear [m/s^2], tilt [deg].
pub type Features = [f64; 3];

/// One fitted instance: its features, observed yaw [deg], the map's
/// critical sled speed at its soil [m/s] (capped at the censor speed) and its soil.
#[derive(Clone, Copy, Debug)]
pub struct FitSample {
    pub features: Features,
    pub yaw_hat_deg: f64,
    pub v_crit_mps: f64,
    pub soil: SoilClass,
}

/// The map's critical sled speed at a soil and yaw (the map's largest at
/// most) as a number: a threshold as it is, "rolls at the lowest speed" as
/// the map's lowest threshold, no threshold as `censor_mps` (the map study's
/// highest searched speed: it rolls, if at all, above it), between grid
/// soils multilinear in ln (SoilMap::censored_speed).
pub fn target_v_crit(map: &SoilMap, soil: &SoilClass, yaw_deg: f64, censor_mps: f64) -> f64 {
    map.censored_speed(soil, yaw_deg.abs().min(map.yaw_max_deg()), censor_mps)
}

/// The fit sample of one instance: a soil trip of the soil grid that outlasted the observer.
pub fn fit_sample(map: &SoilMap, censor_mps: f64, c: &super::ensemble::Condition, features: Option<Features>) -> Option<FitSample> {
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
    /// Least squares of each ln soil parameter on [1, sink, shear, tilt]
    /// over the samples (at least 8); the critical speed is then the map's at
    /// the estimated soil, and its spread against the map at the true soil
    /// is `sigma`. (A linear law of ln v_crit on the features, tried first,
    /// left a residual sd of 0.25 on the shipped study where the soil
    /// trips' own spread about their soil's mean was 0.05: the map is far
    /// from linear near the beds that do not trip.)
    pub fn fit(samples: &[FitSample], window_s: f64, tilt_s: f64, map: &SoilMap, censor_mps: f64) -> Result<Self> {
        ensure!(
            samples.len() >= 8,
            "the soil observer needs at least 8 soil trips of the tuning part that outlast its window ({} s), got {}",
            window_s.max(tilt_s),
            samples.len()
        );
        let n = samples.len();
        let x4 = DMatrix::from_fn(n, 4, |i, j| {
            let f = &samples[i].features;
            [1.0, f[0], f[1], f[2]][j]
        });
        let mut soil = [[0.0; 4]; 3];
        let mut soil_sigma = [0.0; 3];
        for (a, (coef, sd)) in soil.iter_mut().zip(soil_sigma.iter_mut()).enumerate() {
            let y = DVector::from_fn(n, |i, _| {
                let s = &samples[i].soil;
                [s.c_s_npm, s.d_s_nspm, s.mu_sn][a].ln()
            });
            let (b, e) = least_squares(&x4, &y)?;
            *coef = [b[0], b[1], b[2], b[3]];
            *sd = e;
        }
        let sink_range = samples.iter().fold([f64::INFINITY, f64::NEG_INFINITY], |r, s| [r[0].min(s.features[0]), r[1].max(s.features[0])]);
        let mut fit = ObserverFit {
            window_s,
            tilt_s,
            yaw_max_deg: map.yaw_max_deg(),
            censor_mps,
            soil,
            soil_sigma,
            sigma: 0.0,
            n_fit: n,
            sink_range,
        };
        let r2: f64 = samples.iter().map(|s| (fit.v_crit_mps(map, s.features, s.yaw_hat_deg) / s.v_crit_mps).ln().powi(2)).sum();
        fit.sigma = (r2 / (n as f64 - 4.0).max(1.0)).sqrt();
        Ok(fit)
    }

    /// The arming margin: ln |v_y_hat| - ln(v_crit_hat |cos psi_hat|), the
    /// observed lateral speed over the critical lateral speed at the
    /// estimated soil (minus infinity beyond the map's yaw: never armed).
    pub fn arming_margin(&self, map: &SoilMap, f: Features, v_y_hat_mps: f64, yaw_hat_deg: f64) -> f64 {
        let y = yaw_hat_deg.abs();
        if y > self.yaw_max_deg + 1e-9 {
            return f64::NEG_INFINITY;
        }
        v_y_hat_mps.abs().ln() - (self.v_crit_mps(map, f, y) * y.to_radians().cos()).ln()
    }

    /// The sinkage range where the soft-soil line applies: the fitted range
    /// widened by a quarter of its width on each side [m/s^2].
    pub fn soil_domain(&self) -> (f64, f64) {
        let w = 0.25 * (self.sink_range[1] - self.sink_range[0]);
        (self.sink_range[0] - w, self.sink_range[1] + w)
    }

    /// The estimated critical sled speed [m/s]: the map at the estimated
    /// soil and the observed yaw, a soil without a threshold counting as the
    /// censor speed (SoilMap::censored_speed).
    pub fn v_crit_mps(&self, map: &SoilMap, f: Features, yaw_hat_deg: f64) -> f64 {
        target_v_crit(map, &self.soil_estimate(f), yaw_hat_deg, self.censor_mps)
    }

    /// The soil estimate at the features.
    pub fn soil_estimate(&self, f: Features) -> SoilClass {
        let e = |k: usize| (self.soil[k][0] + self.soil[k][1] * f[0] + self.soil[k][2] * f[1] + self.soil[k][3] * f[2]).exp();
        SoilClass { c_s_npm: e(0), d_s_nspm: e(1), mu_sn: e(2) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_soil_laws_are_recovered_and_the_critical_speed_is_the_maps_at_the_estimate() {
        // ln d_S = 6 - sink exactly, ln c_S and ln mu_SN constant plus a
        // tilt term; the map of tests/data: every combination of two grid values.
        let tmp = tempfile::tempdir().unwrap();
        let csv = tmp.path().join("map.csv");
        let mut text = String::from("model,cell,c_s_npm,d_s_nspm,mu_sn,yaw_deg,status,v_crit_mps,v_crit_kmh,v_below_mps,phi_max_deg,t_rollover_s,peak_roll_rate_radps,ladder\n");
        let mut cell = 0;
        for c in [3000.0, 5000.0] {
            for d in [300.0, 600.0] {
                for mu in [0.01, 0.02] {
                    for yaw in [0.0, 30.0] {
                        let v: f64 = 4.0 + d / 300.0 + 100.0 * mu + yaw / 30.0 + c / 5000.0;
                        text += &format!("full,{cell},{c},{d},{mu},{yaw},threshold,{v},{},{},90,1,3,R\n", v * 3.6, v - 0.1);
                        cell += 1;
                    }
                }
            }
        }
        std::fs::write(&csv, text).unwrap();
        let map = SoilMap::load(&csv, crate::simulation::soil_trip::ModelKind::Full).unwrap();
        let mut s = vec![];
        for i in 0..40 {
            let (sink, shear, tilt) = (0.3 + 0.02 * i as f64, 5.5 + 0.1 * ((i * 7) % 5) as f64, 10.0 + ((i * 3) % 7) as f64);
            let soil = SoilClass { c_s_npm: 4000.0, d_s_nspm: (6.0 - sink).exp(), mu_sn: (-4.6 + 0.01 * tilt).exp() };
            s.push(FitSample {
                features: [sink, shear, tilt],
                yaw_hat_deg: 10.0,
                v_crit_mps: target_v_crit(&map, &soil, 10.0, 14.0),
                soil,
            });
        }
        let f = ObserverFit::fit(&s, 0.04, 0.3, &map, 14.0).unwrap();
        for (got, want) in f.soil[1].iter().zip([6.0, -1.0, 0.0, 0.0]) {
            assert!((got - want).abs() < 1e-9, "{:?}", f.soil[1]);
        }
        for (got, want) in f.soil[2].iter().zip([-4.6, 0.0, 0.0, 0.01]) {
            assert!((got - want).abs() < 1e-9, "{:?}", f.soil[2]);
        }
        assert!(f.soil_sigma.iter().all(|&e| e < 1e-9));
        // Exact soils give the map's own speeds: no spread.
        assert!(f.sigma < 1e-9, "{}", f.sigma);
        let est = f.v_crit_mps(&map, [0.5, 5.6, 12.0], 10.0);
        let want = target_v_crit(&map, &f.soil_estimate([0.5, 5.6, 12.0]), 10.0, 14.0);
        assert!((est - want).abs() < 1e-12 && est > 4.0 && est < 14.0, "{est} {want}");
        // Armed by ln of lateral over critical lateral speed; never beyond the map's yaw.
        let m = f.arming_margin(&map, [0.5, 5.6, 12.0], 8.0, 10.0);
        assert!((m - (8.0f64.ln() - (est * 10f64.to_radians().cos()).ln())).abs() < 1e-12);
        assert_eq!(f.arming_margin(&map, [0.5, 5.6, 12.0], 8.0, 31.0), f64::NEG_INFINITY);
        assert!(ObserverFit::fit(&s[..5], 0.04, 0.3, &map, 14.0).is_err());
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
pub fn observer_errors(detector: &str, fit: &ObserverFit, map: &SoilMap, samples: &[FitSample]) -> ObserverErrors {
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
    let v = sorted(samples.iter().map(|s| rel(fit.v_crit_mps(map, s.features, s.yaw_hat_deg), s.v_crit_mps)).collect());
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
