//! Trigger offsets: a run's time zero off by some milliseconds.
//!
//! Why: a real recording's t = 0 comes from a trigger (a light barrier, the
//! sled's brake signal) that can be late or early by tens of milliseconds.
//! The soil trip's first phase is a sharp impact, so 20 ms of offset is a
//! large misfit that the soil parameters cannot absorb: uncorrected, the
//! baseline ended with mu_SN at a bound and no effect was named.
//!
//! What: each run's offset is a nuisance parameter. At the baseline
//! optimum, its profile over the offset (the run simulated once and kept at
//! every integration step, its samples read at t - offset, its biases its
//! own) gives
//! the estimate on a grid of the integration step over +-`MAX_OFFSET_S`
//! (coarse to fine);
//! the baseline is then recalibrated on the shifted runs and the estimate
//! repeated until it no longer moves. The offsets are kept only when the
//! chi2 they save beats the BIC penalty of one parameter per run, so a
//! series without an offset is left as it is.

use super::objective::{trace_steps, Candidate, Problem, StepTrace};
use crate::physics::soil::SoilParams;
use rayon::prelude::*;

/// The largest offset looked for [s].
pub const MAX_OFFSET_S: f64 = 0.025;
/// The coarse grid of the offset search, in integration steps.
const COARSE: i64 = 4;
/// Rounds of estimate and recalibration at most.
pub const ROUNDS: usize = 6;
/// Offsets below this are taken as none [s] (a few integration steps).
pub const MIN_OFFSET_S: f64 = 0.001;

/// Chi2 of series run `i` with its time stamps moved by `shift_s` (beyond
/// the problem's own offsets), its biases solved on that run alone: its
/// samples read from the run's step trace (`trace`, one simulation for every
/// shift, as simulating the shifted run would give them).
fn shifted_chi2(problem: &Problem, trace: &StepTrace, i: usize, shift_s: f64) -> f64 {
    let run = &problem.series.runs[i];
    let n = problem.lens[i];
    let Some(sim) = trace.at(run.t_s.iter().take(n).map(|t| t - shift_s)) else {
        return f64::INFINITY;
    };
    let mut chi2 = 0.0;
    for (c, (channel, sigma)) in run.channels.iter().zip(&problem.sigma).enumerate() {
        let r: Vec<f64> = channel.iter().take(n).enumerate().filter_map(|(k, m)| m.map(|m| m - sim[k][c])).collect();
        let mean = r.iter().sum::<f64>() / r.len().max(1) as f64;
        chi2 += r.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (sigma * sigma);
    }
    if let (Some(sr), Some(meas)) = (problem.sigma_roll, &run.roll_deg) {
        chi2 += meas.iter().take(n).enumerate().filter_map(|(k, m)| m.map(|m| ((m - sim[k][6]) / sr).powi(2))).sum::<f64>();
    }
    chi2
}

/// Each compared run's trigger offset [s] at candidate `c` (the problem's
/// current offsets plus the best further shift), indexed like the series' runs.
pub fn estimate_offsets(problem: &Problem, c: &Candidate) -> Vec<f64> {
    let soil = SoilParams::<f64>::from_file(&c.soil(problem.v_eps_mps));
    let h = problem.integ.dt_s;
    let k_max = (MAX_OFFSET_S / h).round() as i64;
    let found: Vec<(usize, f64)> = problem
        .runs
        .par_iter()
        .map(|&i| {
            let (run, offset) = (&problem.series.runs[i], problem.time_offsets_s[i]);
            // Simulated once, as far as the largest shift reads it (a step to spare).
            let t_last = run.t_s[problem.lens[i].max(1) - 1] + (k_max + 1) as f64 * h + offset;
            let trace = trace_steps(&problem.vp, &soil, run, t_last, &problem.integ);
            // Total offsets on the step's grid within the bounds: first every
            // `COARSE` steps, then every step around the best of those.
            let best_of = |ks: Vec<i64>| -> i64 {
                let chi2 = ks.into_iter().map(|k| (k, shifted_chi2(problem, &trace, i, k as f64 * h - offset)));
                chi2.min_by(|a, b| a.1.partial_cmp(&b.1).unwrap_or(std::cmp::Ordering::Equal)).map_or(0, |p| p.0)
            };
            let coarse = best_of((-k_max..=k_max).step_by(COARSE as usize).collect());
            let fine = best_of(((coarse - COARSE + 1).max(-k_max)..=(coarse + COARSE - 1).min(k_max)).collect());
            (i, fine as f64 * h)
        })
        .collect();
    let mut out = problem.time_offsets_s.clone();
    for (i, o) in found {
        out[i] = o;
    }
    out
}

/// Whether a set of offsets is worth applying: any of them at least `MIN_OFFSET_S`.
pub fn any_offset(offsets_s: &[f64]) -> bool {
    offsets_s.iter().any(|o| o.abs() >= MIN_OFFSET_S)
}

/// Whether offsets reached the bound of the search (the real offset may be larger).
pub fn at_bound(offset_s: f64) -> bool {
    offset_s.abs() >= MAX_OFFSET_S - 0.5 * MIN_OFFSET_S
}
