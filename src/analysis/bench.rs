//! Benchmarks of the batch engine: instance-steps per second of each model on
//! the GPU and CPU paths (one run, so that the ratio compares like with
//! like). (The calibration's residual kernel: calibrate::bench.)
//! `rollmap bench` prints these reports; `scripts/device-check.sh` collects them.

use crate::analysis::crosscheck::{sample_instances, Space};
use crate::engine::layout::BYTES_PER_INSTANCE;
use crate::engine::{Backend, Batch, BatchResult, Progress};
use crate::io::{soil::default_soil, VehicleFile};
use crate::simulation::soil_trip::{Integration, ModelKind};
use anyhow::Result;
use serde::Serialize;

/// What to benchmark.
#[derive(Clone, Debug)]
pub struct BenchSpec {
    /// Batch sizes.
    pub sizes: Vec<usize>,
    pub models: Vec<ModelKind>,
    /// Simulated time per instance [s].
    pub t_end_s: f64,
    /// The CPU path only at sizes up to this.
    pub cpu_max: usize,
    /// Each measurement this many times, keeping the fastest.
    pub repeat: usize,
}

/// One (model, path, size) measurement, the fastest of its repeats.
#[derive(Clone, Debug, Serialize)]
pub struct BenchRow {
    pub model: String,
    /// `gpu` or `cpu`.
    pub backend: String,
    pub backend_detail: String,
    pub n: usize,
    pub instance_steps: u64,
    pub elapsed_s: f64,
    pub instance_steps_per_s: f64,
}

#[derive(Clone, Debug, Serialize)]
pub struct Ratio {
    pub model: String,
    pub n: usize,
    pub gpu_over_cpu: f64,
}

/// The cost of one full-model instance-step in simplified ones.
#[derive(Clone, Debug, Serialize)]
pub struct CostRatio {
    pub n: usize,
    pub backend: String,
    pub full_over_simplified_cost: f64,
}

#[derive(Clone, Debug, Serialize)]
pub struct BenchReport {
    pub adapter: String,
    pub cpu: String,
    pub vehicle: String,
    pub bytes_per_instance: usize,
    pub steps_per_instance: u64,
    pub results: Vec<BenchRow>,
    pub ratios: Vec<Ratio>,
    pub cost_ratios: Vec<CostRatio>,
}

/// Soil trips of random instances over the cross-check's space, every model
/// on the GPU and (up to `cpu_max`) the CPU path. The repeats go round every
/// model and path in turn, so that a spell of a busy machine slows all of
/// them, not the one being timed. `progress(label, p)` is told of each batch.
pub fn soil_trip_bench(
    gpu: &Backend,
    vehicle: &VehicleFile,
    spec: &BenchSpec,
    progress: &(dyn Fn(&str, Progress) + Sync),
) -> Result<BenchReport> {
    anyhow::ensure!(!spec.sizes.is_empty() && spec.sizes.iter().all(|&n| n > 0 && n <= 10_000_000), "sizes: each in [1, 1e7]");
    anyhow::ensure!(spec.t_end_s > 0.0 && spec.t_end_s <= 10.0, "t_end_s: must lie in (0, 10]");
    let cpu = Backend::Cpu { f64: false };
    let integ = Integration { t_end_s: spec.t_end_s, ..Default::default() };
    let v_eps = default_soil()?.v_eps_mps;
    let mut report = BenchReport {
        adapter: gpu.name(),
        cpu: cpu.name(),
        vehicle: vehicle.name.clone(),
        bytes_per_instance: BYTES_PER_INSTANCE,
        steps_per_instance: integ.steps() as u64,
        results: vec![],
        ratios: vec![],
        cost_ratios: vec![],
    };
    for &n in &spec.sizes {
        let instances = sample_instances(&Space::default(), n, 7, v_eps);
        let runs: Vec<(ModelKind, &str, &Backend)> = spec
            .models
            .iter()
            .flat_map(|&m| [(m, "gpu", gpu), (m, "cpu", &cpu)])
            .filter(|&(_, name, _)| name == "gpu" || n <= spec.cpu_max)
            .collect();
        let mut best: Vec<Option<BatchResult>> = vec![None; runs.len()];
        for _ in 0..spec.repeat.max(1) {
            for (k, &(model, name, be)) in runs.iter().enumerate() {
                let batch = Batch { model, vehicle: vehicle.clone(), integ, instances: instances.clone(), trace: vec![] };
                let label = format!("{} {name} n={n}", model.name());
                let r = be.soil_trips(&batch, Some(&|p| progress(&label, p)))?;
                if best[k].as_ref().is_none_or(|b| r.elapsed_s < b.elapsed_s) {
                    best[k] = Some(r);
                }
            }
        }
        for (k, &(model, name, be)) in runs.iter().enumerate() {
            let r = best[k].as_ref().expect("at least one repeat");
            report.results.push(BenchRow {
                model: model.name().into(),
                backend: name.into(),
                backend_detail: be.name(),
                n,
                instance_steps: r.instance_steps,
                elapsed_s: r.elapsed_s,
                instance_steps_per_s: r.instance_steps_per_s(),
            });
        }
    }
    let rate = |m: &str, b: &str, n: usize| {
        report.results.iter().find(|r| r.model == m && r.backend == b && r.n == n).map(|r| r.instance_steps_per_s)
    };
    let mut ratios = vec![];
    let mut costs = vec![];
    for &n in &spec.sizes {
        for m in &spec.models {
            if let (Some(g), Some(c)) = (rate(m.name(), "gpu", n), rate(m.name(), "cpu", n)) {
                ratios.push(Ratio { model: m.name().into(), n, gpu_over_cpu: g / c });
            }
        }
        for b in ["gpu", "cpu"] {
            if let (Some(f), Some(s)) = (rate(ModelKind::Full.name(), b, n), rate(ModelKind::Simplified.name(), b, n)) {
                costs.push(CostRatio { n, backend: b.into(), full_over_simplified_cost: s / f });
            }
        }
    }
    report.ratios = ratios;
    report.cost_ratios = costs;
    Ok(report)
}
