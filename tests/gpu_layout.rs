//! Every kernel parses and validates with naga (no GPU needed), its workgroup
//! size is the Rust constant, and every shared WGSL struct has the member
//! offsets and size of its #[repr(C)] Rust twin.

use rollmap::engine::layout::*;
use rollmap::engine::shaders::{kernel_source, validate, Kernel};
use std::mem::{offset_of, size_of};

fn struct_layout(module: &naga::Module, name: &str) -> (Vec<(String, u32)>, u32) {
    for (_, ty) in module.types.iter() {
        if ty.name.as_deref() == Some(name) {
            if let naga::TypeInner::Struct { members, span } = &ty.inner {
                return (members.iter().map(|m| (m.name.clone().unwrap_or_default(), m.offset)).collect(), *span);
            }
        }
    }
    panic!("struct {name} not in the shader");
}

macro_rules! check_struct {
    ($module:expr, $wgsl:literal, $rust:ty, [$($field:ident),* $(,)?]) => {{
        let (members, span) = struct_layout($module, $wgsl);
        let rust: Vec<(String, u32)> = vec![$((stringify!($field).to_string(), offset_of!($rust, $field) as u32)),*];
        assert_eq!(members, rust, "{} member offsets differ from {}", $wgsl, stringify!($rust));
        assert_eq!(span as usize, size_of::<$rust>(), "{} size differs from {}", $wgsl, stringify!($rust));
    }};
}

#[test]
fn kernels_validate_and_shared_structs_match_their_rust_twins() {
    for kernel in Kernel::ALL {
        let (m, wg) = validate(kernel).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(wg, [WORKGROUP_SIZE, 1, 1]);
        check_struct!(&m, "PlanePoint", GpuPlanePoint, [y, z, weight, pad]);
        check_struct!(&m, "ChassisPoint", GpuChassisPoint, [pos, pad]);
        check_struct!(&m, "Corner", GpuCorner, [x, y, z0, preload, load0, dz0, arb, inv_m_x, inv_m_y, guide_tan, pad0, pad1]);
        check_struct!(
            &m,
            "TireCurve",
            GpuTireCurve,
            [df0_nom, df0_2nom, fm_nom, fm_2nom, sm_nom, sm_2nom, fs_nom, fs_2nom, ss_nom, ss_2nom, pad0, pad1]
        );
        check_struct!(
            &m,
            "Vehicle",
            GpuVehicle,
            [
                plane,
                points,
                corners,
                curves,
                mass,
                mass_chassis,
                gravity,
                n_points,
                inertia_xx,
                inertia_yy,
                inertia_zz,
                inertia_xz,
                cog_height,
                chassis_cog_height,
                track,
                wheel_base,
                wheel_mass,
                wheel_spin_inertia,
                contact_inv_m,
                lateral_field,
                spring,
                damper,
                bump_travel,
                rebound_travel,
                stop_stiffness,
                fz_nom,
                r0,
                a1,
                a2,
                tire_damping,
                v_n,
                trail0,
                f_r,
                contact_stiffness,
                contact_damping,
                contact_friction,
                contact_v_eps,
                sensor_x,
                sensor_y,
                sensor_z,
                dt,
                phi_roll,
                rest_speed,
                rest_omega,
                rest_time,
                settle_slide,
                settle_roll,
                settle_roll_rate,
                steering_ratio,
                drive_max_torque,
                drive_kp,
                drive_ki,
                pad0,
                pad1,
                pad2,
                pad3
            ]
        );
        check_struct!(&m, "GpuEffects", GpuEffects, [lanes]);
        check_struct!(&m, "Control", GpuControl, [n_instances, steps_this_dispatch, total_steps, trace_every]);
        check_struct!(
            &m,
            "InstanceParams",
            GpuInstanceParams,
            [c_s, d_s, mu_sn, v_eps, speed, yaw, rigid, trace_slot, shear_on_slip, pad0, pad1, pad2, effects]
        );
        check_struct!(&m, "InstanceState", GpuInstanceState, [pos, vel, q, omega, wz, wz_dot, spin, z_s, z_max, x_e, y_e]);
        check_struct!(
            &m,
            "InstanceOutcome",
            GpuInstanceOutcome,
            [status, step, phi_max, t_phi_max, t_rollover, peak_roll_rate, lateral, final_speed, rest_since, settled_since, pad1, pad2]
        );
        check_struct!(&m, "TraceSample", GpuTraceSample, [t, roll, gyro_x, gyro_y, gyro_z, acc_x, acc_y, acc_z, speed, lateral]);
        check_struct!(
            &m,
            "SteerParams",
            GpuSteerParams,
            [speed, steer_input, steer_start, steer_end, window_start, trace_slot, pad1, pad2]
        );
        check_struct!(
            &m,
            "SteerOutcome",
            GpuSteerOutcome,
            [status, step, sum_yaw_rate, sum_ay, sum_ay_ground, sum_speed, n_window, spun_out, max_sideslip, phi_max, pad0, pad1]
        );
        check_struct!(&m, "MeasuredSample", GpuMeasuredSample, [t, roll_deg, mask, pad, gyro, acc]);
        check_struct!(
            &m,
            "ResidualOutcome",
            GpuResidualOutcome,
            [status, step, first, count, next, pad0, pad1, pad2, sum_gyro, sum_acc, sq_gyro, sq_acc, n_gyro, n_acc, roll]
        );
        check_struct!(
            &m,
            "SensingParams",
            GpuSensingParams,
            [
                instance,
                maneuver,
                steer_input,
                steer_start,
                steer_ramp,
                sine_frequency,
                steer_dwell,
                end_step,
                seed,
                sample_every,
                n_settings,
                gyro_bias,
                bias_hat,
                gyro_sigma,
                gyro_range,
                alpha,
                deadline,
                v_y_hat,
                acc_sigma,
                acc_bias_y,
                acc_bias_z,
                observer_window,
                pad0,
                pad1,
                pad2,
                v_crit_lat
            ]
        );
        check_struct!(
            &m,
            "DetectorSetting",
            GpuDetectorSetting,
            [kind, slot, a, b, obs_sink, obs_shear, fallback_p0, fallback_phi0, soil_p0, soil_phi0, sink_lo, sink_hi]
        );
        check_struct!(
            &m,
            "SensingOutcome",
            GpuSensingOutcome,
            [run, t_deadline, phi_hat, rate_f, acc_f, sink, shear, observed, pad0, fire]
        );
    }
}

/// Each kernel's per-instance bindings hold the WGSL structs its row of the
/// kernel table names (the Rust side sizes and labels its buffers from it).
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

#[test]
fn every_kernel_binds_the_structs_of_its_table_row() {
    use rollmap::engine::shaders::KERNELS;
    for (row, kernel) in KERNELS.iter().zip(Kernel::ALL) {
        assert_eq!(row.kernel, kernel, "KERNELS is in the order of Kernel");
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
    use rollmap::engine::shaders::{validate_files, FILES};
    let break_file = |file: &str, find: &str, replace: &str, marker: &str| {
        let files: Vec<(&str, String)> =
            FILES.iter().map(|(n, t)| (*n, if *n == file { t.replacen(find, replace, 1) } else { t.to_string() })).collect();
        let line = files.iter().find(|(n, _)| *n == file).unwrap().1.lines().position(|l| l.contains(marker)).unwrap() + 1;
        let refs: Vec<(&str, &str)> = files.iter().map(|(n, t)| (*n, t.as_str())).collect();
        (validate_files("full", "full_trip.wgsl", &refs).map(|_| ()).unwrap_err(), line)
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
