//! `rollmap synth-series` and `rollmap series`.

use anyhow::{Context, Result};
use clap::Args;
use rollmap::io::{soil::default_soil, SoilFile, VehicleFile};
use rollmap::measured::series::Series;
use rollmap::measured::synth::{write_series, SynthSpec};
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct SynthArgs {
    /// Output folder of the series (series.toml + one CSV per run).
    #[arg(long)]
    pub out: PathBuf,
    /// Series name.
    #[arg(long, default_value = "synthetic")]
    pub name: String,
    /// Vehicle: a name known to rollmap or a vehicle file.
    #[arg(long, default_value = "scaled-suv")]
    pub vehicle: String,
    /// Soil of the bed (as `rollmap run --soil`); default: the paper's sand bed.
    #[arg(long)]
    pub soil: Option<String>,
    /// Sled speeds of the runs [km/h], comma separated.
    #[arg(long, value_delimiter = ',', default_value = "24,20")]
    pub speeds_kmh: Vec<f64>,
    /// Yaw orientations [deg], comma separated: one run per speed and yaw.
    #[arg(long, value_delimiter = ',', default_value = "0", allow_negative_numbers = true)]
    pub yaw_deg: Vec<f64>,
    /// Sensor noise (standard deviations): gyro [rad/s], acc [m/s^2], roll [deg].
    #[arg(long, default_value = "gyro=0.02,acc=0.15,roll=0.5")]
    pub noise: String,
    /// Largest per-channel bias (drawn uniformly within +-): gyro [rad/s], acc [m/s^2].
    #[arg(long, default_value = "gyro=0.01,acc=0.1")]
    pub bias: String,
    /// Sample rate [Hz].
    #[arg(long, default_value_t = 1000.0)]
    pub sample_rate_hz: f64,
    /// Length of each run [s].
    #[arg(long, default_value_t = 1.5)]
    pub t_end_s: f64,
    /// IMU position relative to the CoG, chassis frame [m]: x,y,z.
    #[arg(long, value_delimiter = ',', default_value = "0,0,0.05", allow_negative_numbers = true)]
    pub sensor_position_m: Vec<f64>,
    /// Random seed of noise and biases.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Coloured sensor noise: low-pass the white noise at this cut-off [Hz] (sd kept).
    #[arg(long)]
    pub noise_lowpass_hz: Option<f64>,
    /// Trigger offset: recorded time = true time + this [s].
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub trigger_offset_s: f64,
    /// IMU mounted rotated from its nominal axes: roll,pitch,yaw [deg].
    #[arg(long, value_delimiter = ',', default_value = "0,0,0", allow_negative_numbers = true)]
    pub imu_misalignment_deg: Vec<f64>,
    /// Bias drift within a run: largest rate per channel (uniform within +-), gyro [rad/s/s], acc [m/s^2/s].
    #[arg(long, default_value = "gyro=0,acc=0")]
    pub bias_drift: String,
    /// Integration step of the generator [s] (default: the engine's).
    #[arg(long)]
    pub dt_s: Option<f64>,
    /// The generator's model fidelity (the calibration assumes `full`).
    #[arg(long, default_value = "full", value_parser = crate::cli::gpu::parse_model)]
    pub generator_model: rollmap::simulation::soil_trip::ModelKind,
    #[arg(long, long_help = format!("Switch on an effect the baseline lacks, NAME:param=value,... (repeatable): {}", rollmap::physics::effects::effect_forms()))]
    pub effect: Vec<String>,
}

fn pairs(opt: &str, spec: &str, keys: &[&str]) -> Result<Vec<f64>> {
    let mut out = vec![0.0; keys.len()];
    for kv in spec.split(',').filter(|s| !s.trim().is_empty()) {
        let (k, v) = kv.split_once('=').with_context(|| format!("{opt}: `{kv}` is not key=value"))?;
        let i = keys
            .iter()
            .position(|x| *x == k.trim())
            .with_context(|| format!("{opt}: unknown key `{}` (known: {})", k.trim(), keys.join(", ")))?;
        let v: f64 = v.trim().parse().with_context(|| format!("{opt}: `{}` is not a number", v.trim()))?;
        anyhow::ensure!(v.is_finite() && v >= 0.0, "{opt}: {k} must be >= 0");
        out[i] = v;
    }
    Ok(out)
}

