//! `rollmap run` and `rollmap critical`.

use crate::cli::gpu::{open_backend, BackendKind};
use anyhow::{bail, Context, Result};
use clap::Args;
use rollmap::engine::{Batch, Instance, SteerBatch};
use rollmap::io::{soil::default_soil, SoilFile, VehicleFile};
use rollmap::simulation::soil_trip::{Critical, Integration, ModelKind};
use std::path::PathBuf;

/// What defines one cell: vehicle, soil, model, yaw and integration settings.
#[derive(Args, Clone, Debug)]
pub struct CellArgs {
    /// Vehicle model fidelity.
    #[arg(long, default_value = "full", value_parser = crate::cli::gpu::parse_model)]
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
    /// End time of a run [s] (default: the soil trip's cap of the engine's
    /// integration settings; a step steer's own length).
    #[arg(long)]
    pub t_end_s: Option<f64>,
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
    /// Maneuver: the flying-floor soil trip, or a step steer on dry pavement (full model).
    #[arg(long, value_enum, default_value_t = ManeuverKind::SoilTrip)]
    pub maneuver: ManeuverKind,
    /// Step steer: steering (servo) input after the smoothed step [deg]; positive turns left.
    #[arg(long, default_value_t = 25.0, allow_negative_numbers = true)]
    pub steer_deg: f64,
    /// Step steer: start of the smoothed step [s].
    #[arg(long, default_value_t = 1.0)]
    pub steer_start_s: f64,
    /// Step steer: duration of the smoothed step [s].
    #[arg(long, default_value_t = 0.2)]
    pub steer_ramp_s: f64,
    /// Where to run: the CPU reference (f64, or f32 with --f32) or the GPU kernels (f32).
    #[arg(long, value_enum, default_value_t = BackendKind::Cpu)]
    pub backend: BackendKind,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum ManeuverKind {
    /// Slide sideways off the sled into the sand bed (docs/scenario.md).
    SoilTrip,
    /// Smoothed steering step at constant speed on dry pavement (paper section 5.1).
    StepSteer,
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
    /// Where the runs of the bisection go: the CPU reference (f64, or f32 with --f32) or the GPU kernels (f32).
    #[arg(long, value_enum, default_value_t = BackendKind::Cpu)]
    pub backend: BackendKind,
}

/// The loaded, validated inputs of a cell.
pub struct CellInputs {
    pub vehicle: VehicleFile,
    pub soil: SoilFile,
    pub integ: Integration,
}

impl CellArgs {
    pub fn load(&self) -> Result<CellInputs> {
        let vehicle = VehicleFile::load(&self.vehicle)?;
        for note in vehicle.tire_consistency_notes() {
            eprintln!("note: {note}");
        }
        let base = default_soil()?;
        let soil = match &self.soil {
            None => base,
            Some(spec) => SoilFile::parse_spec(spec, &base)?,
        };
        let d = Integration::default();
        let integ = Integration { dt_s: self.dt_s, t_end_s: self.t_end_s.unwrap_or(d.t_end_s), phi_roll_deg: self.phi_roll_deg, ..d };
        check("--dt-s", integ.dt_s > 0.0 && integ.dt_s <= 0.01, "must lie in (0, 0.01] s")?;
        check("--t-end-s", integ.t_end_s > 0.0 && integ.t_end_s <= 600.0, "must lie in (0, 600] s")?;
        check("--phi-roll-deg", integ.phi_roll_deg > 0.0 && integ.phi_roll_deg <= 180.0, "must lie in (0, 180] deg")?;
        check("--yaw-deg", self.yaw_deg.is_finite() && self.yaw_deg.abs() <= 180.0, "must lie in [-180, 180] deg")?;
        Ok(CellInputs { vehicle, soil, integ })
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

pub fn run_command(a: RunArgs) -> Result<()> {
    if a.maneuver == ManeuverKind::StepSteer {
        return run_step_steer_cli(a);
    }
    let cell = a.cell.load()?;
    let v = a.speed.mps()?;
    let yaw = a.cell.yaw_deg.to_radians();
    let trace = a.out.is_some();
    let backend = open_backend(a.backend, a.cell.f32)?;
    let batch = Batch {
        model: a.cell.model,
        vehicle: cell.vehicle.clone(),
        integ: cell.integ,
        instances: vec![Instance::new(&cell.soil, v, yaw)],
        trace: if trace { vec![0] } else { vec![] },
    };
    let mut r = backend.soil_trips(&batch, None)?;
    let (o, rows) = (r.outcomes[0], r.traces.pop().unwrap_or_default());
    if let Some(dir) = &a.out {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        rollmap::io::output::write_csv(&dir.join("trace.csv"), &rows)?;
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
        rollmap::io::trace::plot_soil_trip(&dir.join("roll.png"), &title, &rows, cell.integ.phi_roll_deg)?;
    }
    if a.json {
        let j = serde_json::json!({
            "model": a.cell.model.name(),
            "vehicle": cell.vehicle.name,
            "soil": soil_json(&cell.soil),
            "sled_speed_mps": v,
            "yaw_deg": a.cell.yaw_deg,
            "precision": if a.cell.f32 || a.backend == BackendKind::Gpu { "f32" } else { "f64" },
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
    let backend = open_backend(a.backend, a.cell.f32)?;
    let c = backend.critical_speed(a.cell.model, &cell.vehicle, &cell.soil, yaw, a.from_mps, a.to_mps, a.resolution_mps, &cell.integ)?;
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
            Critical::Undecided { speed_mps } => {
                println!(
                    "UNDECIDED at {speed_mps} m/s: still moving at the cap of {} s (no result; raise integration.t_end_s)",
                    cell.integ.t_end_s
                )
            }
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

fn run_step_steer_cli(a: RunArgs) -> Result<()> {
    use rollmap::simulation::step_steer::StepSteer;
    if a.cell.model != ModelKind::Full {
        bail!("--maneuver step-steer needs --model full (the roll-plane model has no yaw motion)");
    }
    let cell = a.cell.load()?;
    let v = a.speed.mps()?;
    let mut integ = cell.integ;
    let m = StepSteer {
        speed_mps: v,
        steer_deg: a.steer_deg,
        steer_start_s: a.steer_start_s,
        steer_ramp_s: a.steer_ramp_s,
        ..StepSteer::new(v, a.steer_deg)
    };
    let m = StepSteer { t_end_s: a.cell.t_end_s.unwrap_or(m.t_end_s), ..m };
    m.validate().map_err(|e| anyhow::anyhow!("step steer: {e}"))?;
    integ.t_end_s = m.t_end_s;
    let trace = a.out.is_some();
    let backend = open_backend(a.backend, a.cell.f32)?;
    let r = backend.run(&SteerBatch { vehicle: cell.vehicle.clone(), integ, maneuvers: vec![m], trace })?;
    let (o, rows) = (r.outcomes[0], r.traces.into_iter().next().unwrap_or_default());
    let kin = v * o.wheel_steer_rad / cell.vehicle.geometry.wheel_base_m;
    if let Some(dir) = &a.out {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        rollmap::io::output::write_csv(&dir.join("trace.csv"), &rows)?;
        let title = format!("step steer {} deg at {:.2} m/s (front wheels {:.1} deg)", a.steer_deg, v, o.wheel_steer_rad.to_degrees());
        rollmap::io::trace::plot_step_steer(&dir.join("steer.png"), &title, &rows, o.yaw_rate_ss_radps, kin, o.ay_ss_mps2)?;
    }
    if a.json {
        let mut j = serde_json::to_value(o)?;
        j["maneuver"] = "step_steer".into();
        j["speed_mps"] = v.into();
        j["steer_deg"] = a.steer_deg.into();
        j["kinematic_yaw_rate_radps"] = kin.into();
        j["backend"] = format!("{:?}", a.backend).to_lowercase().into();
        println!("{j}");
    } else {
        println!("rollmap run: step steer, full model, vehicle {}, dry pavement", cell.vehicle.name);
        println!("  speed {:.3} m/s, steering input {} deg -> front wheels {:.2} deg", v, a.steer_deg, o.wheel_steer_rad.to_degrees());
        if o.diverged {
            println!("  DIVERGED (no result)");
        } else {
            println!("  steady-state yaw rate       {:.4} rad/s (kinematic v delta / l: {kin:.4})", o.yaw_rate_ss_radps);
            println!(
                "  steady-state lateral acc.   {:.3} m/s^2 (sensor), {:.3} m/s^2 (CoG, horizontal)",
                o.ay_ss_mps2, o.ay_ground_ss_mps2
            );
            println!(
                "  max sideslip {:.1} deg, max roll {:.1} deg; spun out: {}; rolled over: {}",
                o.max_sideslip_deg, o.phi_max_deg, o.spun_out, o.rolled_over
            );
        }
        if let Some(dir) = &a.out {
            println!("  wrote {}/trace.csv and {}/steer.png", dir.display(), dir.display());
        }
    }
    Ok(())
}

#[derive(Args, Debug)]
pub struct SteadyArgs {
    /// The steady-state study file (see studies/step-steer.toml).
    pub file: PathBuf,
    /// Output folder for steady_state.csv and steady_state.png.
    #[arg(long)]
    pub out: PathBuf,
    /// Where the maneuvers run.
    #[arg(long, value_enum, default_value_t = BackendKind::Cpu)]
    pub backend: BackendKind,
    /// Print the rows as JSON.
    #[arg(long)]
    pub json: bool,
}

pub fn steady_state(a: SteadyArgs) -> Result<()> {
    use rollmap::study::steady_state::{plot_steady_state, steady_rows, SteadyStateFile};
    let f = SteadyStateFile::load(&a.file)?;
    let vehicle = VehicleFile::load(&f.vehicle)?;
    let maneuvers = f.maneuvers();
    let integ = Integration { t_end_s: f.maneuver.t_end_s, ..Default::default() };
    let t0 = std::time::Instant::now();
    let backend = open_backend(a.backend, false)?;
    let outcomes = backend.run(&SteerBatch { vehicle: vehicle.clone(), integ, maneuvers: maneuvers.clone(), trace: false })?.outcomes;
    let rows = steady_rows(&maneuvers, &outcomes, vehicle.geometry.wheel_base_m);
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    rollmap::io::output::write_csv(&a.out.join("steady_state.csv"), &rows)?;
    let title = format!("{}: steady state against speed ({})", f.name, vehicle.name);
    rollmap::io::output::with_atomic_path(&a.out.join("steady_state.png"), |p| plot_steady_state(p, &title, &rows))?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&rows)?);
    } else {
        println!(
            "{} maneuvers in {:.1} s; wrote {}/steady_state.csv and steady_state.png",
            rows.len(),
            t0.elapsed().as_secs_f64(),
            a.out.display()
        );
        for r in &rows {
            println!(
                "  {:5.2} m/s, input {:6.1} deg: yaw rate {:7.4} rad/s (kinematic {:7.4}), a_y {:6.3} m/s^2{}{}",
                r.speed_mps,
                r.steer_deg,
                r.yaw_rate_ss_radps,
                r.kinematic_yaw_rate_radps,
                r.ay_ss_mps2,
                if r.spun_out { ", SPUN OUT" } else { "" },
                if r.rolled_over { ", ROLLED OVER" } else { "" }
            );
        }
    }
    Ok(())
}
