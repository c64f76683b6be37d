//! Closing the loop with measured data (docs/measured-data.md "close the loop"):
//! calibrate the baseline soil model to all runs of a series, trace the
//! residual to an effect of the library (recalibrate with each, select with a
//! penalty for the extra parameter), report the error before and after.
//!
//! The populations of the global stage and the local rounds are evaluated by
//! the GPU residual kernel or the CPU reference; the local polish, the
//! outcomes and the reports always use the CPU reference in f64.

pub mod adequacy;
pub mod bench;
pub mod held_out;
pub mod least_squares;
pub mod model_error;
pub mod mount;
pub mod nuisance;
pub mod objective;
pub mod pipeline;
pub mod posterior;
pub mod posterior_study;
pub mod predict;
pub mod predictive;
pub mod psis;
pub mod report;
pub mod search;
pub mod selection;
pub mod space;
pub mod tempering;
pub mod trigger;

pub use held_out::{cross_validate, held_out_outcomes, HeldOutOutcome};
pub use pipeline::close_the_loop;
use search::Calibrated;
use serde::Serialize;
use space::Budget;

/// An effect is accepted when its BIC beats the baseline's and it removes at
/// least this share of the baseline's RMS roll-rate error (so that fitting
/// noise, or a slightly better optimum of the same model, is not taken for an effect).
pub const MIN_ROLL_RATE_IMPROVEMENT: f64 = 0.20;

/// ... and it must remove at least this share of the *systematic* roll-rate
/// error, the part above the sensor noise (sqrt(rms^2 - sigma^2)): an effect
/// that leaves most of it is not the explanation, only something that bends
/// towards a model error the library does not have (measured: a series made
/// with a different tire, no effect, is 39 % "explained" by tire_relaxation).
pub const MIN_SYSTEMATIC_EXPLAINED: f64 = 0.5;

#[derive(Clone, Debug, Serialize)]
pub struct CandidateScore {
    pub effect: String,
    /// The family the effect belongs to (both velocity-shear laws are `velocity_shear`).
    pub family: String,
    pub words: String,
    pub calibrated: Calibrated,
    pub rms_roll_rate_radps: f64,
    /// BIC = chi2 + p ln N.
    pub bic: f64,
    /// BIC of the baseline minus this one (> 0: better).
    pub delta_bic: f64,
    /// Share of the baseline's RMS roll-rate error it removes.
    pub roll_rate_improvement: f64,
    /// Share of the baseline's systematic roll-rate error (above the noise) it removes.
    pub systematic_explained: f64,
    /// Leave-one-run-out cross-validation: the chi-square of every run
    /// predicted by the family calibrated on the other runs, summed (None
    /// with a single run, or when the candidate failed BIC or the improvement).
    pub cv_chi2: Option<f64>,
    /// The same for the baseline.
    pub cv_chi2_baseline: Option<f64>,
    pub accepted: bool,
}

#[derive(Clone, Debug, Serialize)]
pub struct Calibration {
    pub baseline: Calibrated,
    pub candidates: Vec<CandidateScore>,
    pub chosen: Option<usize>,
    pub noise_sigma: [f64; 6],
    /// Each series run's trigger offset [s] as estimated (trigger.rs; all 0
    /// when none paid for itself): the fit compares its samples at t - offset.
    pub time_offsets_s: Vec<f64>,
    /// The IMU's mount angles (roll, pitch, yaw [rad]) as estimated (mount.rs;
    /// 0 when they did not pay for themselves), taken out of the readings.
    pub mount_rad: [f64; 3],
    /// The tempered posterior of the final family (None with a budget of no MCMC steps),
    /// sampled on the CPU reference in f64 whatever the search's backend.
    pub posterior: Option<posterior::Posterior>,
    /// Whether the final model is adequate for the series, and why not.
    pub adequacy: adequacy::Adequacy,
    /// Leave-one-run-out outcome predictions of the baseline and of the final model.
    pub held_out_baseline: Vec<HeldOutOutcome>,
    pub held_out_final: Vec<HeldOutOutcome>,
    /// The final model's demonstrated error in sled speed (model_error.rs),
    /// which predictions carry on top of the posterior.
    pub model_error: Option<model_error::ModelError>,
    /// Wall time of each stage of the pipeline (pipeline.rs), in order.
    pub stage_times: Vec<pipeline::StageTime>,
    /// An effect chosen first and dropped when, after the nuisances were
    /// decided again with it, it no longer passed (pipeline.rs re-decision).
    pub dropped_at_re_decision: Option<String>,
    pub budget: Budget,
    /// Where the population objectives were computed.
    pub backend: String,
}

impl Calibration {
    /// A calibration with only its baseline so far, on `problem`'s alignment.
    pub fn new(baseline: Calibrated, problem: &objective::Problem, budget: &Budget, ev: &crate::engine::Backend) -> Self {
        Calibration {
            baseline,
            candidates: vec![],
            chosen: None,
            noise_sigma: problem.sigma,
            time_offsets_s: problem.time_offsets_s.clone(),
            mount_rad: problem.mount_rad,
            posterior: None,
            adequacy: adequacy::Adequacy {
                adequate: true,
                reasons: vec![],
                diagnosis: vec![],
                model_error_kmh: None,
                held_out_misses: vec![],
                channels: vec![],
            },
            held_out_baseline: vec![],
            held_out_final: vec![],
            model_error: None,
            stage_times: vec![],
            dropped_at_re_decision: None,
            budget: *budget,
            backend: ev.name(),
        }
    }

    /// Records `problem`'s alignment (trigger offsets, mount) as the one the calibration refers to.
    pub fn set_alignment(&mut self, problem: &objective::Problem) {
        self.time_offsets_s = problem.time_offsets_s.clone();
        self.mount_rad = problem.mount_rad;
        self.noise_sigma = problem.sigma;
    }

    /// The final model: the chosen effect's calibration, or the baseline.
    pub fn final_calibrated(&self) -> &Calibrated {
        self.chosen.map(|i| &self.candidates[i].calibrated).unwrap_or(&self.baseline)
    }
    pub(crate) fn final_calibrated_mut(&mut self) -> &mut Calibrated {
        match self.chosen {
            Some(i) => &mut self.candidates[i].calibrated,
            None => &mut self.baseline,
        }
    }
}

/// The systematic part of an RMS roll-rate error `rms` [rad/s]: what is
/// above the gyro noise `sigma`, sqrt(rms^2 - sigma^2) (0 where below it).
pub fn systematic(rms: f64, sigma: f64) -> f64 {
    (rms * rms - sigma * sigma).max(0.0).sqrt()
}

pub fn rms_roll_rate(c: &Calibrated) -> f64 {
    let runs = &c.fit.runs;
    (runs.iter().map(|r| r.rms_roll_rate_radps.powi(2)).sum::<f64>() / runs.len().max(1) as f64).sqrt()
}

/// Where a calibration stands: families done of all, the one now calibrated,
/// and the model evaluations so far (each one simulates every run).
pub struct Stage<'a> {
    pub done: usize,
    pub total: usize,
    pub family: &'a str,
    pub evaluations: usize,
}
