//! `rollmap sensing`: a sensing study (detectors over an ensemble), the merge
//! of its shards, or a tuned detector on a measured series.

use super::gpu::{open_backend, BackendKind};
use anyhow::{bail, Context, Result};
use clap::Args;
use rollmap::measured::series::Series;
use rollmap::sensing::detector::Detector;
use rollmap::sensing::outputs::{write_events, write_outputs};
use rollmap::sensing::run::{merge_shards, run_sensing_study};
use rollmap::sensing::series::{detect_on_series, SeriesUnit};
use rollmap::sensing::spec::SensingStudy;
use rollmap::study::search::Shard;
use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};

#[derive(Args, Debug)]
pub struct SensingArgs {
    /// The sensing-study file (see studies/sensing-paper.toml).
    pub file: Option<PathBuf>,
    /// Output folder (default: the file's `out`, else out/NAME). Rerunning the same command resumes from its checkpoint.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Where the ensemble runs: GPU kernels (f32) or the CPU reference (f64).
    #[arg(long, value_enum, default_value_t = BackendKind::Gpu)]
    pub backend: BackendKind,
    /// Run only the i-th of N disjoint parts of the ensemble (its events and checkpoint); combine with --merge.
    #[arg(long)]
    pub shard: Option<String>,
    /// Merge these complete shard folders of FILE into --out and evaluate.
    #[arg(long, num_args = 1..)]
    pub merge: Vec<PathBuf>,
    /// A measured series folder to run a tuned detector on (with --detector).
    #[arg(long)]
    pub series: Option<PathBuf>,
    /// The detector file for --series (e.g. OUT/detector-phase-plane.toml).
    #[arg(long)]
    pub detector: Option<PathBuf>,
    /// --series: the unit's estimate of the gyro-x bias [rad/s].
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub bias_radps: f64,
    /// --series: the deployment deadline, |roll| reaching this [deg].
    #[arg(long, default_value_t = 40.0)]
    pub deadline_deg: f64,
    /// --series: time constant of the unit's rate filter [s].
    #[arg(long, default_value_t = 0.01)]
    pub rate_filter_tau_s: f64,
    /// Print the result as JSON.
    #[arg(long)]
    pub json: bool,
    /// Testing aid: stop (as if killed) after this many batches; rerun to resume.
    #[arg(long, hide = true)]
    pub stop_after_batches: Option<usize>,
}

pub fn sensing(a: SensingArgs) -> Result<()> {
    if let Some(dir) = &a.series {
        return on_series(&a, dir);
    }
    let file = a.file.as_ref().context("give a sensing-study file, or --series DIR --detector FILE")?;
    let study = SensingStudy::load(file)?;
    let dir =
        a.out.clone().or_else(|| study.spec.out.clone().map(PathBuf::from)).unwrap_or_else(|| PathBuf::from("out").join(&study.spec.name));
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    if !a.merge.is_empty() {
        let cp = merge_shards(&study, &a.merge)?;
        let s = write_outputs(&dir, &study, &cp)?;
        return print_summary(&s, &dir, a.json);
    }
    let shard = match &a.shard {
        Some(s) => Shard::parse(s)?,
        None => Shard::whole(),
    };
    let backend = open_backend(a.backend, false)?;
    let total = rollmap::sensing::run::shard_members(&study, shard).len();
    let bar = super::gpu::progress_bar(total, &format!("sensing {}", study.spec.name));
    let base = AtomicUsize::new(0);
    let inner = |p: rollmap::engine::Progress| {
        bar.set_position((base.load(Ordering::Relaxed) + p.finished) as u64);
        bar.set_message(format!("{:.2e} instance-steps/s", p.instance_steps as f64 / p.elapsed_s.max(1e-9)));
    };
    let mut batches = 0usize;
    let stop = a.stop_after_batches;
    let mut after = |done: usize| {
        base.store(done, Ordering::Relaxed);
        bar.set_position(done as u64);
        batches += 1;
        stop.is_none_or(|s| batches < s)
    };
    let info = run_sensing_study(&study, &backend, shard, &dir, rollmap::sensing::run::BATCH, Some(&inner), &mut after)
        .with_context(|| format!("sensing study {}", file.display()))?;
    bar.finish_and_clear();
    if info.stopped {
        eprintln!("stopped after {batches} batches; rerun the same command to resume from {}/checkpoint.json", dir.display());
        std::process::exit(130);
    }
    if info.resumed > 0 {
        eprintln!("resumed {} of {} instances from {}/checkpoint.json", info.resumed, info.checkpoint.total, dir.display());
    }
    if shard.n > 1 {
        write_events(&dir, &study, &info.checkpoint.events)?;
        println!(
            "wrote shard {}/{} to {} ({} instances): merge all shards with `rollmap sensing {} --out DIR --merge SHARD_DIRS...`",
            shard.i,
            shard.n,
            dir.display(),
            info.checkpoint.events.len(),
            file.display()
        );
        return Ok(());
    }
    let s = write_outputs(&dir, &study, &info.checkpoint)?;
    print_summary(&s, &dir, a.json)
}