pub fn synth(a: SynthArgs) -> Result<()> {
    let vehicle = VehicleFile::load(&a.vehicle)?;
    let mut soil = match &a.soil {
        None => default_soil()?,
        Some(s) => SoilFile::parse_spec(s, &default_soil()?)?,
    };
    for e in &a.effect {
        soil.effects.apply(e).map_err(|m| anyhow::anyhow!("--effect {e}: {m}"))?;
    }
    let noise = pairs("--noise", &a.noise, &["gyro", "acc", "roll"])?;
    let bias = pairs("--bias", &a.bias, &["gyro", "acc"])?;
    anyhow::ensure!(a.sensor_position_m.len() == 3, "--sensor-position-m: give x,y,z");
    anyhow::ensure!(
        !a.speeds_kmh.is_empty() && a.speeds_kmh.iter().all(|v| v.is_finite() && *v >= 0.0 && *v <= 180.0),
        "--speeds-kmh: each in [0, 180]"
    );
    anyhow::ensure!(a.t_end_s > 0.0 && a.t_end_s <= 60.0, "--t-end-s: must lie in (0, 60]");
    anyhow::ensure!(!a.yaw_deg.is_empty() && a.yaw_deg.iter().all(|y| y.is_finite() && y.abs() <= 90.0), "--yaw-deg: each in [-90, 90]");
    let runs = a.yaw_deg.iter().flat_map(|&y| a.speeds_kmh.iter().map(move |v| (format!("v{v}-psi{y}"), v / 3.6, y))).collect();
    let comment = format!("synthetic: made by `rollmap {}`", std::env::args().skip(1).collect::<Vec<_>>().join(" "));
    let spec = SynthSpec {
        name: a.name.clone(),
        vehicle_ref: a.vehicle.clone(),
        vehicle,
        soil,
        runs,
        sample_rate_hz: a.sample_rate_hz,
        t_end_s: a.t_end_s,
        sensor_position_m: [a.sensor_position_m[0], a.sensor_position_m[1], a.sensor_position_m[2]],
        noise_gyro_radps: noise[0],
        noise_acc_mps2: noise[1],
        noise_roll_deg: noise[2],
        bias_gyro_radps: bias[0],
        bias_acc_mps2: bias[1],
        seed: a.seed,
        comment,
        realism: {
            anyhow::ensure!(a.imu_misalignment_deg.len() == 3, "--imu-misalignment-deg: give roll,pitch,yaw");
            anyhow::ensure!(a.noise_lowpass_hz.is_none_or(|f| f > 0.0 && f.is_finite()), "--noise-lowpass-hz must be > 0");
            anyhow::ensure!(a.trigger_offset_s.abs() <= 0.5, "--trigger-offset-s must lie in [-0.5, 0.5] s");
            let drift = pairs("--bias-drift", &a.bias_drift, &["gyro", "acc"])?;
            rollmap::measured::synth::Realism {
                noise_lowpass_hz: a.noise_lowpass_hz,
                trigger_offset_s: a.trigger_offset_s,
                imu_misalignment_deg: [a.imu_misalignment_deg[0], a.imu_misalignment_deg[1], a.imu_misalignment_deg[2]],
                bias_drift_gyro_radps2: drift[0],
                bias_drift_acc_mps3: drift[1],
                dt_s: a.dt_s,
                generator_model: (a.generator_model != rollmap::simulation::soil_trip::ModelKind::Full).then_some(a.generator_model),
            }
        },
    };
    let b = write_series(&spec, &a.out)?;
    println!(
        "wrote synthetic series `{}` to {} ({} runs{})",
        a.name,
        a.out.display(),
        spec.runs.len(),
        if spec.soil.effects.is_off() { String::new() } else { format!(", effects {}", spec.soil.effects.describe()) }
    );
    println!("  biases drawn: gyro {:.4} {:.4} {:.4} rad/s, acc {:.3} {:.3} {:.3} m/s^2", b[0], b[1], b[2], b[3], b[4], b[5]);
    Ok(())
}

