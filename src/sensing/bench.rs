//! The sensing kernel against the soil-trip kernel on the same load
//! (`rollmap bench --sensing FILE`): the soil trips of a sensing study's
//! ensemble, run once by the sensing kernel with every detector setting of
//! the study and once by the soil-trip kernel (the same trips, the same end
//! rules, no unit), timed in turn, best of `repeat`; instance-steps per
//! second of each and their ratio.

use super::ensemble::Member;
use super::run::{batch_of, fit_observers, shard_members};
use super::spec::SensingStudy;
use crate::engine::{Backend, Batch, Instance};
use crate::simulation::sensing_run::Maneuver;
use crate::simulation::soil_trip::ModelKind;
use crate::study::shard::Shard;
use anyhow::Result;
use serde::Serialize;

#[derive(Clone, Debug, Serialize)]
pub struct SensingBench {
    pub study: String,
    pub backend: String,
    /// Soil trips run by each kernel, and the settings the sensing kernel evaluated.
    pub soil_trips: usize,
    pub settings: usize,
    pub instance_steps: u64,
    pub sensing_instance_steps_per_s: f64,
    pub soil_trip_instance_steps_per_s: f64,
    /// sensing / soil trip.
    pub ratio: f64,
}

/// Runs the comparison on `backend`, on every soil trip of the ensemble or
/// on at most `max_trips` of them, evenly spread over it (every k-th).
pub fn sensing_bench(study: &SensingStudy, backend: &Backend, repeat: usize, max_trips: Option<usize>) -> Result<SensingBench> {
    anyhow::ensure!(max_trips != Some(0), "--trips: at least one soil trip");
    let fitted = study.with_observers(&fit_observers(study, backend)?);
    let mut members: Vec<Member> =
        shard_members(&fitted, Shard::whole()).into_iter().filter(|m| m.condition.maneuver == "soil_trip").collect();
    if let Some(max) = max_trips {
        let every = members.len().div_ceil(max).max(1);
        members = members.into_iter().step_by(every).collect();
    }
    let refs: Vec<&Member> = members.iter().collect();
    let sensing = batch_of(&fitted, &refs);
    let trips = Batch {
        model: ModelKind::Full,
        vehicle: fitted.vehicle.clone(),
        integ: fitted.integ,
        instances: members
            .iter()
            .filter_map(|m| match m.instance.maneuver {
                Maneuver::SoilTrip { soil, speed_mps, yaw_rad } => Some(Instance { soil, speed_mps, yaw_rad }),
                _ => None,
            })
            .collect(),
        trace: vec![],
    };
    let (mut best_s, mut best_t, mut steps) = (0.0f64, 0.0f64, 0u64);
    for _ in 0..repeat.max(1) {
        let r = backend.sensing_runs(&sensing, None)?;
        best_s = best_s.max(r.instance_steps as f64 / r.elapsed_s.max(1e-9));
        steps = r.instance_steps;
        let t = backend.soil_trips(&trips, None)?;
        best_t = best_t.max(t.instance_steps as f64 / t.elapsed_s.max(1e-9));
    }
    Ok(SensingBench {
        study: fitted.spec.name.clone(),
        backend: backend.name(),
        soil_trips: members.len(),
        settings: sensing.settings.len(),
        instance_steps: steps,
        sensing_instance_steps_per_s: best_s,
        soil_trip_instance_steps_per_s: best_t,
        ratio: best_s / best_t.max(1e-9),
    })
}
