//! `rollmap study` and `rollmap merge`.

use super::gpu::{open_backend, BackendKind};
use anyhow::{Context, Result};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use rollmap::study::search::Shard;
use rollmap::study::spec::Study;
use rollmap::study::{merge as merge_shards, run_study, StudyReport};
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct StudyArgs {
    /// The study file (TOML; see studies/quick.toml).
    pub file: PathBuf,
    /// Output folder (default: the study file's `out`, else out/NAME). Rerunning the
    /// same command resumes an interrupted study from its checkpoint there.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Where batches run: GPU kernels (f32) or the CPU reference (f64).
    #[arg(long, value_enum, default_value_t = BackendKind::Gpu)]
    pub backend: BackendKind,
    /// Run only the i-th of N disjoint parts of the grid (0 <= i < N); combine with `rollmap merge`.
    #[arg(long)]
    pub shard: Option<String>,
    /// Skip the cross-check of a sample of cells on the other backend.
    #[arg(long)]
    pub no_check: bool,
    /// Print the report as JSON.
    #[arg(long)]
    pub json: bool,
    /// Testing aid: stop (as if killed) after this many batches; rerun to resume.
    #[arg(long, hide = true)]
    pub stop_after_batches: Option<usize>,
}

#[derive(Args, Debug)]
pub struct MergeArgs {
    /// Shard output folders (all N of one study).
    #[arg(required = true)]
    pub dirs: Vec<PathBuf>,
    /// Output folder of the merged map.
    #[arg(long)]
    pub out: PathBuf,
    /// Print the report as JSON.
    #[arg(long)]
    pub json: bool,
}

fn print_report(r: &StudyReport, json: bool) -> Result<()> {
    if json {
        println!("{}", serde_json::to_string_pretty(r)?);
        return Ok(());
    }
    println!("wrote {}/map.csv, summary.md and {} images", r.out.display(), r.images.len());
    println!(
        "  {} cells{}; {:.1} s wall, {:.1} s batch compute, {} instance-steps = {:.3e} instance-steps/s on {}",
        r.cells,
        if r.resumed_from > 0 { format!(" ({} resumed from a checkpoint)", r.resumed_from) } else { String::new() },
        r.wall_s,
        r.compute_s,
        r.instance_steps,
        r.instance_steps_per_s,
        r.backend
    );
    if let Some(c) = &r.sample_check {
        println!("  sample cross-check on {}: {} of {} cells agree", c.backend, c.agreed, c.checked);
        for d in &c.disagreements {
            println!("  DISAGREEMENT: {d}");
        }
    }
    Ok(())
}

