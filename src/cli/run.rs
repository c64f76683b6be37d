//! `rollmap run` and `rollmap critical`.

use anyhow::{bail, Context, Result};
use clap::Args;
use rollmap::data::{soil::default_soil, SoilFile, VehicleFile};
use rollmap::physics::params::VehicleParams;
use rollmap::physics::soil::SoilParams;
use rollmap::plot::{stacked_panels, Panel, Series};
use rollmap::real::Real;
use rollmap::scenario::{critical_speed, run as run_trip, Critical, Integration, ModelKind, Outcome, TraceRow};
use std::path::PathBuf;

/// What defines one cell: vehicle, soil, model, yaw and integration settings.
#[derive(Args, Clone, Debug)]
pub struct CellArgs {
    /// Vehicle model fidelity.
    #[arg(long, value_enum, default_value_t = ModelKind::Full)]
    pub model: ModelKind,
    /// Yaw orientation psi [deg]: 0 slides the vehicle straight to its right side, 90 straight forward.
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub yaw_deg: f64,
    /// Soil: `c_s=N/m,d_s=N s/m,mu_sn=-` (keys not given keep the default soil's values),
    /// `rigid`, a soil file, or a soil name in studies/soils/. Default: the paper's sand bed.
    #[arg(long)]
    pub soil: Option<String>,
    /// Vehicle: a name known to rollmap (`scaled-suv`) or a vehicle file.
    #[arg(long, default_value = "scaled-suv")]
    pub vehicle: String,
    /// Integration step [s].
    #[arg(long, default_value_t = Integration::default().dt_s)]
    pub dt_s: f64,
    /// End time of a run [s].
    #[arg(long, default_value_t = Integration::default().t_end_s)]
    pub t_end_s: f64,
    /// Roll angle that counts as rollover [deg].
    #[arg(long, default_value_t = Integration::default().phi_roll_deg)]
    pub phi_roll_deg: f64,
    /// Run the CPU reference in f32 instead of f64.
    #[arg(long)]
    pub f32: bool,
}

/// A sled speed, in km/h or m/s.
#[derive(Args, Clone, Debug)]
#[group(required = true, multiple = false)]
pub struct SpeedArgs {
    /// Sled speed [km/h].
    #[arg(long, allow_negative_numbers = true)]
    pub speed_kmh: Option<f64>,
    /// Sled speed [m/s].
    #[arg(long, allow_negative_numbers = true)]
    pub speed_mps: Option<f64>,
}

#[derive(Args, Debug)]
pub struct RunArgs {
    #[command(flatten)]
    pub cell: CellArgs,
    #[command(flatten)]
    pub speed: SpeedArgs,
    /// Write trace.csv (time, roll, IMU signals) and roll.png (roll angle and rate over time) here.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Print one JSON object instead of the summary.
    #[arg(long)]
    pub json: bool,
    /// Where to run: the CPU reference (f64, or f32 with --f32) or the GPU kernels (f32).
    #[arg(long, value_enum, default_value_t = crate::cli::gpu::BackendKind::Cpu)]
    pub backend: crate::cli::gpu::BackendKind,
}