fn print_summary(s: &rollmap::sensing::outputs::SensingSummary, dir: &std::path::Path, json: bool) -> Result<()> {
    if json {
        println!("{}", serde_json::to_string_pretty(s)?);
        return Ok(());
    }
    println!("wrote {}/events.csv, summary.md, report.json, roc.png, margin.png, lead.png and detector-NAME.toml", dir.display());
    println!(
        "  {} instances ({} rollovers, {} misuse, {} undecided, {} diverged); {:.3e} instance-steps in {:.1} s = {:.3e} instance-steps/s on {}",
        s.instances,
        s.labels.rollovers,
        s.labels.misuse_soil_trips + s.labels.misuse_road,
        s.labels.undecided,
        s.labels.diverged,
        s.instance_steps as f64,
        s.elapsed_s,
        s.instance_steps as f64 / s.elapsed_s.max(1e-9),
        s.backend
    );
    println!(
        "  tuned on the tuning part ({} instances), scored on the evaluation part ({} instances), rates with 95 % intervals:",
        s.tuning_events, s.evaluation_events
    );
    for r in &s.detectors {
        let t = &r.settings[r.tuned];
        println!(
            "  {:<18} tuned {}{}: in time {}, misuse {}{}, margin median {} ms",
            r.name,
            t.setting,
            if r.at_edge.is_some() { " (AT THE SWEEP'S EDGE)" } else { "" },
            rollmap::sensing::outputs::rate_ci(t.in_time, t.rollovers),
            rollmap::sensing::outputs::rate_ci(t.misuse_fires, t.misuse_runs),
            if r.clean { "" } else { " (no clean setting)" },
            t.margin_quantile_s(0.5).map(|m| format!("{:.0}", m * 1000.0)).unwrap_or("-".into())
        );
    }
    for l in &s.leads {
        let q =
            |v: &[f64], x: f64, k: f64| rollmap::sensing::evaluate::quantile(v, x).map(|m| format!("{:.0}", m * k)).unwrap_or("-".into());
        println!(
            "  lead of {} over {}: median {} ms (5-95 %: {} to {} ms), {} % of the phase-plane time (5-95 %: {} to {} %) on {} rollovers both detect in time",
            l.early,
            l.late,
            q(&l.leads_s, 0.5, 1000.0),
            q(&l.leads_s, 0.05, 1000.0),
            q(&l.leads_s, 0.95, 1000.0),
            q(&l.shares, 0.5, 100.0),
            q(&l.shares, 0.05, 100.0),
            q(&l.shares, 0.95, 100.0),
            l.both
        );
    }
    Ok(())
}

fn on_series(a: &SensingArgs, dir: &std::path::Path) -> Result<()> {
    let Some(det_file) = &a.detector else {
        bail!("--series needs --detector FILE (a detector file, e.g. a sensing study's detector-NAME.toml)")
    };
    let det = Detector::load(det_file)?;
    let series = Series::load(dir)?;
    let unit = SeriesUnit { bias_hat_radps: a.bias_radps, rate_filter_tau_s: a.rate_filter_tau_s, deadline_roll_deg: a.deadline_deg };
    let runs = detect_on_series(&series, &det, &unit)?;
    // The combined detector's lead over its fallback phase plane, on the rollovers both detect.
    let mut leads: Vec<f64> =
        runs.iter().filter(|r| r.rolled_over == Some(true)).filter_map(|r| Some(r.t_phase_plane_s? - r.t_fire_s?)).collect();
    leads.sort_by(f64::total_cmp);
    let lead_median_s = rollmap::sensing::evaluate::quantile(&leads, 0.5);
    if a.json {
        let mut j = serde_json::json!({ "detector": det.name(), "series": dir, "runs": runs });
        if det.observer().is_some() {
            j["lead_over_phase_plane"] = serde_json::json!({ "rollovers": leads.len(), "median_s": lead_median_s, "leads_s": leads });
        }
        println!("{}", serde_json::to_string_pretty(&j)?);
        return Ok(());
    }
    println!("detector {} ({}) on {}:", det.name(), det.describe(det.base_value()), dir.display());
    for r in &runs {
        let outcome = match r.rolled_over {
            Some(true) => "rolled over",
            Some(false) => "no rollover",
            None => "outcome unknown",
        };
        let verdict = match (r.rolled_over, r.fired, r.in_time) {
            (Some(true), true, Some(true)) => "in time".to_string(),
            (Some(true), true, _) => "LATE".to_string(),
            (Some(true), false, _) => "MISSED".to_string(),
            (Some(false), true, _) => "MISUSE FIRE".to_string(),
            (Some(false), false, _) => "correctly silent".to_string(),
            _ => String::new(),
        };
        println!(
            "  {:<10} {:<16} fired {:<3} t_fire {:>8}  deadline {:>8}  {verdict}",
            r.id,
            outcome,
            if r.fired { "yes" } else { "no" },
            r.t_fire_s.map(|t| format!("{t:.3} s")).unwrap_or("-".into()),
            r.t_deadline_s.map(|t| format!("{t:.3} s")).unwrap_or("-".into())
        );
        if let (Some(soil), Some(v)) = (&r.soil_estimate, r.v_crit_hat_mps) {
            println!(
                "  {:<10} soil estimate c_S {:.0} N/m, d_S {:.0} N s/m, mu_SN {:.4}; v_crit estimate {v:.2} m/s; fallback phase plane alone {}",
                "",
                soil.c_s_npm,
                soil.d_s_nspm,
                soil.mu_sn,
                r.t_phase_plane_s.map(|t| format!("{t:.3} s")).unwrap_or("silent".into())
            );
        }
    }
    if det.observer().is_some() {
        println!(
            "  lead over the fallback phase plane: median {} on the {} rollovers both detect",
            lead_median_s.map(|l| format!("{:.0} ms", 1000.0 * l)).unwrap_or("-".into()),
            leads.len()
        );
    }
    Ok(())
}
