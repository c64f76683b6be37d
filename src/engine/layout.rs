//! Buffer layouts shared with the WGSL kernels: `#[repr(C)]` Pod twins of the
//! structs in `shaders/shared/types.wgsl` (checked member by member against
//! naga's reflection in tests/gpu_layout.rs) and the constants both sides use,
//! which the WGSL gets from [`wgsl_constants`], so each has one source.

use crate::physics::chassis_contact::AIRBORNE_SLIDE_MPS;
use crate::physics::detectors::{
    KIND_ENERGY, KIND_MAP_PRECRASH, KIND_OBSERVER_PRECRASH, KIND_PHASE_PLANE, KIND_TIME_TO_ROLLOVER, MAX_FIRES,
};
pub use crate::physics::effects::GpuEffects;
use crate::physics::full::MIN_WHEEL_COS;
use crate::physics::implicit::{STAGE_IMPLICIT_STEPS, X_EXPLICIT};
use crate::physics::params::VehicleParams;
use crate::physics::soil::DEFAULT_V_EPS_MPS;
use crate::physics::{MAX_CHASSIS_POINTS, MAX_PLANE_POINTS};
use crate::simulation::sensing_run::{MANEUVER_FISHHOOK, MANEUVER_SINE_WITH_DWELL, MANEUVER_SOIL_TRIP, MANEUVER_STEP_STEER};
use crate::simulation::soil_trip::Integration;
use bytemuck::{Pod, Zeroable};

