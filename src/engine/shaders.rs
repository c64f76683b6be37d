//! The WGSL sources and their composition. WGSL has no module system, so each
//! file states what it is and what it uses in naga_oil's syntax:
//! `#define_import_path rollmap::NAME` and `#import rollmap::OTHER` lines.
//! A kernel is a root file (entry point `main`); its source is the generated
//! constants prelude followed by every module it imports, depth first, each
//! once, dependencies before their users, then the root. Directive lines stay
//! in as comments, so a line of the composed source maps back to a file and
//! line of `shaders/` for parse and validation errors alike.

use super::layout::wgsl_constants;
use crate::simulation::soil_trip::ModelKind;

/// Every WGSL file of `shaders/` (file name, text). The order here does not
/// matter: imports decide the composition.
pub const FILES: [(&str, &str); 20] = [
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
}

/// The kernel table, in the order of [`Kernel`].
pub const KERNELS: [KernelSpec; 5] = [
    KernelSpec {
        kernel: Kernel::Full,
        name: "full",
        root: "full_trip.wgsl",
        params: "InstanceParams",
        outcome: "InstanceOutcome",
        sample: "TraceSample",
        samples_label: "trace samples (written)",
        specialized: true,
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
    },
];

impl Kernel {
    pub const ALL: [Kernel; 5] = [Kernel::Full, Kernel::Simplified, Kernel::StepSteer, Kernel::Residual, Kernel::Sensing];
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

/// Where a file's lines start in a composed source: (file, first line), in order.
pub type SourceMap = Vec<(String, usize)>;

fn import_path(text: &str) -> Option<&str> {
    text.lines().find_map(|l| l.trim().strip_prefix("#define_import_path ").map(str::trim))
}

fn imports(text: &str) -> impl Iterator<Item = &str> {
    text.lines().filter_map(|l| l.trim().strip_prefix("#import ").map(str::trim))
}

/// Composes the source of a root file from `files`; fails on an unknown
/// import or an import cycle, naming the file.
pub fn compose(root: &str, files: &[(&str, &str)]) -> Result<(String, SourceMap), String> {
    let text_of = |name: &str| files.iter().find(|(n, _)| *n == name).map(|(_, t)| *t);
    let file_of = |path: &str| files.iter().find(|(_, t)| import_path(t) == Some(path)).map(|(n, _)| *n);
    fn visit<'a>(
        file: &'a str,
        text_of: &dyn Fn(&str) -> Option<&'a str>,
        file_of: &dyn Fn(&str) -> Option<&'a str>,
        stack: &mut Vec<&'a str>,
        order: &mut Vec<&'a str>,
    ) -> Result<(), String> {
        if order.contains(&file) {
            return Ok(());
        }
        if stack.contains(&file) {
            return Err(format!("shaders/{file}: import cycle through {}", stack.join(" -> ")));
        }
        let text = text_of(file).ok_or_else(|| format!("shaders/{file}: no such shader file"))?;
        stack.push(file);
        for imp in imports(text) {
            let dep = file_of(imp).ok_or_else(|| format!("shaders/{file}: `#import {imp}`: no file defines that import path"))?;
            visit(dep, text_of, file_of, stack, order)?;
        }
        stack.pop();
        order.push(file);
        Ok(())
    }
    let mut order = vec![];
    visit(root, &text_of, &file_of, &mut vec![], &mut order)?;
    let mut src = wgsl_constants();
    let mut map = vec![];
    for file in order {
        map.push((file.to_string(), src.lines().count() + 1));
        for line in text_of(file).unwrap_or_default().lines() {
            let t = line.trim_start();
            if t.starts_with("#import ") || t.starts_with("#define_import_path ") {
                src.push_str("// ");
            }
            src.push_str(line);
            src.push('\n');
        }
    }
    Ok((src, map))
}

/// The composed source of a kernel and its source map.
pub fn kernel_source(kernel: impl Into<Kernel>) -> (String, SourceMap) {
    compose(kernel.into().root(), &FILES).expect("the shipped shaders compose (tests/gpu_layout.rs)")
}

/// Which file and line of `shaders/` a line of the composed source is.
pub fn locate(map: &SourceMap, line: usize) -> String {
    match map.iter().rev().find(|(_, start)| *start <= line) {
        Some((name, start)) => format!("shaders/{name}:{}", line - start + 1),
        None => format!("constants prelude line {line}"),
    }
}

/// Parses and validates a kernel with naga; returns the module and its workgroup size.
pub fn validate(kernel: impl Into<Kernel>) -> Result<(naga::Module, [u32; 3]), String> {
    let k: Kernel = kernel.into();
    validate_files(k.name(), k.root(), &FILES)
}

/// Parses and validates the kernel of root file `root` composed from `files`;
/// errors name the kernel and the file and line they come from.
pub fn validate_files(name: &str, root: &str, files: &[(&str, &str)]) -> Result<(naga::Module, [u32; 3]), String> {
    let (src, map) = compose(root, files).map_err(|e| format!("{name} kernel: {e}"))?;
    let module = naga::front::wgsl::parse_str(&src).map_err(|e| {
        let loc = e.location(&src).map(|l| locate(&map, l.line_number as usize)).unwrap_or_default();
        format!("{name} kernel: WGSL parse error at {loc}: {}", e.emit_to_string(&src))
    })?;
    naga::valid::Validator::new(naga::valid::ValidationFlags::all(), naga::valid::Capabilities::all()).validate(&module).map_err(|e| {
        let loc = e.spans().next().map(|(span, _)| locate(&map, span.location(&src).line_number as usize)).unwrap_or_default();
        format!("{name} kernel: WGSL validation error at {loc}: {}", e.emit_to_string(&src))
    })?;
    let ep = module.entry_points.iter().find(|e| e.name == "main").ok_or_else(|| format!("{name} kernel has no `main`"))?;
    let wg = ep.workgroup_size;
    Ok((module, wg))
}
