//! `rollmap adapters`, `rollmap crosscheck`, `rollmap bench`: the GPU batch engine's commands.

use anyhow::{Context, Result};
use clap::{Args, ValueEnum};
use indicatif::{ProgressBar, ProgressStyle};
use rollmap::analysis::crosscheck::{crosscheck_model, sample_instances, ModelReport, Space};
use rollmap::engine::gpu::{describe, list_adapters, GpuEngine};
use rollmap::engine::{Backend, Progress};
use rollmap::io::{soil::default_soil, VehicleFile};
use rollmap::simulation::soil_trip::ModelKind;

/// Where batches run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum BackendKind {
    /// WGSL kernels (f32) on the best adapter: a real GPU, else the software one (lavapipe).
    Gpu,
    /// The CPU reference in f64, parallel over instances.
    Cpu,
}

/// Opens the backend a command names (`--backend`, and `--f32` for the CPU reference).
pub fn open_backend(kind: BackendKind, f32: bool) -> Result<Backend> {
    let k = match (kind, f32) {
        (BackendKind::Gpu, _) => rollmap::engine::BackendKind::Gpu,
        (BackendKind::Cpu, false) => rollmap::engine::BackendKind::Cpu,
        (BackendKind::Cpu, true) => rollmap::engine::BackendKind::CpuF32,
    };
    Backend::open(k).context("opening the GPU backend (no adapter? try `--backend cpu`)")
}

/// Opens the GPU backend.
pub fn open_gpu() -> Result<Backend> {
    open_backend(BackendKind::Gpu, false)
}

/// The models a command runs (`--model simplified|full|both`).
#[derive(Clone, Debug)]
pub struct Models(pub Vec<ModelKind>);

/// `--model`: one model, or `both`.
pub fn parse_models(s: &str) -> std::result::Result<Models, String> {
    if s == "both" {
        return Ok(Models(ModelKind::ALL.to_vec()));
    }
    Ok(Models(vec![s.parse::<ModelKind>().map_err(|e| format!("{e} or both"))?]))
}

/// `--model` of one model.
pub fn parse_model(s: &str) -> std::result::Result<ModelKind, String> {
    s.parse()
}

/// An indicatif bar fed by batch progress: instances finished, instance-steps/s, ETA.
pub fn progress_bar(total: usize, what: &str) -> ProgressBar {
    let bar = ProgressBar::new(total as u64);
    bar.set_style(
        ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} instances, {msg} ETA {eta}").unwrap().progress_chars("=> "),
    );
    bar.set_prefix(what.to_string());
    bar
}

pub fn feed(bar: &ProgressBar, p: Progress) {
    bar.set_position(p.finished as u64);
    bar.set_message(format!("{:.2e} instance-steps/s", p.instance_steps as f64 / p.elapsed_s.max(1e-9)));
}

#[derive(Args, Debug)]
pub struct AdaptersArgs {}

pub fn adapters(_: AdaptersArgs) -> Result<()> {
    let list = list_adapters();
    if list.is_empty() {
        println!("wgpu sees no adapter. Install Mesa's software Vulkan driver (bash scripts/setup-system.sh) or use --backend cpu.");
    }
    for (i, a) in list.iter().enumerate() {
        println!("{i}: {} driver {} {}", describe(a), a.driver, a.driver_info);
    }
    if !list.is_empty() {
        let g = GpuEngine::new()?;
        println!("chosen: {}", g.adapter_label());
    }
    Ok(())
}

