//! GPU vs CPU reference cross-check: random instances over the whole parameter
//! space, run on the GPU (f32) and on the CPU reference in f32 and f64.
//!
//! An instance within a small margin of its own critical speed may honestly
//! flip its outcome between precisions: such instances are found by running
//! the f64 reference at speed (1 - m) and (1 + m) and counted apart.

use crate::engine::{Backend, Batch, BatchResult, Instance};
use crate::io::VehicleFile;
use crate::physics::effects::EFFECTS;
use crate::physics::soil::SoilParams;
use crate::simulation::soil_trip::{Integration, ModelKind, Outcome, TraceRow};
use anyhow::Result;
use rand::{Rng, SeedableRng};
use serde::Serialize;

/// The sampled parameter space (log-uniform where the range spans decades).
#[derive(Clone, Copy, Debug, Serialize)]
pub struct Space {
    pub c_s_npm: (f64, f64),
    pub d_s_nspm: (f64, f64),
    pub mu_sn: (f64, f64),
    pub speed_mps: (f64, f64),
    pub yaw_deg: (f64, f64),
}

impl Default for Space {
    fn default() -> Self {
        Space { c_s_npm: (1.0e3, 1.0e5), d_s_nspm: (50.0, 5.0e3), mu_sn: (1.0e-3, 1.0), speed_mps: (1.0, 10.0), yaw_deg: (0.0, 90.0) }
    }
}

pub fn sample_instances(space: &Space, n: usize, seed: u64, v_eps_mps: f64) -> Vec<Instance> {
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let mut log = |r: (f64, f64)| (r.0.ln() + rng.random::<f64>() * (r.1.ln() - r.0.ln())).exp();
    let mut out = Vec::with_capacity(n);
    for _ in 0..n {
        let c_s = log(space.c_s_npm);
        let d_s = log(space.d_s_nspm);
        let mu = log(space.mu_sn);
        let soil = SoilParams { rigid: false, c_s, d_s, mu_sn: mu, v_eps: v_eps_mps, shear_on_slip: false, effects: Default::default() };
        out.push(Instance { soil, speed_mps: 0.0, yaw_rad: 0.0 });
    }
    for inst in out.iter_mut() {
        inst.speed_mps = space.speed_mps.0 + rng.random::<f64>() * (space.speed_mps.1 - space.speed_mps.0);
        inst.yaw_rad = (space.yaw_deg.0 + rng.random::<f64>() * (space.yaw_deg.1 - space.yaw_deg.0)).to_radians();
    }
    out
}

/// The same instances with one effect of the effects library switched on in
/// each (in turn, in the order of the effects table), its parameters drawn
/// log-uniformly over their typical range, so that the
/// cross-check covers the effects' WGSL mirrors too.
pub fn with_random_effects(instances: &[Instance], seed: u64) -> Vec<Instance> {
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let mut log = |lo: f64, hi: f64| (lo.ln() + rng.random::<f64>() * (hi.ln() - lo.ln())).exp();
    instances
        .iter()
        .enumerate()
        .map(|(i, inst)| {
            let mut e = crate::io::soil::EffectsSpec::default();
            let def = &EFFECTS[i % EFFECTS.len()];
            for p in def.params {
                e.set(p.name, log(p.typical.0, p.typical.1));
            }
            Instance { soil: SoilParams { effects: e, ..inst.soil }, ..*inst }
        })
        .collect()
}

/// Agreement of one backend with the f64 reference.
#[derive(Clone, Debug, Serialize)]
pub struct Agreement {
    /// Share of instances outside the near-threshold margin with the same rolled_over.
    pub outcome_agreement: f64,
    pub disagreements: usize,
    /// Largest |phi_max| difference among instances with the same outcome [deg].
    pub max_phi_max_err_deg: f64,
    /// Largest difference of the time of rollover among instances that both rolled [s].
    pub max_t_rollover_err_s: f64,
    /// Outcome flips among the near-threshold instances (honest precision effects).
    pub near_threshold_flips: usize,
}

#[derive(Clone, Debug, Serialize)]
pub struct ModelReport {
    pub model: &'static str,
    pub n: usize,
    pub rolled_over: usize,
    pub diverged_gpu: usize,
    pub diverged_cpu: usize,
    pub near_threshold: usize,
    pub near_threshold_margin: f64,
    pub gpu_vs_cpu_f64: Agreement,
    pub gpu_vs_cpu_f32: Agreement,
    pub cpu_f32_vs_cpu_f64: Agreement,
    pub trace: TraceCheck,
    pub precision: PrecisionCheck,
    pub gpu_instance_steps_per_s: f64,
    pub cpu_f64_instance_steps_per_s: f64,
}

