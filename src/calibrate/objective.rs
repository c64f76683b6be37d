//! The calibration objective: simulated sensor signals at the measured time
//! stamps, residuals per channel and run, IMU biases eliminated in closed form
//! (the optimal constant bias of a channel is its mean residual over all runs
//! of the series), channels weighted by their noise level estimated from the
//! data itself.

use crate::engine::kernels::residual::GpuMeasuredSample;
use crate::engine::Instance;
use crate::engine::{Backend, ResidualBatch, ResidualJob, ResidualSums};
use crate::io::soil::EffectsSpec;
use crate::io::{SoilFile, VehicleFile};
use crate::measured::series::{Run, Series};
use crate::physics::driver::Driver;
use crate::physics::full::{full_initial_state, full_observe, full_step};
use crate::physics::params::VehicleParams;
use crate::physics::real::Real;
use crate::physics::soil::SoilParams;
use crate::simulation::soil_trip::{EndCheck, EndReason, Integration};
use bytemuck::Zeroable;
use rayon::prelude::*;
use serde::Serialize;

/// Noise standard deviation of one signal from its second differences (a
/// smooth signal cancels; white noise of sd s gives sd s sqrt(6)), robust to
/// impacts through the median absolute value (sd = MAD / 0.6745). None for
/// fewer than 10 usable differences.
fn second_difference_sigma(x: &[Option<f64>]) -> Option<f64> {
    let mut a: Vec<f64> = (1..x.len().saturating_sub(1)).filter_map(|k| Some((x[k + 1]? - 2.0 * x[k]? + x[k - 1]?).abs())).collect();
    if a.len() < 10 {
        return None;
    }
    a.sort_by(|p, q| p.partial_cmp(q).unwrap());
    Some(a[a.len() / 2] / 0.6745 / 6f64.sqrt())
}

fn median(mut v: Vec<f64>) -> Option<f64> {
    v.sort_by(|p, q| p.partial_cmp(q).unwrap());
    v.get(v.len() / 2).copied()
}

/// Noise standard deviation of each IMU channel, the median over runs. A
/// channel whose noise cannot be estimated (fewer than 10 usable second
/// differences in every run) is an error naming it: a stand-in value would
/// weight it in units of its own.
pub fn noise_levels(series: &Series) -> anyhow::Result<[f64; 6]> {
    const NAMES: [&str; 6] = ["gyro_x_radps", "gyro_y_radps", "gyro_z_radps", "acc_x_mps2", "acc_y_mps2", "acc_z_mps2"];
    let mut out = [0.0; 6];
    for (c, o) in out.iter_mut().enumerate() {
        let s = median(series.runs.iter().filter_map(|r| second_difference_sigma(&r.channels[c])).collect()).ok_or_else(|| {
            anyhow::anyhow!(
                "series `{}`: the noise of {} cannot be estimated (fewer than 10 usable second differences in every run)",
                series.spec.name,
                NAMES[c]
            )
        })?;
        *o = s.max(1e-6);
    }
    Ok(out)
}

/// Noise level of the video roll angle [deg], same estimator; None without roll data.
pub fn roll_noise_level(series: &Series) -> Option<f64> {
    median(series.runs.iter().filter_map(|r| second_difference_sigma(r.roll_deg.as_ref()?)).collect()).map(|s| s.max(1e-3))
}

/// Simulated sensor signals of one run at its time stamps (the full model,
/// not stopped at rollover).
pub struct Simulated {
    /// [channel][sample]
    pub channels: [Vec<f64>; 6],
    pub roll_deg: Vec<f64>,
    /// Whether the simulation rolled over; None when it was not run long enough to tell.
    pub rolled_over: Option<bool>,
    pub diverged: bool,
}

/// The measured roll angle [deg]: the video channel, or where the series has
/// none, the integrated roll rate (trapezoidal; a gyro bias of 0.01 rad/s
/// adds 0.6 deg per second, small against the window angle).
pub fn measured_roll_deg(run: &Run) -> Vec<Option<f64>> {
    measured_roll_deg_less(run, 0.0)
}

/// [`measured_roll_deg`] with the roll rate's bias `bias_radps` taken out
/// of the integral (no effect where the run has a video channel).
pub fn measured_roll_deg_less(run: &Run, bias_radps: f64) -> Vec<Option<f64>> {
    if let Some(r) = &run.roll_deg {
        return r.clone();
    }
    let mut out = Vec::with_capacity(run.t_s.len());
    let (mut phi, mut last): (f64, Option<(f64, f64)>) = (0.0, None);
    for (t, w) in run.t_s.iter().zip(&run.channels[0]) {
        if let Some(w) = w.map(|w| w - bias_radps) {
            if let Some((t0, w0)) = last {
                phi += 0.5 * (w + w0) * (t - t0);
            }
            last = Some((*t, w));
        }
        out.push(Some(phi.to_degrees()));
    }
    out
}

