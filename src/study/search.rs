//! The critical-speed search of every cell at once: a coarse ladder of sled
//! speeds (one batch of all cells x rungs), then batched bisection (each round
//! one batch of every unresolved cell at its bracket's middle) down to the
//! requested resolution. Cells with no rollover in range, rollover at the
//! lowest speed, a non-monotone ladder or a diverged run are reported as such,
//! never folded into a number.
//!
//! The state of every cell is checkpointed after each batch, so an interrupted
//! study resumes where it stopped and gives the same map (every instance is
//! independent of the others and of its place in a batch).

use super::shard::{check_resume, load_checkpoint, save_checkpoint};
use super::spec::Study;
use crate::engine::{Backend, Batch, Instance, ProgressFn};
use crate::simulation::soil_trip::ModelKind;
use crate::simulation::soil_trip::Outcome;
use anyhow::Result;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// One cell of the grid for one model.
#[derive(Clone, Copy, Debug, Serialize, Deserialize, PartialEq)]
pub struct Cell {
    pub model: ModelKind,
    /// Index over all models' cells (model-major, then c_S, d_S, mu_SN, yaw).
    pub index: usize,
    pub c_s_npm: f64,
    pub d_s_nspm: f64,
    pub mu_sn: f64,
    pub yaw_deg: f64,
}

#[derive(Clone, Copy, Debug, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    Threshold,
    NoneInRange,
    RollsAtMin,
    NonMonotone,
    /// A run of the cell was cut at the cap still moving (neither rolled
    /// over nor settled): no threshold can be claimed.
    Undecided,
    Diverged,
}

impl Status {
    pub fn name(self) -> &'static str {
        match self {
            Status::Threshold => "threshold",
            Status::NoneInRange => "none_in_range",
            Status::RollsAtMin => "rolls_at_min",
            Status::NonMonotone => "non_monotone",
            Status::Undecided => "undecided",
            Status::Diverged => "diverged",
        }
    }
}

/// Outcome details of one run, as kept for the map.
#[derive(Clone, Copy, Debug, Serialize, Deserialize, PartialEq)]
pub struct RunSummary {
    pub phi_max_deg: f64,
    pub t_rollover_s: Option<f64>,
    pub peak_roll_rate_radps: f64,
}

impl From<&Outcome> for RunSummary {
    fn from(o: &Outcome) -> Self {
        RunSummary { phi_max_deg: o.phi_max_deg, t_rollover_s: o.t_rollover_s, peak_roll_rate_radps: o.peak_roll_rate_radps }
    }
}

/// The result of one cell.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct CellResult {
    pub status: Status,
    /// Smallest rolling speed found (threshold cells only) [m/s].
    pub v_crit_mps: Option<f64>,
    /// Largest non-rolling speed below it [m/s].
    pub v_below_mps: Option<f64>,
    /// Details of the run at v_crit (threshold cells) or at the lowest rolling rung.
    pub at: Option<RunSummary>,
    /// Ladder outcomes from the lowest speed up: `.` no rollover (settled or
    /// at rest), `R` rollover, `U` undecided (cut at the cap), `D` diverged.
    pub ladder: String,
}

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(tag = "phase", rename_all = "snake_case")]
pub enum CellState {
    Ladder,
    Bisect { lo: f64, hi: f64, hi_run: RunSummary, ladder: String },
    Done(CellResult),
}

/// Classifies a cell from its ladder (speeds ascending).
pub fn classify_ladder(speeds: &[f64], outcomes: &[Outcome]) -> CellState {
    let ladder: String = outcomes
        .iter()
        .map(|o| {
            if o.diverged {
                'D'
            } else if o.rolled_over {
                'R'
            } else if !o.decided() {
                'U'
            } else {
                '.'
            }
        })
        .collect();
    let done = |status, at: Option<RunSummary>| {
        CellState::Done(CellResult { status, v_crit_mps: None, v_below_mps: None, at, ladder: ladder.clone() })
    };
    if ladder.contains('D') {
        return done(Status::Diverged, None);
    }
    if ladder.contains('U') {
        return done(Status::Undecided, None);
    }
    let Some(first) = ladder.find('R') else { return done(Status::NoneInRange, None) };
    let at = RunSummary::from(&outcomes[first]);
    if ladder[first..].contains('.') {
        return done(Status::NonMonotone, Some(at));
    }
    if first == 0 {
        return done(Status::RollsAtMin, Some(at));
    }
    CellState::Bisect { lo: speeds[first - 1], hi: speeds[first], hi_run: at, ladder }
}

/// One bisection step of a cell with the outcome at the bracket's middle.
pub fn bisect_step(state: &CellState, mid_outcome: &Outcome, resolution: f64) -> CellState {
    let CellState::Bisect { lo, hi, hi_run, ladder } = state.clone() else { return state.clone() };
    let mid = 0.5 * (lo + hi);
    let (lo, hi, hi_run) = if mid_outcome.diverged {
        return CellState::Done(CellResult { status: Status::Diverged, v_crit_mps: None, v_below_mps: None, at: None, ladder });
    } else if !mid_outcome.decided() {
        return CellState::Done(CellResult { status: Status::Undecided, v_crit_mps: None, v_below_mps: None, at: None, ladder });
    } else if mid_outcome.rolled_over {
        (lo, mid, RunSummary::from(mid_outcome))
    } else {
        (mid, hi, hi_run)
    };
    finish_if_resolved(CellState::Bisect { lo, hi, hi_run, ladder }, resolution)
}

