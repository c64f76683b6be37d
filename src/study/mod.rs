//! Parameter studies: a study file in, rollover-threshold maps out.
//!
//! [`spec`] reads the study file, [`search`] finds the critical speed of every
//! cell at once (ladder + batched bisection, checkpointed), [`outputs`] writes
//! map.csv, the heatmaps ([`heatmap`]) and summary.md, and merges shards.

pub mod heatmap;
pub mod outputs;
pub mod search;
pub mod shard;
pub mod slurm;
pub mod spec;
pub mod steady_state;

use crate::engine::{Backend, Batch, Instance, ProgressFn};
use anyhow::{Context, Result};
use outputs::{rows_of, write_heatmaps, write_map_csv, write_shard_info, write_summary, MapRow, SampleCheck, ShardInfo};
use search::{advance, AfterBatch, Checkpoint, Shard, Status};
use spec::Study;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// What a finished study command reports.
#[derive(Clone, Debug, serde::Serialize)]
pub struct StudyReport {
    pub out: PathBuf,
    pub cells: usize,
    pub resumed_from: usize,
    pub wall_s: f64,
    pub compute_s: f64,
    pub instance_steps: u64,
    pub instance_steps_per_s: f64,
    pub backend: String,
    pub images: Vec<String>,
    pub sample_check: Option<SampleCheck>,
}

/// Runs (or resumes) a study or one shard of it into `dir`. Returns None when
/// `after` stopped it before the end (it resumes from the checkpoint).
pub fn run_study(
    study: &Study,
    backend: &Backend,
    check_backend: Option<&Backend>,
    shard: Shard,
    dir: &Path,
    progress: Option<ProgressFn>,
    after: AfterBatch,
) -> Result<Option<StudyReport>> {
    let wall = Instant::now();
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let mut cp = match Checkpoint::load(dir, study, shard)? {
        Some(c) => c,
        None => Checkpoint::new(study, shard),
    };
    let resumed_from = cp.resolved();
    let info = |cp: &Checkpoint| ShardInfo {
        study: study.spec.name.clone(),
        study_file: study.file.canonicalize().unwrap_or_else(|_| study.file.clone()),
        fingerprint: cp.fingerprint.clone(),
        shard,
        cells: cp.cells.len(),
        complete: cp.is_complete(),
        compute_s: cp.compute_s,
        instance_steps: cp.instance_steps,
        backend: cp.backend.clone(),
    };
    if !cp.is_complete() {
        write_shard_info(dir, &info(&cp))?;
        if !advance(study, backend, &mut cp, dir, progress, after)? {
            return Ok(None);
        }
    }
    let rows = rows_of(&cp);
    write_map_csv(dir, &rows)?;
    write_shard_info(dir, &info(&cp))?;
    let whole = shard.n == 1;
    let sample_check = match check_backend {
        Some(b) => Some(sample_check(study, &rows, b)?),
        None => None,
    };
    let images = if whole { write_heatmaps(dir, study, &rows)? } else { vec![] };
    let wall_s = wall.elapsed().as_secs_f64();
    write_summary(
        dir,
        study,
        &rows,
        wall_s,
        cp.compute_s,
        cp.instance_steps,
        &cp.backend,
        &images,
        sample_check.as_ref(),
        1,
        Some(&cp.run_ends),
    )?;
    Ok(Some(StudyReport {
        out: dir.to_path_buf(),
        cells: cp.cells.len(),
        resumed_from,
        wall_s,
        compute_s: cp.compute_s,
        instance_steps: cp.instance_steps,
        instance_steps_per_s: cp.instance_steps as f64 / cp.compute_s.max(1e-9),
        backend: cp.backend.clone(),
        images,
        sample_check,
    }))
}