/// Samples up to and including the first one whose measured |roll| reaches
/// `phi_deg` (all of them when it never does).
pub fn samples_until_roll(run: &Run, phi_deg: f64) -> usize {
    let r = measured_roll_deg(run);
    r.iter().position(|v| v.is_some_and(|x| x.abs() >= phi_deg)).map(|k| k + 1).unwrap_or(r.len())
}

/// Integration steps taken by [`simulate`] since the program started, over
/// all threads: the CPU reference's work in a calibration, which its wall
/// time (on a machine whose speed drifts) measures only roughly.
static SIMULATED_STEPS: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);

/// [`SIMULATED_STEPS`] now (a difference of two readings is the work between them).
pub fn simulated_steps() -> u64 {
    SIMULATED_STEPS.load(std::sync::atomic::Ordering::Relaxed)
}

/// Simulates `n` samples of a run; with `outcome`, goes on to the end of the
/// integration (or the rollover) to tell whether it rolls over.
pub fn simulate<T: Real>(
    vp: &VehicleParams<T>,
    soil: &SoilParams<T>,
    run: &Run,
    n: usize,
    outcome: bool,
    integ: &Integration,
) -> Simulated {
    let h = integ.dt_s;
    let hh = T::c(h);
    let mut st = full_initial_state(vp, T::c(run.entry.sled_speed_mps), T::c(run.entry.yaw_deg.to_radians()));
    let mut out = Simulated { channels: Default::default(), roll_deg: vec![], rolled_over: None, diverged: false };
    let mut end = None;
    let mut check = EndCheck::default();
    let mut t = 0.0;
    let mut last = None;
    // One step; None when it diverged. `end` keeps the first end condition met.
    // Counted once per simulation (t / h steps), not per step.
    let counted = |out: Simulated, t: f64| {
        SIMULATED_STEPS.fetch_add((t / h).round() as u64, std::sync::atomic::Ordering::Relaxed);
        out
    };
    let step = |st: &mut _, t: &mut f64, end: &mut Option<EndReason>, check: &mut EndCheck| {
        let r = full_step(vp, soil, st, &Driver::none(), hh);
        *t += h;
        let o = full_observe(vp, st, &r);
        if end.is_none() {
            *end = check.after_step(integ, *t, &o);
        }
        (!o.diverged).then_some(o)
    };
    for k in 0..n {
        // Advance until the sample time is within half a step.
        while t + 0.5 * h < run.t_s[k] {
            let Some(o) = step(&mut st, &mut t, &mut end, &mut check) else {
                out.diverged = true;
                return counted(out, t);
            };
            last = Some(o);
        }
        let o = last.unwrap_or_else(|| {
            let r = crate::physics::full::full_rates(vp, soil, &st, &Driver::none(), hh);
            full_observe(vp, &st, &r)
        });
        let v = [o.gyro.x, o.gyro.y, o.gyro.z, o.acc.x, o.acc.y, o.acc.z].map(|x| x.f64());
        for (ch, x) in out.channels.iter_mut().zip(v) {
            ch.push(x);
        }
        out.roll_deg.push(o.phi.f64().to_degrees());
    }
    if outcome {
        // On until it rolls over or settles (the cap: undecided, None).
        let t_stop = integ.t_end_s.max(run.t_s[n - 1]);
        while end.is_none() && t < t_stop {
            if step(&mut st, &mut t, &mut end, &mut check).is_none() {
                out.diverged = true;
                return counted(out, t);
            }
        }
        out.rolled_over = match end {
            Some(EndReason::RolledOver) => Some(true),
            Some(_) => Some(false),
            None => None,
        };
    }
    counted(out, t)
}

/// A run's observation after every integration step (index 0: the start,
/// m: after m steps) up to a time: what [`simulate`] samples, kept at every
/// step so that the run's samples can be read at any time stamps (the
/// trigger-offset profile, trigger.rs) from one simulation.
pub struct StepTrace {
    /// Time after each step (accumulated as `simulate` does) [s].
    pub t_s: Vec<f64>,
    /// The six IMU channels and the roll angle [deg] at each (the trace
    /// stops before a step that diverged: `at` then answers None there).
    pub obs: Vec<[f64; 7]>,
    h: f64,
}