/// A bracket at the resolution becomes the cell's threshold.
pub fn finish_if_resolved(state: CellState, resolution: f64) -> CellState {
    match state {
        CellState::Bisect { lo, hi, hi_run, ladder } if hi - lo <= resolution * (1.0 + 1e-9) => {
            CellState::Done(CellResult { status: Status::Threshold, v_crit_mps: Some(hi), v_below_mps: Some(lo), at: Some(hi_run), ladder })
        }
        s => s,
    }
}

/// All cells of the study for every model, in index order.
pub fn all_cells(study: &Study) -> Vec<Cell> {
    let mut out = vec![];
    let [cs, ds, mu, yaw] = &study.axes;
    for &model in &study.spec.models {
        for &c_s in cs {
            for &d_s in ds {
                for &m in mu {
                    for &y in yaw {
                        out.push(Cell { model, index: out.len(), c_s_npm: c_s, d_s_nspm: d_s, mu_sn: m, yaw_deg: y });
                    }
                }
            }
        }
    }
    out
}

pub use super::shard::Shard;

/// The checkpoint of a (shard of a) study: every cell's search state.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Checkpoint {
    pub fingerprint: String,
    /// How the runs so far ended (across resumes).
    #[serde(default)]
    pub run_ends: RunEnds,
    pub shard: Shard,
    pub cells: Vec<Cell>,
    pub states: Vec<CellState>,
    /// Compute time and integrated instance-steps so far, across resumes.
    pub compute_s: f64,
    pub instance_steps: u64,
    pub batches: usize,
    pub backend: String,
}

/// How the runs of a study ended: counts by end reason, and how long the
/// decided ones took (before runs were ended by settling, every run was
/// cut at a fixed 1.5 s and counted as "no rollover").
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct RunEnds {
    pub rolled_over: u64,
    pub at_rest: u64,
    pub settled: u64,
    pub undecided: u64,
    pub diverged: u64,
    /// Decided runs (rolled over, at rest, settled) that ended after 1.5 s.
    pub decided_after_1_5_s: u64,
    pub longest_decided_s: f64,
}

impl RunEnds {
    pub fn add(&mut self, o: &Outcome) {
        use crate::simulation::soil_trip::EndReason;
        match o.end {
            EndReason::RolledOver => self.rolled_over += 1,
            EndReason::AtRest => self.at_rest += 1,
            EndReason::Settled => self.settled += 1,
            EndReason::Undecided => self.undecided += 1,
            EndReason::Diverged => self.diverged += 1,
        }
        if o.decided() {
            self.decided_after_1_5_s += (o.t_end_s > 1.5 + 1e-9) as u64;
            self.longest_decided_s = self.longest_decided_s.max(o.t_end_s);
        }
    }
}

impl Checkpoint {
    pub fn new(study: &Study, shard: Shard) -> Self {
        let cells: Vec<Cell> = all_cells(study).into_iter().filter(|c| shard.contains(c)).collect();
        let states = vec![CellState::Ladder; cells.len()];
        Checkpoint {
            fingerprint: study.fingerprint(),
            run_ends: RunEnds::default(),
            shard,
            cells,
            states,
            compute_s: 0.0,
            instance_steps: 0,
            batches: 0,
            backend: String::new(),
        }
    }

    pub fn resolved(&self) -> usize {
        self.states.iter().filter(|s| matches!(s, CellState::Done(_))).count()
    }

    pub fn is_complete(&self) -> bool {
        self.resolved() == self.cells.len()
    }

    /// Loads the checkpoint in `dir` if it is of this study and shard.
    pub fn load(dir: &Path, study: &Study, shard: Shard) -> Result<Option<Self>> {
        let c: Option<Checkpoint> = load_checkpoint(dir, CHECKPOINT)?;
        if let Some(c) = &c {
            check_resume(dir, &c.fingerprint, c.shard, &study.fingerprint(), shard)?;
        }
        Ok(c)
    }

    pub fn save(&self, dir: &Path) -> Result<()> {
        save_checkpoint(dir, CHECKPOINT, self)
    }
}

pub const CHECKPOINT: &str = "checkpoint.json";

/// Most instances in one batch (keeps buffers well inside device binding limits).
pub const MAX_BATCH: usize = 1 << 17;

/// What to do after each batch: observe progress; return false to stop (an interruption).
pub type AfterBatch<'a> = &'a mut dyn FnMut(&Checkpoint) -> bool;

