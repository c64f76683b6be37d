//! The model's own demonstrated error, in the user's units: how far off in
//! sled speed the calibrated model is about what decides a run's outcome.
//!
//! Why: under model error (another tire, an effect the library lacks, a
//! vehicle parameter that is not quite right) the soil parameters are still
//! pinned down well by the data, so the posterior over them is narrow, and a
//! critical speed computed from it inherits that narrowness (measured: a 90 %
//! interval of 0.03 km/h, 1 km/h away from the truth). What the data do show
//! is how well the model reproduces what decides rollover: for each run, the
//! sled speed at which the model reproduces its peak roll angle (a run that
//! did not roll over) or its time to 45 deg (one that did). A correct model
//! does so at the speed the run was driven; a wrong one needs the sled
//! faster or slower. That shift, the run's *speed-equivalent error*, is how
//! far off the critical speed is, in the same units. With three runs or more
//! each run is predicted by the model calibrated on the others (held out);
//! with one or two by the all-runs model (one training run does not identify
//! the soil). With two yaws or more, each yaw is held out as a whole, and the
//! shifts there, over the distance to the nearest training yaw, give how the
//! error grows away from the measured yaws (else an assumed slope).
//!
//! Assumptions (docs/calibration.md "Predictive uncertainty"): the critical
//! speed's error at a new condition is distributed like the runs'
//! speed-equivalent errors, centred on zero, with a scale estimated from them
//! as their RMS, so with n runs the discrepancy is a Student t with n degrees
//! of freedom; it grows in quadrature with the yaw distance to the nearest
//! measured run.

use super::objective::{Candidate, Problem};
use serde::{Deserialize, Serialize};

/// The largest shift searched, as a share of the run's sled speed.
pub const MAX_SHIFT_SHARE: f64 = 0.3;

/// One run's speed-equivalent error.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RunSpeedError {
    pub id: String,
    pub sled_speed_mps: f64,
    pub yaw_deg: f64,
    /// The sled-speed shift [m/s] at which the model calibrated on the other
    /// runs reproduces this run best (positive: the model needs it faster).
    pub shift_mps: f64,
    /// The shift ended at the search's limit (+-MAX_SHIFT_SHARE of the speed):
    /// the model is off by at least this much.
    pub at_limit: bool,
    /// The shift's own noise [m/s]: the margin's measurement noise over its
    /// slope in speed (large for a run far from its threshold, whose peak
    /// roll hardly depends on the speed). Infinite where the margin does
    /// not move with the speed at all, which JSON writes as null.
    #[serde(default, deserialize_with = "null_as_infinite")]
    pub noise_mps: f64,
}

/// JSON has no infinity: serde_json writes it as null, read back here.
fn null_as_infinite<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::INFINITY))
}

impl RunSpeedError {
    /// shift^2 less noise^2, floored at 0.
    pub fn excess_sq(&self) -> f64 {
        let noise = if self.noise_mps.is_finite() { self.noise_mps } else { f64::INFINITY };
        (self.shift_mps.powi(2) - noise.powi(2)).max(0.0)
    }
}

/// A run's speed-equivalent error when its whole yaw is held out.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct YawHeldOut {
    pub run: RunSpeedError,
    /// How far its yaw is from the nearest yaw of the training runs [deg].
    pub yaw_distance_deg: f64,
}

/// The discrepancy a prediction carries on top of the posterior.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ModelError {
    pub runs: Vec<RunSpeedError>,
    /// Scale of the discrepancy on the critical speed at a measured yaw
    /// [m/s]: the shifts' spread beyond their own noise ([`ModelError::from_runs`]).
    pub vcrit_sd_mps: f64,
    /// Its degrees of freedom (the number of runs that gave a shift).
    pub dof: usize,
    /// `held_out` (each run predicted by the model calibrated on the others)
    /// or `in_sample` (one or two runs: the all-runs model, an optimistic figure).
    pub kind: String,
    /// Growth of the scale with the distance to the nearest measured yaw
    /// [m/s per deg]: sd(yaw) = sqrt(vcrit_sd^2 + (slope d)^2).
    pub yaw_slope_mps_per_deg: f64,
    /// `held_out` (from the yaws held out as a whole) or `assumed`
    /// (ASSUMED_YAW_SLOPE_MPS_PER_DEG: the series has one yaw).
    pub yaw_slope_kind: String,
    pub yaw_held_out: Vec<YawHeldOut>,
}