#[derive(Args, Debug)]
pub struct CrosscheckArgs {
    /// Which model(s): simplified, full or both.
    #[arg(long, default_value = "both", value_parser = parse_models)]
    pub model: Models,
    /// Number of random instances over the parameter space (c_S 1e3-1e5 N/m, d_S 50-5000 N s/m,
    /// mu_SN 1e-3-1, sled speed 1-10 m/s, yaw 0-90 deg).
    #[arg(long, default_value_t = 500)]
    pub n: usize,
    /// Random seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Switch on one effect of the effects library in every instance (in turn), drawn at random.
    #[arg(long)]
    pub effects: bool,
    /// Relative speed margin [-] within which an instance counts as near its own threshold.
    #[arg(long, default_value_t = 0.02)]
    pub margin: f64,
    /// Vehicle: a name known to rollmap or a vehicle file.
    #[arg(long, default_value = "scaled-suv")]
    pub vehicle: String,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

pub fn crosscheck(a: CrosscheckArgs) -> Result<()> {
    anyhow::ensure!(a.n > 0 && a.n <= 1_000_000, "--n: must lie in [1, 1000000]");
    anyhow::ensure!(a.margin > 0.0 && a.margin < 0.5, "--margin: must lie in (0, 0.5)");
    let vehicle = VehicleFile::load(&a.vehicle)?;
    let gpu = open_gpu()?;
    let v_eps = default_soil()?.v_eps_mps;
    let mut instances = sample_instances(&Space::default(), a.n, a.seed, v_eps);
    if a.effects {
        instances = rollmap::analysis::crosscheck::with_random_effects(&instances, a.seed);
    }
    let mut reports: Vec<ModelReport> = vec![];
    for &model in &a.model.0 {
        let bar = ProgressBar::new_spinner();
        bar.set_message(format!(
            "cross-checking the {} model: {} instances on GPU, CPU f32, CPU f64 (x3 for the margin)",
            model.name(),
            a.n
        ));
        bar.enable_steady_tick(std::time::Duration::from_millis(200));
        let r = crosscheck_model(&gpu, &vehicle, model, &instances, a.margin, 4)?;
        bar.finish_and_clear();
        reports.push(r);
    }
    let steer = if a.model.0.contains(&ModelKind::Full) {
        Some(rollmap::analysis::crosscheck::crosscheck_step_steer(&gpu, &vehicle, a.n.clamp(4, 64), a.seed)?)
    } else {
        None
    };
    let adapter = gpu.name();
    let worst = reports.iter().map(|r| r.gpu_vs_cpu_f64.outcome_agreement).fold(1.0, f64::min);
    if a.json {
        let near: usize = reports.iter().map(|r| r.near_threshold).sum();
        let phi = reports.iter().map(|r| r.gpu_vs_cpu_f64.max_phi_max_err_deg).fold(0.0, f64::max);
        let j = serde_json::json!({
            "adapter": adapter,
            "n": a.n,
            "seed": a.seed,
            "effects": a.effects,
            "outcome_agreement": worst,
            "near_threshold": near,
            "max_phi_max_err_deg": phi,
            "space": Space::default(),
            "models": reports,
            "step_steer": steer,
        });
        println!("{}", serde_json::to_string_pretty(&j)?);
    } else {
        println!("cross-check on {adapter}, {} random instances (seed {}), near-threshold margin {}%", a.n, a.seed, a.margin * 100.0);
        for r in &reports {
            println!(
                "{} model: {} rolled over, {} near their threshold, diverged GPU {} / CPU {}",
                r.model, r.rolled_over, r.near_threshold, r.diverged_gpu, r.diverged_cpu
            );
            for (name, ag) in
                [("GPU vs CPU f64", &r.gpu_vs_cpu_f64), ("GPU vs CPU f32", &r.gpu_vs_cpu_f32), ("CPU f32 vs f64", &r.cpu_f32_vs_cpu_f64)]
            {
                println!(
                    "  {name}: outcome agreement {:.4} ({} disagree) outside the margin; near-threshold flips {}; max |d phi_max| {:.3} deg, max |d t_rollover| {:.4} s",
                    ag.outcome_agreement, ag.disagreements, ag.near_threshold_flips, ag.max_phi_max_err_deg, ag.max_t_rollover_err_s
                );
            }
            let t = &r.trace;
            println!(
                "  traces GPU vs CPU f32 ({} instances, {} samples, first 0.5 s): roll {:.4} deg (tol {}), gyro x {:.4} rad/s (tol {}), acc y {:.4} m/s^2 (tol {}): {}",
                t.instances.len(), t.samples, t.max_roll_err_deg, t.tol_roll_deg, t.max_gyro_x_err_radps, t.tol_gyro_x_radps, t.max_acc_y_err_mps2, t.tol_acc_y_mps2,
                if t.passed { "pass" } else { "FAIL" }
            );
            let pr = &r.precision;
            println!(
                "  f32 precision, the paper's runs against CPU f64 up to {} deg ({} samples): max |d gyro x| GPU {:.2e} rad/s ({} {:.1e}: {}), CPU f32 {:.2e} (ratio {:.2})",
                rollmap::analysis::crosscheck::PRECISION_ROLL_DEG,
                pr.samples,
                pr.gpu_vs_f64_max_gyro_x_radps,
                if pr.within_bound { "within" } else { "BEYOND" },
                pr.bound_radps,
                if pr.within_bound { "the compensated sums hold" } else { "the shader compiler may have folded the compensated sums" },
                pr.cpu_f32_vs_f64_max_gyro_x_radps,
                pr.ratio
            );
        }
        if let Some(s) = &steer {
            println!(
                "step steer (full model, dry pavement), {} maneuvers, GPU vs CPU f32: outcome agreement {:.4}, max |d yaw rate_ss| {:.2e} rad/s, max |d a_y,ss| {:.2e} m/s^2",
                s.n, s.outcome_agreement, s.max_yaw_rate_ss_err_radps, s.max_ay_ss_err_mps2
            );
        }
    }
    Ok(())
}

#[derive(Args, Debug)]
pub struct BenchArgs {
    /// Batch sizes.
    #[arg(long, value_delimiter = ',', default_value = "1000,10000,100000")]
    pub sizes: Vec<usize>,
    /// Simulated time per instance [s] (the benchmark measures steps, not whole runs).
    #[arg(long, default_value_t = 0.25)]
    pub t_end_s: f64,
    /// Which model(s): simplified, full or both.
    #[arg(long, default_value = "both", value_parser = parse_models)]
    pub model: Models,
    /// Skip the CPU path at sizes above this (it is the slow one).
    #[arg(long, default_value_t = 100_000)]
    pub cpu_max: usize,
    /// Time each measurement this many times, going round every model and
    /// path in turn, and keep the fastest (the least disturbed by whatever
    /// else the machine runs).
    #[arg(long, default_value_t = 3)]
    pub repeat: usize,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
    /// Benchmark the calibration's residual kernel on this measured series
    /// instead (on the series' own vehicle): populations of --sizes
    /// candidate soils, GPU vs CPU reference (f64).
    #[arg(long)]
    pub series: Option<std::path::PathBuf>,
    /// Benchmark the sensing kernel against the soil-trip kernel on the soil
    /// trips of this sensing study (the same trips, side by side, best of --repeat).
    #[arg(long)]
    pub sensing: Option<std::path::PathBuf>,
    /// With --sensing: at most this many of the study's soil trips, evenly
    /// spread over its ensemble (every k-th); all of them when not given.
    #[arg(long)]
    pub trips: Option<usize>,
    /// Vehicle of the soil-trip benchmark: a name known to rollmap or a vehicle file.
    #[arg(long, default_value = "scaled-suv")]
    pub vehicle: String,
}

/// `bench --series`: the residual kernel on the series' own vehicle.
fn bench_residual(a: &BenchArgs, dir: &std::path::Path) -> Result<()> {
    let s = rollmap::measured::series::Series::load(dir)?;
    let g = open_gpu()?;
    let r = rollmap::calibrate::bench::residual_bench(&g, &s, &a.sizes, a.cpu_max)?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&r)?);
        return Ok(());
    }
    for x in &r.results {
        println!(
            "residual {:30} n={:6}: {:.1} candidates/s = {:.3e} instance-steps/s ({:.2} s; {} finite)",
            x.backend, x.n, x.candidates_per_s, x.instance_steps_per_s, x.elapsed_s, x.finite
        );
    }
    for (n, ratio) in &r.ratios {
        println!("residual n={n:6}: GPU/CPU ratio {ratio:.2}");
    }
    println!(
        "series `{}` ({} runs, vehicle {}, {:.0} steps per candidate); adapter {}",
        r.series, r.runs, r.vehicle, r.steps_per_candidate, r.adapter
    );
    Ok(())
}