#[derive(Args, Debug)]
pub struct SeriesArgs {
    /// A measured series folder (series.toml + run CSVs).
    pub dir: PathBuf,
}

pub fn series(a: SeriesArgs) -> Result<()> {
    let s = Series::load(&a.dir)?;
    println!(
        "series `{}`: vehicle {}, {} runs, nominal {} Hz, IMU at {:?} m",
        s.spec.name,
        s.spec.vehicle,
        s.runs.len(),
        s.spec.sample_rate_hz,
        s.spec.sensor.position_m
    );
    for r in &s.runs {
        let span = (r.t_s.first().unwrap(), r.t_s.last().unwrap());
        println!(
            "  {}: {} samples, t {:.3} .. {:.3} s, sled {:.3} m/s, yaw {} deg, rolled over: {}",
            r.entry.id,
            r.t_s.len(),
            span.0,
            span.1,
            r.entry.sled_speed_mps,
            r.entry.yaw_deg,
            r.entry.rolled_over.map(|b| b.to_string()).unwrap_or_else(|| "not given".into())
        );
    }
    if s.defects.is_empty() {
        println!("no defects");
    }
    for d in &s.defects {
        println!("  defect: {d}");
    }
    Ok(())
}

#[derive(Args, Debug)]
pub struct CalibrateArgs {
    /// A measured series folder.
    pub dir: PathBuf,
    /// Output folder for report.md, report.json and the pictures.
    #[arg(long)]
    pub out: PathBuf,
    /// Only these effect candidates (comma separated; default: the whole effects library).
    #[arg(long, value_delimiter = ',', long_help = format!("Only these effect candidates (comma separated; default: the whole library: {})", rollmap::physics::effects::effect_names()))]
    pub effects: Vec<String>,
    /// Candidates of the global stage (the library's default, which the tests validate).
    #[arg(long, default_value_t = rollmap::calibrate::space::Budget::default().global)]
    pub global: usize,
    /// Rounds of the local refinement.
    #[arg(long, default_value_t = rollmap::calibrate::space::Budget::default().rounds)]
    pub rounds: usize,
    /// Walkers of the posterior's ensemble sampler.
    #[arg(long, default_value_t = rollmap::calibrate::space::Budget::default().walkers)]
    pub walkers: usize,
    /// Steps of the ensemble sampler (half of them burn-in; 0: no posterior, Gauss-Newton sigmas only).
    #[arg(long, default_value_t = rollmap::calibrate::space::Budget::default().mcmc_steps)]
    pub mcmc_steps: usize,
    /// Where the search's populations are evaluated: the GPU residual kernel or the CPU reference.
    #[arg(long, value_enum, default_value_t = super::gpu::BackendKind::Gpu)]
    pub backend: super::gpu::BackendKind,
    /// Window angle [deg]: each run is compared until its measured roll angle reaches it (the trip phase).
    #[arg(long, default_value_t = rollmap::calibrate::objective::WINDOW_ROLL_DEG)]
    pub window_roll_deg: f64,
    /// Random seed of the search.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Print report.json.
    #[arg(long)]
    pub json: bool,
}

