//! Running a sensing study: the ensemble in batches on a backend, a
//! checkpoint after each batch (an interrupted study resumes), shards
//! (`--shard i/N`, instances with index % N == i) and their merge, on the
//! map study's machinery (study::shard).

use super::ensemble::{ensemble, Member};
use super::evaluate::Event;
use super::observer::{fit_sample, FitSample, ObserverFit};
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
    /// Per detector slot: the soil observer fitted on the tuning part (observer-armed detectors without one in their file).
    #[serde(default)]
    pub observers: Vec<Option<ObserverFit>>,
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

/// Fits every observer-armed detector of the study that has no fit yet
/// (docs/sensing.md "Soil observer"): the soil trips of the tuning part run
/// to the end of the observer's window only, and their features are fitted
/// against the detector's map at each trip's soil. Every shard fits on the
/// whole tuning part, so all shards arm alike.
pub fn fit_observers(study: &SensingStudy, backend: &Backend) -> Result<Vec<Option<ObserverFit>>> {
    let slots = study.unfitted_observers();
    let mut fits = vec![None; study.detectors.len()];
    if slots.is_empty() {
        return Ok(fits);
    }
    let members: Vec<Member> =
        ensemble(study).into_iter().filter(|m| m.condition.part.tunes() && m.condition.maneuver == "soil_trip").collect();
    let refs: Vec<&Member> = members.iter().collect();
    let mut batch = batch_of(study, &refs);
    batch.settings.clear();
    batch.integ.t_end_s = (study.unit.observer_end() + 2) as f64 * study.unit.sample_every as f64 * study.integ.dt_s;
    eprintln!(
        "fitting the soil observer: {} soil trips of the tuning part over its {:.0} ms window and to its tilt at {:.0} ms",
        members.len(),
        1000.0 * study.observer_window_s(),
        1000.0 * study.observer_tilt_s()
    );
    let r = backend.sensing_runs(&batch, None)?;
    for slot in slots {
        let d = &study.detectors[slot];
        let (Some(map), Some(censor)) = (&d.soil_map, d.spec.map_speed_max_mps) else { continue };
        let samples: Vec<FitSample> =
            members.iter().zip(&r.outcomes).filter_map(|(m, o)| fit_sample(map, censor, &m.condition, o.features)).collect();
        let fit = ObserverFit::fit(&samples, study.observer_window_s(), study.observer_tilt_s(), map, censor)
            .with_context(|| format!("detector `{}`", d.name()))?;
        fits[slot] = Some(fit);
    }
    Ok(fits)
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
    let fingerprint = study.fingerprint();
    let saved = SensingCheckpoint::load(dir)?;
    if let Some(cp) = &saved {
        check_resume(dir, &cp.fingerprint, cp.shard, &fingerprint, shard)?;
    }
    // The observer fits: the checkpoint's when resuming (the events so far used them).
    let observers = match &saved {
        Some(cp) if cp.observers.len() == study.detectors.len() => cp.observers.clone(),
        _ => fit_observers(study, backend)?,
    };
    let fitted = study.with_observers(&observers);
    let study = &fitted;
    let members = shard_members(study, shard);
    let mut cp = match saved {
        Some(cp) => cp,
        None => SensingCheckpoint {
            study: study.spec.name.clone(),
            fingerprint,
            shard,
            total: members.len(),
            events: vec![],
            instance_steps: 0,
            elapsed_s: 0.0,
            backend: backend.name(),
            observers,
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
                features: o.features,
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
    if let Some(k) = parts.iter().position(|p| p.observers != parts[0].observers) {
        anyhow::bail!(
            "{} and {}: their soil observers were fitted differently (another backend?): rerun the shards on one backend",
            dirs[0].display(),
            dirs[k].display()
        );
    }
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
        observers: parts[0].observers.clone(),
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
