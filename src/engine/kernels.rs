//! The kernel table: every kernel of the engine, its WGSL root file and the
//! structs its bindings hold, and the WGSL files they are composed from.
//! Adding a kernel touches three files (docs/architecture.md): its root file
//! in `shaders/`, its job in `kernels/` (the Rust twins of its structs, the
//! packing of a batch, the CPU mirror: a [`KernelJob`](super::job::KernelJob)),
//! and this one (a variant of [`Kernel`], a row of [`KERNELS`], a line of
//! [`FILES`], a `mod` line). The soil trips and sensing runs predate the
//! job trait and keep their own dispatch in engine/gpu.rs and engine/cpu.rs
//! (per-batch specialization, progress, splitting above the binding limit).

pub mod residual;
pub mod step_steer;

use super::layout::{GpuTwin, Twin};
use crate::simulation::soil_trip::ModelKind;

/// Every WGSL file of `shaders/` (file name, text). The order here does not
/// matter: imports decide the composition.
pub const FILES: &[(&str, &str)] = &[
    ("shared/types.wgsl", include_str!("../../shaders/shared/types.wgsl")),
    ("bindings.wgsl", include_str!("../../shaders/bindings.wgsl")),
    ("tmeasy.wgsl", include_str!("../../shaders/tmeasy.wgsl")),
    ("soil.wgsl", include_str!("../../shaders/soil.wgsl")),
    ("implicit.wgsl", include_str!("../../shaders/implicit.wgsl")),
    ("rigid_body.wgsl", include_str!("../../shaders/rigid_body.wgsl")),
    ("chassis_contact.wgsl", include_str!("../../shaders/chassis_contact.wgsl")),
    ("driver.wgsl", include_str!("../../shaders/driver.wgsl")),
    ("scenario.wgsl", include_str!("../../shaders/scenario.wgsl")),
    ("trace.wgsl", include_str!("../../shaders/trace.wgsl")),
    ("full.wgsl", include_str!("../../shaders/full.wgsl")),
    ("simplified.wgsl", include_str!("../../shaders/simplified.wgsl")),
    ("soil_trip.wgsl", include_str!("../../shaders/soil_trip.wgsl")),
    ("full_trip.wgsl", include_str!("../../shaders/full_trip.wgsl")),
    ("simplified_trip.wgsl", include_str!("../../shaders/simplified_trip.wgsl")),
    ("step_steer.wgsl", include_str!("../../shaders/step_steer.wgsl")),
    ("residual.wgsl", include_str!("../../shaders/residual.wgsl")),
    ("noise.wgsl", include_str!("../../shaders/noise.wgsl")),
    ("detectors.wgsl", include_str!("../../shaders/detectors.wgsl")),
    ("sensing_run.wgsl", include_str!("../../shaders/sensing_run.wgsl")),
];

/// The kernels: the soil trip of each model, the full model's step steer,
/// the calibration residual and the sensing runs. What each is lives in
/// [`KERNELS`], in this order.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Kernel {
    Full,
    Simplified,
    StepSteer,
    /// The calibration residual of the full model against measured runs.
    Residual,
    /// Sensing runs: soil trips and road maneuvers with the detectors online.
    Sensing,
}

/// One kernel: the root file whose `main` is its entry point, the WGSL
/// struct each per-instance binding holds (bindings 2, 4 and 5 of
/// shaders/bindings.wgsl, which the root names with the aliases
/// KernelParams, KernelOutcome, KernelSample; tests/gpu_layout.rs checks
/// each against the module), what binding 5 carries, and whether its
/// pipelines are specialized per batch (engine/specialization.rs).
#[derive(Clone, Copy, Debug)]
pub struct KernelSpec {
    pub kernel: Kernel,
    pub name: &'static str,
    pub root: &'static str,
    pub params: &'static str,
    pub outcome: &'static str,
    pub sample: &'static str,
    /// The label of binding 5's buffer: what it carries for this kernel.
    pub samples_label: &'static str,
    pub specialized: bool,
    /// The Rust twins of the structs its root file declares (the shared ones
    /// of shaders/shared/types.wgsl are layout::SHARED_TWINS); the layout
    /// test checks each against the module.
    pub twins: &'static [fn() -> Twin],
}

/// The kernel table, in the order of [`Kernel`].
pub const KERNELS: &[KernelSpec] = &[
    KernelSpec {
        kernel: Kernel::Full,
        name: "full",
        root: "full_trip.wgsl",
        params: "InstanceParams",
        outcome: "InstanceOutcome",
        sample: "TraceSample",
        samples_label: "trace samples (written)",
        specialized: true,
        twins: &[],
    },
    KernelSpec {
        kernel: Kernel::Simplified,
        name: "simplified",
        root: "simplified_trip.wgsl",
        params: "InstanceParams",
        outcome: "InstanceOutcome",
        sample: "TraceSample",
        samples_label: "trace samples (written)",
        specialized: true,
        twins: &[],
    },
    KernelSpec {
        kernel: Kernel::StepSteer,
        name: "step_steer",
        root: "step_steer.wgsl",
        params: "SteerParams",
        outcome: "SteerOutcome",
        sample: "TraceSample",
        samples_label: "trace samples (written)",
        specialized: false,
        twins: &[step_steer::GpuSteerParams::twin, step_steer::GpuSteerOutcome::twin],
    },
    KernelSpec {
        kernel: Kernel::Residual,
        name: "residual",
        root: "residual.wgsl",
        params: "InstanceParams",
        outcome: "ResidualOutcome",
        sample: "MeasuredSample",
        samples_label: "measured samples (read)",
        specialized: false,
        twins: &[residual::GpuMeasuredSample::twin, residual::GpuResidualOutcome::twin],
    },
    KernelSpec {
        kernel: Kernel::Sensing,
        name: "sensing",
        root: "sensing_run.wgsl",
        params: "SensingParams",
        outcome: "SensingOutcome",
        sample: "DetectorSetting",
        samples_label: "detector settings (read)",
        specialized: false,
        twins: &[],
    },
];

impl Kernel {
    /// Every kernel, in the order of [`KERNELS`].
    pub const ALL: [Kernel; KERNELS.len()] = {
        let mut all = [Kernel::Full; KERNELS.len()];
        let mut i = 0;
        while i < KERNELS.len() {
            all[i] = KERNELS[i].kernel;
            i += 1;
        }
        all
    };
    /// Its row of [`KERNELS`].
    pub fn spec(self) -> &'static KernelSpec {
        &KERNELS[self as usize]
    }
    pub fn name(self) -> &'static str {
        self.spec().name
    }
    /// Its root file.
    pub fn root(self) -> &'static str {
        self.spec().root
    }
}

impl From<ModelKind> for Kernel {
    fn from(m: ModelKind) -> Self {
        match m {
            ModelKind::Full => Kernel::Full,
            ModelKind::Simplified => Kernel::Simplified,
        }
    }
}