/// Sample-by-sample comparison of GPU and CPU f32 traces of a few instances.
#[derive(Clone, Debug, Serialize)]
pub struct TraceCheck {
    pub instances: Vec<usize>,
    pub samples: usize,
    pub max_roll_err_deg: f64,
    pub max_gyro_x_err_radps: f64,
    pub max_acc_y_err_mps2: f64,
    /// Tolerances the comparison is held to (stated, not tuned per run).
    pub tol_roll_deg: f64,
    pub tol_gyro_x_radps: f64,
    pub tol_acc_y_mps2: f64,
    /// Trace comparison window [s]: until the first of the two ends.
    pub passed: bool,
}

/// The f32 error of the roll rate of the paper's runs (the default soil,
/// 20 and 24 km/h, yaw 0: the soil trips where f32 errs most), the GPU and
/// the CPU reference in f32 each against the CPU reference in f64, up to
/// PRECISION_ROLL_DEG of roll. The GPU should stay within
/// F32_GYRO_BOUND_RADPS, about as close as its CPU mirror (ratio near 1 or
/// below). Where a shader compiler folds the compensated sums away
/// (docs/model.md "Integration"), or where a GPU's less accurate math
/// functions meet a cancelling formula, it does not.
#[derive(Clone, Debug, Serialize)]
pub struct PrecisionCheck {
    pub samples: usize,
    pub gpu_vs_f64_max_gyro_x_radps: f64,
    pub cpu_f32_vs_f64_max_gyro_x_radps: f64,
    /// gpu_vs_f64 / cpu_f32_vs_f64.
    pub ratio: f64,
    /// F32_GYRO_BOUND_RADPS, and whether gpu_vs_f64 stays within it.
    pub bound_radps: f64,
    pub within_bound: bool,
}

/// How far an f32 soil trip's roll rate may stray from f64 on the paper's
/// runs [rad/s]: a twentieth of the gyro noise of the shipped series (0.02
/// rad/s); tests/rigid_body.rs (CPU mirror) and tests/gpu_crosscheck.rs
/// (GPU). On lavapipe the GPU errs by 2.0e-4, the CPU mirror by 4.6e-4; the
/// compensated sums folded away (tried once) 6.7e-3, z_S's gain as 1 - exp(-x)
/// (soil.rs `exp_gain_series`) 1.9e-3.
pub const F32_GYRO_BOUND_RADPS: f64 = 1e-3;

/// Roll angle up to which [`PrecisionCheck`] compares the traces [deg]
/// (beyond, a contact event's timing rather than the rounding decides).
pub const PRECISION_ROLL_DEG: f64 = 45.0;
/// The sled speeds of [`PrecisionCheck`] [km/h].
pub const PRECISION_KMH: [f64; 2] = [20.0, 24.0];

/// The largest roll-rate difference [rad/s] of `trace` from `reference`
/// while the reference's roll stays below `roll_deg`, and the samples
/// compared.
pub fn max_gyro_x_diff(trace: &[TraceRow], reference: &[TraceRow], roll_deg: f64) -> (usize, f64) {
    let n = reference.iter().take_while(|r| r.roll_deg.abs() < roll_deg).count().min(trace.len());
    (n, (0..n).map(|k| (trace[k].gyro_x_radps - reference[k].gyro_x_radps).abs()).fold(0.0, f64::max))
}

fn precision_check(gpu: &[Vec<TraceRow>], cpu32: &[Vec<TraceRow>], cpu64: &[Vec<TraceRow>]) -> PrecisionCheck {
    let (mut g, mut c, mut samples) = (0.0f64, 0.0f64, 0);
    for ((a, b), r) in gpu.iter().zip(cpu32).zip(cpu64) {
        let (n, dg) = max_gyro_x_diff(a, r, PRECISION_ROLL_DEG);
        let (_, dc) = max_gyro_x_diff(b, r, PRECISION_ROLL_DEG);
        (g, c, samples) = (g.max(dg), c.max(dc), samples + n);
    }
    PrecisionCheck {
        samples,
        gpu_vs_f64_max_gyro_x_radps: g,
        cpu_f32_vs_f64_max_gyro_x_radps: c,
        ratio: g / c,
        bound_radps: F32_GYRO_BOUND_RADPS,
        within_bound: g < F32_GYRO_BOUND_RADPS,
    }
}