/// The yaw slope assumed when a series has runs at a single yaw, so the data
/// cannot say how the model carries to another [m/s per deg]: 0.05 km/h per
/// degree. ASSUMED, from the one case measured (docs/calibration.md): a
/// series made with another tire, calibrated at yaw 0, is off by 1.35 km/h
/// at 30 deg (0.045 km/h per degree).
pub const ASSUMED_YAW_SLOPE_MPS_PER_DEG: f64 = 0.05 / 3.6;

impl ModelError {
    /// From the runs' shifts.
    pub fn from_runs(runs: Vec<RunSpeedError>, kind: &str) -> Self {
        let n = runs.len();
        // The discrepancy's variance by the method of moments (DerSimonian
        // and Laird's, for shifts centred on zero): each shift y ~ N(0, sd^2
        // + v), v its own noise's square, weighted by 1 / v, so that a run
        // whose outcome hardly depends on the speed (a large v) counts for
        // little; floored at 0 as a whole. (Floored run by run, as this was
        // until the peaks' noise was estimated well, every run whose shift
        // happened to exceed its own noise added to the model error: on the
        // generator's own model, 4 runs, 1.9 km/h from the two runs at 30
        // deg, -5.4 +- 3.8 and -7.2 +- 8.4 km/h.)
        let used: Vec<(f64, f64)> =
            runs.iter().filter(|r| r.noise_mps.is_finite()).map(|r| (r.shift_mps, r.noise_mps.max(1e-9).powi(2))).collect();
        let sum_w: f64 = used.iter().map(|(_, v)| 1.0 / v).sum();
        let q: f64 = used.iter().map(|(y, v)| y * y / v).sum();
        let sd = if sum_w > 0.0 { ((q - used.len() as f64) / sum_w).max(0.0).sqrt() } else { 0.0 };
        ModelError {
            runs,
            vcrit_sd_mps: sd,
            dof: n,
            kind: kind.to_string(),
            yaw_slope_mps_per_deg: ASSUMED_YAW_SLOPE_MPS_PER_DEG,
            yaw_slope_kind: "assumed".into(),
            yaw_held_out: vec![],
        }
    }

    /// With the shifts of runs whose yaw was held out as a whole: the slope
    /// is their spread beyond the scale at a measured yaw and their own
    /// noise, per degree of distance to the nearest training yaw.
    pub fn with_yaw_held_out(mut self, held: Vec<YawHeldOut>) -> Self {
        // As the scale (from_runs), by the method of moments: each shift
        // y ~ N(0, sd^2 + v + (slope d)^2), weighted by 1 / (sd^2 + v).
        let used: Vec<(f64, f64, f64)> = held
            .iter()
            .filter(|h| h.yaw_distance_deg > 0.0 && h.run.noise_mps.is_finite())
            .map(|h| (h.run.shift_mps, (self.vcrit_sd_mps.powi(2) + h.run.noise_mps.powi(2)).max(1e-18), h.yaw_distance_deg))
            .collect();
        if !used.is_empty() {
            let q: f64 = used.iter().map(|(y, v, _)| y * y / v).sum();
            let sum_wd2: f64 = used.iter().map(|(_, v, d)| d * d / v).sum();
            self.yaw_slope_mps_per_deg = ((q - used.len() as f64) / sum_wd2).max(0.0).sqrt();
            self.yaw_slope_kind = "held_out".into();
        }
        self.yaw_held_out = held;
        self
    }

    /// The scale at a yaw `d` degrees from the nearest measured one [m/s].
    pub fn sd_at_mps(&self, yaw_distance_deg: f64) -> f64 {
        (self.vcrit_sd_mps.powi(2) + (self.yaw_slope_mps_per_deg * yaw_distance_deg).powi(2)).sqrt()
    }
    /// The half-width of the central 90 % interval of the discrepancy [m/s].
    pub fn half_width_90_mps(&self) -> f64 {
        self.vcrit_sd_mps * student_t_quantile(0.95, self.dof.max(1) as f64)
    }
}