#[derive(Args, Debug)]
pub struct CriticalArgs {
    #[command(flatten)]
    pub cell: CellArgs,
    /// Lowest sled speed searched [m/s].
    #[arg(long, default_value_t = 1.0)]
    pub from_mps: f64,
    /// Highest sled speed searched [m/s].
    #[arg(long, default_value_t = 10.0)]
    pub to_mps: f64,
    /// Speed resolution [m/s].
    #[arg(long, default_value_t = 0.01)]
    pub resolution_mps: f64,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// The loaded, validated inputs of a cell.
pub struct Cell {
    pub vehicle: VehicleFile,
    pub soil: SoilFile,
    pub integ: Integration,
}

impl CellArgs {
    pub fn load(&self) -> Result<Cell> {
        let vehicle = VehicleFile::load(&self.vehicle)?;
        for note in vehicle.tire_consistency_notes() {
            eprintln!("note: {note}");
        }
        let base = default_soil()?;
        let soil = match &self.soil {
            None => base,
            Some(spec) => SoilFile::parse_spec(spec, &base)?,
        };
        let integ = Integration { dt_s: self.dt_s, t_end_s: self.t_end_s, phi_roll_deg: self.phi_roll_deg, ..Default::default() };
        check("--dt-s", integ.dt_s > 0.0 && integ.dt_s <= 0.01, "must lie in (0, 0.01] s")?;
        check("--t-end-s", integ.t_end_s > 0.0 && integ.t_end_s <= 600.0, "must lie in (0, 600] s")?;
        check("--phi-roll-deg", integ.phi_roll_deg > 0.0 && integ.phi_roll_deg <= 180.0, "must lie in (0, 180] deg")?;
        check("--yaw-deg", self.yaw_deg.is_finite() && self.yaw_deg.abs() <= 180.0, "must lie in [-180, 180] deg")?;
        Ok(Cell { vehicle, soil, integ })
    }
}

fn check(opt: &str, ok: bool, what: &str) -> Result<()> {
    if !ok {
        bail!("{opt}: {what}");
    }
    Ok(())
}

impl SpeedArgs {
    pub fn mps(&self) -> Result<f64> {
        let v = match (self.speed_kmh, self.speed_mps) {
            (Some(k), _) => k / 3.6,
            (_, Some(m)) => m,
            _ => bail!("give --speed-kmh or --speed-mps"),
        };
        check("sled speed", v.is_finite() && (0.0..=50.0).contains(&v), "must lie in [0, 50] m/s")?;
        Ok(v)
    }
}

fn run_in<T: Real>(cell: &Cell, model: ModelKind, v: f64, yaw: f64, trace: bool) -> (Outcome, Vec<TraceRow>) {
    let vp = VehicleParams::<T>::from_file(&cell.vehicle);
    let sp = SoilParams::<T>::from_file(&cell.soil);
    run_trip(model, &vp, &sp, v, yaw, &cell.integ, trace)
}

pub fn run(a: RunArgs) -> Result<()> {
    let cell = a.cell.load()?;
    let v = a.speed.mps()?;
    let yaw = a.cell.yaw_deg.to_radians();
    let trace = a.out.is_some();
    let (o, rows) = if a.backend == crate::cli::gpu::BackendKind::Gpu {
        let gpu = crate::cli::gpu::open_gpu()?;
        let batch = rollmap::engine::Batch {
            model: a.cell.model,
            vehicle: cell.vehicle.clone(),
            integ: cell.integ,
            instances: vec![rollmap::engine::Instance::new(&cell.soil, v, yaw)],
            trace: if trace { vec![0] } else { vec![] },
        };
        let mut r = gpu.run(&batch, None)?;
        (r.outcomes[0], r.traces.pop().unwrap_or_default())
    } else if a.cell.f32 {
        run_in::<f32>(&cell, a.cell.model, v, yaw, trace)
    } else {
        run_in::<f64>(&cell, a.cell.model, v, yaw, trace)
    };
    if let Some(dir) = &a.out {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        rollmap::output::write_csv(&dir.join("trace.csv"), &rows)?;
        let title = format!(
            "{} model, {:.2} km/h, yaw {} deg, soil {}: {}",
            a.cell.model.name(),
            v * 3.6,
            a.cell.yaw_deg,
            soil_label(&cell.soil),
            if o.diverged {
                "DIVERGED"
            } else if o.rolled_over {
                "rollover"
            } else {
                "no rollover"
            }
        );
        plot_trace(&dir.join("roll.png"), &title, &rows, cell.integ.phi_roll_deg)?;
    }
    if a.json {
        let j = serde_json::json!({
            "model": a.cell.model.name(),
            "vehicle": cell.vehicle.name,
            "soil": soil_json(&cell.soil),
            "sled_speed_mps": v,
            "yaw_deg": a.cell.yaw_deg,
            "precision": if a.cell.f32 || a.backend == crate::cli::gpu::BackendKind::Gpu { "f32" } else { "f64" },
            "backend": format!("{:?}", a.backend).to_lowercase(),
            "rolled_over": o.rolled_over,
            "phi_max_deg": o.phi_max_deg,
            "t_phi_max_s": o.t_phi_max_s,
            "t_rollover_s": o.t_rollover_s,
            "peak_roll_rate_radps": o.peak_roll_rate_radps,
            "lateral_slide_m": o.lateral_slide_m,
            "final_speed_mps": o.final_speed_mps,
            "t_end_s": o.t_end_s,
            "end": o.end,
            "diverged": o.diverged,
        });
        println!("{j}");
    } else {
        println!("rollmap run: {} model, vehicle {}, soil {}", a.cell.model.name(), cell.vehicle.name, soil_label(&cell.soil));
        println!("  sled speed      {:.3} m/s ({:.1} km/h), yaw {} deg", v, v * 3.6, a.cell.yaw_deg);
        if o.diverged {
            println!("  DIVERGED at t = {:.4} s: the state left its physical bounds (no result)", o.t_end_s);
        } else {
            println!("  rolled over     {}", if o.rolled_over { "YES" } else { "no" });
            if let Some(t) = o.t_rollover_s {
                println!("  rollover at     {t:.3} s");
            }
            println!("  max roll angle  {:.1} deg at {:.3} s", o.phi_max_deg, o.t_phi_max_s);
            println!("  peak roll rate  {:.2} rad/s", o.peak_roll_rate_radps);
            println!("  lateral slide   {:.3} m; run ended at {:.3} s ({:?})", o.lateral_slide_m, o.t_end_s, o.end);
        }
        if let Some(dir) = &a.out {
            println!("  wrote {}/trace.csv and {}/roll.png", dir.display(), dir.display());
        }
    }
    if o.diverged {
        std::process::exit(3);
    }
    Ok(())
}

pub fn critical(a: CriticalArgs) -> Result<()> {
    let cell = a.cell.load()?;
    check("--from-mps", a.from_mps >= 0.0 && a.from_mps < a.to_mps, "must be >= 0 and below --to-mps")?;
    check("--resolution-mps", a.resolution_mps > 0.0, "must be > 0")?;
    let yaw = a.cell.yaw_deg.to_radians();
    let c = if a.cell.f32 {
        let vp = VehicleParams::<f32>::from_file(&cell.vehicle);
        critical_speed(a.cell.model, &vp, &SoilParams::from_file(&cell.soil), yaw, a.from_mps, a.to_mps, a.resolution_mps, &cell.integ)
    } else {
        let vp = VehicleParams::<f64>::from_file(&cell.vehicle);
        critical_speed(a.cell.model, &vp, &SoilParams::from_file(&cell.soil), yaw, a.from_mps, a.to_mps, a.resolution_mps, &cell.integ)
    };
    if a.json {
        let mut j = serde_json::to_value(c)?;
        j["model"] = a.cell.model.name().into();
        j["soil"] = soil_json(&cell.soil);
        j["yaw_deg"] = a.cell.yaw_deg.into();
        println!("{j}");
    } else {
        match c {
            Critical::Threshold { v_crit_mps } => {
                println!("critical sled speed: {:.3} m/s ({:.2} km/h), resolution {} m/s", v_crit_mps, v_crit_mps * 3.6, a.resolution_mps)
            }
            Critical::NoneInRange => println!("no rollover up to {} m/s", a.to_mps),
            Critical::RollsAtMin => println!("rolls over already at {} m/s", a.from_mps),
            Critical::Diverged { speed_mps } => println!("DIVERGED at {speed_mps} m/s (no result)"),
        }
    }
    Ok(())
}

pub fn soil_label(s: &SoilFile) -> String {
    if s.rigid {
        "rigid".into()
    } else {
        format!("c_S {} N/m, d_S {} N s/m, mu_SN {}", s.c_s_npm, s.d_s_nspm, s.mu_sn)
    }
}

fn soil_json(s: &SoilFile) -> serde_json::Value {
    serde_json::json!({"rigid": s.rigid, "c_s_npm": s.c_s_npm, "d_s_nspm": s.d_s_nspm, "mu_sn": s.mu_sn})
}

fn plot_trace(path: &std::path::Path, title: &str, rows: &[TraceRow], phi_roll_deg: f64) -> Result<()> {
    let pts = |f: fn(&TraceRow) -> f64| rows.iter().map(|r| (r.t_s, f(r))).collect::<Vec<_>>();
    let panels = [
        Panel {
            y_label: "roll angle [deg]".into(),
            series: vec![Series { name: "roll angle phi".into(), points: pts(|r| r.roll_deg) }],
            marks: vec![(phi_roll_deg, format!("rollover ({phi_roll_deg} deg)")), (0.0, String::new())],
            x_label: None,
        },
        Panel {
            y_label: "roll rate [rad/s]".into(),
            series: vec![Series { name: "roll rate (gyro x)".into(), points: pts(|r| r.gyro_x_radps) }],
            marks: vec![(0.0, String::new())],
            x_label: None,
        },
    ];
    rollmap::output::with_atomic_path(path, |p| stacked_panels(p, title, "time [s]", &panels))
}
