//! Every kernel parses and validates with naga (no GPU needed), its workgroup
//! size is the Rust constant, and every shared WGSL struct has the member
//! offsets and size of its #[repr(C)] Rust twin.

use rollmap::engine::layout::*;
use rollmap::engine::shaders::{validate, Kernel};
use rollmap::scenario::ModelKind;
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
        check_struct!(
            &m,
            "Vehicle",
            GpuVehicle,
            [
                mass, inertia, body, wheel, susp, susp2, corner_a, corner_b, corner_c, tire_a, tire_b, curve_df0, curve_fm, curve_sm,
                curve_fs, curve_ss, contact, sensor, scenario, scenario2, drive, points
            ]
        );
        check_struct!(&m, "GpuEffects", GpuEffects, [lanes]);
        check_struct!(&m, "Control", GpuControl, [n_instances, steps_this_dispatch, total_steps, trace_every]);
        check_struct!(&m, "InstanceParams", GpuInstanceParams, [c_s, d_s, mu_sn, v_eps, speed, yaw, rigid, trace_slot, effects]);
        check_struct!(&m, "InstanceState", GpuInstanceState, [pos, vel, q, omega, wz, wz_dot, spin, z_s, z_max, x_e, y_e]);
        check_struct!(
            &m,
            "InstanceOutcome",
            GpuInstanceOutcome,
            [status, step, phi_max, t_phi_max, t_rollover, peak_roll_rate, lateral, final_speed, rest_since, pad0, pad1, pad2]
        );
        check_struct!(&m, "TraceSample", GpuTraceSample, [t, roll, gyro_x, gyro_y, gyro_z, acc_x, acc_y, acc_z, speed, lateral]);
        check_struct!(&m, "SteerParams", GpuSteerParams, [speed, steer_input, steer_start, steer_end, window_start, pad0, pad1, pad2]);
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
    }
}

#[test]
fn a_broken_shader_is_reported_with_its_file_and_line() {
    let (src, map) = rollmap::engine::shaders::kernel_source(ModelKind::Full);
    let line = src.lines().position(|l| l.contains("fn slips(")).unwrap() + 1;
    assert!(rollmap::engine::shaders::locate(&map, line).starts_with("shaders/tmeasy.wgsl:"));
}