/// Tolerances of the trace-level check, GPU vs CPU f32 over the first 0.5 s of
/// instances away from their threshold.
pub const TRACE_TOL_ROLL_DEG: f64 = 0.01;
pub const TRACE_TOL_GYRO_X_RADPS: f64 = 0.005;
pub const TRACE_TOL_ACC_Y_MPS2: f64 = 0.1;
pub const TRACE_WINDOW_S: f64 = 0.5;

fn compare(a: &[Outcome], b: &[Outcome], near: &[bool]) -> Agreement {
    let mut agree = 0;
    let mut outside = 0;
    let mut flips = 0;
    let mut dphi = 0.0f64;
    let mut dt = 0.0f64;
    for i in 0..a.len() {
        if a[i].diverged || b[i].diverged {
            continue;
        }
        let same = a[i].rolled_over == b[i].rolled_over;
        if near[i] {
            flips += (!same) as usize;
        } else {
            outside += 1;
            agree += same as usize;
        }
        if same {
            dphi = dphi.max((a[i].phi_max_deg - b[i].phi_max_deg).abs());
            if let (Some(x), Some(y)) = (a[i].t_rollover_s, b[i].t_rollover_s) {
                dt = dt.max((x - y).abs());
            }
        }
    }
    Agreement {
        outcome_agreement: if outside > 0 { agree as f64 / outside as f64 } else { 1.0 },
        disagreements: outside - agree,
        max_phi_max_err_deg: dphi,
        max_t_rollover_err_s: dt,
        near_threshold_flips: flips,
    }
}

fn trace_check(gpu: &[Vec<TraceRow>], cpu: &[Vec<TraceRow>], instances: Vec<usize>) -> TraceCheck {
    let (mut roll, mut gyro, mut acc, mut samples) = (0.0f64, 0.0f64, 0.0f64, 0);
    for (g, c) in gpu.iter().zip(cpu) {
        for (a, b) in g.iter().zip(c).take_while(|(a, _)| a.t_s <= TRACE_WINDOW_S + 1e-9) {
            roll = roll.max((a.roll_deg - b.roll_deg).abs());
            gyro = gyro.max((a.gyro_x_radps - b.gyro_x_radps).abs());
            acc = acc.max((a.acc_y_mps2 - b.acc_y_mps2).abs());
            samples += 1;
        }
    }
    TraceCheck {
        instances,
        samples,
        max_roll_err_deg: roll,
        max_gyro_x_err_radps: gyro,
        max_acc_y_err_mps2: acc,
        tol_roll_deg: TRACE_TOL_ROLL_DEG,
        tol_gyro_x_radps: TRACE_TOL_GYRO_X_RADPS,
        tol_acc_y_mps2: TRACE_TOL_ACC_Y_MPS2,
        passed: samples > 0 && roll <= TRACE_TOL_ROLL_DEG && gyro <= TRACE_TOL_GYRO_X_RADPS && acc <= TRACE_TOL_ACC_Y_MPS2,
    }
}