/// Re-runs a sample of threshold cells on `backend`: at v_crit it must roll
/// over, at v_below it must not.
pub fn sample_check(study: &Study, rows: &[MapRow], backend: &Backend) -> Result<SampleCheck> {
    let mut out = SampleCheck { backend: backend.name(), checked: 0, agreed: 0, disagreements: vec![] };
    for &model in &study.spec.models {
        let thr: Vec<&MapRow> = rows.iter().filter(|r| r.model == model && r.status == Status::Threshold).collect();
        let k = thr.len().min(12);
        let picked: Vec<&MapRow> = (0..k).map(|j| thr[j * thr.len() / k.max(1)]).collect();
        let mut instances = vec![];
        for r in &picked {
            let soil = study.soil_at(r.c_s_npm, r.d_s_nspm, r.mu_sn);
            instances.push(Instance::new(&soil, r.v_crit_mps.unwrap(), r.yaw_deg.to_radians()));
            instances.push(Instance::new(&soil, r.v_below_mps.unwrap(), r.yaw_deg.to_radians()));
        }
        if instances.is_empty() {
            continue;
        }
        let res =
            backend.soil_trips(&Batch { model, vehicle: study.vehicle.clone(), integ: study.integ, instances, trace: vec![] }, None)?;
        for (j, r) in picked.iter().enumerate() {
            let (at, below) = (&res.outcomes[2 * j], &res.outcomes[2 * j + 1]);
            out.checked += 1;
            if at.rolled_over && !below.rolled_over {
                out.agreed += 1;
            } else {
                out.disagreements.push(format!(
                    "{} cell {} (c_S {}, d_S {}, mu_SN {}, yaw {}): at v_crit {:.3} m/s rolled_over={}, at {:.3} m/s rolled_over={}",
                    serde_json::to_value(model)?.as_str().unwrap_or(""),
                    r.cell,
                    r.c_s_npm,
                    r.d_s_nspm,
                    r.mu_sn,
                    r.yaw_deg,
                    r.v_crit_mps.unwrap(),
                    at.rolled_over,
                    r.v_below_mps.unwrap(),
                    below.rolled_over
                ));
            }
        }
    }
    Ok(out)
}

/// Merges complete shard folders of one study into `out`: the same map.csv,
/// images and summary a single run gives.
pub fn merge(dirs: &[PathBuf], out: &Path) -> Result<StudyReport> {
    let wall = Instant::now();
    let (infos, rows) = outputs::collect_shards(dirs)?;
    let first = &infos[0];
    let study = Study::load(&first.study_file).with_context(|| format!("loading the shards' study {}", first.study_file.display()))?;
    anyhow::ensure!(
        study.fingerprint() == first.fingerprint,
        "{}: the study file changed since the shards ran (fingerprint {} vs {})",
        first.study_file.display(),
        study.fingerprint(),
        first.fingerprint
    );
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let compute_s = infos.iter().map(|i| i.compute_s).sum();
    let instance_steps = infos.iter().map(|i| i.instance_steps).sum();
    let mut backends: Vec<String> = infos.iter().map(|i| i.backend.clone()).collect();
    backends.sort();
    backends.dedup();
    let backend = backends.join("; ");
    write_map_csv(out, &rows)?;
    let images = write_heatmaps(out, &study, &rows)?;
    let wall_s = wall.elapsed().as_secs_f64();
    write_summary(out, &study, &rows, wall_s, compute_s, instance_steps, &backend, &images, None, infos.len(), None)?;
    write_shard_info(
        out,
        &ShardInfo {
            study: study.spec.name.clone(),
            study_file: first.study_file.clone(),
            fingerprint: first.fingerprint.clone(),
            shard: Shard::whole(),
            cells: rows.len(),
            complete: true,
            compute_s,
            instance_steps,
            backend: backend.clone(),
        },
    )?;
    Ok(StudyReport {
        out: out.to_path_buf(),
        cells: rows.len(),
        resumed_from: 0,
        wall_s,
        compute_s,
        instance_steps,
        instance_steps_per_s: instance_steps as f64 / f64::max(compute_s, 1e-9),
        backend,
        images,
        sample_check: None,
    })
}