/// The roll angle whose crossing time marks a rollover run's timing [deg]:
/// past the compared window (25 deg), well short of the roof.
pub const TIMING_ROLL_DEG: f64 = 45.0;

/// How far the simulated run at sled speed `v` is from the measured run `k`
/// in what decides rollover, as a number that grows with the speed and is 0
/// where they agree: for a run that did not roll over, the simulated peak
/// roll angle minus the measured one [deg]; for one that did, the measured
/// time to TIMING_ROLL_DEG minus the simulated one under the recording's
/// noise [s] (-1 s when the simulation never gets there within the record).
/// With the margin's measurement noise: the spread of the simulated
/// smoothed peak ([`noisy_peak`]) or crossing time ([`noisy_crossing`])
/// under the recording's noise.
pub fn outcome_margin_and_noise(
    problem: &Problem,
    k: usize,
    soil: &crate::physics::soil::SoilParams<f64>,
    v: f64,
    measured: &[Option<f64>],
    rolled: bool,
) -> (f64, f64) {
    let mut run = problem.series.runs[k].clone();
    run.entry.sled_speed_mps = v;
    let n = run.t_s.len();
    let sim = super::objective::simulate(&problem.vp, soil, &run, n, false, &problem.integ);
    if sim.diverged {
        return (f64::NAN, f64::NAN);
    }
    let noise = match problem.sigma_roll {
        Some(sd) => RollNoise::White { sd_deg: sd },
        None => RollNoise::IntegratedGyro { sd_radps: problem.sigma[0] },
    };
    if rolled {
        let dt = sample_interval(&run.t_s);
        let Some(km) = crossing(measured.iter().copied()) else { return (f64::NAN, dt) };
        if crossing(sim.roll_deg.iter().map(|&x| Some(x))).is_none() {
            return (-1.0, dt);
        }
        let (mean, sd) = noisy_crossing(&run.t_s, &sim.roll_deg, measured, noise, k as u64);
        (run.t_s[km] - mean, sd)
    } else {
        let (mean, sd) = noisy_peak(&run.t_s, &sim.roll_deg, measured, noise, k as u64);
        (mean - smoothed_peak(&run.t_s, measured), sd)
    }
}

fn sample_interval(t: &[f64]) -> f64 {
    if t.len() > 1 {
        (t[t.len() - 1] - t[0]) / (t.len() - 1) as f64
    } else {
        1e-3
    }
}

/// The noise of a recorded roll angle: the video's (white), or, without a
/// video channel, the integrated gyro's (a random walk).
#[derive(Clone, Copy, Debug)]
pub enum RollNoise {
    White { sd_deg: f64 },
    IntegratedGyro { sd_radps: f64 },
}

/// Noise draws behind [`noisy_peak`].
pub const PEAK_NOISE_DRAWS: usize = 32;

/// The smoothed peak the recording would show of the simulated roll angle
/// `sim`: mean and sd over PEAK_NOISE_DRAWS draws of the recording's noise
/// added to it (at the samples `measured` has). The largest of many noisy
/// averages is biased up, the more the flatter the peak (a 0.5 s plateau
/// of a run that did not roll over holds some 25 independent +-10 ms
/// averages, whose largest is about 2 sds above the plateau); compared with
/// the measured peak, which carries the same bias, the margin is unbiased.
/// The draws are the same at every speed (`seed`), so that the margin stays
/// a smooth function of the speed for the bisection.
pub fn noisy_peak(t: &[f64], sim: &[f64], measured: &[Option<f64>], noise: RollNoise, seed: u64) -> (f64, f64) {
    mean_and_sd(&under_noise(t, sim, measured, noise, seed, |x| smoothed_peak(t, x)))
}