/// Runs the cross-check of one model.
pub fn crosscheck_model(
    gpu: &Backend,
    vehicle: &VehicleFile,
    model: ModelKind,
    instances: &[Instance],
    margin: f64,
    n_traces: usize,
) -> Result<ModelReport> {
    let integ = Integration::default();
    let batch = |insts: Vec<Instance>, trace: Vec<usize>| Batch { model, vehicle: vehicle.clone(), integ, instances: insts, trace };
    let base = batch(instances.to_vec(), vec![]);
    let cpu64 = Backend::Cpu { f64: true };
    let cpu32 = Backend::Cpu { f64: false };
    let g: BatchResult = gpu.soil_trips(&base, None)?;
    let c64 = cpu64.soil_trips(&base, None)?;
    let c32 = cpu32.soil_trips(&base, None)?;
    let scaled = |f: f64| instances.iter().map(|i| Instance { speed_mps: i.speed_mps * f, ..*i }).collect::<Vec<_>>();
    let lo = cpu64.soil_trips(&batch(scaled(1.0 - margin), vec![]), None)?;
    let hi = cpu64.soil_trips(&batch(scaled(1.0 + margin), vec![]), None)?;
    let near: Vec<bool> = (0..instances.len()).map(|i| lo.outcomes[i].rolled_over != hi.outcomes[i].rolled_over).collect();
    // Trace a few instances away from their threshold: rolling and not rolling ones.
    let mut traced: Vec<usize> = vec![];
    for want in [true, false] {
        traced.extend((0..instances.len()).filter(|&i| !near[i] && c64.outcomes[i].rolled_over == want).take(n_traces.div_ceil(2)));
    }
    let tb = batch(traced.iter().map(|&i| instances[i]).collect(), (0..traced.len()).collect());
    let gt = gpu.soil_trips(&tb, None)?;
    let ct = cpu32.soil_trips(&tb, None)?;
    // The paper's runs, traced on all three.
    let soil = crate::io::soil::default_soil()?;
    let pb = batch(PRECISION_KMH.iter().map(|k| Instance::new(&soil, k / 3.6, 0.0)).collect(), (0..PRECISION_KMH.len()).collect());
    let (pg, p32, p64) = (gpu.soil_trips(&pb, None)?, cpu32.soil_trips(&pb, None)?, cpu64.soil_trips(&pb, None)?);
    Ok(ModelReport {
        model: model.name(),
        n: instances.len(),
        rolled_over: c64.outcomes.iter().filter(|o| o.rolled_over).count(),
        diverged_gpu: g.outcomes.iter().filter(|o| o.diverged).count(),
        diverged_cpu: c64.outcomes.iter().filter(|o| o.diverged).count(),
        near_threshold: near.iter().filter(|&&x| x).count(),
        near_threshold_margin: margin,
        gpu_vs_cpu_f64: compare(&g.outcomes, &c64.outcomes, &near),
        gpu_vs_cpu_f32: compare(&g.outcomes, &c32.outcomes, &near),
        cpu_f32_vs_cpu_f64: compare(&c32.outcomes, &c64.outcomes, &near),
        trace: trace_check(&gt.traces, &ct.traces, traced),
        precision: precision_check(&pg.traces, &p32.traces, &p64.traces),
        gpu_instance_steps_per_s: g.instance_steps_per_s(),
        cpu_f64_instance_steps_per_s: c64.instance_steps_per_s(),
    })
}

/// GPU vs CPU f32 on step steers (the on-road maneuvers).
#[derive(Clone, Debug, Serialize)]
pub struct SteerCheck {
    pub n: usize,
    /// Share of maneuvers with the same spun_out and rolled_over.
    pub outcome_agreement: f64,
    pub max_yaw_rate_ss_err_radps: f64,
    pub max_ay_ss_err_mps2: f64,
}

/// Step steers over speeds 0.5-6 m/s and inputs +-5..40 deg, GPU vs CPU f32.
pub fn crosscheck_step_steer(gpu: &Backend, vehicle: &VehicleFile, n: usize, seed: u64) -> Result<SteerCheck> {
    use crate::engine::SteerBatch;
    use crate::simulation::step_steer::StepSteer;
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let maneuvers: Vec<StepSteer> = (0..n)
        .map(|_| {
            let speed = 0.5 + 5.5 * rng.random::<f64>();
            let mag = 5.0 + 35.0 * rng.random::<f64>();
            StepSteer::new(speed, if rng.random::<bool>() { mag } else { -mag })
        })
        .collect();
    let integ = Integration { t_end_s: maneuvers[0].t_end_s, ..Integration::default() };
    let batch = SteerBatch { vehicle: vehicle.clone(), integ, maneuvers, trace: false };
    let g = gpu.run(&batch)?.outcomes;
    let c = Backend::Cpu { f64: false }.run(&batch)?.outcomes;
    let same = g.iter().zip(&c).filter(|(a, b)| a.spun_out == b.spun_out && a.rolled_over == b.rolled_over).count();
    let both = g.iter().zip(&c).filter(|(a, b)| !a.spun_out && !b.spun_out && !a.rolled_over && !b.rolled_over);
    let (mut dy, mut da) = (0.0f64, 0.0f64);
    for (a, b) in both {
        dy = dy.max((a.yaw_rate_ss_radps - b.yaw_rate_ss_radps).abs());
        da = da.max((a.ay_ss_mps2 - b.ay_ss_mps2).abs());
    }
    Ok(SteerCheck { n, outcome_agreement: same as f64 / n.max(1) as f64, max_yaw_rate_ss_err_radps: dy, max_ay_ss_err_mps2: da })
}