/// [`StepTrace`] of `run` (its speed and yaw) until `t_last_s` is within half a step.
pub fn trace_steps<T: Real>(vp: &VehicleParams<T>, soil: &SoilParams<T>, run: &Run, t_last_s: f64, integ: &Integration) -> StepTrace {
    let h = integ.dt_s;
    let hh = T::c(h);
    let mut st = full_initial_state(vp, T::c(run.entry.sled_speed_mps), T::c(run.entry.yaw_deg.to_radians()));
    let row = |o: &crate::physics::Observation<T>| {
        let v = [o.gyro.x, o.gyro.y, o.gyro.z, o.acc.x, o.acc.y, o.acc.z].map(|x| x.f64());
        [v[0], v[1], v[2], v[3], v[4], v[5], o.phi.f64().to_degrees()]
    };
    let first = full_observe(vp, &st, &crate::physics::full::full_rates(vp, soil, &st, &Driver::none(), hh));
    let mut out = StepTrace { t_s: vec![0.0], obs: vec![row(&first)], h };
    let mut t = 0.0;
    while t + 0.5 * h < t_last_s {
        let r = full_step(vp, soil, &mut st, &Driver::none(), hh);
        t += h;
        let o = full_observe(vp, &st, &r);
        if o.diverged {
            break;
        }
        out.t_s.push(t);
        out.obs.push(row(&o));
    }
    out
}

impl StepTrace {
    /// The observations [`simulate`] takes at the increasing sample times
    /// `times` (the first step within half a step of each); None where one
    /// needs a step beyond the trace (where simulate diverges, or past its end).
    pub fn at(&self, times: impl Iterator<Item = f64>) -> Option<Vec<[f64; 7]>> {
        let mut m = 0;
        times
            .map(|tk| {
                while self.t_s[m] + 0.5 * self.h < tk {
                    m += 1;
                    if m == self.t_s.len() {
                        return None;
                    }
                }
                Some(self.obs[m])
            })
            .collect()
    }
}

/// A candidate model: soil parameters and effects.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Candidate {
    pub c_s_npm: f64,
    pub d_s_nspm: f64,
    pub mu_sn: f64,
    pub effects: EffectsSpec,
}

impl Candidate {
    pub fn soil(&self, v_eps_mps: f64) -> SoilFile {
        SoilFile::bed(self.c_s_npm, self.d_s_nspm, self.mu_sn, v_eps_mps, self.effects)
    }
}

/// The fit of a candidate to a series.
#[derive(Clone, Debug, Serialize)]
pub struct Fit {
    /// Weighted sum of squared bias-corrected residuals (chi-square if the noise levels are right).
    pub objective: f64,
    pub samples: usize,
    /// Bias per channel [gyro rad/s x3, acc m/s^2 x3].
    pub biases: [f64; 6],
    pub runs: Vec<RunFit>,
    pub diverged: bool,
}

#[derive(Clone, Debug, Serialize)]
pub struct RunFit {
    pub id: String,
    /// RMS of the bias-corrected roll-rate residual [rad/s].
    pub rms_roll_rate_radps: f64,
    pub rms_acc_y_mps2: f64,
    /// The run's share of the objective (with the biases of all runs: the
    /// shares add up to it).
    pub chi2: f64,
    /// RMS roll-rate residual over all that was simulated (the whole run up
    /// to the measured rollover, when assessed) [rad/s].
    pub rms_roll_rate_whole_radps: f64,
    /// End of the compared window [s].
    pub window_end_s: f64,
    pub simulated_rolled_over: Option<bool>,
    pub measured_rolled_over: Option<bool>,
    /// Peak |roll| simulated and measured (video, or the integrated roll rate) [deg].
    pub peak_roll_sim_deg: f64,
    pub peak_roll_meas_deg: f64,
}

/// Everything the objective needs about a series, prepared once.
///
/// The objective compares each run from first soil contact until the measured
/// roll angle reaches the window angle (`window_roll_deg`, 25 deg by default):
/// the trip phase, in which the response depends smoothly on the soil. Beyond
/// it, near a rollover threshold, the response is governed by when (and
/// whether) the vehicle tips, which a change of 3 % in a soil parameter moves
/// by tenths of a second; there the rollover outcome is compared instead, as a
/// constraint on the calibration. The error figures of the report are over
/// the same window (and, for information, over the whole run).
#[derive(Clone)]
pub struct Problem<'a> {
    /// The series, its time stamps moved by `time_offsets_s` when those are
    /// not zero (then an owned, shifted copy).
    pub series: std::borrow::Cow<'a, Series>,
    /// Each series run's trigger offset [s] (trigger.rs): its time stamps
    /// are compared as t - offset.
    pub time_offsets_s: Vec<f64>,
    /// The IMU's mount angles (roll, pitch, yaw about the body axes [rad],
    /// mount.rs) taken out of the measured gyro and accelerometer vectors.
    pub mount_rad: [f64; 3],
    /// The vehicle as the series names it (a name rollmap knows, or a path).
    pub vehicle_ref: String,
    pub vehicle: VehicleFile,
    pub vp: VehicleParams<f64>,
    pub integ: Integration,
    pub sigma: [f64; 6],
    /// Noise level of the video roll angle [deg], when the series has it (a seventh channel).
    pub sigma_roll: Option<f64>,
    pub v_eps_mps: f64,
    pub window_roll_deg: f64,
    /// Runs compared, as indices into the series (all of them unless held out).
    pub runs: Vec<usize>,
    /// Samples compared per run (the window, possibly cut shorter by `windowed`).
    pub lens: Vec<usize>,
    /// Samples of the trip window per run.
    pub trip_lens: Vec<usize>,
    /// Samples of the whole run, up to the measured rollover (rows after the
    /// vehicle landed on its roof carry the impact, not the trip).
    pub all_lens: Vec<usize>,
}

