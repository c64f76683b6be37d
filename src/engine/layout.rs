//! Buffer layouts shared with the WGSL kernels: `#[repr(C)]` Pod twins of the
//! structs in `shaders/shared/types.wgsl` (checked member by member against
//! naga's reflection in tests/gpu_layout.rs) and the constants both sides use,
//! which the WGSL gets from [`wgsl_constants`], so each has one source.

use crate::physics::detectors::{KIND_ENERGY, KIND_MAP_PRECRASH, KIND_PHASE_PLANE, KIND_TIME_TO_ROLLOVER, MAX_FIRES};
pub use crate::physics::effects::GpuEffects;
use crate::physics::full::MIN_WHEEL_COS;
use crate::physics::implicit::X_EXPLICIT;
use crate::physics::params::VehicleParams;
use crate::physics::{MAX_CHASSIS_POINTS, MAX_PLANE_POINTS};
use crate::simulation::sensing_run::{MANEUVER_SINE_WITH_DWELL, MANEUVER_SOIL_TRIP, MANEUVER_STEP_STEER};
use crate::simulation::soil_trip::Integration;
use bytemuck::{Pod, Zeroable};

/// Invocations per workgroup of every kernel.
pub const WORKGROUP_SIZE: u32 = 64;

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
         const MIN_WHEEL_COS: f32 = {MIN_WHEEL_COS:?};\n\
         const STATUS_NEW: u32 = {STATUS_NEW}u;\n\
         const STATUS_RUNNING: u32 = {STATUS_RUNNING}u;\n\
         const STATUS_ROLLED_OVER: u32 = {STATUS_ROLLED_OVER}u;\n\
         const STATUS_AT_REST: u32 = {STATUS_AT_REST}u;\n\
         const STATUS_END_TIME: u32 = {STATUS_END_TIME}u;\n\
         const STATUS_DIVERGED: u32 = {STATUS_DIVERGED}u;\n\
         const STATUS_SETTLED: u32 = {STATUS_SETTLED}u;\n\
         const SPIN_SIDESLIP_RAD: f32 = {:?};\n\
         const MAX_FIRE_VEC4S: u32 = {}u;\n\
         const KIND_PHASE_PLANE: u32 = {KIND_PHASE_PLANE}u;\n\
         const KIND_ENERGY: u32 = {KIND_ENERGY}u;\n\
         const KIND_MAP_PRECRASH: u32 = {KIND_MAP_PRECRASH}u;\n\
         const KIND_TIME_TO_ROLLOVER: u32 = {KIND_TIME_TO_ROLLOVER}u;\n\
         const MANEUVER_SOIL_TRIP: u32 = {MANEUVER_SOIL_TRIP}u;\n\
         const MANEUVER_STEP_STEER: u32 = {MANEUVER_STEP_STEER}u;\n\
         const MANEUVER_SINE_WITH_DWELL: u32 = {MANEUVER_SINE_WITH_DWELL}u;\n{}{}",
        spin,
        MAX_FIRES / 4,
        crate::physics::effects::wgsl_effects(),
        super::specialization::wgsl_overrides()
    )
}

/// Twin of WGSL `Vehicle` (uniform; vec4 fields only).
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct GpuVehicle {
    pub plane: [[f32; 4]; MAX_PLANE_POINTS],
    pub points: [[f32; 4]; MAX_CHASSIS_POINTS],
    pub mass: [f32; 4],
    pub inertia: [f32; 4],
    pub body: [f32; 4],
    pub wheel: [f32; 4],
    pub susp: [f32; 4],
    pub susp2: [f32; 4],
    pub corner_a: [[f32; 4]; 4],
    pub corner_b: [[f32; 4]; 4],
    pub corner_c: [[f32; 4]; 4],
    pub tire_a: [f32; 4],
    pub tire_b: [f32; 4],
    pub curve_df0: [f32; 4],
    pub curve_fm: [f32; 4],
    pub curve_sm: [f32; 4],
    pub curve_fs: [f32; 4],
    pub curve_ss: [f32; 4],
    pub contact: [f32; 4],
    pub sensor: [f32; 4],
    pub scenario: [f32; 4],
    pub scenario2: [f32; 4],
    pub drive: [f32; 4],
}

/// Twin of WGSL `Control`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct GpuControl {
    pub n_instances: u32,
    pub steps_this_dispatch: u32,
    pub total_steps: u32,
    pub trace_every: u32,
}

/// Twin of WGSL `InstanceParams`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable, PartialEq)]
pub struct GpuInstanceParams {
    pub c_s: f32,
    pub d_s: f32,
    pub mu_sn: f32,
    pub v_eps: f32,
    pub speed: f32,
    pub yaw: f32,
    pub rigid: u32,
    pub trace_slot: i32,
    /// The effects library's parameters in table order (src/physics/effects.rs).
    pub effects: GpuEffects,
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
            effects: GpuEffects::of(&inst.soil.effects),
        }
    }
}

/// Twin of WGSL `InstanceState`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct GpuInstanceState {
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
}