/// The layout of a WGSL struct's Rust twin: member names and offsets in
/// declaration order, and the size. The layout test compares it with naga's
/// reflection of every kernel that declares the struct ([`check_twin`]).
#[derive(Clone, Debug, PartialEq)]
pub struct Twin {
    pub wgsl: &'static str,
    pub rust: &'static str,
    pub members: Vec<(&'static str, u32)>,
    pub size: u32,
}

/// A `#[repr(C)]` Pod struct with a WGSL twin of the name `WGSL`. Declare it
/// with [`gpu_twin!`], which derives the member list from the struct itself.
pub trait GpuTwin: Pod {
    const WGSL: &'static str;
    fn members() -> Vec<(&'static str, u32)>;
    fn twin() -> Twin {
        Twin { wgsl: Self::WGSL, rust: std::any::type_name::<Self>(), members: Self::members(), size: std::mem::size_of::<Self>() as u32 }
    }
}

/// Declares a Rust twin of a WGSL struct: `gpu_twin! { #[repr(C)] #[derive(..)]
/// pub struct GpuName as "WgslName" { pub field: type, .. } }` defines the
/// struct as written and implements [`GpuTwin`] with its members in order.
macro_rules! gpu_twin {
    ($(#[$m:meta])* pub struct $name:ident as $wgsl:literal { $($(#[$fm:meta])* pub $f:ident : $t:ty),* $(,)? }) => {
        $(#[$m])*
        pub struct $name {
            $($(#[$fm])* pub $f: $t),*
        }
        impl $crate::engine::layout::GpuTwin for $name {
            const WGSL: &'static str = $wgsl;
            fn members() -> Vec<(&'static str, u32)> {
                vec![$((stringify!($f), std::mem::offset_of!($name, $f) as u32)),*]
            }
        }
    };
}
pub(crate) use gpu_twin;

// The effects block is declared in physics (layer 0), below this module.
impl GpuTwin for GpuEffects {
    const WGSL: &'static str = "GpuEffects";
    fn members() -> Vec<(&'static str, u32)> {
        vec![("lanes", std::mem::offset_of!(GpuEffects, lanes) as u32)]
    }
}

/// The twins of the structs of shaders/shared/types.wgsl, which every kernel
/// declares (each kernel's own structs are in its row of the kernel table).
pub const SHARED_TWINS: &[fn() -> Twin] = &[
    GpuPlanePoint::twin,
    GpuChassisPoint::twin,
    GpuCorner::twin,
    GpuTireCurve::twin,
    GpuVehicle::twin,
    GpuEffects::twin,
    GpuControl::twin,
    GpuInstanceParams::twin,
    GpuInstanceState::twin,
    GpuInstanceOutcome::twin,
    GpuTraceSample::twin,
    GpuSensingParams::twin,
    GpuDetectorSetting::twin,
    GpuSensingOutcome::twin,
];

/// Compares a twin with the struct of its WGSL name in a naga module: the
/// member names and offsets in order, and the size.
pub fn check_twin(module: &naga::Module, twin: &Twin) -> Result<(), String> {
    let found = module.types.iter().find_map(|(_, ty)| match &ty.inner {
        naga::TypeInner::Struct { members, span } if ty.name.as_deref() == Some(twin.wgsl) => Some((members, *span)),
        _ => None,
    });
    let (members, span) = found.ok_or_else(|| format!("struct {} (twin of {}) is not in the module", twin.wgsl, twin.rust))?;
    let wgsl: Vec<(&str, u32)> = members.iter().map(|m| (m.name.as_deref().unwrap_or(""), m.offset)).collect();
    if wgsl != twin.members {
        return Err(format!("{} members (name, offset) {:?} differ from {}'s {:?}", twin.wgsl, wgsl, twin.rust, twin.members));
    }
    if span != twin.size {
        return Err(format!("{} is {} bytes, {} is {}", twin.wgsl, span, twin.rust, twin.size));
    }
    Ok(())
}

/// Invocations per workgroup of every kernel on a GPU (two warps, one wavefront).
pub const WORKGROUP_SIZE: u32 = 64;

/// Invocations per workgroup on a CPU adapter (lavapipe): it runs each
/// workgroup on one thread, its invocations as the SIMD lanes (8 f32 in
/// 256 bits), so 64 put a calibration's population of 16 walkers x 4 runs
/// on a single core (docs/gpu-engine.md; the stage times of
/// docs/calibration.md's timing table, commit 7df3ec4, show the effect).
pub const CPU_WORKGROUP_SIZE: u32 = 8;

/// The workgroup size of an adapter of type `t`.
pub fn workgroup_size_for(t: wgpu::DeviceType) -> u32 {
    if t == wgpu::DeviceType::Cpu {
        CPU_WORKGROUP_SIZE
    } else {
        WORKGROUP_SIZE
    }
}

/// A composed kernel source with the prelude's workgroup size set to `wg`
/// (the prelude declares WORKGROUP_SIZE; None if it does not).
pub fn with_workgroup_size(src: &str, wg: u32) -> Option<String> {
    let line = format!("const WORKGROUP_SIZE: u32 = {WORKGROUP_SIZE}u;\n");
    src.contains(&line).then(|| src.replacen(&line, &format!("const WORKGROUP_SIZE: u32 = {wg}u;\n"), 1))
}

/// What a binding of the shared bind group holds (twin of shaders/bindings.wgsl).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BindingKind {
    Uniform,
    StorageRead,
    StorageReadWrite,
}

/// The bind group of every kernel, in binding order: vehicle, control,
/// params, states, outcomes, samples (trace or measured).
pub const BINDINGS: [(&str, BindingKind); 6] = [
    ("vehicle", BindingKind::Uniform),
    ("control", BindingKind::Uniform),
    ("params", BindingKind::StorageRead),
    ("states", BindingKind::StorageReadWrite),
    ("outcomes", BindingKind::StorageReadWrite),
    ("samples", BindingKind::StorageReadWrite),
];

/// Instance status codes (InstanceOutcome.status).
pub const STATUS_NEW: u32 = 0;
pub const STATUS_RUNNING: u32 = 1;
pub const STATUS_ROLLED_OVER: u32 = 2;
pub const STATUS_AT_REST: u32 = 3;
pub const STATUS_END_TIME: u32 = 4;
pub const STATUS_DIVERGED: u32 = 5;
/// A soil trip that settled (simulation/soil_trip.rs EndCheck): no rollover, decided.
pub const STATUS_SETTLED: u32 = 6;

/// The WGSL prelude: every constant the kernels share with Rust.
pub fn wgsl_constants() -> String {
    let spin = crate::simulation::step_steer::SPIN_SIDESLIP_DEG.to_radians() as f32;
    format!(
        "const MAX_CHASSIS_POINTS: u32 = {MAX_CHASSIS_POINTS}u;\n\
         const MAX_PLANE_POINTS: u32 = {MAX_PLANE_POINTS}u;\n\
         const WORKGROUP_SIZE: u32 = {WORKGROUP_SIZE}u;\n\
         const X_EXPLICIT: f32 = {X_EXPLICIT:?};\n\
         const STAGE_IMPLICIT_STEPS: f32 = {STAGE_IMPLICIT_STEPS:?};\n\
         const MIN_WHEEL_COS: f32 = {MIN_WHEEL_COS:?};\n\
         const AIRBORNE_SLIDE_MPS: f32 = {AIRBORNE_SLIDE_MPS:?};\n\
         const DEFAULT_V_EPS_MPS: f32 = {DEFAULT_V_EPS_MPS:?};\n\
         const STATUS_NEW: u32 = {STATUS_NEW}u;\n\
         const STATUS_RUNNING: u32 = {STATUS_RUNNING}u;\n\
         const STATUS_ROLLED_OVER: u32 = {STATUS_ROLLED_OVER}u;\n\
         const STATUS_AT_REST: u32 = {STATUS_AT_REST}u;\n\
         const STATUS_END_TIME: u32 = {STATUS_END_TIME}u;\n\
         const STATUS_DIVERGED: u32 = {STATUS_DIVERGED}u;\n\
         const STATUS_SETTLED: u32 = {STATUS_SETTLED}u;\n\
         const SPIN_SIDESLIP_RAD: f32 = {:?};\n\
         const MAX_FIRE_VEC4S: u32 = {}u;\n\
         const MAX_DETECTORS: u32 = {}u;\n\
         const KIND_PHASE_PLANE: u32 = {KIND_PHASE_PLANE}u;\n\
         const KIND_ENERGY: u32 = {KIND_ENERGY}u;\n\
         const KIND_MAP_PRECRASH: u32 = {KIND_MAP_PRECRASH}u;\n\
         const KIND_TIME_TO_ROLLOVER: u32 = {KIND_TIME_TO_ROLLOVER}u;\n\
         const KIND_OBSERVER_PRECRASH: u32 = {KIND_OBSERVER_PRECRASH}u;\n\
         const MANEUVER_SOIL_TRIP: u32 = {MANEUVER_SOIL_TRIP}u;\n\
         const MANEUVER_STEP_STEER: u32 = {MANEUVER_STEP_STEER}u;\n\
         const MANEUVER_SINE_WITH_DWELL: u32 = {MANEUVER_SINE_WITH_DWELL}u;\n\
         const MANEUVER_FISHHOOK: u32 = {MANEUVER_FISHHOOK}u;\n{}{}",
        spin,
        MAX_FIRES / 4,
        crate::physics::detectors::MAX_DETECTORS,
        crate::physics::effects::wgsl_effects(),
        super::specialization::wgsl_overrides()
    )
}

gpu_twin! {
    /// Twin of WGSL `PlanePoint`.
    #[repr(C)]
    #[derive(Clone, Copy, Debug, Pod, Zeroable)]
    pub struct GpuPlanePoint as "PlanePoint" {
        pub y: f32,
        pub z: f32,
        pub weight: f32,
        pub pad: f32,
    }
}

gpu_twin! {
    /// Twin of WGSL `ChassisPoint`.
    #[repr(C)]
    #[derive(Clone, Copy, Debug, Pod, Zeroable)]
    pub struct GpuChassisPoint as "ChassisPoint" {
        pub pos: [f32; 3],
        pub pad: f32,
    }
}

gpu_twin! {
    /// Twin of WGSL `Corner` (physics::params::Corner).
    #[repr(C)]
    #[derive(Clone, Copy, Debug, Pod, Zeroable)]
    pub struct GpuCorner as "Corner" {
        pub x: f32,
        pub y: f32,
        pub z0: f32,
        pub preload: f32,
        pub load0: f32,
        pub dz0: f32,
        pub arb: f32,
        pub inv_m_x: f32,
        pub inv_m_y: f32,
        pub guide_tan: f32,
        pub pad0: f32,
        pub pad1: f32,
    }
}

gpu_twin! {
    /// Twin of WGSL `TireCurve`: one direction's TMeasy curve at F_zN and 2 F_zN.
    #[repr(C)]
    #[derive(Clone, Copy, Debug, Pod, Zeroable)]
    pub struct GpuTireCurve as "TireCurve" {
        pub df0_nom: f32,
        pub df0_2nom: f32,
        pub fm_nom: f32,
        pub fm_2nom: f32,
        pub sm_nom: f32,
        pub sm_2nom: f32,
        pub fs_nom: f32,
        pub fs_2nom: f32,
        pub ss_nom: f32,
        pub ss_2nom: f32,
        pub pad0: f32,
        pub pad1: f32,
    }
}

gpu_twin! {
    /// Twin of WGSL `Vehicle` (uniform): VehicleParams' fields by their names,
    /// plus the integration settings the kernels read.
    #[repr(C)]
    #[derive(Clone, Copy, Debug, Pod, Zeroable)]
    pub struct GpuVehicle as "Vehicle" {
        pub plane: [GpuPlanePoint; MAX_PLANE_POINTS],
        pub points: [GpuChassisPoint; MAX_CHASSIS_POINTS],
        pub corners: [GpuCorner; 4],
        pub curves: [GpuTireCurve; 2],
        pub mass: f32,
        pub mass_chassis: f32,
        pub gravity: f32,
        pub n_points: u32,
        pub inertia_xx: f32,
        pub inertia_yy: f32,
        pub inertia_zz: f32,
        pub inertia_xz: f32,
        pub cog_height: f32,
        pub chassis_cog_height: f32,
        pub track: f32,
        pub wheel_base: f32,
        pub wheel_mass: f32,
        pub wheel_spin_inertia: f32,
        pub contact_inv_m: f32,
        pub lateral_field: f32,
        pub spring: f32,
        pub damper: f32,
        pub bump_travel: f32,
        pub rebound_travel: f32,
        pub stop_stiffness: f32,
        pub fz_nom: f32,
        pub r0: f32,
        pub a1: f32,
        pub a2: f32,
        pub tire_damping: f32,
        pub v_n: f32,
        pub trail0: f32,
        pub f_r: f32,
        pub contact_stiffness: f32,
        pub contact_damping: f32,
        pub contact_friction: f32,
        pub contact_v_eps: f32,
        pub sensor_x: f32,
        pub sensor_y: f32,
        pub sensor_z: f32,
        pub dt: f32,
        pub phi_roll: f32,
        pub rest_speed: f32,
        pub rest_omega: f32,
        pub rest_time: f32,
        pub settle_slide: f32,
        pub settle_roll: f32,
        pub settle_roll_rate: f32,
        pub steering_ratio: f32,
        pub drive_max_torque: f32,
        pub drive_kp: f32,
        pub drive_ki: f32,
        pub pad0: f32,
        pub pad1: f32,
        pub pad2: f32,
        pub pad3: f32,
    }
}

gpu_twin! {
    /// Twin of WGSL `Control`.
    #[repr(C)]
    #[derive(Clone, Copy, Debug, Pod, Zeroable)]
    pub struct GpuControl as "Control" {
        pub n_instances: u32,
        pub steps_this_dispatch: u32,
        pub total_steps: u32,
        pub trace_every: u32,
        /// Always 0: ORed into the WGSL compensated sums so that the shader
        /// compiler cannot fold them (shaders/rigid_body.wgsl `opaque3/4`).
        pub exact_zero: u32,
        pub pad0: u32,
        pub pad1: u32,
        pub pad2: u32,
    }
}

gpu_twin! {
    /// Twin of WGSL `InstanceParams`.
    #[repr(C)]
    #[derive(Clone, Copy, Debug, Pod, Zeroable, PartialEq)]
    pub struct GpuInstanceParams as "InstanceParams" {
        pub c_s: f32,
        pub d_s: f32,
        pub mu_sn: f32,
        pub v_eps: f32,
        pub speed: f32,
        pub yaw: f32,
        pub rigid: u32,
        pub trace_slot: i32,
        pub shear_on_slip: u32,
        pub pad0: u32,
        pub pad1: u32,
        pub pad2: u32,
        /// The effects library's parameters in table order (src/physics/effects.rs).
        pub effects: GpuEffects,
    }
}

impl GpuInstanceParams {
    /// An instance as the kernels read it (`trace_slot` -1: no trace).
    pub fn of(inst: &crate::engine::Instance, trace_slot: i32) -> Self {
        GpuInstanceParams {
            c_s: inst.soil.c_s as f32,
            d_s: inst.soil.d_s as f32,
            mu_sn: inst.soil.mu_sn as f32,
            v_eps: inst.soil.v_eps as f32,
            speed: inst.speed_mps as f32,
            yaw: inst.yaw_rad as f32,
            rigid: inst.soil.rigid as u32,
            trace_slot,
            shear_on_slip: inst.soil.shear_on_slip as u32,
            pad0: 0,
            pad1: 0,
            pad2: 0,
            effects: GpuEffects::of(&inst.soil.effects),
        }
    }
}

gpu_twin! {
    /// Twin of WGSL `InstanceState`.
    #[repr(C)]
    #[derive(Clone, Copy, Debug, Pod, Zeroable)]
    pub struct GpuInstanceState as "InstanceState" {
        pub pos: [f32; 4],
        pub vel: [f32; 4],
        pub q: [f32; 4],
        pub omega: [f32; 4],
        pub wz: [f32; 4],
        pub wz_dot: [f32; 4],
        pub spin: [f32; 4],
        pub z_s: [f32; 4],
        pub z_max: [f32; 4],
        pub x_e: [f32; 4],
        pub y_e: [f32; 4],
        pub c_pos: [f32; 4],
        pub c_vel: [f32; 4],
        pub c_q: [f32; 4],
        pub c_omega: [f32; 4],
        pub c_wz: [f32; 4],
        pub c_wz_dot: [f32; 4],
        pub c_spin: [f32; 4],
        pub c_z_s: [f32; 4],
    }
}

gpu_twin! {
    /// Twin of WGSL `InstanceOutcome`.
    #[repr(C)]
    #[derive(Clone, Copy, Debug, Pod, Zeroable, PartialEq)]
    pub struct GpuInstanceOutcome as "InstanceOutcome" {
        pub status: u32,
        pub step: u32,
        pub phi_max: f32,
        pub t_phi_max: f32,
        pub t_rollover: f32,
        pub peak_roll_rate: f32,
        pub lateral: f32,
        pub final_speed: f32,
        pub rest_since: f32,
        pub settled_since: f32,
        pub pad1: f32,
        pub pad2: f32,
    }
}

gpu_twin! {
    /// Twin of WGSL `TraceSample`.
    #[repr(C)]
    #[derive(Clone, Copy, Debug, Pod, Zeroable, PartialEq)]
    pub struct GpuTraceSample as "TraceSample" {
        pub t: f32,
        pub roll: f32,
        pub gyro_x: f32,
        pub gyro_y: f32,
        pub gyro_z: f32,
        pub acc_x: f32,
        pub acc_y: f32,
        pub acc_z: f32,
        pub speed: f32,
        pub lateral: f32,
    }
}

gpu_twin! {
    /// Twin of WGSL `SensingParams`.
    #[repr(C)]
    #[derive(Clone, Copy, Debug, Pod, Zeroable, PartialEq)]
    pub struct GpuSensingParams as "SensingParams" {
        /// Soil (the rigid road for a road maneuver), speed and yaw.
        pub instance: GpuInstanceParams,
        pub maneuver: u32,
        pub steer_input: f32,
        pub steer_start: f32,
        pub steer_ramp: f32,
        pub sine_frequency: f32,
        pub steer_dwell: f32,
        pub end_step: u32,
        pub seed: u32,
        pub sample_every: u32,
        pub n_settings: u32,
        pub gyro_bias: f32,
        pub bias_hat: f32,
        pub gyro_sigma: f32,
        pub gyro_range: f32,
        pub alpha: f32,
        pub deadline: f32,
        pub v_y_hat: f32,
        pub acc_sigma: f32,
        pub acc_bias_y: f32,
        pub acc_bias_z: f32,
        pub observer_window: u32,
        pub observer_tilt: u32,
        pub pad1: u32,
        pub pad2: u32,
        pub v_crit_lat: [[f32; 4]; 2],
    }
}

gpu_twin! {
    /// Twin of WGSL `DetectorSetting`.
    #[repr(C)]
    #[derive(Clone, Copy, Debug, Pod, Zeroable, PartialEq)]
    pub struct GpuDetectorSetting as "DetectorSetting" {
        pub kind: u32,
        pub slot: u32,
        pub a: f32,
        pub b: f32,
        pub fallback_p0: f32,
        pub fallback_phi0: f32,
        pub soil_p0: f32,
        pub soil_phi0: f32,
        pub sink_lo: f32,
        pub sink_hi: f32,
    }
}

gpu_twin! {
    /// Twin of WGSL `SensingOutcome`.
    #[repr(C)]
    #[derive(Clone, Copy, Debug, Pod, Zeroable, PartialEq)]
    pub struct GpuSensingOutcome as "SensingOutcome" {
        pub run: GpuInstanceOutcome,
        pub t_deadline: f32,
        pub phi_hat: f32,
        pub rate_f: f32,
        pub acc_f: f32,
        pub sink: f32,
        pub shear: f32,
        pub tilt: f32,
        pub observed: f32,
        pub fire: [[f32; 4]; MAX_FIRES / 4],
    }
}

/// Device memory per instance [bytes]: parameters, state and outcome (traces extra).
pub const BYTES_PER_INSTANCE: usize =
    std::mem::size_of::<GpuInstanceParams>() + std::mem::size_of::<GpuInstanceState>() + std::mem::size_of::<GpuInstanceOutcome>();

impl GpuDetectorSetting {
    pub fn of(s: &crate::physics::detectors::Setting<f64>) -> Self {
        GpuDetectorSetting {
            kind: s.kind,
            slot: s.slot,
            a: s.a as f32,
            b: s.b as f32,
            fallback_p0: s.fallback_p0 as f32,
            fallback_phi0: s.fallback_phi0 as f32,
            soil_p0: s.soil_p0 as f32,
            soil_phi0: s.soil_phi0 as f32,
            sink_lo: s.sink_lo as f32,
            sink_hi: s.sink_hi as f32,
        }
    }
}

impl GpuVehicle {
    pub fn new(p: &VehicleParams<f32>, integ: &Integration) -> Self {
        let t = &p.tire;
        let mut points = [GpuChassisPoint::zeroed(); MAX_CHASSIS_POINTS];
        for (j, pt) in p.points.iter().enumerate().take(p.n_points) {
            points[j] = GpuChassisPoint { pos: [pt.x, pt.y, pt.z], pad: 0.0 };
        }
        let curve = |d: &crate::physics::tmeasy::CurvePair<f32>| GpuTireCurve {
            df0_nom: d.at_nom.df0,
            df0_2nom: d.at_2nom.df0,
            fm_nom: d.at_nom.fm,
            fm_2nom: d.at_2nom.fm,
            sm_nom: d.at_nom.sm,
            sm_2nom: d.at_2nom.sm,
            fs_nom: d.at_nom.fs,
            fs_2nom: d.at_2nom.fs,
            ss_nom: d.at_nom.ss,
            ss_2nom: d.at_2nom.ss,
            pad0: 0.0,
            pad1: 0.0,
        };
        GpuVehicle {
            plane: p.plane_points.map(|q| GpuPlanePoint { y: q.y, z: q.z, weight: q.weight, pad: 0.0 }),
            points,
            corners: p.corners.map(|c| GpuCorner {
                x: c.x,
                y: c.y,
                z0: c.z0,
                preload: c.preload,
                load0: c.load0,
                dz0: c.dz0,
                arb: c.arb,
                inv_m_x: c.inv_m_x,
                inv_m_y: c.inv_m_y,
                guide_tan: c.guide_tan,
                pad0: 0.0,
                pad1: 0.0,
            }),
            curves: [curve(&t.x), curve(&t.y)],
            mass: p.mass,
            mass_chassis: p.mass_chassis,
            gravity: p.gravity,
            n_points: p.n_points as u32,
            inertia_xx: p.inertia.xx,
            inertia_yy: p.inertia.yy,
            inertia_zz: p.inertia.zz,
            inertia_xz: p.inertia.xz,
            cog_height: p.cog_height,
            chassis_cog_height: p.chassis_cog_height,
            track: p.track,
            wheel_base: p.wheel_base,
            wheel_mass: p.wheel_mass,
            wheel_spin_inertia: p.wheel_spin_inertia,
            contact_inv_m: p.contact_inv_m,
            lateral_field: p.lateral_field,
            spring: p.spring,
            damper: p.damper,
            bump_travel: p.bump_travel,
            rebound_travel: p.rebound_travel,
            stop_stiffness: p.stop_stiffness,
            fz_nom: t.fz_nom,
            r0: t.r0,
            a1: t.a1,
            a2: t.a2,
            tire_damping: t.dz,
            v_n: t.v_n,
            trail0: t.trail0,
            f_r: t.f_r,
            contact_stiffness: p.contact_stiffness,
            contact_damping: p.contact_damping,
            contact_friction: p.contact_friction,
            contact_v_eps: p.contact_v_eps,
            sensor_x: p.sensor_position.x,
            sensor_y: p.sensor_position.y,
            sensor_z: p.sensor_position.z,
            dt: integ.dt_s as f32,
            phi_roll: integ.phi_roll_deg.to_radians() as f32,
            rest_speed: integ.rest_speed_mps as f32,
            rest_omega: integ.rest_omega_radps as f32,
            rest_time: integ.rest_time_s as f32,
            settle_slide: integ.settle_slide_mps as f32,
            settle_roll: integ.settle_roll_deg.to_radians() as f32,
            settle_roll_rate: integ.settle_roll_rate_radps as f32,
            steering_ratio: p.steering_ratio,
            drive_max_torque: p.drive_max_torque,
            drive_kp: p.drive_kp,
            drive_ki: p.drive_ki,
            pad0: 0.0,
            pad1: 0.0,
            pad2: 0.0,
            pad3: 0.0,
        }
    }
}
