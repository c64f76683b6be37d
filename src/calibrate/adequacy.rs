//! Whether the calibrated model is adequate for predicting rollover, judged
//! in the user's units: its demonstrated error on the critical speed
//! (model_error.rs) within a tolerance, every measured and every held-out
//! rollover outcome reproduced, no parameter at a search bound. A residual
//! far above the sensor noise is reported as a diagnosis (which runs, which
//! phase of the run, which channel), with per-channel chi2/N and the
//! residuals' correlation time, but does not by itself make the model
//! unfit: real recordings always carry model error, and what a user acts on
//! is how far off it puts the critical speed.

use super::objective::Problem;
use super::space::families;
use super::{rms_roll_rate, Calibration};
use serde::Serialize;

/// A residual whose RMS exceeds this many noise sigmas is "far above the noise".
pub const FAR_ABOVE_NOISE: f64 = 3.0;

/// A parameter within this share of its search range of a bound is "at the bound".
pub const AT_BOUND: f64 = 0.01;

/// The model error on the critical speed (its scale, model_error.rs) above
/// which the model is not adequate for prediction [km/h].
pub const MODEL_ERROR_TOLERANCE_KMH: f64 = 1.0;

#[derive(Clone, Debug, Serialize)]
pub struct Adequacy {
    pub adequate: bool,
    /// Why not, one sentence each (empty when adequate).
    pub reasons: Vec<String>,
    /// What the residual says about the model, one sentence each (informs,
    /// does not decide).
    pub diagnosis: Vec<String>,
    /// The model error on the critical speed [km/h] (None: not estimated).
    pub model_error_kmh: Option<f64>,
    /// Held-out runs whose rollover outcome the model calibrated on the others gets wrong.
    pub held_out_misses: Vec<String>,
    /// Per channel: chi2 / N of the final model and the integrated
    /// autocorrelation time of its normalised residual [samples].
    pub channels: Vec<ChannelFit>,
}

#[derive(Clone, Debug, Serialize)]
pub struct ChannelFit {
    pub channel: String,
    pub chi2_per_sample: f64,
    pub tau_samples: f64,
}

const CHANNELS: [&str; 7] = [
    "roll rate (gyro x)",
    "pitch rate (gyro y)",
    "yaw rate (gyro z)",
    "longitudinal acceleration",
    "lateral acceleration",
    "vertical acceleration",
    "roll angle (video)",
];

