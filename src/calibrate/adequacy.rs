//! Whether the calibrated model is adequate for the series: a parameter at a
//! search bound, a rollover outcome it does not reproduce, or a residual far
//! above the sensor noise that no effect of the library explains each mean
//! that the numbers it gives (and the maps made from them) are not to be
//! trusted as they stand. Said in words a vehicle engineer reads: which
//! runs, which phase of the run, which channel.

use super::objective::Problem;
use super::search::families;
use super::{rms_roll_rate, Calibration};
use serde::Serialize;

/// A residual whose RMS exceeds this many noise sigmas is "far above the noise".
pub const FAR_ABOVE_NOISE: f64 = 3.0;

/// A parameter within this share of its search range of a bound is "at the bound".
pub const AT_BOUND: f64 = 0.01;

#[derive(Clone, Debug, Serialize)]
pub struct Adequacy {
    pub adequate: bool,
    /// Why not, one sentence each (empty when adequate).
    pub reasons: Vec<String>,
}

const CHANNELS: [&str; 6] = [
    "roll rate (gyro x)",
    "pitch rate (gyro y)",
    "yaw rate (gyro z)",
    "longitudinal acceleration",
    "lateral acceleration",
    "vertical acceleration",
];

pub fn assess(problem: &Problem, o: &Calibration) -> Adequacy {
    let fin = o.final_calibrated();
    let fam = families().into_iter().find(|f| f.name == fin.family).expect("a family of the library");
    let mut reasons = vec![];
    // 1. A parameter at a bound of its search range.
    for (k, p) in fam.params.iter().enumerate() {
        let u = super::search::unit_of(&fam, &fin.x)[k];
        let neutral_bound = k == 3 && fam.neutral().is_some_and(|n| (fin.x[k] - n).abs() < 1e-12);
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
        reasons.push(format!(
            "the roll-rate residual stays at {rms:.3} rad/s, {:.0} times the gyro noise ({sigma:.3} rad/s){}: runs {}; the channel that fits worst is the {}",
            rms / sigma,
            if o.chosen.is_none() { ", and no effect of the library explains it" } else { " even with the chosen effect" },
            words.join(", "),
            CHANNELS[worst_channel]
        ));
    }
    Adequacy { adequate: reasons.is_empty(), reasons }
}