/// The time [s] at which the recording would first show the simulated roll
/// angle `sim` at TIMING_ROLL_DEG: mean and sd over PEAK_NOISE_DRAWS draws
/// of the recording's noise, as [`noisy_peak`] (a draw that never gets there
/// counts at the record's end). A noisy angle first reaches the threshold
/// early, when its noise lifts it there: at 0.2 deg/ms and 0.5 deg of video
/// noise, 2 ms early on average with a spread of 2 ms, where the crossing
/// of the noise-free simulation against the recorded one biased the margin
/// by that and one sample interval was taken for its spread (the generator's
/// own soil then needed a shift of 3.3 of that noise: a model error of 0.12
/// km/h on its own model, `tests/calibration_objective.rs`
/// `the_timing_margins_noise_model_is_its_spread_over_seeds`). Floored at the
/// sd of a whole-sample rounding, for a recording without noise.
pub fn noisy_crossing(t: &[f64], sim: &[f64], measured: &[Option<f64>], noise: RollNoise, seed: u64) -> (f64, f64) {
    let n = t.len().min(sim.len()).min(measured.len());
    let (mean, sd) =
        mean_and_sd(&under_noise(t, sim, measured, noise, seed, |x| crossing(x.iter().copied()).map_or(t[n.max(1) - 1], |i| t[i])));
    (mean, sd.max(sample_interval(t) / 12f64.sqrt()))
}

/// The index of the first sample at or beyond TIMING_ROLL_DEG (missing samples skipped).
fn crossing(x: impl Iterator<Item = Option<f64>>) -> Option<usize> {
    x.enumerate().find(|(_, x)| x.is_some_and(|x| x.abs() >= TIMING_ROLL_DEG)).map(|(i, _)| i)
}

/// `stat` of PEAK_NOISE_DRAWS draws of the recording's noise added to the
/// simulated roll angle `sim` at the samples `measured` has, the same draws
/// for the same `seed`.
fn under_noise(
    t: &[f64],
    sim: &[f64],
    measured: &[Option<f64>],
    noise: RollNoise,
    seed: u64,
    stat: impl Fn(&[Option<f64>]) -> f64,
) -> Vec<f64> {
    use rand::{Rng, SeedableRng};
    let n = t.len().min(sim.len()).min(measured.len());
    let mut rng = rand::rngs::StdRng::seed_from_u64(0x9ea4_0000 ^ seed);
    let dt = sample_interval(t);
    (0..PEAK_NOISE_DRAWS)
        .map(|_| {
            let mut walk = 0.0;
            let x: Vec<Option<f64>> = (0..n)
                .map(|i| {
                    let u1: f64 = rng.random::<f64>().max(1e-300);
                    let g = (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * rng.random::<f64>()).cos();
                    let e = match noise {
                        RollNoise::White { sd_deg } => sd_deg * g,
                        RollNoise::IntegratedGyro { sd_radps } => {
                            walk += (sd_radps * g * dt).to_degrees();
                            walk
                        }
                    };
                    measured[i].map(|_| sim[i] + e)
                })
                .collect();
            stat(&x)
        })
        .collect()
}

fn mean_and_sd(x: &[f64]) -> (f64, f64) {
    let mean = x.iter().sum::<f64>() / x.len() as f64;
    let sd = (x.iter().map(|p| (p - mean).powi(2)).sum::<f64>() / (x.len() - 1) as f64).sqrt();
    (mean, sd)
}

/// Half-width of the moving average a peak roll angle is taken over [s]: the
/// peak of a noisy signal is biased up by about three noise sds (which
/// reads as the model needing a faster sled); averaged over +-10 ms at
/// 1 kHz the bias is a seventh of that, and what is left is matched by
/// taking the simulated peak under the same noise ([`noisy_peak`]).
pub const PEAK_SMOOTH_S: f64 = 0.01;

/// The largest |moving average over +-PEAK_SMOOTH_S| of a signal (missing samples skipped).
fn smoothed_peak(t: &[f64], x: &[Option<f64>]) -> f64 {
    let mut best = 0.0f64;
    let (mut lo, mut hi) = (0usize, 0usize);
    let (mut sum, mut cnt) = (0.0, 0usize);
    for k in 0..x.len().min(t.len()) {
        while hi < x.len().min(t.len()) && t[hi] <= t[k] + PEAK_SMOOTH_S {
            if let Some(v) = x[hi] {
                sum += v;
                cnt += 1;
            }
            hi += 1;
        }
        while t[lo] < t[k] - PEAK_SMOOTH_S {
            if let Some(v) = x[lo] {
                sum -= v;
                cnt -= 1;
            }
            lo += 1;
        }
        if cnt > 0 {
            best = best.max((sum / cnt as f64).abs());
        }
    }
    best
}

