//! The calibration's residual kernel against the CPU reference objective on
//! a measured series (`rollmap bench --series`): candidate evaluations per
//! second on both paths, on the series' own vehicle.

use super::objective::{Candidate, Problem, WINDOW_ROLL_DEG};
use crate::analysis::crosscheck::{sample_instances, Space};
use crate::engine::Backend;
use crate::io::soil::default_soil;
use crate::measured::series::Series;
use anyhow::Result;
use serde::Serialize;

/// One population size of the residual benchmark on one path.
#[derive(Clone, Debug, Serialize)]
pub struct ResidualRow {
    pub backend: String,
    pub n: usize,
    pub elapsed_s: f64,
    pub candidates_per_s: f64,
    pub instance_steps_per_s: f64,
    /// Candidates whose objective came out finite.
    pub finite: usize,
}

#[derive(Clone, Debug, Serialize)]
pub struct ResidualReport {
    pub series: String,
    /// The series' own vehicle (its `vehicle` field).
    pub vehicle: String,
    pub adapter: String,
    pub runs: usize,
    pub steps_per_candidate: f64,
    pub results: Vec<ResidualRow>,
    /// GPU over CPU candidates per second, per size where both ran.
    pub ratios: Vec<(usize, f64)>,
}

/// The calibration's residual kernel against the CPU reference objective on
/// one series: populations of `sizes` candidate soils, each all the series' runs.
pub fn residual_bench(gpu: &Backend, series: &Series, sizes: &[usize], cpu_max: usize) -> Result<ResidualReport> {
    let vehicle = series.vehicle()?;
    let p = Problem::new(series, &vehicle, default_soil()?.v_eps_mps, WINDOW_ROLL_DEG)?;
    let h = p.integ.dt_s;
    let steps_per_candidate: f64 = p.runs.iter().map(|&i| series.runs[i].t_s[p.lens[i] - 1] / h).sum();
    let cpu = Backend::Cpu { f64: true };
    let mut results = vec![];
    let mut ratios = vec![];
    for &n in sizes {
        let cands: Vec<Candidate> = sample_instances(&Space::default(), n, 3, 0.01)
            .iter()
            .map(|i| Candidate { c_s_npm: i.soil.c_s, d_s_nspm: i.soil.d_s, mu_sn: i.soil.mu_sn, effects: Default::default() })
            .collect();
        let mut rates = vec![];
        for (name, ev) in [("gpu", gpu), ("cpu", &cpu)] {
            if name == "cpu" && n > cpu_max {
                continue;
            }
            let t0 = std::time::Instant::now();
            let v = p.objectives(&cands, ev)?;
            let dt = t0.elapsed().as_secs_f64();
            let rate = n as f64 / dt;
            rates.push(rate);
            results.push(ResidualRow {
                backend: ev.name(),
                n,
                elapsed_s: dt,
                candidates_per_s: rate,
                instance_steps_per_s: rate * steps_per_candidate,
                finite: v.iter().filter(|x| x.is_finite()).count(),
            });
        }
        if rates.len() == 2 {
            ratios.push((n, rates[0] / rates[1]));
        }
    }
    Ok(ResidualReport {
        series: series.spec.name.clone(),
        vehicle: vehicle.name.clone(),
        adapter: gpu.name(),
        runs: series.runs.len(),
        steps_per_candidate,
        results,
        ratios,
    })
}
