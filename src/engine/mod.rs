//! The batch engine: many soil-trip instances of one vehicle and model at
//! once, on the GPU (WGSL kernels, f32) or on the CPU reference (rayon, f32 or
//! f64), behind one API so that every study can run on either backend.

pub mod cpu;
pub mod gpu;
pub mod job;
pub mod kernels;
pub mod layout;
pub mod shaders;
pub mod specialization;

pub use job::KernelJob;
pub use kernels::residual::{ResidualBatch, ResidualJob, ResidualSums};
pub use kernels::step_steer::{SteerBatch, SteerResult};

use crate::io::{SoilFile, VehicleFile};
use crate::physics::detectors::{Setting, MAX_DETECTORS, MAX_FIRES};
use crate::physics::soil::SoilParams;
use crate::simulation::sensing_run::{SensingInstance, SensingOutcome, UnitSpec};
use crate::simulation::soil_trip::{bisect_critical, Critical, Integration, ModelKind, Outcome, TraceRow};

/// One instance: a soil bed and a sled run (a cell of a study grid at one speed).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Instance {
    /// The soil bed, effects included, as the physics reads it.
    pub soil: SoilParams<f64>,
    pub speed_mps: f64,
    pub yaw_rad: f64,
}

impl Instance {
    pub fn new(soil: &SoilFile, speed_mps: f64, yaw_rad: f64) -> Self {
        Instance { soil: SoilParams::from_file(soil), speed_mps, yaw_rad }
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
        self.integ.steps()
    }
    pub fn trace_every(&self) -> u32 {
        self.integ.trace_every()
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

/// Sensing runs of the full model (soil trips and road maneuvers) with the
/// simulated unit evaluating every setting at every IMU sample.
#[derive(Clone, Debug)]
pub struct SensingBatch {
    pub vehicle: VehicleFile,
    pub integ: Integration,
    pub unit: UnitSpec,
    /// Every setting of every detector, in the order of the fire times returned.
    pub settings: Vec<Setting<f64>>,
    pub instances: Vec<SensingInstance>,
}

/// Outcomes of a sensing batch, in instance order.
#[derive(Clone, Debug)]
pub struct SensingResult {
    pub outcomes: Vec<SensingOutcome>,
    pub instance_steps: u64,
    pub elapsed_s: f64,
    pub backend: String,
}

impl SensingBatch {
    fn check(&self) -> anyhow::Result<()> {
        anyhow::ensure!(
            self.settings.len() <= MAX_FIRES,
            "sensing: {} settings in all, at most {MAX_FIRES} ({} detectors x {} settings)",
            self.settings.len(),
            MAX_DETECTORS,
            MAX_FIRES / MAX_DETECTORS
        );
        anyhow::ensure!(
            self.settings.iter().all(|s| (s.slot as usize) < MAX_DETECTORS),
            "sensing: a setting's detector slot is >= {MAX_DETECTORS}"
        );
        anyhow::ensure!(self.unit.sample_every >= 1, "sensing: the IMU sample interval must be at least one integration step");
        Ok(())
    }
    /// The steps of the longest run.
    pub fn total_steps(&self) -> u32 {
        self.instances.iter().map(|i| i.maneuver.end_step(&self.integ)).max().unwrap_or(0)
    }
}

/// Which backend to open.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BackendKind {
    /// The WGSL kernels (f32) on the best adapter.
    Gpu,
    /// The CPU reference in f64.
    Cpu,
    /// The CPU reference in f32 (to tell precision from logic).
    CpuF32,
}

/// Where a batch runs: every kernel (soil trips, step steers, calibration
/// residuals) behind one call each, for the GPU and the CPU reference in f32 or f64.
pub enum Backend {
    Cpu { f64: bool },
    Gpu(Box<gpu::GpuEngine>),
}

impl Backend {
    /// Opens a backend; the GPU one says which adapter it uses, in one log line.
    pub fn open(kind: BackendKind) -> Result<Self, gpu::GpuError> {
        Ok(match kind {
            BackendKind::Gpu => {
                let g = gpu::GpuEngine::new()?;
                eprintln!("rollmap: GPU adapter {}", g.adapter_label());
                Backend::Gpu(Box::new(g))
            }
            BackendKind::Cpu => Backend::Cpu { f64: true },
            BackendKind::CpuF32 => Backend::Cpu { f64: false },
        })
    }

    /// Runs a batch of soil trips to completion.
    pub fn soil_trips(&self, batch: &Batch, progress: Option<ProgressFn>) -> anyhow::Result<BatchResult> {
        match self {
            Backend::Cpu { f64: true } => Ok(cpu::soil_trips::<f64>(batch, progress)),
            Backend::Cpu { f64: false } => Ok(cpu::soil_trips::<f32>(batch, progress)),
            Backend::Gpu(g) => Ok(g.soil_trips(batch, progress)?),
        }
    }

    /// The critical sled speed of one cell (bisection, each probe a batch of one run).
    #[allow(clippy::too_many_arguments)]
    pub fn critical_speed(
        &self,
        model: ModelKind,
        vehicle: &VehicleFile,
        soil: &SoilFile,
        yaw_rad: f64,
        lo: f64,
        hi: f64,
        tol: f64,
        integ: &Integration,
    ) -> anyhow::Result<Critical> {
        bisect_critical(lo, hi, tol, |v| {
            let batch =
                Batch { model, vehicle: vehicle.clone(), integ: *integ, instances: vec![Instance::new(soil, v, yaw_rad)], trace: vec![] };
            Ok(self.soil_trips(&batch, None)?.outcomes[0])
        })
    }

    /// Runs a kernel job (step steers, calibration residuals, ...;
    /// engine/job.rs): its check, then its kernel or its CPU mirror.
    pub fn run<J: KernelJob>(&self, job: &J) -> anyhow::Result<J::Output> {
        job.check()?;
        match self {
            Backend::Cpu { f64: true } => Ok(job.cpu::<f64>()),
            Backend::Cpu { f64: false } => Ok(job.cpu::<f32>()),
            Backend::Gpu(g) => Ok(g.run_job(job)?),
        }
    }

    /// Runs sensing runs to completion: per instance the label, the deadline and one fire time per setting.
    pub fn sensing_runs(&self, batch: &SensingBatch, progress: Option<ProgressFn>) -> anyhow::Result<SensingResult> {
        batch.check()?;
        match self {
            Backend::Cpu { f64: true } => Ok(cpu::sensing_runs::<f64>(batch, progress)),
            Backend::Cpu { f64: false } => Ok(cpu::sensing_runs::<f32>(batch, progress)),
            Backend::Gpu(g) => Ok(g.sensing_runs(batch, progress)?),
        }
    }

    /// The backend that cross-checks this one: the CPU reference in f64 for
    /// the GPU; for the CPU reference in f64, the same in f32 (precision only).
    pub fn check_backend(&self) -> Backend {
        match self {
            Backend::Gpu(_) | Backend::Cpu { f64: false } => Backend::Cpu { f64: true },
            Backend::Cpu { f64: true } => Backend::Cpu { f64: false },
        }
    }

    pub fn is_gpu(&self) -> bool {
        matches!(self, Backend::Gpu(_))
    }

    pub fn name(&self) -> String {
        match self {
            Backend::Cpu { f64 } => format!("cpu {} ({} threads)", if *f64 { "f64" } else { "f32" }, rayon::current_num_threads()),
            Backend::Gpu(g) => format!("gpu: {}", g.adapter_label()),
        }
    }
}