/// Advances every unresolved cell until all are resolved, checkpointing in `dir`
/// after each batch. Returns false when `after` asked to stop.
pub fn advance(
    study: &Study,
    backend: &Backend,
    cp: &mut Checkpoint,
    dir: &Path,
    progress: Option<ProgressFn>,
    after: AfterBatch,
) -> Result<bool> {
    let ladder = study.ladder();
    let res = study.spec.search.resolution_mps;
    cp.backend = backend.name();
    while !cp.is_complete() {
        for model in study.spec.models.clone() {
            // (cell position, speeds) of this model's pending work.
            let mut work: Vec<(usize, Vec<f64>)> = vec![];
            for (k, (cell, st)) in cp.cells.iter().zip(&cp.states).enumerate() {
                if cell.model != model {
                    continue;
                }
                match st {
                    CellState::Ladder => work.push((k, ladder.clone())),
                    CellState::Bisect { lo, hi, .. } => work.push((k, vec![0.5 * (lo + hi)])),
                    CellState::Done(_) => {}
                }
            }
            let mut start = 0;
            while start < work.len() {
                let mut end = start;
                let mut n = 0;
                while end < work.len() && n + work[end].1.len() <= MAX_BATCH.max(work[start].1.len()) {
                    n += work[end].1.len();
                    end += 1;
                }
                let chunk = &work[start..end];
                let mut instances = Vec::with_capacity(n);
                for (k, speeds) in chunk {
                    let c = &cp.cells[*k];
                    let soil = study.soil_at(c.c_s_npm, c.d_s_nspm, c.mu_sn);
                    instances.extend(speeds.iter().map(|&v| Instance::new(&soil, v, c.yaw_deg.to_radians())));
                }
                let batch = Batch { model, vehicle: study.vehicle.clone(), integ: study.integ, instances, trace: vec![] };
                let r = backend.soil_trips(&batch, progress)?;
                let mut at = 0;
                for (k, speeds) in chunk {
                    let outs = &r.outcomes[at..at + speeds.len()];
                    at += speeds.len();
                    let next = match &cp.states[*k] {
                        CellState::Ladder => finish_if_resolved(classify_ladder(speeds, outs), res),
                        st @ CellState::Bisect { .. } => bisect_step(st, &outs[0], res),
                        done => done.clone(),
                    };
                    cp.states[*k] = next;
                }
                cp.compute_s += r.elapsed_s;
                cp.instance_steps += r.instance_steps;
                r.outcomes.iter().for_each(|o| cp.run_ends.add(o));
                cp.batches += 1;
                cp.save(dir)?;
                if !after(cp) {
                    return Ok(false);
                }
                start = end;
            }
        }
    }
    Ok(true)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::simulation::soil_trip::EndReason;

    fn o(rolled: bool) -> Outcome {
        Outcome {
            rolled_over: rolled,
            phi_max_deg: if rolled { 90.0 } else { 20.0 },
            t_phi_max_s: 0.5,
            t_rollover_s: rolled.then_some(0.5),
            peak_roll_rate_radps: 3.0,
            lateral_slide_m: -1.0,
            final_speed_mps: 0.0,
            t_end_s: 1.0,
            end: if rolled { EndReason::RolledOver } else { EndReason::Settled },
            diverged: false,
        }
    }

    #[test]
    fn ladder_classification_reports_special_cells_as_such() {
        let v = [1.0, 2.0, 3.0, 4.0];
        let status = |p: &str| match classify_ladder(&v, &p.chars().map(|c| o(c == 'R')).collect::<Vec<_>>()) {
            CellState::Done(r) => Some(r.status),
            _ => None,
        };
        assert_eq!(status("...."), Some(Status::NoneInRange));
        assert_eq!(status("RRRR"), Some(Status::RollsAtMin));
        assert_eq!(status(".R.R"), Some(Status::NonMonotone));
        assert_eq!(status("R.RR"), Some(Status::NonMonotone));
        assert_eq!(status("..RR"), None);
        let mut d: Vec<_> = "..RR".chars().map(|c| o(c == 'R')).collect();
        d[1].diverged = true;
        assert!(matches!(classify_ladder(&v, &d), CellState::Done(CellResult { status: Status::Diverged, .. })));
    }

    #[test]
    fn bisection_stops_at_the_resolution_with_the_smallest_rolling_speed() {
        let v = [1.0, 2.0, 3.0, 4.0];
        // True threshold 2.34: rolls at or above it.
        let truth = 2.34;
        let mut st = classify_ladder(&v, &v.iter().map(|&s| o(s >= truth)).collect::<Vec<_>>());
        let mut rounds = 0;
        while let CellState::Bisect { lo, hi, .. } = st {
            st = bisect_step(&st, &o(0.5 * (lo + hi) >= truth), 0.05);
            rounds += 1;
        }
        let CellState::Done(r) = st else { unreachable!() };
        assert_eq!(r.status, Status::Threshold);
        let (vc, vb) = (r.v_crit_mps.unwrap(), r.v_below_mps.unwrap());
        assert!(vc >= truth && vb < truth && vc - vb <= 0.05 + 1e-12, "{vb} .. {vc}");
        assert_eq!(rounds, 5);
    }

    #[test]
    fn shards_partition_the_grid() {
        assert!(Shard::parse("4/4").is_err() && Shard::parse("1/0").is_err() && Shard::parse("x").is_err());
        let s = Shard::parse("1/3").unwrap();
        assert_eq!((s.i, s.n), (1, 3));
    }
}
