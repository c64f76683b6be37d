//! The WGSL sources: one kernel per file (`shaders/*_step.wgsl`, entry point
//! `main`) and the modules it uses, concatenated in a fixed order after the
//! constants prelude (WGSL has no `#import`). Errors from naga are reported
//! with the line in the composed source and the file it came from.

use super::layout::wgsl_constants;
use crate::scenario::ModelKind;

/// (file name, text) of every shader module, in composition order.
pub const MODULES: [(&str, &str); 8] = [
    ("shared/types.wgsl", include_str!("../../shaders/shared/types.wgsl")),
    ("tmeasy.wgsl", include_str!("../../shaders/tmeasy.wgsl")),
    ("soil.wgsl", include_str!("../../shaders/soil.wgsl")),
    ("implicit.wgsl", include_str!("../../shaders/implicit.wgsl")),
    ("rigid_body.wgsl", include_str!("../../shaders/rigid_body.wgsl")),
    ("chassis_contact.wgsl", include_str!("../../shaders/chassis_contact.wgsl")),
    ("driver.wgsl", include_str!("../../shaders/driver.wgsl")),
    ("scenario.wgsl", include_str!("../../shaders/scenario.wgsl")),
];

pub const FULL: [(&str, &str); 3] = [
    ("full.wgsl", include_str!("../../shaders/full.wgsl")),
    ("trace.wgsl", include_str!("../../shaders/trace.wgsl")),
    ("full_step.wgsl", include_str!("../../shaders/full_step.wgsl")),
];

pub const STEP_STEER: [(&str, &str); 2] =
    [("full.wgsl", include_str!("../../shaders/full.wgsl")), ("step_steer.wgsl", include_str!("../../shaders/step_steer.wgsl"))];

pub const RESIDUAL: [(&str, &str); 2] =
    [("full.wgsl", include_str!("../../shaders/full.wgsl")), ("residual.wgsl", include_str!("../../shaders/residual.wgsl"))];

pub const SIMPLIFIED: [(&str, &str); 3] = [
    ("simplified.wgsl", include_str!("../../shaders/simplified.wgsl")),
    ("trace.wgsl", include_str!("../../shaders/trace.wgsl")),
    ("simplified_step.wgsl", include_str!("../../shaders/simplified_step.wgsl")),
];

/// The kernels: the soil trip of each model and the full model's step steer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kernel {
    Full,
    Simplified,
    StepSteer,
    /// The calibration residual of the full model against measured runs.
    Residual,
}

impl Kernel {
    pub const ALL: [Kernel; 4] = [Kernel::Full, Kernel::Simplified, Kernel::StepSteer, Kernel::Residual];
    pub fn name(self) -> &'static str {
        match self {
            Kernel::Full => "full",
            Kernel::Simplified => "simplified",
            Kernel::StepSteer => "step_steer",
            Kernel::Residual => "residual",
        }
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

/// The composed source of a kernel and, per file, its first line in it.
pub fn kernel_source(kernel: impl Into<Kernel>) -> (String, Vec<(&'static str, usize)>) {
    let mut src = wgsl_constants();
    let mut map = vec![];
    let model_files: &[(&str, &str)] = match kernel.into() {
        Kernel::Full => &FULL,
        Kernel::Simplified => &SIMPLIFIED,
        Kernel::StepSteer => &STEP_STEER,
        Kernel::Residual => &RESIDUAL,
    };
    for (name, text) in MODULES.iter().chain(model_files) {
        map.push((*name, src.lines().count() + 1));
        src.push_str(text);
        src.push('\n');
    }
    (src, map)
}

/// Which file and line of `shaders/` a line of the composed source is.
pub fn locate(map: &[(&'static str, usize)], line: usize) -> String {
    match map.iter().rev().find(|(_, start)| *start <= line) {
        Some((name, start)) => format!("shaders/{name}:{}", line - start + 1),
        None => format!("constants prelude line {line}"),
    }
}

/// Parses and validates a kernel with naga; returns the module and its workgroup size.
pub fn validate(kernel: impl Into<Kernel>) -> Result<(naga::Module, [u32; 3]), String> {
    let model: Kernel = kernel.into();
    let (src, map) = kernel_source(model);
    let module = naga::front::wgsl::parse_str(&src).map_err(|e| {
        let loc = e.location(&src).map(|l| locate(&map, l.line_number as usize)).unwrap_or_default();
        format!("{} kernel: WGSL parse error at {loc}: {}", model.name(), e.emit_to_string(&src))
    })?;
    naga::valid::Validator::new(naga::valid::ValidationFlags::all(), naga::valid::Capabilities::all())
        .validate(&module)
        .map_err(|e| format!("{} kernel: WGSL validation error: {}", model.name(), e.emit_to_string(&src)))?;
    let ep = module.entry_points.iter().find(|e| e.name == "main").ok_or_else(|| format!("{} kernel has no `main`", model.name()))?;
    let wg = ep.workgroup_size;
    Ok((module, wg))
}