/// The speed shift [m/s] at which candidate `cand` reproduces what decides
/// series run `k`'s outcome (its peak roll angle, or its time to
/// TIMING_ROLL_DEG when it rolled over), and whether it ended at the
/// search's limit. The compared window of the fit cannot say this: while
/// the wheels slide the soil's shear is Coulomb-like, so the first 25 deg
/// of roll hardly depend on the sled speed above the threshold; what does
/// is how far the roll goes, or how soon. Bisection on the margin, which
/// grows with the speed, within +-MAX_SHIFT_SHARE of the speed, to
/// SHIFT_TOLERANCE_SHARE of it; with the shift's noise (third).
pub fn best_speed_shift(problem: &Problem, k: usize, cand: &Candidate) -> (f64, bool, f64) {
    speed_shift(problem, k, cand, true)
}

/// The roll rate's bias in run `k` at `soil` where the run has no video
/// channel (0 where it has): the mean of measured - simulated roll rate over
/// the compared window, as the fit solves it (objective.rs). The
/// integrated gyro carries the bias as a ramp: at the 0.01 rad/s the
/// synthetic series draw it moves a peak 0.6 s after contact by 0.34 deg,
/// several times the peak's noise, which read as a speed shift of up to
/// 11 noise sds at the generator's own soil (`tests/calibration_objective.rs`
/// `imu_only_shifts_need_the_gyro_bias_out`). One simulation.
pub fn roll_rate_bias(problem: &Problem, k: usize, soil: &crate::physics::soil::SoilParams<f64>) -> f64 {
    let run = &problem.series.runs[k];
    if run.roll_deg.is_some() {
        return 0.0;
    }
    let n = problem.lens[k];
    let sim = super::objective::simulate(&problem.vp, soil, run, n, false, &problem.integ);
    if sim.diverged {
        return 0.0;
    }
    let r: Vec<f64> = run.channels[0].iter().take(n).zip(&sim.channels[0]).filter_map(|(m, s)| m.map(|m| m - s)).collect();
    if r.is_empty() {
        0.0
    } else {
        r.iter().sum::<f64>() / r.len() as f64
    }
}

/// Bracket the shift's bisection ends at, as a share of the speed; also for
/// [`shift_spread`]'s draws, and not coarser there: every draw bisects on
/// the same grid, so draws whose shifts share a final bracket get the same
/// midpoint, and a bracket of 1 % of the speed (0.06 m/s) collapsed spreads
/// of a few hundredths of a m/s to 0, which doubled the 4-run `own`
/// series' model error (`scripts/predictive-coverage.sh --kinds own
/// --seeds 11`: 0.143 km/h and intervals 0.61 km/h wide, 0.068 and 0.29 at 2e-3).
const SHIFT_TOLERANCE_SHARE: f64 = 2e-3;

