//! Every kernel parses and validates with naga (no GPU needed), its workgroup
//! size is the Rust constant, and every shared WGSL struct has the member
//! offsets and size of its #[repr(C)] Rust twin.

use rollmap::engine::layout::*;
use rollmap::engine::shaders::{kernel_source, validate, validate_files, Kernel, FILES, KERNELS};

/// The shipped shader files with `find` replaced by `replace` in `file`
/// (which must contain it).
fn files_with(file: &str, find: &str, replace: &str) -> Vec<(&'static str, String)> {
    assert!(FILES.iter().any(|(n, t)| *n == file && t.contains(find)), "{find} not in {file}");
    FILES.iter().map(|(n, t)| (*n, if *n == file { t.replacen(find, replace, 1) } else { t.to_string() })).collect()
}

fn as_refs<'a>(files: &'a [(&'static str, String)]) -> Vec<(&'static str, &'a str)> {
    files.iter().map(|(n, t)| (*n, t.as_str())).collect()
}

/// Every shared struct (types.wgsl) in every kernel, and each kernel's own
/// structs (its row of the kernel table) in that kernel, against their Rust
/// twins, whose member lists `gpu_twin!` derives from the Rust structs.
#[test]
fn kernels_validate_and_shared_structs_match_their_rust_twins() {
    for spec in KERNELS {
        let (m, wg) = validate(spec.kernel).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(wg, [WORKGROUP_SIZE, 1, 1]);
        for twin in SHARED_TWINS.iter().chain(spec.twins) {
            check_twin(&m, &twin()).unwrap_or_else(|e| panic!("{} kernel: {e}", spec.name));
        }
        // What its bindings hold is among the structs checked.
        let checked: Vec<&str> = SHARED_TWINS.iter().chain(spec.twins).map(|t| t().wgsl).collect();
        for name in [spec.params, spec.outcome, spec.sample] {
            assert!(checked.contains(&name), "{} kernel: {name} has no Rust twin in SHARED_TWINS or its table row", spec.name);
        }
    }
}

/// The layout check fails on a mislabelled field (two members of the same
/// type swapped in the WGSL, offsets unchanged) and on a member added.
#[test]
fn a_mislabelled_or_added_wgsl_member_fails_the_layout_check() {
    use rollmap::engine::kernels::step_steer::{GpuSteerOutcome, GpuSteerParams};
    use rollmap::engine::layout::GpuTwin;
    let broken = |find: &str, replace: &str, twin: fn() -> Twin| {
        let files = files_with("step_steer.wgsl", find, replace);
        let (m, _) = validate_files("step_steer", "step_steer.wgsl", &as_refs(&files)).unwrap_or_else(|e| panic!("{e}"));
        check_twin(&m, &twin())
    };
    let swap = ("sum_ay: f32,\n    sum_ay_ground: f32,", "sum_ay_ground: f32,\n    sum_ay: f32,");
    assert_eq!(broken(swap.0, swap.0, GpuSteerOutcome::twin), Ok(()));
    let e = broken(swap.0, swap.1, GpuSteerOutcome::twin).unwrap_err();
    assert!(e.contains("SteerOutcome") && e.contains("GpuSteerOutcome"), "{e}");
    // SteerParams: the kernel only reads it, so one more member still validates.
    let e = broken("pad2: f32,\n}", "pad2: f32,\n    pad3: f32,\n}", GpuSteerParams::twin).unwrap_err();
    assert!(e.contains("SteerParams") && e.contains("pad3"), "{e}");
}

/// The engine builds its modules with the adapter's workgroup size (64 on a
/// GPU, 8 on lavapipe): the prelude's constant is what sets it in every kernel.
#[test]
fn the_adapter_workgroup_size_reaches_every_kernel() {
    assert_eq!(workgroup_size_for(wgpu::DeviceType::Cpu), CPU_WORKGROUP_SIZE);
    assert_eq!(workgroup_size_for(wgpu::DeviceType::DiscreteGpu), WORKGROUP_SIZE);
    for kernel in Kernel::ALL {
        let src = with_workgroup_size(&kernel_source(kernel).0, CPU_WORKGROUP_SIZE).expect("the prelude declares WORKGROUP_SIZE");
        let m = naga::front::wgsl::parse_str(&src).unwrap_or_else(|e| panic!("{}: {e}", kernel.name()));
        let ep = m.entry_points.iter().find(|e| e.name == "main").unwrap();
        assert_eq!(ep.workgroup_size, [CPU_WORKGROUP_SIZE, 1, 1], "{}", kernel.name());
    }
    assert_eq!(with_workgroup_size("fn main() {}", 8), None);
}

/// Each kernel's per-instance bindings hold the WGSL structs its row of the
/// kernel table names (the Rust side sizes and labels its buffers from it).
#[test]
fn every_kernel_binds_the_structs_of_its_table_row() {
    for (i, row) in KERNELS.iter().enumerate() {
        // Kernel::spec indexes the table by the enum's discriminant.
        let kernel = row.kernel;
        assert_eq!(kernel as usize, i, "KERNELS is in the order of Kernel");
        assert_eq!(kernel.spec().name, row.name);
        let (m, _) = validate(kernel).unwrap_or_else(|e| panic!("{e}"));
        for (binding, want) in [(2u32, row.params), (4, row.outcome), (5, row.sample)] {
            let (_, var) = m
                .global_variables
                .iter()
                .find(|(_, v)| v.binding.as_ref().is_some_and(|b| b.group == 0 && b.binding == binding))
                .unwrap_or_else(|| panic!("{}: binding {binding} missing", row.name));
            let naga::TypeInner::Array { base, .. } = m.types[var.ty].inner else {
                panic!("{}: binding {binding} is not an array", row.name)
            };
            let got = m.types[base].name.clone().unwrap_or_default();
            assert_eq!(got, want, "{}: binding {binding} holds {got}, the kernel table says {want}", row.name);
        }
    }
}

/// The bind group of every kernel is the Rust table BINDINGS.
#[test]
fn every_kernel_binds_what_the_rust_table_says() {
    for kernel in Kernel::ALL {
        let (m, _) = validate(kernel).unwrap_or_else(|e| panic!("{e}"));
        for (i, (name, kind)) in BINDINGS.iter().enumerate() {
            let (_, var) = m
                .global_variables
                .iter()
                .find(|(_, v)| v.binding.as_ref().is_some_and(|b| b.group == 0 && b.binding == i as u32))
                .unwrap_or_else(|| panic!("{}: binding {i} missing", kernel.name()));
            assert_eq!(var.name.as_deref(), Some(*name), "{}: binding {i}", kernel.name());
            let space = match kind {
                BindingKind::Uniform => naga::AddressSpace::Uniform,
                BindingKind::StorageRead => naga::AddressSpace::Storage { access: naga::StorageAccess::LOAD },
                BindingKind::StorageReadWrite => {
                    naga::AddressSpace::Storage { access: naga::StorageAccess::LOAD | naga::StorageAccess::STORE }
                }
            };
            assert_eq!(var.space, space, "{}: binding {i} ({name})", kernel.name());
        }
    }
}

/// Errors of a broken shader name the file and line where it is broken:
/// a syntax error (parse) and a type error (validation), each injected
/// into one module of a copy of the shipped sources.
#[test]
fn a_broken_shader_is_reported_with_its_file_and_line() {
    let break_file = |file: &str, find: &str, replace: &str, marker: &str| {
        let files = files_with(file, find, replace);
        let line = files.iter().find(|(n, _)| *n == file).unwrap().1.lines().position(|l| l.contains(marker)).unwrap() + 1;
        (validate_files("full", "full_trip.wgsl", &as_refs(&files)).map(|_| ()).unwrap_err(), line)
    };
    // Parse error: a missing semicolon in the soil model.
    let (e, line) = break_file("soil.wgsl", "let dz = dz_geo - z_s;", "let dz = dz_geo - z_s", "let dz = dz_geo - z_s");
    assert!(
        e.contains("parse error") && e.contains(&format!("shaders/soil.wgsl:{}", line + 1))
            || e.contains(&format!("shaders/soil.wgsl:{line}")),
        "{e}"
    );
    // Validation error: a bool where the tire model wants an f32.
    let (e, line) = break_file("tmeasy.wgsl", "fn slips(", "fn slips_unused() -> f32 { return true; }\nfn slips(", "slips_unused");
    assert!(e.contains("validation error") && e.contains(&format!("shaders/tmeasy.wgsl:{line}")), "{e}");
    // An import nobody defines is named with its file.
    let (e, _) = break_file("full.wgsl", "#import rollmap::soil\n", "#import rollmap::wet_soil\n", "wet_soil");
    assert!(e.contains("shaders/full.wgsl") && e.contains("rollmap::wet_soil"), "{e}");
}
