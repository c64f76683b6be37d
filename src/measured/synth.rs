//! Simulated series in the measured format: the full model's sensor signals
//! at the sample rate, with Gaussian sensor noise and a constant bias per
//! channel, so that anyone can make test data (`rollmap synth-series`).

use super::series::{RunEntry, SensorSpec, SeriesFile, CHANNELS};
use crate::io::{SoilFile, VehicleFile};
use crate::physics::params::VehicleParams;
use crate::physics::soil::SoilParams;
use crate::simulation::soil_trip::{run_soil_trip, Integration, ModelKind};
use anyhow::{ensure, Context, Result};
use rand::{Rng, SeedableRng};
use std::path::Path;

/// What to simulate and how to disturb it.
#[derive(Clone, Debug)]
pub struct SynthSpec {
    pub name: String,
    pub vehicle: VehicleFile,
    /// The vehicle as the series names it (`scaled-suv` or a path).
    pub vehicle_ref: String,
    pub soil: SoilFile,
    /// (id, sled speed [m/s], yaw [deg]).
    pub runs: Vec<(String, f64, f64)>,
    pub sample_rate_hz: f64,
    pub t_end_s: f64,
    pub sensor_position_m: [f64; 3],
    /// Standard deviations of the white noise.
    pub noise_gyro_radps: f64,
    pub noise_acc_mps2: f64,
    pub noise_roll_deg: f64,
    /// Biases are drawn uniformly from +-these, once per channel and series.
    pub bias_gyro_radps: f64,
    pub bias_acc_mps2: f64,
    pub seed: u64,
    /// How it was made (the command line), written into series.toml.
    pub comment: String,
    /// What real recordings do beyond white noise and a constant bias.
    pub realism: Realism,
}

/// Imperfections of real recordings (all off by default), for testing the
/// calibration against what it was not built for.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Realism {
    /// Coloured noise: the white noise passed through a first-order low-pass
    /// of this cut-off [Hz] (its standard deviation kept).
    pub noise_lowpass_hz: Option<f64>,
    /// Trigger offset: the recorded time is the true time plus this [s]
    /// (samples at a recorded time <= 0 are dropped).
    pub trigger_offset_s: f64,
    /// IMU mounted rotated from its nominal axes by (roll, pitch, yaw) [deg].
    pub imu_misalignment_deg: [f64; 3],
    /// Bias drift within a run: each channel's bias changes at a rate drawn
    /// uniformly within +- this (gyro [rad/s/s], acc [m/s^2/s]).
    pub bias_drift_gyro_radps2: f64,
    pub bias_drift_acc_mps3: f64,
    /// Integration step of the generator [s] (the calibration uses its own default).
    pub dt_s: Option<f64>,
    /// The generator's model fidelity (None: the full model, which the calibration assumes).
    pub generator_model: Option<ModelKind>,
}

