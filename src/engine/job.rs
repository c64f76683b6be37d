//! A kernel job: a batch that runs on either backend through one call,
//! [`Backend::run`](super::Backend::run). The job packs itself for its WGSL
//! kernel (the vehicle uniform, one `Params` per instance, the initial
//! outcomes and binding 5), reads the outcomes back into its results, and
//! runs the same physics on the CPU reference in f32 or f64. The engine does
//! the rest: pipelines from the kernel table, the buffers checked against the
//! adapter's limits, the chunked dispatch until every instance has finished.

use super::kernels::Kernel;
use super::layout::{GpuTraceSample, GpuVehicle};
use crate::physics::real::Real;

/// What a job hands to its kernel.
pub struct Launch<P, O> {
    pub vehicle: GpuVehicle,
    /// One per instance (binding 2).
    pub params: Vec<P>,
    /// Steps of the longest instance; every instance must have finished by then.
    pub total_steps: u32,
    /// Steps between trace samples.
    pub trace_every: u32,
    /// Instances whose traces binding 5 holds (0: none, or binding 5 is an input).
    pub n_traced: usize,
    /// Initial outcomes (binding 4); zeros when None.
    pub outcomes: Option<Vec<O>>,
    /// Binding 5's contents when it is an input (measured samples, settings);
    /// when None it holds the traces.
    pub binding5: Option<Vec<u8>>,
}

/// A batch of one kernel. `Params` and `Outcome` are the Rust twins of the
/// structs its bindings 2 and 4 hold (the kernel table names them).
pub trait KernelJob {
    type Params: bytemuck::Pod;
    type Outcome: bytemuck::Pod;
    type Output;
    const KERNEL: Kernel;

    /// Checks the batch before it runs on either backend.
    fn check(&self) -> anyhow::Result<()> {
        Ok(())
    }
    /// The kernel's inputs.
    fn launch(&self) -> Result<Launch<Self::Params, Self::Outcome>, String>;
    /// An outcome's (status, steps run): the engine's finish test (status >=
    /// STATUS_ROLLED_OVER is finished) and progress read it.
    fn status(o: &Self::Outcome) -> (u32, u32);
    /// The results, from the outcomes and the raw trace samples read back.
    fn finish(
        &self,
        launch: &Launch<Self::Params, Self::Outcome>,
        outcomes: Vec<Self::Outcome>,
        traces: Vec<GpuTraceSample>,
    ) -> Self::Output;
    /// The same batch on the CPU reference in precision `T`: the kernel's mirror.
    fn cpu<T: Real + Send + Sync>(&self) -> Self::Output;
}
