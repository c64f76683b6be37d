//! The calibration objective: simulated sensor signals at the measured time
//! stamps, residuals per channel and run, IMU biases eliminated in closed form
//! (the optimal constant bias of a channel is its mean residual over all runs
//! of the series), channels weighted by their noise level estimated from the
//! data itself.

use crate::data::soil::EffectsSpec;
use crate::data::{SoilFile, VehicleFile};
use crate::measured::series::{Run, Series};
use crate::physics::driver::Driver;
use crate::physics::full::{full_initial_state, full_observe, full_step};
use crate::physics::params::VehicleParams;
use crate::physics::soil::SoilParams;
use crate::scenario::Integration;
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

/// Noise standard deviation of each IMU channel, the median over runs.
pub fn noise_levels(series: &Series) -> [f64; 6] {
    std::array::from_fn(|c| {
        median(series.runs.iter().filter_map(|r| second_difference_sigma(&r.channels[c])).collect()).unwrap_or(1.0).max(1e-6)
    })
}

/// Noise level of the video roll angle [deg], same estimator; None without roll data.
pub fn roll_noise_level(series: &Series) -> Option<f64> {
    median(series.runs.iter().filter_map(|r| second_difference_sigma(r.roll_deg.as_ref()?)).collect()).map(|s| s.max(1e-3))
}

/// Simulated sensor signals of one run at its time stamps (the full model,
/// not stopped at rollover: the comparison runs to the last sample).
pub struct Simulated {
    /// [channel][sample]
    pub channels: [Vec<f64>; 6],
    pub roll_deg: Vec<f64>,
    pub rolled_over: bool,
    pub diverged: bool,
}

/// The last sample compared: until the measured roll angle (if given) reaches
/// the rollover angle, as rows after the vehicle landed on its roof carry
/// the impact, not the trip.
pub fn compared_len(run: &Run, phi_roll_deg: f64) -> usize {
    match &run.roll_deg {
        Some(r) => r.iter().position(|v| v.is_some_and(|x| x.abs() >= phi_roll_deg)).map(|k| k + 1).unwrap_or(r.len()),
        None => run.t_s.len(),
    }
}

pub fn simulate(vp: &VehicleParams<f64>, soil: &SoilParams<f64>, run: &Run, n: usize, full_n: usize, integ: &Integration) -> Simulated {
    let h = integ.dt_s;
    let mut st = full_initial_state(vp, run.entry.sled_speed_mps, run.entry.yaw_deg.to_radians());
    let mut out = Simulated { channels: Default::default(), roll_deg: vec![], rolled_over: false, diverged: false };
    let mut t = 0.0;
    let mut k = 0;
    let mut last = None;
    while k < n {
        // Advance until the sample time is within half a step.
        while t + 0.5 * h < run.t_s[k] {
            let r = full_step(vp, soil, &mut st, &Driver::none(), h);
            t += h;
            let o = full_observe(vp, &st, &r);
            if o.diverged {
                out.diverged = true;
                return out;
            }
            out.rolled_over |= o.phi.abs() >= integ.phi_roll_deg.to_radians();
            last = Some(o);
        }
        let o = last.unwrap_or_else(|| {
            let r = crate::physics::full::full_rates(vp, soil, &st, &Driver::none(), h);
            full_observe(vp, &st, &r)
        });
        let v = [o.gyro.x, o.gyro.y, o.gyro.z, o.acc.x, o.acc.y, o.acc.z];
        for (ch, x) in out.channels.iter_mut().zip(v) {
            ch.push(x);
        }
        out.roll_deg.push(o.phi.to_degrees());
        k += 1;
    }
    // The outcome: when the comparison ended at the measured rollover (or the
    // run's end), go on a little to see whether the simulation rolls over too.
    let t_stop = run.t_s[n - 1] + 0.3;
    while !out.rolled_over && t < t_stop && n == full_n {
        let r = full_step(vp, soil, &mut st, &Driver::none(), h);
        t += h;
        let o = full_observe(vp, &st, &r);
        if o.diverged {
            break;
        }
        out.rolled_over |= o.phi.abs() >= integ.phi_roll_deg.to_radians();
    }
    out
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
    pub simulated_rolled_over: bool,
    pub measured_rolled_over: Option<bool>,
    /// Peak |roll| simulated and measured (video) [deg].
    pub peak_roll_sim_deg: f64,
    pub peak_roll_meas_deg: Option<f64>,
}

/// Everything the objective needs about a series, prepared once.
pub struct Problem<'a> {
    pub series: &'a Series,
    pub vehicle: VehicleFile,
    pub vp: VehicleParams<f64>,
    pub integ: Integration,
    pub sigma: [f64; 6],
    /// Noise level of the video roll angle [deg], when the series has it (a seventh channel).
    pub sigma_roll: Option<f64>,
    pub v_eps_mps: f64,
    /// Samples compared per run (the window).
    pub lens: Vec<usize>,
    /// Samples of the whole comparison per run.
    pub full_lens: Vec<usize>,
}

