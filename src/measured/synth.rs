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
    let integ = Integration::default();
    let every = 1.0 / spec.sample_rate_hz / integ.dt_s;
    ensure!(
        (every - every.round()).abs() < 1e-9 && every.round() >= 1.0,
        "the sample interval must be a multiple of the integration step {} s",
        integ.dt_s
    );
    let integ = Integration { t_end_s: spec.t_end_s, trace_dt_s: 1.0 / spec.sample_rate_hz, ..integ };
    let mut vf = spec.vehicle.clone();
    vf.sensor.position_m = spec.sensor_position_m;
    let vp = VehicleParams::<f64>::from_file(&vf);
    let soil = SoilParams::<f64>::from_file(&spec.soil);
    let mut rng = rand::rngs::StdRng::seed_from_u64(spec.seed);
    let bias: [f64; 6] = std::array::from_fn(|c| {
        let b = if c < 3 { spec.bias_gyro_radps } else { spec.bias_acc_mps2 };
        (2.0 * rng.random::<f64>() - 1.0) * b
    });
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let mut entries = vec![];
    for (id, speed, yaw) in &spec.runs {
        let (o, rows) = run_soil_trip(ModelKind::Full, &vp, &soil, *speed, yaw.to_radians(), &integ, true);
        ensure!(!o.diverged, "run {id}: the simulation diverged");
        let mut w = csv::Writer::from_writer(vec![]);
        let mut header = vec!["t_s"];
        header.extend(CHANNELS);
        header.push("roll_deg");
        w.write_record(&header)?;
        for r in &rows {
            let clean = [r.gyro_x_radps, r.gyro_y_radps, r.gyro_z_radps, r.acc_x_mps2, r.acc_y_mps2, r.acc_z_mps2];
            let mut rec = vec![format!("{:.6}", r.t_s)];
            for (c, v) in clean.iter().enumerate() {
                let sd = if c < 3 { spec.noise_gyro_radps } else { spec.noise_acc_mps2 };
                rec.push(format!("{:.6}", v + bias[c] + sd * gaussian(&mut rng)));
            }
            rec.push(format!("{:.4}", r.roll_deg + spec.noise_roll_deg * gaussian(&mut rng)));
            w.write_record(&rec)?;
        }
        let file = format!("{id}.csv");
        crate::io::output::write_atomic(&dir.join(&file), &w.into_inner()?)?;
        entries.push(RunEntry { id: id.clone(), file, sled_speed_mps: *speed, yaw_deg: *yaw, rolled_over: Some(o.rolled_over) });
    }
    let series = SeriesFile {
        name: spec.name.clone(),
        vehicle: spec.vehicle_ref.clone(),
        sample_rate_hz: spec.sample_rate_hz,
        sensor: SensorSpec { position_m: spec.sensor_position_m },
        runs: entries,
    };
    let text = format!(
        "# SYNTHETIC series (not measured): {}\n# effects: {}\n# soil c_S {} N/m, d_S {} N s/m, mu_SN {}; noise gyro {} rad/s, acc {} m/s^2; biases up to {} rad/s, {} m/s^2; seed {}\n{}",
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
        toml::to_string(&series)?
    );
    crate::io::output::write_atomic(&dir.join("series.toml"), text.as_bytes())?;
    Ok(bias)
}