/// [`best_speed_shift`], the noise computed only `with_noise` (else NaN:
/// two simulations or more saved).
fn speed_shift(problem: &Problem, k: usize, cand: &Candidate, with_noise: bool) -> (f64, bool, f64) {
    let v0 = problem.series.runs[k].entry.sled_speed_mps;
    let limit = MAX_SHIFT_SHARE * v0;
    let soil = crate::physics::soil::SoilParams::<f64>::from_file(&cand.soil(problem.v_eps_mps));
    let measured = super::objective::measured_roll_deg_less(&problem.series.runs[k], roll_rate_bias(problem, k, &soil));
    let rolled = problem.series.runs[k].entry.rolled_over.unwrap_or_else(|| measured.iter().flatten().any(|r| r.abs() >= TIMING_ROLL_DEG));
    let g = |dv: f64| outcome_margin_and_noise(problem, k, &soil, v0 + dv, &measured, rolled).0;
    let (g0, noise) = outcome_margin_and_noise(problem, k, &soil, v0, &measured, rolled);
    if !g0.is_finite() {
        return (0.0, false, f64::INFINITY);
    }
    // The shift's own noise: the margin's measurement noise (the measured
    // peak's spread, as that of the simulated one under the same noise)
    // over the margin's slope in speed there (a run whose outcome hardly
    // depends on the speed, far from its threshold, says little about it).
    // A crossing time moves in whole samples: where +-1 % of the speed does
    // not move it, the slope is taken over a wider step.
    // And no steeper than the secant from the recorded speed to the shift
    // (g there is 0): where the margin is flat near the recorded speed and
    // steep only far from it, the local slope at the shift would call a
    // shift precise that the recording cannot tell from none. (On the
    // 4-run bulldozing example remade with the midpoint integrator, a
    // correct model, the time to 45 deg of v24-psi0 is 0.283 s at 24 km/h
    // and 0.285 s at 19 km/h, the measured 0.284 s: the shift went to 19.15
    // km/h with a local noise of 0.49 km/h and made a model error of 3.25
    // km/h.) For a margin linear in the speed the two slopes agree.
    let shift_noise = |dv: f64| {
        if !with_noise {
            return f64::NAN;
        }
        let secant = if dv != 0.0 { g0.abs() / dv.abs() } else { f64::INFINITY };
        for share in [0.01, 0.05, 0.2] {
            let h = share * v0;
            let slope = (g(dv + h) - g(dv - h)) / (2.0 * h);
            if slope.is_finite() && slope.abs() > 0.0 {
                return noise / slope.abs().min(secant);
            }
        }
        f64::INFINITY
    };
    // A crossing time is a whole number of samples, and under little noise
    // every draw's is the same: a rollover run the model reproduces to the
    // sample can have a margin of exactly 0: no shift
    // (signum would read 0 as positive and search to the limit for a sign
    // change that is already there).
    if g0 == 0.0 {
        return (0.0, false, shift_noise(0.0));
    }
    // The margin grows with the speed: a positive one needs a slower sled.
    let far = if g0 > 0.0 { -limit } else { limit };
    let gf = g(far);
    if gf.is_finite() && gf.signum() == g0.signum() {
        return (far, true, shift_noise(far));
    }
    let (mut a, mut b) = (0.0f64, far);
    while (b - a).abs() > SHIFT_TOLERANCE_SHARE * v0 {
        let m = 0.5 * (a + b);
        let gm = g(m);
        if gm.is_finite() && gm.signum() == g0.signum() {
            a = m;
        } else {
            b = m;
        }
    }
    let dv = 0.5 * (a + b);
    (dv, false, shift_noise(dv))
}

/// Draws of the predicting soil's uncertainty per held-out shift ([`shift_spread`]).
pub const PARAMETER_DRAWS: usize = 8;

/// The spread [m/s] a run's speed shift takes from the uncertainty of the
/// soil that predicts it: the sd of [`best_speed_shift`] over `draws` of
/// that soil (candidates). A held-out shift is the model's error plus the
/// recording's noise plus this: on the 4-run bulldozing example (a correct
/// model, chi2/N 1.0) the soil calibrated on three runs shifted the fourth
/// by 1.27 m/s against a recording noise of 0.13, and counted as model error
/// that made the critical speed's 90 % interval 11 km/h wide. Infinite with
/// fewer than two draws that give a shift.
pub fn shift_spread(problem: &Problem, k: usize, draws: &[Candidate]) -> f64 {
    use rayon::prelude::*;
    let shifts: Vec<f64> = draws.par_iter().map(|c| speed_shift(problem, k, c, false).0).filter(|s| s.is_finite()).collect();
    super::posterior::sd(&shifts)
}