pub fn study(a: StudyArgs) -> Result<()> {
    let study = Study::load(&a.file)?;
    let shard = match &a.shard {
        Some(s) => Shard::parse(s)?,
        None => Shard::whole(),
    };
    let dir =
        a.out.clone().or_else(|| study.spec.out.clone().map(PathBuf::from)).unwrap_or_else(|| PathBuf::from("out").join(&study.spec.name));
    let backend = open_backend(a.backend, false)?;
    if study.posterior_dir().is_some() {
        anyhow::ensure!(a.shard.is_none(), "{}: a posterior study runs whole (no --shard)", a.file.display());
        let bar = super::gpu::progress_bar(0, &format!("study {}", study.spec.name));
        let r = rollmap::calibrate::posterior_study::run(
            &study,
            &backend,
            &dir,
            100,
            Some(&|p| {
                bar.set_length(p.total as u64);
                super::gpu::feed(&bar, p)
            }),
        )?;
        bar.finish_and_clear();
        if a.json {
            println!("{}", serde_json::to_string_pretty(&r)?);
        } else {
            println!("wrote {}/posterior_map.csv, vcrit.csv, summary.md and {} images", r.out.display(), r.images.len());
            println!(
                "  {} cells x {} posterior samples; {:.1} s, {:.3e} instance-steps/s on {}{}",
                r.cells,
                r.samples,
                r.wall_s,
                r.instance_steps as f64 / r.wall_s.max(1e-9),
                r.backend,
                if r.adequate { "" } else { "; the calibration's model is NOT adequate (summary.md)" }
            );
        }
        return Ok(());
    }
    let check = (!a.no_check).then(|| backend.check_backend());
    let total = study.cells_per_model() * study.spec.models.len();
    let bar = ProgressBar::new(total.div_ceil(shard.n) as u64);
    bar.set_style(
        ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} cells resolved, {msg} ETA {eta}").unwrap().progress_chars("=> "),
    );
    bar.set_prefix(format!("study {}", study.spec.name));
    let mut batches = 0usize;
    let stop = a.stop_after_batches;
    let mut after = |cp: &rollmap::study::search::Checkpoint| {
        bar.set_length(cp.cells.len() as u64);
        bar.set_position(cp.resolved() as u64);
        bar.set_message(format!("{:.2e} instance-steps/s", cp.instance_steps as f64 / cp.compute_s.max(1e-9)));
        batches += 1;
        stop.is_none_or(|s| batches < s)
    };
    // Within a batch: its instance-steps per second.
    let inner = |p: rollmap::engine::Progress| {
        bar.set_message(format!(
            "batch {}/{} instances, {:.2e} instance-steps/s",
            p.finished,
            p.total,
            p.instance_steps as f64 / p.elapsed_s.max(1e-9)
        ));
    };
    let report = run_study(&study, &backend, check.as_ref(), shard, &dir, Some(&inner), &mut after)
        .with_context(|| format!("study {}", a.file.display()))?;
    bar.finish_and_clear();
    match report {
        Some(r) => print_report(&r, a.json),
        None => {
            eprintln!("stopped after {batches} batches; rerun the same command to resume from {}/checkpoint.json", dir.display());
            std::process::exit(130);
        }
    }
}

pub fn merge(a: MergeArgs) -> Result<()> {
    let r = merge_shards(&a.dirs, &a.out)?;
    print_report(&r, a.json)
}

#[derive(Args, Debug)]
pub struct SlurmArgs {
    /// The study file.
    pub file: PathBuf,
    /// Number of shards (array tasks).
    #[arg(long)]
    pub shards: usize,
    /// Folder for the scripts, logs, shard outputs (shard-i/) and the merged map (map/).
    #[arg(long)]
    pub out: PathBuf,
    /// Slurm partition.
    #[arg(long)]
    pub partition: Option<String>,
    /// Generic resources per array task, e.g. gpu:1.
    #[arg(long)]
    pub gres: Option<String>,
    /// Time limit per job, e.g. 01:00:00.
    #[arg(long)]
    pub time: Option<String>,
    /// Where each shard runs.
    #[arg(long, value_enum, default_value_t = BackendKind::Gpu)]
    pub backend: BackendKind,
    /// Submit the array and the merge job (needs sbatch).
    #[arg(long)]
    pub submit: bool,
}

pub fn slurm(a: SlurmArgs) -> Result<()> {
    use rollmap::study::slurm::{write_scripts, SlurmOptions};
    let study = Study::load(&a.file)?;
    let cells = study.cells_per_model() * study.spec.models.len();
    anyhow::ensure!(a.shards >= 1 && a.shards <= cells, "--shards: must lie in [1, {cells}] (the study has {cells} cells)");
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let out = a.out.canonicalize()?;
    let o = SlurmOptions {
        study_file: a.file.canonicalize()?,
        study_name: study.spec.name.clone(),
        shards: a.shards,
        out: out.clone(),
        partition: a.partition,
        gres: a.gres,
        time: a.time,
        backend: format!("{:?}", a.backend).to_lowercase(),
        rollmap: std::env::current_exe()?,
    };
    let files = write_scripts(&o)?;
    for f in &files {
        println!("wrote {}", f.display());
    }
    if a.submit {
        let st = std::process::Command::new("bash")
            .arg(out.join("submit.sh"))
            .status()
            .context("running submit.sh (is Slurm's sbatch on PATH?)")?;
        anyhow::ensure!(st.success(), "submit.sh failed ({st})");
    } else {
        println!("submit with: bash {}", out.join("submit.sh").display());
    }
    Ok(())
}