/// The default window angle [deg].
pub const WINDOW_ROLL_DEG: f64 = 25.0;

/// Runs residual jobs through `run` longest first and returns their sums in
/// the jobs' order. A GPU steps a workgroup's invocations in lockstep until
/// the longest of them ends (lavapipe: a workgroup is 8 SIMD lanes), and a
/// population lists each candidate's runs in turn, so every workgroup would
/// hold a long run and cost as much as one (own-model 6-run series: windows
/// of 673 to 1500 samples). Sorted, a workgroup holds jobs of about one
/// length (the engine then deals the workgroups over the adapter's threads:
/// gpu.rs `dealt_order`).
fn in_length_order(
    jobs: Vec<ResidualJob>,
    run: impl FnOnce(Vec<ResidualJob>) -> anyhow::Result<Vec<ResidualSums>>,
) -> anyhow::Result<Vec<ResidualSums>> {
    let mut order: Vec<usize> = (0..jobs.len()).collect();
    order.sort_by_key(|&j| std::cmp::Reverse(jobs[j].samples));
    let mut slots: Vec<Option<ResidualJob>> = jobs.into_iter().map(Some).collect();
    let sorted: Vec<ResidualJob> = order.iter().map(|&j| slots[j].take().expect("each job once")).collect();
    let sums = run(sorted)?;
    anyhow::ensure!(sums.len() == order.len(), "residual kernel returned {} sums for {} jobs", sums.len(), order.len());
    let mut out: Vec<Option<ResidualSums>> = vec![None; order.len()];
    for (&j, s) in order.iter().zip(sums) {
        out[j] = Some(s);
    }
    Ok(out.into_iter().map(|s| s.expect("every job evaluated once")).collect())
}

impl<'a> Problem<'a> {
    pub fn new(series: &'a Series, vehicle: &VehicleFile, v_eps_mps: f64, window_roll_deg: f64) -> anyhow::Result<Self> {
        let mut vf = vehicle.clone();
        vf.sensor.position_m = series.spec.sensor.position_m;
        let vp = VehicleParams::<f64>::from_file(&vf);
        let integ = Integration::default();
        let trip_lens: Vec<usize> = series.runs.iter().map(|r| samples_until_roll(r, window_roll_deg)).collect();
        let all_lens: Vec<usize> = series.runs.iter().map(|r| samples_until_roll(r, integ.phi_roll_deg)).collect();
        Ok(Problem {
            series: std::borrow::Cow::Borrowed(series),
            time_offsets_s: vec![0.0; series.runs.len()],
            mount_rad: [0.0; 3],
            vehicle_ref: vehicle.name.clone(),
            vehicle: vf,
            vp,
            integ,
            sigma: noise_levels(series)?,
            sigma_roll: roll_noise_level(series),
            v_eps_mps,
            window_roll_deg,
            runs: (0..series.runs.len()).collect(),
            lens: trip_lens.clone(),
            trip_lens,
            all_lens,
        })
    }

    /// Where the vehicle came from (a name rollmap knows or a path), for the outputs.
    pub fn with_vehicle_ref(mut self, r: &str) -> Self {
        self.vehicle_ref = r.to_string();
        self
    }