fn gaussian(rng: &mut impl Rng) -> f64 {
    // Box-Muller.
    let u1: f64 = rng.random::<f64>().max(1e-300);
    let u2: f64 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

/// Writes series.toml and one CSV per run into `dir`. Returns the biases drawn (per channel).
pub fn write_series(spec: &SynthSpec, dir: &Path) -> Result<[f64; 6]> {
    ensure!(spec.sample_rate_hz > 0.0 && spec.sample_rate_hz <= 100_000.0, "--sample-rate-hz must lie in (0, 1e5]");
    let re = &spec.realism;
    let integ = Integration { dt_s: re.dt_s.unwrap_or(Integration::default().dt_s), ..Integration::default() };
    ensure!(integ.dt_s > 0.0 && integ.dt_s <= 0.01, "the generator's step must lie in (0, 0.01] s");
    let every = 1.0 / spec.sample_rate_hz / integ.dt_s;
    ensure!(
        (every - every.round()).abs() < 1e-9 && every.round() >= 1.0,
        "the sample interval must be a multiple of the integration step {} s",
        integ.dt_s
    );
    // The run goes on to its outcome (up to the cap); the record ends at t_end_s.
    let integ = Integration { t_end_s: spec.t_end_s.max(integ.t_end_s), trace_dt_s: 1.0 / spec.sample_rate_hz, ..integ };
    let mut vf = spec.vehicle.clone();
    vf.sensor.position_m = spec.sensor_position_m;
    let vp = VehicleParams::<f64>::from_file(&vf);
    let soil = SoilParams::<f64>::from_file(&spec.soil);
    let mut rng = rand::rngs::StdRng::seed_from_u64(spec.seed);
    let bias: [f64; 6] = std::array::from_fn(|c| {
        let b = if c < 3 { spec.bias_gyro_radps } else { spec.bias_acc_mps2 };
        (2.0 * rng.random::<f64>() - 1.0) * b
    });
    let drift: [f64; 6] = std::array::from_fn(|c| {
        let d = if c < 3 { re.bias_drift_gyro_radps2 } else { re.bias_drift_acc_mps3 };
        (2.0 * rng.random::<f64>() - 1.0) * d
    });
    // Sensor axes rotated by the misalignment: a vector v reads R^T v.
    let [r, p, y] = re.imu_misalignment_deg.map(f64::to_radians);
    let rot = nalgebra::Rotation3::from_euler_angles(r, p, y);
    let a_lp = re.noise_lowpass_hz.map(|f| (-2.0 * std::f64::consts::PI * f / spec.sample_rate_hz).exp());
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let mut entries = vec![];
    for (id, speed, yaw) in &spec.runs {
        let (o, rows) = run_soil_trip(re.generator_model.unwrap_or(ModelKind::Full), &vp, &soil, *speed, yaw.to_radians(), &integ, true);
        ensure!(!o.diverged, "run {id}: the simulation diverged");
        let mut w = csv::Writer::from_writer(vec![]);
        let mut header = vec!["t_s"];
        header.extend(CHANNELS);
        header.push("roll_deg");
        w.write_record(&header)?;
        let mut coloured = [0.0f64; 7];
        for (k, r) in rows.iter().enumerate() {
            let g = rot.inverse() * nalgebra::Vector3::new(r.gyro_x_radps, r.gyro_y_radps, r.gyro_z_radps);
            let acc = rot.inverse() * nalgebra::Vector3::new(r.acc_x_mps2, r.acc_y_mps2, r.acc_z_mps2);
            let clean = [g.x, g.y, g.z, acc.x, acc.y, acc.z];
            // White noise, or a stationary first-order low-pass of it with the same sd.
            let mut noise = |c: usize| match a_lp {
                None => gaussian(&mut rng),
                Some(a) => {
                    let e = gaussian(&mut rng);
                    coloured[c] = if k == 0 { e } else { a * coloured[c] + (1.0 - a * a).sqrt() * e };
                    coloured[c]
                }
            };
            let t_rec = r.t_s + re.trigger_offset_s;
            let mut rec = vec![format!("{:.6}", t_rec)];
            for (c, v) in clean.iter().enumerate() {
                let sd = if c < 3 { spec.noise_gyro_radps } else { spec.noise_acc_mps2 };
                rec.push(format!("{:.6}", v + bias[c] + drift[c] * r.t_s + sd * noise(c)));
            }
            rec.push(format!("{:.4}", r.roll_deg + spec.noise_roll_deg * noise(6)));
            if t_rec > 0.0 && r.t_s <= spec.t_end_s + 1e-9 {
                w.write_record(&rec)?;
            }
        }
        let file = format!("{id}.csv");
        crate::io::output::write_atomic(&dir.join(&file), &w.into_inner()?)?;
        entries.push(RunEntry {
            id: id.clone(),
            file,
            sled_speed_mps: *speed,
            yaw_deg: *yaw,
            rolled_over: o.decided().then_some(o.rolled_over),
        });
    }
    let series = SeriesFile {
        name: spec.name.clone(),
        vehicle: spec.vehicle_ref.clone(),
        sample_rate_hz: spec.sample_rate_hz,
        sensor: SensorSpec { position_m: spec.sensor_position_m },
        runs: entries,
    };
    let text = format!(
        "# SYNTHETIC series (not measured): {}\n# effects: {}\n# soil c_S {} N/m, d_S {} N s/m, mu_SN {}; noise gyro {} rad/s, acc {} m/s^2; biases up to {} rad/s, {} m/s^2; seed {}\n# recording: {:?}\n{}",
        spec.comment,
        spec.soil.effects.describe(),
        spec.soil.c_s_npm,
        spec.soil.d_s_nspm,
        spec.soil.mu_sn,
        spec.noise_gyro_radps,
        spec.noise_acc_mps2,
        spec.bias_gyro_radps,
        spec.bias_acc_mps2,
        spec.seed,
        spec.realism,
        toml::to_string(&series)?
    );
    crate::io::output::write_atomic(&dir.join("series.toml"), text.as_bytes())?;
    Ok(bias)
}
