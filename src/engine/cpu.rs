//! The CPU path of the batch API: the CPU reference, parallel over instances (rayon).

use super::{Batch, BatchResult, Progress, ProgressFn, SensingBatch, SensingResult};
use crate::physics::detectors::Setting;
use crate::physics::params::VehicleParams;
use crate::physics::real::Real;
use crate::physics::soil::SoilParams;
use crate::simulation::sensing_run::run_sensing;
use crate::simulation::soil_trip::run_soil_trip;
use rayon::prelude::*;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::time::Instant;

/// Soil trips on the CPU reference.
pub fn soil_trips<T: Real + Send + Sync>(batch: &Batch, progress: Option<ProgressFn>) -> BatchResult {
    let vp = VehicleParams::<T>::from_file(&batch.vehicle);
    let start = Instant::now();
    let done = AtomicUsize::new(0);
    let steps = AtomicU64::new(0);
    let n = batch.instances.len();
    let results: Vec<_> = batch
        .instances
        .par_iter()
        .enumerate()
        .map(|(i, inst)| {
            let soil: SoilParams<T> = inst.soil.cast();
            let want_trace = batch.trace.contains(&i);
            let (o, rows) = run_soil_trip(batch.model, &vp, &soil, inst.speed_mps, inst.yaw_rad, &batch.integ, want_trace);
            let k = (o.t_end_s / batch.integ.dt_s).round() as u64;
            let total = steps.fetch_add(k, Ordering::Relaxed) + k;
            let finished = done.fetch_add(1, Ordering::Relaxed) + 1;
            if let Some(p) = progress {
                if finished.is_multiple_of(256) || finished == n {
                    p(Progress { finished, total: n, instance_steps: total, elapsed_s: start.elapsed().as_secs_f64() });
                }
            }
            (o, rows)
        })
        .collect();
    let elapsed_s = start.elapsed().as_secs_f64();
    let traces = batch.trace.iter().map(|&i| results[i].1.clone()).collect();
    BatchResult {
        outcomes: results.into_iter().map(|r| r.0).collect(),
        traces,
        instance_steps: steps.into_inner(),
        elapsed_s,
        backend: format!("cpu {} ({} threads)", std::any::type_name::<T>(), rayon::current_num_threads()),
    }
}

/// Sensing runs on the CPU reference, parallel over instances.
pub fn sensing_runs<T: Real + Send + Sync>(batch: &SensingBatch, progress: Option<ProgressFn>) -> SensingResult {
    let vp = VehicleParams::<T>::from_file(&batch.vehicle);
    let settings: Vec<Setting<T>> = batch.settings.iter().map(|s| s.cast::<T>()).collect();
    let start = Instant::now();
    let done = AtomicUsize::new(0);
    let steps = AtomicU64::new(0);
    let n = batch.instances.len();
    let outcomes: Vec<_> = batch
        .instances
        .par_iter()
        .map(|inst| {
            let o = run_sensing(&vp, inst, &settings, &batch.unit, &batch.integ);
            let k = (o.t_end_s / batch.integ.dt_s).round() as u64;
            let total = steps.fetch_add(k, Ordering::Relaxed) + k;
            let finished = done.fetch_add(1, Ordering::Relaxed) + 1;
            if let Some(p) = progress {
                if finished.is_multiple_of(64) || finished == n {
                    p(Progress { finished, total: n, instance_steps: total, elapsed_s: start.elapsed().as_secs_f64() });
                }
            }
            o
        })
        .collect();
    SensingResult {
        outcomes,
        instance_steps: steps.into_inner(),
        elapsed_s: start.elapsed().as_secs_f64(),
        backend: format!("cpu {} ({} threads)", std::any::type_name::<T>(), rayon::current_num_threads()),
    }
}