pub fn assess(problem: &Problem, o: &Calibration) -> Adequacy {
    let fin = o.final_calibrated();
    let sims_all = problem.simulate_window(&fin.candidate);
    let channels: Vec<ChannelFit> = (0..7)
        .filter_map(|c| {
            let r: Vec<f64> = if c < 6 {
                problem
                    .runs
                    .iter()
                    .zip(&sims_all)
                    .flat_map(|(&i, sim)| problem.normalised_residuals(i, sim, &fin.fit.biases, c).flatten().collect::<Vec<_>>())
                    .collect()
            } else {
                let sr = problem.sigma_roll?;
                problem
                    .runs
                    .iter()
                    .zip(&sims_all)
                    .flat_map(|(&i, sim)| {
                        let meas = problem.series.runs[i].roll_deg.as_ref();
                        let n = sim.roll_deg.len();
                        meas.into_iter()
                            .flat_map(move |m| m.iter().take(n).enumerate().filter_map(move |(k, v)| v.map(|v| (v - sim.roll_deg[k]) / sr)))
                    })
                    .collect()
            };
            (!r.is_empty()).then(|| ChannelFit {
                channel: CHANNELS[c].to_string(),
                chi2_per_sample: r.iter().map(|v| v * v).sum::<f64>() / r.len() as f64,
                tau_samples: super::tempering::autocorrelation_time(&r),
            })
        })
        .collect();
    let mut diagnosis = vec![];
    let fam = families().into_iter().find(|f| f.name == fin.family).expect("a family of the library");
    let mut reasons = vec![];
    // 1. A parameter at a bound of its search range.
    for (k, p) in fam.params.iter().enumerate() {
        let u = super::space::unit_of(&fam, &fin.x)[k];
        let neutral_bound = Some(k) == fam.strength_index() && fam.neutral().is_some_and(|n| (fin.x[k] - n).abs() < 1e-12);
        if !neutral_bound && !(AT_BOUND..=1.0 - AT_BOUND).contains(&u) {
            reasons.push(format!(
                "`{}` ended at the {} bound of its search range ({} of [{}, {}]): the model reaches for values outside what a soil of this kind has, a sign that it is compensating for something it lacks",
                p.name,
                if u < 0.5 { "lower" } else { "upper" },
                p.value(fin.x[k]),
                p.value(p.lo),
                p.value(p.hi)
            ));
        }
    }
    // 1b. A trigger offset at the bound of its search: the real one may be larger.
    for (r, &dt) in problem.series.runs.iter().zip(&o.time_offsets_s) {
        if super::trigger::at_bound(dt) {
            reasons.push(format!(
                "run `{}`: its time zero was found {:+.1} ms off, at the limit of the search (+-{:.0} ms): check the trigger of that recording",
                r.entry.id,
                dt * 1e3,
                super::trigger::MAX_OFFSET_S * 1e3
            ));
        }
    }
    // 2. Rollover outcomes it does not reproduce.
    for r in &fin.fit.runs {
        if let (Some(m), Some(s)) = (r.measured_rolled_over, r.simulated_rolled_over) {
            if m != s {
                reasons.push(format!(
                    "run `{}`: the vehicle {} in the test but {} in the calibrated model",
                    r.id,
                    if m { "rolled over" } else { "did not roll over" },
                    if s { "rolls over" } else { "does not" }
                ));
            }
        }
    }
    // 3. A residual far above the noise that no effect explains.
    let sigma = problem.sigma[0];
    let rms = rms_roll_rate(fin);
    if rms > FAR_ABOVE_NOISE * sigma {
        let cand = &fin.candidate;
        let sims = problem.simulate_window(cand);
        let mut words = vec![];
        let mut chi_by_channel = [0.0f64; 6];
        for ((&i, sim), rf) in problem.runs.iter().zip(&sims).zip(&fin.fit.runs) {
            for (c, chi) in chi_by_channel.iter_mut().enumerate() {
                *chi += problem.normalised_residuals(i, sim, &fin.fit.biases, c).flatten().map(|r| r * r).sum::<f64>();
            }
            if rf.rms_roll_rate_radps > FAR_ABOVE_NOISE * sigma {
                // Where in the compared window the roll-rate residual is largest (thirds).
                let n = sim.channels[0].len();
                let mut third = [0.0f64; 3];
                for (k, r) in problem.normalised_residuals(i, sim, &fin.fit.biases, 0).enumerate() {
                    if let Some(r) = r {
                        third[(3 * k / n.max(1)).min(2)] += r * r;
                    }
                }
                let worst = (0..3).max_by(|&a, &b| third[a].partial_cmp(&third[b]).unwrap()).unwrap();
                let phase = ["the first contact and dig-in", "the roll-up", "the late part (tipping or falling back)"][worst];
                words.push(format!(
                    "`{}` ({:.3} rad/s, {:.0}x the noise, mostly in {} up to {:.2} s)",
                    rf.id,
                    rf.rms_roll_rate_radps,
                    rf.rms_roll_rate_radps / sigma,
                    phase,
                    rf.window_end_s
                ));
            }
        }
        let worst_channel = (0..6).max_by(|&a, &b| chi_by_channel[a].partial_cmp(&chi_by_channel[b]).unwrap()).unwrap();
        diagnosis.push(format!(
            "the roll-rate residual stays at {rms:.3} rad/s, {:.0} times the gyro noise ({sigma:.3} rad/s){}: runs {}; the channel that fits worst is the {}",
            rms / sigma,
            if o.chosen.is_none() { ", and no effect of the library explains it" } else { " even with the chosen effect" },
            words.join(", "),
            CHANNELS[worst_channel]
        ));
    }
    // 4. Held-out outcomes the model calibrated on the other runs gets wrong.
    let held_out_misses: Vec<String> = o
        .held_out_final
        .iter()
        .filter(|h| matches!((h.measured_rolled_over, h.predicted_rolled_over), (Some(m), Some(p)) if m != p))
        .map(|h| h.id.clone())
        .collect();
    for id in &held_out_misses {
        reasons.push(format!("run `{id}`: calibrated on the other runs, the model gets its rollover outcome wrong"));
    }
    // 5. The model error on the critical speed.
    let model_error_kmh = o.model_error.as_ref().map(|m| m.vcrit_sd_mps * 3.6);
    if let Some(m) = &o.model_error {
        let worst = m.runs.iter().max_by(|a, b| a.shift_mps.abs().total_cmp(&b.shift_mps.abs()));
        if m.vcrit_sd_mps * 3.6 > MODEL_ERROR_TOLERANCE_KMH || m.runs.iter().any(|r| r.at_limit && r.excess_sq() > 0.0) {
            reasons.push(format!(
                "the model is off by +-{:.2} km/h in sled speed when it predicts a run it has not seen (tolerance {MODEL_ERROR_TOLERANCE_KMH} km/h){}: critical speeds from it carry that error (the predictive intervals include it)",
                m.vcrit_sd_mps * 3.6,
                worst.map(|w| format!("; worst `{}`, {:+.2} km/h{}", w.id, w.shift_mps * 3.6, if w.at_limit { ", at the search limit" } else { "" })).unwrap_or_default()
            ));
        }
    }
    Adequacy { adequate: reasons.is_empty(), reasons, diagnosis, model_error_kmh, held_out_misses, channels }
}