impl<'a> Problem<'a> {
    pub fn new(series: &'a Series, vehicle: &VehicleFile, v_eps_mps: f64) -> Self {
        let mut vf = vehicle.clone();
        vf.sensor.position_m = series.spec.sensor.position_m;
        let vp = VehicleParams::<f64>::from_file(&vf);
        let integ = Integration::default();
        let lens: Vec<usize> = series.runs.iter().map(|r| compared_len(r, integ.phi_roll_deg)).collect();
        Problem {
            series,
            vehicle: vf,
            vp,
            integ,
            sigma: noise_levels(series),
            sigma_roll: roll_noise_level(series),
            v_eps_mps,
            full_lens: lens.clone(),
            lens,
        }
    }

    /// The same problem compared only up to `t_s` of each run (all of it when
    /// `t_s` is infinite): the early response depends smoothly on the soil,
    /// the late one, near a rollover threshold, does not.
    pub fn windowed(&self, t_s: f64) -> Problem<'a> {
        let lens = self
            .series
            .runs
            .iter()
            .zip(&self.full_lens)
            .map(|(r, &n)| r.t_s[..n].iter().take_while(|&&t| t <= t_s).count().max(1))
            .collect();
        Problem {
            series: self.series,
            vehicle: self.vehicle.clone(),
            vp: self.vp,
            integ: self.integ,
            sigma: self.sigma,
            sigma_roll: self.sigma_roll,
            v_eps_mps: self.v_eps_mps,
            lens,
            full_lens: self.full_lens.clone(),
        }
    }

    pub fn simulate_all(&self, c: &Candidate) -> Vec<Simulated> {
        let soil = SoilParams::<f64>::from_file(&c.soil(self.v_eps_mps));
        self.series
            .runs
            .iter()
            .zip(self.lens.iter().zip(&self.full_lens))
            .map(|(r, (&n, &f))| simulate(&self.vp, &soil, r, n, f, &self.integ))
            .collect()
    }

    /// Evaluates a candidate: bias-corrected weighted residuals of all runs.
    pub fn fit(&self, c: &Candidate) -> Fit {
        let sims = self.simulate_all(c);
        self.fit_of(&sims)
    }

    pub fn fit_of(&self, sims: &[Simulated]) -> Fit {
        if sims.iter().any(|s| s.diverged) {
            return Fit { objective: f64::INFINITY, samples: 0, biases: [0.0; 6], runs: vec![], diverged: true };
        }
        let mut sum = [0.0f64; 6];
        let mut cnt = [0usize; 6];
        for (run, sim) in self.series.runs.iter().zip(sims) {
            for c in 0..6 {
                for (k, m) in run.channels[c].iter().take(sim.channels[c].len()).enumerate() {
                    if let Some(m) = m {
                        sum[c] += m - sim.channels[c][k];
                        cnt[c] += 1;
                    }
                }
            }
        }
        let biases: [f64; 6] = std::array::from_fn(|c| if cnt[c] > 0 { sum[c] / cnt[c] as f64 } else { 0.0 });
        let mut objective = 0.0;
        let mut runs = vec![];
        for (run, sim) in self.series.runs.iter().zip(sims) {
            let mut ss = [0.0f64; 6];
            let mut nn = [0usize; 6];
            for c in 0..6 {
                for (k, m) in run.channels[c].iter().take(sim.channels[c].len()).enumerate() {
                    if let Some(m) = m {
                        let r = m - biases[c] - sim.channels[c][k];
                        ss[c] += r * r;
                        nn[c] += 1;
                    }
                }
                objective += ss[c] / (self.sigma[c] * self.sigma[c]);
            }
            if let (Some(sr), Some(meas)) = (self.sigma_roll, &run.roll_deg) {
                for (k, m) in meas.iter().take(sim.roll_deg.len()).enumerate() {
                    if let Some(m) = m {
                        let r = (m - sim.roll_deg[k]) / sr;
                        objective += r * r;
                    }
                }
            }
            let rms = |c: usize| (ss[c] / nn[c].max(1) as f64).sqrt();
            runs.push(RunFit {
                id: run.entry.id.clone(),
                rms_roll_rate_radps: rms(0),
                rms_acc_y_mps2: rms(4),
                simulated_rolled_over: sim.rolled_over,
                measured_rolled_over: run.entry.rolled_over,
                peak_roll_sim_deg: sim.roll_deg.iter().fold(0.0, |a: f64, b| a.max(b.abs())),
                peak_roll_meas_deg: run.roll_deg.as_ref().map(|r| r.iter().flatten().fold(0.0, |a: f64, b| a.max(b.abs()))),
            });
        }
        Fit { objective, samples: cnt.iter().sum(), biases, runs, diverged: false }
    }
}