pub fn calibrate(a: CalibrateArgs) -> Result<()> {
    use rollmap::calibrate::{close_the_loop, objective::Problem, report, space::Budget};
    let t0 = std::time::Instant::now();
    let s = Series::load(&a.dir)?;
    for d in &s.defects {
        eprintln!("series defect: {d}");
    }
    let vehicle_ref = s.vehicle_ref();
    let vehicle = s.vehicle()?;
    anyhow::ensure!(a.window_roll_deg > 0.0 && a.window_roll_deg <= 90.0, "--window-roll-deg must lie in (0, 90]");
    let problem = Problem::new(&s, &vehicle, default_soil()?.v_eps_mps, a.window_roll_deg)?.with_vehicle_ref(&vehicle_ref);
    let budget =
        Budget { global: a.global.max(16), rounds: a.rounds.max(1), walkers: a.walkers, mcmc_steps: a.mcmc_steps, ..Budget::default() };
    let ev = super::gpu::open_backend(a.backend, false)?;
    let bar = indicatif::ProgressBar::new(1);
    bar.set_style(
        indicatif::ProgressStyle::with_template("calibrating [{bar:20}] {pos}/{len} {msg} ({elapsed})").unwrap().progress_chars("=> "),
    );
    let t_bar = std::time::Instant::now();
    // When stderr is a log file (no bar drawn), each stage still says itself.
    let log = !std::io::IsTerminal::is_terminal(&std::io::stderr());
    let last = std::cell::RefCell::new(String::new());
    let o = close_the_loop(&problem, &budget, a.seed, &a.effects, &ev, &|s| {
        if log && *last.borrow() != s.family {
            eprintln!("calibrate: {} ({} model evaluations, {:.0} s)", s.family, s.evaluations, t_bar.elapsed().as_secs_f64());
            *last.borrow_mut() = s.family.to_string();
        }
        bar.set_length(s.total as u64);
        bar.set_position(s.done as u64);
        let rate = s.evaluations as f64 / t_bar.elapsed().as_secs_f64().max(1e-9);
        bar.set_message(format!("{}; {} model evaluations, {rate:.0}/s", s.family, s.evaluations));
    })?;
    bar.finish_and_clear();
    let j = report::write(&a.out, &problem, &o, t0.elapsed().as_secs_f64())?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&j)?);
    } else {
        println!("calibrated `{}` in {:.1} s; wrote {}/report.md, report.json", s.spec.name, t0.elapsed().as_secs_f64(), a.out.display());
        println!("  chosen effect: {}", j["chosen_effect"].as_str().unwrap_or("none (the baseline explains the data)"));
        println!(
            "  RMS roll-rate error: baseline {:.4} rad/s -> final {:.4} rad/s",
            j["baseline"]["rms_roll_rate_radps"].as_f64().unwrap_or(f64::NAN),
            j["final"]["rms_roll_rate_radps"].as_f64().unwrap_or(f64::NAN)
        );
    }
    Ok(())
}

#[derive(Args, Debug)]
pub struct PredictArgs {
    /// A calibration folder (`rollmap calibrate --out`): report.json, soil.toml, posterior.csv.
    pub dir: PathBuf,
    /// Sled speeds [km/h], comma separated.
    #[arg(long, value_delimiter = ',', conflicts_with_all = ["from_kmh", "to_kmh", "step_kmh"])]
    pub speeds_kmh: Vec<f64>,
    /// Lowest sled speed of a range [km/h].
    #[arg(long, requires_all = ["to_kmh", "step_kmh"])]
    pub from_kmh: Option<f64>,
    /// Highest sled speed of a range [km/h].
    #[arg(long)]
    pub to_kmh: Option<f64>,
    /// Step of the range [km/h].
    #[arg(long)]
    pub step_kmh: Option<f64>,
    /// Yaw orientations [deg], comma separated.
    #[arg(long, value_delimiter = ',', default_value = "0", allow_negative_numbers = true)]
    pub yaw_deg: Vec<f64>,
    /// Write predict.csv and predict.png here.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Print one JSON object: {"cells": [...], "v_crit": [...]}.
    #[arg(long)]
    pub json: bool,
    /// Posterior samples used (evenly thinned from posterior.csv).
    #[arg(long, default_value_t = 100)]
    pub samples: usize,
    /// Where the batch runs.
    #[arg(long, value_enum, default_value_t = super::gpu::BackendKind::Gpu)]
    pub backend: super::gpu::BackendKind,
}

