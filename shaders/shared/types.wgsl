// Shared buffer types of the batch kernels. Their Rust twins are the
// #[repr(C)] Pod structs of src/engine/layout.rs; tests/gpu_layout.rs
// compares naga's reflected member names and offsets with Rust's field names
// and offset_of!. Uniform structs carry their padding as named members, so no
// implicit padding can differ between the two.
#define_import_path rollmap::types

// Vehicle parameters (src/physics/params.rs VehicleParams, same names), one
// per batch. Arrays of 16-byte-multiple structs first (the uniform layout
// aligns each to 16), then scalars, padded to 16. Units: SI, angles in rad.
struct PlanePoint {      // roll-plane outline point (simplified model)
    y: f32,
    z: f32,
    weight: f32,        // 0: unused slot
    pad: f32,
}

struct ChassisPoint {    // chassis contact point, chassis frame
    pos: vec3<f32>,
    pad: f32,
}

struct Corner {          // one wheel corner (0 FL, 1 FR, 2 RL, 3 RR)
    x: f32,
    y: f32,
    z0: f32,            // design wheel-centre height
    preload: f32,       // spring force at z0
    load0: f32,         // static wheel load
    dz0: f32,           // static tire deflection
    arb: f32,           // anti-roll bar rate
    inv_m_x: f32,       // contact mobility along x
    inv_m_y: f32,       // contact mobility along y
    guide_tan: f32,     // tangent of the wheel guide's tilt
    pad0: f32,
    pad1: f32,
}

struct TireCurve {       // TMeasy characteristic of one direction at F_zN and 2 F_zN (T2)
    df0_nom: f32,
    df0_2nom: f32,
    fm_nom: f32,
    fm_2nom: f32,
    sm_nom: f32,
    sm_2nom: f32,
    fs_nom: f32,
    fs_2nom: f32,
    ss_nom: f32,
    ss_2nom: f32,
    pad0: f32,
    pad1: f32,
}

struct Vehicle {
    plane: array<PlanePoint, MAX_PLANE_POINTS>,
    points: array<ChassisPoint, MAX_CHASSIS_POINTS>,
    corners: array<Corner, 4>,
    curves: array<TireCurve, 2>, // 0: x, 1: y
    mass: f32,
    mass_chassis: f32,
    gravity: f32,
    n_points: u32,
    inertia_xx: f32,
    inertia_yy: f32,
    inertia_zz: f32,
    inertia_xz: f32,
    cog_height: f32,
    chassis_cog_height: f32,
    track: f32,
    wheel_base: f32,
    wheel_mass: f32,
    wheel_spin_inertia: f32,
    contact_inv_m: f32,
    lateral_field: f32,
    spring: f32,
    damper: f32,
    bump_travel: f32,
    rebound_travel: f32,
    stop_stiffness: f32,
    fz_nom: f32,
    r0: f32,
    a1: f32,
    a2: f32,
    tire_damping: f32,
    v_n: f32,
    trail0: f32,
    f_r: f32,
    contact_stiffness: f32,
    contact_damping: f32,
    contact_friction: f32,
    contact_v_eps: f32,
    sensor_x: f32,
    sensor_y: f32,
    sensor_z: f32,
    // Integration settings (src/simulation/soil_trip.rs Integration)
    dt: f32,
    phi_roll: f32,
    rest_speed: f32,
    rest_omega: f32,
    rest_time: f32,
    settle_slide: f32,
    settle_roll: f32,
    settle_roll_rate: f32,
    steering_ratio: f32,
    drive_max_torque: f32,
    drive_kp: f32,
    drive_ki: f32,
    pad0: f32,
    pad1: f32,
    pad2: f32,
    pad3: f32,
}

// Per-dispatch control.
struct Control {
    n_instances: u32,
    steps_this_dispatch: u32,
    total_steps: u32,
    trace_every: u32,
    // Always 0, read at run time so that the compiler cannot fold the
    // compensated sums (rigid_body.wgsl `opaque3/4`).
    exact_zero: u32,
    pad0: u32,
    pad1: u32,
    pad2: u32,
}

// Per-instance inputs (a cell of the study grid).
struct InstanceParams {
    c_s: f32,
    d_s: f32,
    mu_sn: f32,
    v_eps: f32,
    speed: f32,
    yaw: f32,
    rigid: u32,
    trace_slot: i32,    // -1: no trace
    shear_on_slip: u32, // S3 against the sliding velocity (soil file shear_velocity = "slip")
    pad0: u32,
    pad1: u32,
    pad2: u32,
    effects: GpuEffects, // the effects library's parameters (generated prelude)
}

