//! The CPU path of the batch API: the CPU reference, parallel over instances (rayon).

use super::{Batch, BatchResult, Progress, ProgressFn};
use crate::physics::params::VehicleParams;
use crate::physics::soil::SoilParams;
use crate::real::Real;
use crate::scenario::run;
use rayon::prelude::*;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::time::Instant;

pub fn run_batch<T: Real + Send + Sync>(batch: &Batch, progress: Option<ProgressFn>) -> BatchResult {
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
            let soil = SoilParams::<T>::from_file(&inst.soil());
            let want_trace = batch.trace.contains(&i);
            let (o, rows) = run(batch.model, &vp, &soil, inst.speed_mps, inst.yaw_rad, &batch.integ, want_trace);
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