/// Twin of WGSL `InstanceOutcome`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable, PartialEq)]
pub struct GpuInstanceOutcome {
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

/// Twin of WGSL `TraceSample`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable, PartialEq)]
pub struct GpuTraceSample {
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

/// Twin of WGSL `SteerParams`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable, PartialEq)]
pub struct GpuSteerParams {
    pub speed: f32,
    pub steer_input: f32,
    pub steer_start: f32,
    pub steer_end: f32,
    pub window_start: f32,
    /// -1: no trace.
    pub trace_slot: i32,
    pub pad1: f32,
    pub pad2: f32,
}

/// Twin of WGSL `SteerOutcome`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable, PartialEq)]
pub struct GpuSteerOutcome {
    pub status: u32,
    pub step: u32,
    pub sum_yaw_rate: f32,
    pub sum_ay: f32,
    pub sum_ay_ground: f32,
    pub sum_speed: f32,
    pub n_window: u32,
    pub spun_out: u32,
    pub max_sideslip: f32,
    pub phi_max: f32,
    pub pad0: f32,
    pub pad1: f32,
}

/// Twin of WGSL `MeasuredSample`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable, PartialEq)]
pub struct GpuMeasuredSample {
    pub t: f32,
    pub roll_deg: f32,
    pub mask: u32,
    pub pad: u32,
    pub gyro: [f32; 4],
    pub acc: [f32; 4],
}

/// Twin of WGSL `ResidualOutcome`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable, PartialEq)]
pub struct GpuResidualOutcome {
    pub status: u32,
    pub step: u32,
    pub first: u32,
    pub count: u32,
    pub next: u32,
    pub pad0: u32,
    pub pad1: u32,
    pub pad2: u32,
    pub sum_gyro: [f32; 4],
    pub sum_acc: [f32; 4],
    pub sq_gyro: [f32; 4],
    pub sq_acc: [f32; 4],
    pub n_gyro: [f32; 4],
    pub n_acc: [f32; 4],
    pub roll: [f32; 4],
}

/// Twin of WGSL `SensingParams`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable, PartialEq)]
pub struct GpuSensingParams {
    pub c_s: f32,
    pub d_s: f32,
    pub mu_sn: f32,
    pub v_eps: f32,
    pub speed: f32,
    pub yaw: f32,
    pub rigid: u32,
    pub maneuver: u32,
    pub steer_input: f32,
    pub steer_start: f32,
    pub steer_b: f32,
    pub steer_c: f32,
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
    pub pad0: f32,
    pub v_crit_lat: [f32; 4],
    pub effects: GpuEffects,
}

/// Twin of WGSL `DetectorSetting`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable, PartialEq)]
pub struct GpuDetectorSetting {
    pub kind: u32,
    pub slot: u32,
    pub a: f32,
    pub b: f32,
}

/// Twin of WGSL `SensingOutcome`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable, PartialEq)]
pub struct GpuSensingOutcome {
    pub run: GpuInstanceOutcome,
    pub t_deadline: f32,
    pub phi_hat: f32,
    pub rate_f: f32,
    pub acc_f: f32,
    pub fire: [[f32; 4]; MAX_FIRES / 4],
}

/// Device memory per instance [bytes]: parameters, state and outcome (traces extra).
pub const BYTES_PER_INSTANCE: usize =
    std::mem::size_of::<GpuInstanceParams>() + std::mem::size_of::<GpuInstanceState>() + std::mem::size_of::<GpuInstanceOutcome>();

impl GpuVehicle {
    pub fn new(p: &VehicleParams<f32>, integ: &Integration) -> Self {
        let c = &p.corners;
        let t = &p.tire;
        let four = |f: &dyn Fn(usize) -> [f32; 4]| std::array::from_fn(f);
        let mut points = [[0.0; 4]; MAX_CHASSIS_POINTS];
        for (j, pt) in p.points.iter().enumerate().take(p.n_points) {
            points[j] = [pt.x, pt.y, pt.z, 0.0];
        }
        let curves =
            |f: &dyn Fn(&crate::physics::tmeasy::Curve<f32>) -> f32| [f(&t.x.at_nom), f(&t.x.at_2nom), f(&t.y.at_nom), f(&t.y.at_2nom)];
        GpuVehicle {
            plane: p.plane_points.map(|q| [q.y, q.z, q.weight, 0.0]),
            points,
            mass: [p.mass, p.mass_chassis, p.gravity, p.n_points as f32],
            inertia: [p.inertia.xx, p.inertia.yy, p.inertia.zz, p.inertia.xz],
            body: [p.cog_height, p.chassis_cog_height, p.track, p.wheel_base],
            wheel: [p.wheel_mass, p.wheel_spin_inertia, p.contact_inv_m, p.lateral_field],
            susp: [p.spring, p.damper, p.bump_travel, p.rebound_travel],
            susp2: [p.stop_stiffness, 0.0, 0.0, 0.0],
            corner_a: four(&|i| [c[i].x, c[i].y, c[i].z0, c[i].preload]),
            corner_b: four(&|i| [c[i].load0, c[i].dz0, c[i].arb, c[i].inv_m_x]),
            corner_c: four(&|i| [c[i].inv_m_y, c[i].guide_tan, 0.0, 0.0]),
            tire_a: [t.fz_nom, t.r0, t.a1, t.a2],
            tire_b: [t.dz, t.v_n, t.trail0, t.f_r],
            curve_df0: curves(&|c| c.df0),
            curve_fm: curves(&|c| c.fm),
            curve_sm: curves(&|c| c.sm),
            curve_fs: curves(&|c| c.fs),
            curve_ss: curves(&|c| c.ss),
            contact: [p.contact_stiffness, p.contact_damping, p.contact_friction, p.contact_v_eps],
            sensor: [p.sensor_position.x, p.sensor_position.y, p.sensor_position.z, 0.0],
            scenario: [
                integ.dt_s as f32,
                integ.phi_roll_deg.to_radians() as f32,
                integ.rest_speed_mps as f32,
                integ.rest_omega_radps as f32,
            ],
            scenario2: [
                integ.rest_time_s as f32,
                integ.settle_slide_mps as f32,
                integ.settle_roll_deg.to_radians() as f32,
                integ.settle_roll_rate_radps as f32,
            ],
            drive: [p.steering_ratio, p.drive_max_torque, p.drive_kp, p.drive_ki],
        }
    }
}