pub fn bench(a: BenchArgs) -> Result<()> {
    if let Some(dir) = &a.series {
        return bench_residual(&a, dir);
    }
    if let Some(file) = &a.sensing {
        let study = rollmap::sensing::spec::SensingStudy::load(file)?;
        let gpu = open_gpu()?;
        let r = rollmap::sensing::bench::sensing_bench(&study, &gpu, a.repeat, a.trips)?;
        if a.json {
            println!("{}", serde_json::to_string_pretty(&r)?);
            return Ok(());
        }
        println!(
            "sensing kernel   {} soil trips x {} settings: {:.3e} instance-steps/s\nsoil-trip kernel the same trips:           {:.3e} instance-steps/s\nratio sensing / soil trip: {:.2} ({:.3e} instance-steps each, best of {}, {})",
            r.soil_trips,
            r.settings,
            r.sensing_instance_steps_per_s,
            r.soil_trip_instance_steps_per_s,
            r.ratio,
            r.instance_steps as f64,
            a.repeat.max(1),
            r.backend
        );
        return Ok(());
    }
    let vehicle = VehicleFile::load(&a.vehicle)?;
    let gpu = open_gpu()?;
    let spec = rollmap::analysis::bench::BenchSpec {
        sizes: a.sizes.clone(),
        models: a.model.0.clone(),
        t_end_s: a.t_end_s,
        cpu_max: a.cpu_max,
        repeat: a.repeat,
    };
    let bar = std::sync::Mutex::new((String::new(), ProgressBar::hidden()));
    let r = rollmap::analysis::bench::soil_trip_bench(&gpu, &vehicle, &spec, &|label, p| {
        let mut b = bar.lock().unwrap();
        if b.0 != label {
            b.1.finish_and_clear();
            *b = (label.to_string(), progress_bar(p.total, label));
        }
        feed(&b.1, p);
    })?;
    bar.lock().unwrap().1.finish_and_clear();
    if a.json {
        println!("{}", serde_json::to_string_pretty(&r)?);
        return Ok(());
    }
    for x in &r.results {
        println!(
            "{:10} {:4} n={:7}: {:.3e} instance-steps/s ({:.2} s, {})",
            x.model, x.backend, x.n, x.instance_steps_per_s, x.elapsed_s, x.backend_detail
        );
    }
    for x in &r.ratios {
        println!("{:10} n={:7}: GPU/CPU ratio {:.2}", x.model, x.n, x.gpu_over_cpu);
    }
    for x in &r.cost_ratios {
        println!("cost per instance-step, full/simplified {} n={:7}: {:.2}", x.backend, x.n, x.full_over_simplified_cost);
    }
    println!(
        "adapter {}; vehicle {}; device memory per instance {} bytes (parameters, state, outcome)",
        r.adapter, r.vehicle, r.bytes_per_instance
    );
    Ok(())
}
