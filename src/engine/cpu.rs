//! The CPU path of the batch API: the CPU reference, parallel over instances (rayon).

use super::{Batch, BatchResult, Progress, ProgressFn, ResidualBatch, ResidualSums, SensingBatch, SensingResult, SteerBatch, SteerResult};
use crate::physics::detectors::Setting;
use crate::physics::driver::Driver;
use crate::physics::full::{full_initial_state, full_observe, full_rates, full_step};
use crate::physics::params::VehicleParams;
use crate::physics::real::Real;
use crate::physics::soil::SoilParams;
use crate::physics::Observation;
use crate::simulation::sensing_run::run_sensing;
use crate::simulation::soil_trip::run_soil_trip;
use crate::simulation::step_steer::run_step_steer;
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

/// Step steers on the CPU reference, parallel over maneuvers.
pub fn step_steers<T: Real + Send + Sync>(batch: &SteerBatch) -> SteerResult {
    let vp = VehicleParams::<T>::from_file(&batch.vehicle);
    let runs: Vec<_> = batch.maneuvers.par_iter().map(|m| run_step_steer(&vp, m, &batch.integ, batch.trace)).collect();
    let traces = if batch.trace { runs.iter().map(|r| r.1.clone()).collect() } else { vec![] };
    SteerResult { outcomes: runs.into_iter().map(|r| r.0).collect(), traces }
}

/// The residual sums on the CPU reference: mirror of shaders/residual.wgsl
/// (a sample is taken once the time is within half a step of it; samples at
/// first contact see the initial state), parallel over jobs.
pub fn residuals<T: Real + Send + Sync>(batch: &ResidualBatch) -> Vec<ResidualSums> {
    let vp = VehicleParams::<T>::from_file(&batch.vehicle);
    let h = batch.integ.dt_s;
    let hh = T::c(h);
    batch
        .jobs
        .par_iter()
        .map(|j| {
            let soil: SoilParams<T> = j.instance.soil.cast();
            let samples = &batch.measured[j.run][..j.samples];
            let mut st = full_initial_state(&vp, T::c(j.instance.speed_mps), T::c(j.instance.yaw_rad));
            let mut out = ResidualSums::default();
            let mut next = 0;
            let accumulate = |out: &mut ResidualSums, next: &mut usize, o: &Observation<T>, t: f64| {
                while *next < samples.len() && t + 0.5 * h >= samples[*next].t as f64 {
                    accumulate_residual(out, &samples[*next], o);
                    *next += 1;
                }
            };
            let first = full_observe(&vp, &st, &full_rates(&vp, &soil, &st, &Driver::none(), hh));
            accumulate(&mut out, &mut next, &first, 0.0);
            let mut step = 0u64;
            while next < samples.len() {
                let r = full_step(&vp, &soil, &mut st, &Driver::none(), hh);
                step += 1;
                let o = full_observe(&vp, &st, &r);
                if o.diverged {
                    out.diverged = true;
                    break;
                }
                accumulate(&mut out, &mut next, &o, step as f64 * h);
            }
            out
        })
        .collect()
}

/// Adds the residuals measured - simulated of one sample to the sums.
fn accumulate_residual<T: Real>(out: &mut ResidualSums, m: &super::layout::GpuMeasuredSample, o: &Observation<T>) {
    let sim = [o.gyro.x, o.gyro.y, o.gyro.z, o.acc.x, o.acc.y, o.acc.z].map(|x| x.f64());
    let meas = [m.gyro[0], m.gyro[1], m.gyro[2], m.acc[0], m.acc[1], m.acc[2]];
    for c in 0..6 {
        if m.mask & (1 << c) != 0 {
            let r = meas[c] as f64 - sim[c];
            out.sum[c] += r;
            out.sq[c] += r * r;
            out.n[c] += 1.0;
        }
    }
    if m.mask & (1 << 6) != 0 {
        let r = m.roll_deg as f64 - o.phi.f64().to_degrees();
        out.roll_sq += r * r;
        out.roll_n += 1.0;
    }
}