/// Quantile of Student's t distribution with `nu` degrees of freedom (by
/// bisection on its CDF, which is the regularised incomplete beta function).
pub fn student_t_quantile(p: f64, nu: f64) -> f64 {
    let (mut lo, mut hi) = (-1e3, 1e3);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if student_t_cdf(mid, nu) < p {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// CDF of Student's t distribution with `nu` degrees of freedom.
pub fn student_t_cdf(t: f64, nu: f64) -> f64 {
    let x = nu / (nu + t * t);
    let tail = 0.5 * regularized_incomplete_beta(0.5 * nu, 0.5, x);
    if t >= 0.0 {
        1.0 - tail
    } else {
        tail
    }
}

/// I_x(a, b) by its continued fraction (Numerical Recipes' betacf, Lentz).
fn regularized_incomplete_beta(a: f64, b: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    if x >= 1.0 {
        return 1.0;
    }
    let ln_front = ln_gamma(a + b) - ln_gamma(a) - ln_gamma(b) + a * x.ln() + b * (1.0 - x).ln();
    let cf = |a: f64, b: f64, x: f64| {
        let tiny = 1e-300;
        let (qab, qap, qam) = (a + b, a + 1.0, a - 1.0);
        let mut c = 1.0;
        let mut d = 1.0 - qab * x / qap;
        if d.abs() < tiny {
            d = tiny;
        }
        d = 1.0 / d;
        let mut h = d;
        for m in 1..300 {
            let m = m as f64;
            let m2 = 2.0 * m;
            let aa = m * (b - m) * x / ((qam + m2) * (a + m2));
            d = 1.0 + aa * d;
            d = if d.abs() < tiny { tiny } else { d };
            c = 1.0 + aa / c;
            c = if c.abs() < tiny { tiny } else { c };
            d = 1.0 / d;
            h *= d * c;
            let aa = -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2));
            d = 1.0 + aa * d;
            d = if d.abs() < tiny { tiny } else { d };
            c = 1.0 + aa / c;
            c = if c.abs() < tiny { tiny } else { c };
            d = 1.0 / d;
            let del = d * c;
            h *= del;
            if (del - 1.0).abs() < 1e-14 {
                break;
            }
        }
        h
    };
    if x < (a + 1.0) / (a + b + 2.0) {
        ln_front.exp() * cf(a, b, x) / a
    } else {
        1.0 - ln_front.exp() * cf(b, a, 1.0 - x) / b
    }
}

