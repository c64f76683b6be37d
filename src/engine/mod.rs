//! The batch engine: many soil-trip instances of one vehicle and model at
//! once, on the GPU (WGSL kernels, f32) or on the CPU reference (rayon, f32 or
//! f64), behind one API so that every study can run on either backend.

pub mod cpu;
pub mod gpu;
pub mod layout;
pub mod shaders;

use crate::data::{SoilFile, VehicleFile};
use crate::scenario::{Integration, ModelKind, Outcome, TraceRow};
use serde::Serialize;

/// One instance: a soil and a sled run (a cell of a study grid at one speed).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Instance {
    pub rigid: bool,
    pub c_s_npm: f64,
    pub d_s_nspm: f64,
    pub mu_sn: f64,
    pub v_eps_mps: f64,
    pub speed_mps: f64,
    pub yaw_rad: f64,
    /// Effects the baseline lacks (CPU backend only so far).
    pub effects: crate::data::soil::EffectsSpec,
}

impl Instance {
    pub fn new(soil: &SoilFile, speed_mps: f64, yaw_rad: f64) -> Self {
        Instance {
            rigid: soil.rigid,
            c_s_npm: soil.c_s_npm,
            d_s_nspm: soil.d_s_nspm,
            mu_sn: soil.mu_sn,
            v_eps_mps: soil.v_eps_mps,
            speed_mps,
            yaw_rad,
            effects: soil.effects,
        }
    }

    pub fn soil(&self) -> SoilFile {
        SoilFile { rigid: self.rigid, ..SoilFile::bed(self.c_s_npm, self.d_s_nspm, self.mu_sn, self.v_eps_mps, self.effects) }
    }
}

/// A batch: one vehicle and model, integration settings, many instances, and
/// the indices of the instances whose sampled traces are wanted.
#[derive(Clone, Debug)]
pub struct Batch {
    pub model: ModelKind,
    pub vehicle: VehicleFile,
    pub integ: Integration,
    pub instances: Vec<Instance>,
    pub trace: Vec<usize>,
}

impl Batch {
    pub fn total_steps(&self) -> u32 {
        (self.integ.t_end_s / self.integ.dt_s).round() as u32
    }
    pub fn trace_every(&self) -> u32 {
        ((self.integ.trace_dt_s / self.integ.dt_s).round() as u32).max(1)
    }
}

/// Results of a batch, in instance order.
#[derive(Clone, Debug)]
pub struct BatchResult {
    pub outcomes: Vec<Outcome>,
    /// One trace per entry of `Batch::trace`.
    pub traces: Vec<Vec<TraceRow>>,
    /// Steps actually integrated, summed over instances (finished instances stop early).
    pub instance_steps: u64,
    pub elapsed_s: f64,
    /// Which backend ran it, e.g. `gpu: llvmpipe (Vulkan, Cpu)` or `cpu f64 (2 threads)`.
    pub backend: String,
}

impl BatchResult {
    pub fn instance_steps_per_s(&self) -> f64 {
        self.instance_steps as f64 / self.elapsed_s.max(1e-12)
    }
}

/// Progress of a running batch, reported after each chunk.
#[derive(Clone, Copy, Debug)]
pub struct Progress {
    pub finished: usize,
    pub total: usize,
    pub instance_steps: u64,
    pub elapsed_s: f64,
}

/// A progress observer (the CLI draws an indicatif bar with it).
pub type ProgressFn<'a> = &'a (dyn Fn(Progress) + Sync);

/// Where a batch runs.
pub enum Backend {
    Cpu { f64: bool },
    Gpu(Box<gpu::GpuEngine>),
}

impl Backend {
    pub fn run(&self, batch: &Batch, progress: Option<ProgressFn>) -> anyhow::Result<BatchResult> {
        match self {
            Backend::Cpu { f64: true } => Ok(cpu::run_batch::<f64>(batch, progress)),
            Backend::Cpu { f64: false } => Ok(cpu::run_batch::<f32>(batch, progress)),
            Backend::Gpu(g) => Ok(g.run(batch, progress)?),
        }
    }

    pub fn name(&self) -> String {
        match self {
            Backend::Cpu { f64 } => format!("cpu {} ({} threads)", if *f64 { "f64" } else { "f32" }, rayon::current_num_threads()),
            Backend::Gpu(g) => format!("gpu: {}", g.adapter_label()),
        }
    }
}