    fn with(&self, runs: Vec<usize>, lens: Vec<usize>) -> Problem<'a> {
        Problem { runs, lens, ..self.clone() }
    }

    /// The same problem with each series run's time stamps compared as
    /// t - `offsets_s[i]` (a trigger offset; the offsets replace the current ones).
    pub fn with_time_offsets(&self, offsets_s: &[f64]) -> Problem<'a> {
        let mut p = self.with(self.runs.clone(), self.lens.clone());
        if offsets_s.iter().zip(&self.time_offsets_s).all(|(a, b)| a == b) {
            return p;
        }
        let mut series = self.series.clone().into_owned();
        for ((run, &new), &old) in series.runs.iter_mut().zip(offsets_s).zip(&self.time_offsets_s) {
            for t in run.t_s.iter_mut() {
                *t -= new - old;
            }
        }
        p.series = std::borrow::Cow::Owned(series);
        p.time_offsets_s = offsets_s.to_vec();
        p
    }

    /// The same problem with the measured gyro and accelerometer vectors
    /// turned back by the IMU mount angles `mount_rad` (roll, pitch, yaw; they
    /// replace the current ones). A sensor turned by R reads R^T v, so the
    /// body-frame vector is R times the reading; a sample with a component
    /// missing loses the other two of that sensor.
    pub fn with_mount(&self, mount_rad: [f64; 3]) -> Problem<'a> {
        let mut p = self.with(self.runs.clone(), self.lens.clone());
        if mount_rad == self.mount_rad {
            return p;
        }
        let rot = |a: [f64; 3]| nalgebra::Rotation3::from_euler_angles(a[0], a[1], a[2]);
        let turn = rot(mount_rad) * rot(self.mount_rad).inverse();
        let mut series = self.series.clone().into_owned();
        for run in series.runs.iter_mut() {
            for k in 0..run.t_s.len() {
                for s in [0, 3] {
                    let v = (run.channels[s][k], run.channels[s + 1][k], run.channels[s + 2][k]);
                    let w = match v {
                        (Some(x), Some(y), Some(z)) => Some(turn * nalgebra::Vector3::new(x, y, z)),
                        _ => None,
                    };
                    for j in 0..3 {
                        run.channels[s + j][k] = w.map(|w| w[j]);
                    }
                }
            }
        }
        p.series = std::borrow::Cow::Owned(series);
        p.mount_rad = mount_rad;
        p
    }

    /// The same problem compared only up to `t_s` of each run's window (all
    /// of it when `t_s` is infinite): a continuation in time for the search.
    pub fn windowed(&self, t_s: f64) -> Problem<'a> {
        let lens = (0..self.series.runs.len())
            .map(|i| {
                let r = &self.series.runs[i];
                r.t_s[..self.trip_lens[i]].iter().take_while(|&&t| t <= t_s).count().max(1)
            })
            .collect();
        self.with(self.runs.clone(), lens)
    }

    /// The same problem with series run `k` simulated at another sled speed
    /// (its measured signals unchanged): the speed-equivalent error of a
    /// run (model_error.rs).
    pub fn with_sled_speed(&self, k: usize, speed_mps: f64) -> Problem<'a> {
        let mut p = self.clone();
        p.series.to_mut().runs[k].entry.sled_speed_mps = speed_mps;
        p
    }

    /// The problem on a subset of the runs (cross-validation).
    pub fn subset(&self, runs: &[usize]) -> Problem<'a> {
        self.with(runs.to_vec(), self.lens.clone())
    }

    fn simulate_runs(&self, c: &Candidate, lens: &[usize], outcome: bool) -> Vec<Simulated> {
        let soil = SoilParams::<f64>::from_file(&c.soil(self.v_eps_mps));
        // The runs in parallel too: a lone Nelder-Mead walk, a line-search
        // trial or a fold's assessment then keeps both cores busy (rayon
        // nests, so a population spread over candidates loses nothing).
        self.runs.par_iter().map(|&i| simulate(&self.vp, &soil, &self.series.runs[i], lens[i], outcome, &self.integ)).collect()
    }

    /// The objective of a candidate simulated by the CPU reference in f32 (to
    /// tell a GPU/CPU difference apart as precision or logic).
    pub fn objective_f32(&self, c: &Candidate) -> f64 {
        let vp = VehicleParams::<f32>::from_file(&self.vehicle);
        let soil = SoilParams::<f32>::from_file(&c.soil(self.v_eps_mps));
        let sims: Vec<Simulated> =
            self.runs.iter().map(|&i| simulate(&vp, &soil, &self.series.runs[i], self.lens[i], false, &self.integ)).collect();
        self.fit_of(&sims).objective
    }

    /// Simulated signals over the compared window (no outcome).
    pub fn simulate_window(&self, c: &Candidate) -> Vec<Simulated> {
        self.simulate_runs(c, &self.lens, false)
    }

    /// Simulated signals over the whole of each compared run, with the outcome (for reports).
    pub fn simulate_all(&self, c: &Candidate) -> Vec<Simulated> {
        self.simulate_runs(c, &self.all_lens, true)
    }

    /// The objective of a candidate (window only, no outcome): what the search minimises.
    pub fn fit(&self, c: &Candidate) -> Fit {
        let sims = self.simulate_runs(c, &self.lens, false);
        self.fit_of(&sims)
    }

    /// The objective and every error figure of a candidate, with the outcome.
    pub fn assess(&self, c: &Candidate) -> Fit {
        let sims = self.simulate_all(c);
        self.fit_of(&sims)
    }

    /// Fit of simulated runs (in the order of `runs`): the objective and the
    /// biases over the compared window, the whole-run figures over what was simulated.
    pub fn fit_of(&self, sims: &[Simulated]) -> Fit {
        self.fit_of_with(sims, None)
    }

    /// Normalised residuals (measured - bias - simulated) / sigma of channel
    /// `c` of series run `i`, sample by sample over what was simulated (None
    /// where the measured sample is missing).
    pub fn normalised_residuals<'s>(
        &'s self,
        i: usize,
        sim: &'s Simulated,
        biases: &'s [f64; 6],
        c: usize,
    ) -> impl Iterator<Item = Option<f64>> + 's {
        let n = sim.channels.get(c).map_or(0, |v| v.len());
        self.series.runs[i].channels[c]
            .iter()
            .take(n)
            .enumerate()
            .map(move |(k, m)| m.map(|m| (m - biases[c] - sim.channels[c][k]) / self.sigma[c]))
    }

    /// The residual vector whose squared norm is the objective: every
    /// normalised IMU residual (the biases eliminated, as the objective does)
    /// and every normalised video roll residual of the compared window, in a
    /// fixed order (the measured samples decide it, not the simulation). None
    /// when the simulation diverged.
    pub fn residual_vector(&self, c: &Candidate) -> Option<Vec<f64>> {
        self.residual_vector_of(&self.simulate_window(c))
    }

    /// [`Problem::residual_vector`] of simulated runs (the compared window
    /// of each run, in the order of `runs`).
    pub fn residual_vector_of(&self, sims: &[Simulated]) -> Option<Vec<f64>> {
        let fit = self.fit_of(sims);
        if fit.diverged {
            return None;
        }
        let mut out = Vec::with_capacity(fit.samples);
        for (&i, sim) in self.runs.iter().zip(sims) {
            let n = self.lens[i].min(sim.channels[0].len());
            for ch in 0..6 {
                out.extend(self.normalised_residuals(i, sim, &fit.biases, ch).take(n).flatten());
            }
            if let (Some(sr), Some(meas)) = (self.sigma_roll, &self.series.runs[i].roll_deg) {
                out.extend(meas.iter().take(n).enumerate().filter_map(|(k, m)| m.map(|m| (m - sim.roll_deg[k]) / sr)));
            }
        }
        Some(out)
    }

    /// The objective of a candidate with the biases given (estimated on
    /// other runs: a held-out run's prediction must not fit its own biases).
    pub fn fit_with_biases(&self, c: &Candidate, biases: &[f64; 6]) -> Fit {
        let sims = self.simulate_runs(c, &self.lens, false);
        self.fit_of_with(&sims, Some(biases))
    }

    fn fit_of_with(&self, sims: &[Simulated], given_biases: Option<&[f64; 6]>) -> Fit {
        if sims.iter().any(|s| s.diverged) {
            return Fit { objective: f64::INFINITY, samples: 0, biases: [0.0; 6], runs: vec![], diverged: true };
        }
        let mut sum = [0.0f64; 6];
        let mut cnt = [0usize; 6];
        for (&i, sim) in self.runs.iter().zip(sims) {
            let run = &self.series.runs[i];
            let n = self.lens[i].min(sim.channels[0].len());
            for c in 0..6 {
                for (k, m) in run.channels[c].iter().take(n).enumerate() {
                    if let Some(m) = m {
                        sum[c] += m - sim.channels[c][k];
                        cnt[c] += 1;
                    }
                }
            }
        }
        let biases: [f64; 6] = match given_biases {
            Some(b) => *b,
            None => std::array::from_fn(|c| if cnt[c] > 0 { sum[c] / cnt[c] as f64 } else { 0.0 }),
        };
        // Every sample the objective sums: the IMU channels' and the video roll angle's.
        let mut roll_samples = 0usize;
        let mut objective = 0.0;
        let mut runs = vec![];
        let meas_roll: Vec<Vec<Option<f64>>> = self.runs.iter().map(|&i| measured_roll_deg(&self.series.runs[i])).collect();
        for ((&i, sim), mroll) in self.runs.iter().zip(sims).zip(&meas_roll) {
            let run = &self.series.runs[i];
            let n = self.lens[i].min(sim.channels[0].len());
            let rms_over = |c: usize, n: usize| {
                let (mut ss, mut nn) = (0.0, 0usize);
                for (k, m) in run.channels[c].iter().take(n).enumerate() {
                    if let Some(m) = m {
                        ss += (m - biases[c] - sim.channels[c][k]).powi(2);
                        nn += 1;
                    }
                }
                (ss, nn)
            };
            let mut chi2 = 0.0;
            for c in 0..6 {
                chi2 += rms_over(c, n).0 / (self.sigma[c] * self.sigma[c]);
            }
            if let (Some(sr), Some(meas)) = (self.sigma_roll, &run.roll_deg) {
                for (k, m) in meas.iter().take(n).enumerate() {
                    if let Some(m) = m {
                        let r = (m - sim.roll_deg[k]) / sr;
                        chi2 += r * r;
                        roll_samples += 1;
                    }
                }
            }
            objective += chi2;
            let rms = |c: usize, n: usize| {
                let (ss, nn) = rms_over(c, n);
                (ss / nn.max(1) as f64).sqrt()
            };
            let whole = sim.channels[0].len();
            runs.push(RunFit {
                id: run.entry.id.clone(),
                rms_roll_rate_radps: rms(0, n),
                rms_acc_y_mps2: rms(4, n),
                chi2,
                rms_roll_rate_whole_radps: rms(0, whole),
                window_end_s: run.t_s[n - 1],
                simulated_rolled_over: sim.rolled_over,
                measured_rolled_over: run.entry.rolled_over,
                peak_roll_sim_deg: sim.roll_deg.iter().fold(0.0, |a: f64, b| a.max(b.abs())),
                peak_roll_meas_deg: mroll.iter().take(whole).flatten().fold(0.0, |a: f64, b| a.max(b.abs())),
            });
        }
        Fit { objective, samples: cnt.iter().sum::<usize>() + roll_samples, biases, runs, diverged: false }
    }

    /// The measured samples of every run of the series as the residual kernel
    /// reads them (up to the end of its trip window; missing values as 0 with
    /// their bit clear in the mask).
    pub fn measured_samples(&self) -> Vec<Vec<GpuMeasuredSample>> {
        self.series
            .runs
            .iter()
            .zip(&self.trip_lens)
            .map(|(run, &n)| {
                (0..n)
                    .map(|k| {
                        let mut s = GpuMeasuredSample { t: run.t_s[k] as f32, ..GpuMeasuredSample::zeroed() };
                        for c in 0..6 {
                            if let Some(v) = run.channels[c][k] {
                                s.mask |= 1 << c;
                                if c < 3 {
                                    s.gyro[c] = v as f32;
                                } else {
                                    s.acc[c - 3] = v as f32;
                                }
                            }
                        }
                        if let (Some(_), Some(Some(r))) = (self.sigma_roll, run.roll_deg.as_ref().map(|r| r[k])) {
                            s.mask |= 1 << 6;
                            s.roll_deg = r as f32;
                        }
                        s
                    })
                    .collect()
            })
            .collect()
    }

    /// The objective of every candidate of a population: on the CPU reference
    /// (f64 whatever the CPU backend's precision, rayon over candidates) or by the residual kernel (f32, one
    /// instance per candidate and run, only the sums come back). Both solve
    /// the biases in closed form the same way; a diverged candidate scores infinity.
    pub fn objectives(&self, cands: &[Candidate], backend: &Backend) -> anyhow::Result<Vec<f64>> {
        Ok(self.objectives_by_run(cands, backend)?.iter().map(|r| r.iter().sum()).collect())
    }

    /// [`Problem::objectives`] per run (in the order of `runs`; each run's
    /// share with the biases of all runs, so that the shares add up to the
    /// objective): what leaving a run out takes away (held_out.rs).
    pub fn objectives_by_run(&self, cands: &[Candidate], backend: &Backend) -> anyhow::Result<Vec<Vec<f64>>> {
        let n_runs = self.runs.len();
        if !backend.is_gpu() {
            return Ok(cands
                .par_iter()
                .map(|c| {
                    let f = self.fit(c);
                    if f.diverged {
                        vec![f64::INFINITY; n_runs]
                    } else {
                        f.runs.iter().map(|r| r.chi2).collect()
                    }
                })
                .collect());
        }
        self.objectives_by_run_split(cands, backend, &vec![false; n_runs])
    }

    /// As [`Problem::objectives_by_run`] with the runs at the positions of
    /// `runs` where `on_cpu` is true simulated by the residual kernel's CPU
    /// mirror in f64 and the others by `gpu`: the runs whose f32 chi2 err
    /// too much for the posterior (posterior.rs `Precision`) leave the rest
    /// on the GPU. The biases are solved over all runs from both sets of sums.
    pub fn objectives_by_run_split(&self, cands: &[Candidate], gpu: &Backend, on_cpu: &[bool]) -> anyhow::Result<Vec<Vec<f64>>> {
        let n_runs = self.runs.len();
        let mut jobs = vec![];
        for c in cands {
            let soil = c.soil(self.v_eps_mps);
            for &i in &self.runs {
                let e = &self.series.runs[i].entry;
                jobs.push(ResidualJob {
                    instance: Instance::new(&soil, e.sled_speed_mps, e.yaw_deg.to_radians()),
                    run: i,
                    samples: self.lens[i],
                });
            }
        }
        let batch = |jobs: Vec<ResidualJob>| ResidualBatch {
            vehicle: self.vehicle.clone(),
            integ: self.integ,
            measured: self.measured_samples(),
            jobs,
        };
        let sums = if on_cpu.iter().any(|&c| c) {
            type Numbered = Vec<(usize, ResidualJob)>;
            let (cpu_jobs, gpu_jobs): (Numbered, Numbered) = jobs.into_iter().enumerate().partition(|(j, _)| on_cpu[j % n_runs.max(1)]);
            let (ci, cj): (Vec<usize>, Vec<ResidualJob>) = cpu_jobs.into_iter().unzip();
            let (gi, gj): (Vec<usize>, Vec<ResidualJob>) = gpu_jobs.into_iter().unzip();
            let (c, g) = rayon::join(
                || Backend::Cpu { f64: true }.run(&batch(cj)),
                || if gj.is_empty() { Ok(vec![]) } else { in_length_order(gj, |j| gpu.run(&batch(j))) },
            );
            let mut all: Vec<Option<ResidualSums>> = vec![None; ci.len() + gi.len()];
            for (i, r) in ci.into_iter().zip(c?).chain(gi.into_iter().zip(g?)) {
                all[i] = Some(r);
            }
            all.into_iter().map(|r| r.expect("every job evaluated once")).collect()
        } else {
            in_length_order(jobs, |j| gpu.run(&batch(j)))?
        };
        Ok(sums
            .chunks(self.runs.len().max(1))
            .map(|per_run| {
                if per_run.iter().any(|s| s.diverged) {
                    return vec![f64::INFINITY; n_runs];
                }
                let mut obj = vec![0.0; per_run.len()];
                for c in 0..6 {
                    let (s, n) = per_run.iter().fold((0.0, 0.0), |a, r| (a.0 + r.sum[c], a.1 + r.n[c]));
                    if n > 0.0 {
                        // Sums of squares about the closed-form bias b = s / n,
                        // run by run: q - 2 b s_r + n_r b^2 (they add up to q - s^2 / n).
                        let b = s / n;
                        for (o, r) in obj.iter_mut().zip(per_run) {
                            *o += (r.sq[c] - 2.0 * b * r.sum[c] + r.n[c] * b * b) / (self.sigma[c] * self.sigma[c]);
                        }
                    }
                }
                if let Some(sr) = self.sigma_roll {
                    for (o, r) in obj.iter_mut().zip(per_run) {
                        *o += r.roll_sq / (sr * sr);
                    }
                }
                obj
            })
            .collect())
    }

    /// Rollover outcomes that disagree with the measured ones (runs without a
    /// measured outcome, or simulations not run to the end, do not count).
    pub fn outcome_mismatches(fit: &Fit) -> usize {
        fit.runs.iter().filter(|r| matches!((r.measured_rolled_over, r.simulated_rolled_over), (Some(m), Some(s)) if m != s)).count()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn jobs_run_longest_first_and_come_back_in_their_order() {
        let soil = crate::io::soil::default_soil().unwrap();
        let lens = [680, 1500, 1402, 673, 707, 1500, 680, 766];
        let jobs: Vec<ResidualJob> =
            lens.iter().enumerate().map(|(i, &n)| ResidualJob { instance: Instance::new(&soil, 6.0, 0.0), run: i, samples: n }).collect();
        let seen = std::cell::RefCell::new(vec![]);
        // The "kernel": each job's sums carry its run index, so the order they come back in shows.
        let sums = in_length_order(jobs, |j| {
            *seen.borrow_mut() = j.iter().map(|j| j.samples).collect();
            Ok(j.iter().map(|j| ResidualSums { roll_n: j.run as f64, ..Default::default() }).collect())
        })
        .unwrap();
        assert_eq!(*seen.borrow(), vec![1500, 1500, 1402, 766, 707, 680, 680, 673]);
        assert_eq!(sums.iter().map(|s| s.roll_n as usize).collect::<Vec<_>>(), (0..lens.len()).collect::<Vec<_>>());
    }
}