/// ln Gamma(x) for x > 0 (Lanczos, g = 7, n = 9).
fn ln_gamma(x: f64) -> f64 {
    const C: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        return (std::f64::consts::PI / (std::f64::consts::PI * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let t = x + 7.5;
    let s: f64 = C[0] + (1..9).map(|i| C[i] / (x + i as f64)).sum::<f64>();
    0.5 * (2.0 * std::f64::consts::PI).ln() + (x + 0.5) * t.ln() - t + s.ln()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A run that did not roll over with a 0.5 s plateau of 12 deg, recorded
    /// with 0.5 deg of white video noise at 1 kHz: the recorded smoothed
    /// peak lies above the clean one by about 0.2 deg (the largest of some 25
    /// independent averages), which the old margin read as the model
    /// needing a faster sled; the simulated peak under the same noise has
    /// that bias too, and its spread is the recorded peak's.
    #[test]
    fn a_noisy_peak_is_compared_with_the_simulated_peak_under_the_same_noise() {
        use rand::{Rng, SeedableRng};
        let t: Vec<f64> = (0..1500).map(|i| i as f64 * 1e-3).collect();
        let sim: Vec<f64> = t
            .iter()
            .map(|&t| {
                if t < 0.2 {
                    60.0 * t
                } else if t < 0.75 {
                    12.0
                } else {
                    (12.0 - 40.0 * (t - 0.75)).max(0.0)
                }
            })
            .collect();
        let clean = smoothed_peak(&t, &sim.iter().map(|&x| Some(x)).collect::<Vec<_>>());
        let all: Vec<Option<f64>> = sim.iter().map(|&x| Some(x)).collect();
        let (mean, sd) = noisy_peak(&t, &sim, &all, RollNoise::White { sd_deg: 0.5 }, 1);
        let mut rng = rand::rngs::StdRng::seed_from_u64(99);
        let recorded: Vec<f64> = (0..200)
            .map(|_| {
                let x: Vec<Option<f64>> = sim
                    .iter()
                    .map(|&s| {
                        let u1: f64 = rng.random::<f64>().max(1e-300);
                        Some(s + 0.5 * (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * rng.random::<f64>()).cos())
                    })
                    .collect();
                smoothed_peak(&t, &x)
            })
            .collect();
        let rm = recorded.iter().sum::<f64>() / 200.0;
        let rsd = (recorded.iter().map(|p| (p - rm).powi(2)).sum::<f64>() / 199.0).sqrt();
        println!("clean peak {clean:.3}, recorded peaks {rm:.3} sd {rsd:.3}, simulated under noise {mean:.3} sd {sd:.3}");
        assert!(rm - clean > 0.15, "the recorded peak's bias {:.3} deg", rm - clean);
        assert!((rm - mean).abs() < 0.05, "margin bias {:.3} deg", rm - mean);
        assert!((sd / rsd - 1.0).abs() < 0.35, "noise {sd:.3} against {rsd:.3}");
    }

    #[test]
    fn student_t_quantiles_match_the_tables() {
        // Two-sided 90 % (one-sided 0.95) critical values.
        for (nu, want) in [(1.0, 6.314), (2.0, 2.920), (4.0, 2.132), (6.0, 1.943), (30.0, 1.697), (1e6, 1.645)] {
            let q = student_t_quantile(0.95, nu);
            assert!((q - want).abs() < 2e-3, "nu {nu}: {q} against {want}");
        }
        assert!((student_t_cdf(0.0, 3.0) - 0.5).abs() < 1e-12);
        assert!((student_t_cdf(-2.920, 2.0) - 0.05).abs() < 1e-3);
    }

    #[test]
    fn an_infinite_shift_noise_reads_back_from_json() {
        // serde_json writes infinity as null; report.json must still read (predict loads it).
        let r =
            RunSpeedError { id: "a".into(), sled_speed_mps: 6.0, yaw_deg: 0.0, shift_mps: 0.0, at_limit: false, noise_mps: f64::INFINITY };
        let m = ModelError::from_runs(vec![r.clone(), RunSpeedError { noise_mps: 0.1, ..r }], "held_out");
        let text = serde_json::to_string(&m).unwrap();
        assert!(text.contains("\"noise_mps\":null"), "{text}");
        let back: ModelError = serde_json::from_str(&text).unwrap();
        assert_eq!(back.runs[0].noise_mps, f64::INFINITY);
        assert_eq!(back.runs[1].noise_mps, 0.1);
    }

    #[test]
    fn the_discrepancy_scale_is_the_shifts_spread_beyond_their_noise() {
        let r = |s: f64| RunSpeedError { id: "a".into(), sled_speed_mps: 6.0, yaw_deg: 0.0, shift_mps: s, at_limit: false, noise_mps: 0.0 };
        let m = ModelError::from_runs(vec![r(0.3), r(-0.4)], "held_out");
        assert!((m.vcrit_sd_mps - (0.125f64).sqrt()).abs() < 1e-12);
        assert_eq!(m.dof, 2);
        assert!((m.half_width_90_mps() - 2.920 * m.vcrit_sd_mps).abs() < 2e-3);
        assert_eq!(m.sd_at_mps(0.0), m.vcrit_sd_mps);
        // A yaw held out as a whole, 30 deg from the training yaws, off by 1 m/s.
        let m = m.with_yaw_held_out(vec![YawHeldOut { run: r(1.0), yaw_distance_deg: 30.0 }]);
        assert_eq!(m.yaw_slope_kind, "held_out");
        assert!((m.sd_at_mps(30.0) - 1.0).abs() < 1e-12, "{}", m.sd_at_mps(30.0));
        // A precise run off by 0.5 m/s beside a noisy one off by 1.4 of its
        // own noise: the scale is the precise run's (a floor run by run
        // made it sqrt((0.25 + 14.4) / 2) = 2.7).
        let precise = RunSpeedError { noise_mps: 0.02, ..r(0.5) };
        let m = ModelError::from_runs(vec![precise, RunSpeedError { noise_mps: 3.8, ..r(-5.4) }], "held_out");
        assert!((m.vcrit_sd_mps - 0.5).abs() < 0.02, "{}", m.vcrit_sd_mps);
        // Shifts within their noise: no model error.
        let m = ModelError::from_runs(
            vec![RunSpeedError { noise_mps: 1.0, ..r(0.9) }, RunSpeedError { noise_mps: 2.0, ..r(-1.5) }],
            "held_out",
        );
        assert_eq!(m.vcrit_sd_mps, 0.0);
        // A shift no larger than its own noise adds nothing.
        let noisy = RunSpeedError { noise_mps: 0.5, ..r(0.4) };
        assert_eq!(noisy.excess_sq(), 0.0);
        assert!((RunSpeedError { noise_mps: 0.3, ..r(0.5) }.excess_sq() - 0.16).abs() < 1e-12);
    }
}
