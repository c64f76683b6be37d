//! Running a sensing study: the ensemble in batches on a backend, a
//! checkpoint after each batch (an interrupted study resumes), shards
//! (`--shard i/N`, instances with index % N == i) and their merge, on the
//! map study's machinery (study::shard).

use super::ensemble::{ensemble, Member};
use super::evaluate::Event;
use super::spec::SensingStudy;
use crate::engine::{Backend, ProgressFn, SensingBatch};
use crate::study::shard::{check_resume, check_shard_set, load_checkpoint, save_checkpoint, Shard, ShardPart};
use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Instances per batch (and checkpoint) of `rollmap sensing`.
pub const BATCH: usize = 2048;

/// The checkpoint's file in a sensing study's folder.
pub const CHECKPOINT: &str = "checkpoint.json";

/// The checkpoint of a (shard of a) sensing study.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SensingCheckpoint {
    pub study: String,
    pub fingerprint: String,
    pub shard: Shard,
    /// Instances of this shard.
    pub total: usize,
    pub events: Vec<Event>,
    /// Integration steps and wall time spent on them (over every invocation).
    pub instance_steps: u64,
    pub elapsed_s: f64,
    pub backend: String,
}

impl SensingCheckpoint {
    pub fn is_complete(&self) -> bool {
        self.events.len() == self.total
    }
    pub fn load(dir: &Path) -> Result<Option<Self>> {
        load_checkpoint(dir, CHECKPOINT)
    }
    fn save(&self, dir: &Path) -> Result<()> {
        save_checkpoint(dir, CHECKPOINT, self)
    }
}

/// What a run of the study did in this invocation.
pub struct RunInfo {
    pub checkpoint: SensingCheckpoint,
    /// Events taken from an earlier invocation's checkpoint.
    pub resumed: usize,
    /// Stopped by `after_batch` before the end.
    pub stopped: bool,
}

/// The batch of some members.
pub fn batch_of(study: &SensingStudy, members: &[&Member]) -> SensingBatch {
    SensingBatch {
        vehicle: study.vehicle.clone(),
        integ: study.integ,
        unit: study.unit,
        settings: study.settings().into_iter().map(|s| s.2).collect(),
        instances: members.iter().map(|m| m.instance).collect(),
    }
}

/// The ensemble members of one shard, in index order.
pub fn shard_members(study: &SensingStudy, shard: Shard) -> Vec<Member> {
    ensemble(study).into_iter().filter(|m| shard.contains_index(m.condition.index)).collect()
}

/// Runs (or resumes) the study's shard into `dir` in batches of `batch`
/// instances; `after_batch(done)` may return false to stop (the checkpoint stays).
pub fn run_sensing_study(
    study: &SensingStudy,
    backend: &Backend,
    shard: Shard,
    dir: &Path,
    batch: usize,
    progress: Option<ProgressFn>,
    after_batch: &mut dyn FnMut(usize) -> bool,
) -> Result<RunInfo> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let members = shard_members(study, shard);
    let fingerprint = study.fingerprint();
    let mut cp = match SensingCheckpoint::load(dir)? {
        Some(cp) => {
            check_resume(dir, &cp.fingerprint, cp.shard, &fingerprint, shard)?;
            cp
        }
        None => SensingCheckpoint {
            study: study.spec.name.clone(),
            fingerprint,
            shard,
            total: members.len(),
            events: vec![],
            instance_steps: 0,
            elapsed_s: 0.0,
            backend: backend.name(),
        },
    };
    let resumed = cp.events.len();
    let mut stopped = false;
    while cp.events.len() < members.len() {
        let todo: Vec<&Member> = members[cp.events.len()..].iter().take(batch.max(1)).collect();
        let r = backend.sensing_runs(&batch_of(study, &todo), progress)?;
        for (m, o) in todo.iter().zip(r.outcomes) {
            cp.events.push(Event {
                condition: m.condition.clone(),
                label: o.label,
                t_end_s: o.t_end_s,
                t_rollover_s: o.t_rollover_s,
                t_deadline_s: o.t_deadline_s,
                phi_max_deg: o.phi_max_deg,
                fire_s: o.fire_s,
            });
        }
        cp.instance_steps += r.instance_steps;
        cp.elapsed_s += r.elapsed_s;
        cp.backend = r.backend;
        cp.save(dir)?;
        if !after_batch(cp.events.len()) && cp.events.len() < members.len() {
            stopped = true;
            break;
        }
    }
    Ok(RunInfo { checkpoint: cp, resumed, stopped })
}

/// The events of complete shard folders of one study, in index order.
pub fn merge_shards(study: &SensingStudy, dirs: &[PathBuf]) -> Result<SensingCheckpoint> {
    let fingerprint = study.fingerprint();
    let mut parts = vec![];
    for d in dirs {
        let cp =
            SensingCheckpoint::load(d)?.with_context(|| format!("{}: no checkpoint.json (not a sensing shard folder?)", d.display()))?;
        parts.push(cp);
    }
    let described: Vec<ShardPart> = dirs
        .iter()
        .zip(&parts)
        .map(|(d, cp)| ShardPart {
            dir: d.clone(),
            study: cp.study.clone(),
            fingerprint: cp.fingerprint.clone(),
            shard: cp.shard,
            complete: cp.is_complete(),
            progress: format!(" ({} of {} instances)", cp.events.len(), cp.total),
        })
        .collect();
    check_shard_set(&described)?;
    if parts[0].fingerprint != fingerprint {
        anyhow::bail!("{}: its events belong to another study (or another version of this one)", dirs[0].display());
    }
    let mut all = SensingCheckpoint {
        study: study.spec.name.clone(),
        fingerprint,
        shard: Shard::whole(),
        total: 0,
        events: vec![],
        instance_steps: 0,
        elapsed_s: 0.0,
        backend: parts[0].backend.clone(),
    };
    for p in parts {
        all.total += p.total;
        all.instance_steps += p.instance_steps;
        all.elapsed_s += p.elapsed_s;
        all.events.extend(p.events);
    }
    all.events.sort_by_key(|e| e.condition.index);
    Ok(all)
}