// Per-instance state: the full model's degrees of freedom; the simplified
// model packs (y, z, phi) in pos, (vy, vz, wx, u) in vel, z_S in z_s.xy.
struct InstanceState {
    pos: vec4<f32>,
    vel: vec4<f32>,
    q: vec4<f32>,
    omega: vec4<f32>,
    wz: vec4<f32>,
    wz_dot: vec4<f32>,
    spin: vec4<f32>,
    z_s: vec4<f32>,
    z_max: vec4<f32>,   // largest z_S so far (soil_plasticity)
    x_e: vec4<f32>,     // contact-patch deflections (tire_relaxation)
    y_e: vec4<f32>,
    c_pos: vec4<f32>,   // the compensations of the full model's integrated states (full.wgsl)
    c_vel: vec4<f32>,
    c_q: vec4<f32>,
    c_omega: vec4<f32>,
    c_wz: vec4<f32>,
    c_wz_dot: vec4<f32>,
    c_spin: vec4<f32>,
    c_z_s: vec4<f32>,
}

// Per-instance outcome (src/simulation/soil_trip.rs Outcome), accumulated while running.
struct InstanceOutcome {
    status: u32,        // STATUS_* constants
    step: u32,          // steps done
    phi_max: f32,       // signed, largest magnitude [rad]
    t_phi_max: f32,
    t_rollover: f32,    // -1: none
    peak_roll_rate: f32,
    lateral: f32,
    final_speed: f32,
    rest_since: f32,    // -1: not resting
    settled_since: f32, // -1: not settled
    pad1: f32,
    pad2: f32,
}

// One trace sample (src/io/trace.rs TraceRow).
struct TraceSample {
    t: f32,
    roll: f32,
    gyro_x: f32,
    gyro_y: f32,
    gyro_z: f32,
    acc_x: f32,
    acc_y: f32,
    acc_z: f32,
    speed: f32,
    lateral: f32,
}

// What the scenario reads off a model after each step (physics/mod.rs Observation).
struct Observation {
    phi: f32,
    gyro: vec3<f32>,
    acc: vec3<f32>,
    speed: f32,
    lateral: f32,
    slide: f32,
    diverged: bool,
}

// Per-instance inputs of a sensing run (src/simulation/sensing_run.rs
// SensingInstance and UnitSpec): the maneuver, the unit's errors and its
// pre-crash information.
struct SensingParams {
    instance: InstanceParams, // soil (rigid road for a road maneuver), speed, yaw; trace_slot -1
    maneuver: u32,      // MANEUVER_* constants
    steer_input: f32,   // [rad], before the steering ratio
    steer_start: f32,
    steer_ramp: f32,    // step steer, fishhook: ramp time [s]
    sine_frequency: f32, // sine with dwell [Hz]
    steer_dwell: f32,   // sine with dwell, fishhook: dwell [s]
    end_step: u32,
    seed: u32,
    sample_every: u32,
    n_settings: u32,
    gyro_bias: f32,
    bias_hat: f32,
    gyro_sigma: f32,
    gyro_range: f32,
    alpha: f32,         // rate filter dt / (tau + dt)
    deadline: f32,      // [rad]
    v_y_hat: f32,
    acc_sigma: f32,     // accelerometer white noise [m/s^2]
    acc_bias_y: f32,    // accelerometer bias left after the unit's estimate [m/s^2]
    acc_bias_z: f32,
    observer_window: u32, // soil observer's window [IMU samples]
    observer_tilt: u32,   // ... and its tilt sample [IMU samples]
    pad1: u32,
    pad2: u32,
    v_crit_lat: array<vec4<f32>, 2>, // per detector slot: [m/s] (map-based), ln [m/s] reference (observer-armed)
}

// One threshold setting of one detector (src/physics/detectors.rs Setting).
struct DetectorSetting {
    kind: u32,
    slot: u32,
    a: f32,
    b: f32,
    fallback_p0: f32,   // observer-armed: fallback phase plane [rad/s], [rad]
    fallback_phi0: f32,
    soil_p0: f32,       // observer-armed: soft-soil line [rad/s], [rad] ...
    soil_phi0: f32,
    sink_lo: f32,       // ... where the sinkage feature lies in [sink_lo, sink_hi] [m/s^2]
    sink_hi: f32,
}

// Per-instance outcome of a sensing run: the run's bookkeeping, the deadline,
// the unit's state between dispatches and the fire time per setting (-1: none).
struct SensingOutcome {
    run: InstanceOutcome,
    t_deadline: f32,
    phi_hat: f32,
    rate_f: f32,
    acc_f: f32,
    sink: f32,     // soil observer's features (UnitState)
    shear: f32,
    tilt: f32,
    observed: f32,
    fire: array<vec4<f32>, MAX_FIRE_VEC4S>,
}