pub fn predict(a: PredictArgs) -> Result<()> {
    use rollmap::calibrate::predict;
    let speeds: Vec<f64> = match (a.from_kmh, a.to_kmh, a.step_kmh) {
        (Some(lo), Some(hi), Some(step)) => {
            anyhow::ensure!(step > 0.0 && hi >= lo && lo >= 0.0, "--from-kmh/--to-kmh/--step-kmh: need 0 <= from <= to and step > 0");
            let n = ((hi - lo) / step + 1e-9).floor() as usize;
            (0..=n).map(|k| ((lo + k as f64 * step) * 1e6).round() / 1e6).collect()
        }
        _ => a.speeds_kmh.clone(),
    };
    anyhow::ensure!(!speeds.is_empty(), "give --speeds-kmh LIST or --from-kmh A --to-kmh B --step-kmh S");
    anyhow::ensure!(speeds.iter().all(|v| v.is_finite() && (0.0..=180.0).contains(v)), "sled speeds must lie in [0, 180] km/h");
    anyhow::ensure!(speeds.windows(2).all(|w| w[0] < w[1]), "sled speeds must increase");
    anyhow::ensure!(a.yaw_deg.iter().all(|y| y.is_finite() && y.abs() <= 180.0), "--yaw-deg: each in [-180, 180]");
    anyhow::ensure!(a.yaw_deg.windows(2).all(|w| w[0] < w[1]), "--yaw-deg must increase");
    anyhow::ensure!(a.samples > 0, "--samples must be > 0");
    let c = predict::load(&a.dir, a.samples)?;
    if !c.adequate {
        eprintln!("warning: the calibration says its model is not adequate for the series; predictions inherit that:");
        for r in &c.adequacy_reasons {
            eprintln!("  - {r}");
        }
    }
    if c.samples.is_empty() {
        eprintln!("note: {} has no posterior.csv: P(rollover) is that of the point estimate alone", a.dir.display());
    }
    let backend = super::gpu::open_backend(a.backend, false)?;
    let n = (c.samples.len() + 1) * speeds.len() * a.yaw_deg.len();
    let bar = super::gpu::progress_bar(n, "predict");
    let p = predict::predict(&c, &speeds, &a.yaw_deg, &backend, Some(&|q| super::gpu::feed(&bar, q)))?;
    bar.finish_and_clear();
    if let Some(dir) = &a.out {
        predict::write(dir, &c, &p, &speeds, &a.yaw_deg)?;
    }
    if a.json {
        println!("{}", serde_json::to_string_pretty(&p)?);
        return Ok(());
    }
    let (lo, hi) = (speeds[0], speeds[speeds.len() - 1]);
    println!(
        "prediction from the calibration of `{}`: {} posterior samples x {} conditions on {} ({:.1} s, {:.2e} instance-steps/s)",
        c.series,
        c.samples.len(),
        speeds.len() * a.yaw_deg.len(),
        p.backend,
        p.elapsed_s,
        p.instance_steps as f64 / p.elapsed_s.max(1e-9)
    );
    match (p.model_error_sd_kmh, p.model_error_dof) {
        (Some(sd), Some(dof)) => println!(
            "  model error carried: +-{sd:.2} km/h on the critical speed at a measured yaw ({dof} degrees of freedom), growing away from the measured yaws (report.md \"Fit for prediction\")"
        ),
        _ => println!("  no model error in this calibration (made by an older rollmap?): the intervals are the posterior's alone"),
    }
    for v in &p.v_crit {
        // A null quantile lies outside the grid: below it where most samples roll at the lowest speed.
        let below = v.below_grid > 0.5;
        let kmh = |x: Option<f64>| {
            x.map(|x| format!("{x:.1}")).unwrap_or_else(|| if below { format!("< {lo:.1}") } else { format!("> {hi:.1}") })
        };
        let bounds = match v.measured_bounds_kmh {
            [None, None] => String::new(),
            [l, u] => format!(
                "; measured runs bound it to ({}, {}]{}",
                l.map_or("-inf".into(), |x| format!("{x:.1}")),
                u.map_or("inf".into(), |x| format!("{x:.1}")),
                if v.outcomes_consistent { "" } else { " (CONTRADICTED by the model: not applied)" }
            ),
        };
        println!(
            "  yaw {:5.1} deg: critical sled speed median {} km/h, 90 % interval [{}, {}] km/h (model error +-{:.2}; posterior alone [{}, {}], point estimate {}){bounds}",
            v.yaw_deg,
            kmh(v.median_kmh),
            kmh(v.p05_kmh),
            kmh(v.p95_kmh),
            v.model_error_sd_kmh.unwrap_or(0.0),
            kmh(v.posterior_p05_kmh),
            kmh(v.posterior_p95_kmh),
            kmh(v.at_estimate_kmh)
        );
        if v.no_threshold > 0 {
            println!("    {} posterior samples gave no threshold (undecided, diverged or not monotone) and are left out", v.no_threshold);
        }
    }
    if let Some(dir) = &a.out {
        println!("  wrote {}/predict.csv and predict.png", dir.display());
    }
    Ok(())
}
