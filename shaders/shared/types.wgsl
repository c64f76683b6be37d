// Shared buffer types of the batch kernels. Their Rust twins are the
// #[repr(C)] Pod structs of src/engine/layout.rs; tests/gpu_layout.rs
// compares naga's reflected offsets with Rust's offset_of!. Uniform data uses
// vec4 fields only, so no implicit padding can differ between the two.
#define_import_path rollmap::types

// Vehicle parameters (src/physics/params.rs VehicleParams), one per batch.
struct Vehicle {
    plane: array<vec4<f32>, MAX_PLANE_POINTS>,    // roll-plane outline: y, z, weight (0: unused), -
    points: array<vec4<f32>, MAX_CHASSIS_POINTS>, // chassis x, y, z, -
    mass: vec4<f32>,         // mass, mass_chassis, gravity, n_points
    inertia: vec4<f32>,      // xx, yy, zz, xz
    body: vec4<f32>,         // cog_height, chassis_cog_height, track, wheel_base
    wheel: vec4<f32>,        // wheel_mass, wheel_spin_inertia, contact_inv_m, -
    susp: vec4<f32>,         // spring, damper, bump_travel, rebound_travel
    susp2: vec4<f32>,        // stop_stiffness, -, -, -
    corner_a: array<vec4<f32>, 4>, // x, y, z0, preload
    corner_b: array<vec4<f32>, 4>, // load0, dz0, arb, inv_m_x
    corner_c: array<vec4<f32>, 4>, // inv_m_y, -, -, -
    tire_a: vec4<f32>,       // fz_nom, r0, a1, a2
    tire_b: vec4<f32>,       // dz (damping), v_n, trail0, f_r
    curve_df0: vec4<f32>,    // x at F_zN, x at 2 F_zN, y at F_zN, y at 2 F_zN
    curve_fm: vec4<f32>,
    curve_sm: vec4<f32>,
    curve_fs: vec4<f32>,
    curve_ss: vec4<f32>,
    contact: vec4<f32>,      // stiffness, damping, friction, v_eps
    sensor: vec4<f32>,       // IMU position xyz, -
    scenario: vec4<f32>,     // h, phi_roll [rad], rest_speed, rest_omega
    scenario2: vec4<f32>,    // rest_time, settle_slide, settle_roll [rad], settle_roll_rate
    drive: vec4<f32>,        // steering_ratio, drive_max_torque, drive_kp, drive_ki
}

// Per-dispatch control.
struct Control {
    n_instances: u32,
    steps_this_dispatch: u32,
    total_steps: u32,
    trace_every: u32,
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
}

// Per-instance outcome (src/scenario.rs Outcome), accumulated while running.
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

// One trace sample (src/scenario.rs TraceRow).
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

// Per-instance inputs of a step steer (src/maneuver.rs StepSteer).
struct SteerParams {
    speed: f32,
    steer_input: f32,   // [rad]
    steer_start: f32,
    steer_end: f32,
    window_start: f32,
    trace_slot: i32,    // -1: no trace
    pad1: f32,
    pad2: f32,
}

// Per-instance outcome of a step steer, accumulated while running.
struct SteerOutcome {
    status: u32,
    step: u32,
    sum_yaw_rate: f32,
    sum_ay: f32,
    sum_ay_ground: f32,
    sum_speed: f32,
    n_window: u32,
    spun_out: u32,
    max_sideslip: f32,  // [rad]
    phi_max: f32,       // [rad], signed
    pad0: f32,
    pad1: f32,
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

// A measured sample for the residual kernel: time, IMU channels, video roll
// angle, and which of them are present (the others are written as 0).
struct MeasuredSample {
    t: f32,
    roll_deg: f32,
    mask: u32,          // bit c: channel c present (0-2 gyro xyz, 3-5 acc xyz), bit 6: roll
    pad: u32,
    gyro: vec4<f32>,    // rad/s, w unused
    acc: vec4<f32>,     // m/s^2, w unused
}

// One (candidate, run) instance of the residual kernel: where its samples
// are and the residual sums (measured minus simulated) it accumulates.
struct ResidualOutcome {
    status: u32,
    step: u32,
    first: u32,         // its first sample in the measured buffer
    count: u32,         // samples compared
    next: u32,          // samples accumulated so far
    pad0: u32,
    pad1: u32,
    pad2: u32,
    sum_gyro: vec4<f32>,  // sum of residuals per channel
    sum_acc: vec4<f32>,
    sq_gyro: vec4<f32>,   // sum of squared residuals per channel
    sq_acc: vec4<f32>,
    n_gyro: vec4<f32>,    // samples present per channel
    n_acc: vec4<f32>,
    roll: vec4<f32>,      // sum of squared roll residuals [deg^2], samples, -, -
}

// Per-instance inputs of a sensing run (src/simulation/sensing_run.rs
// SensingInstance and UnitSpec): the maneuver, the unit's errors and its
// pre-crash information.
struct SensingParams {
    c_s: f32,
    d_s: f32,
    mu_sn: f32,
    v_eps: f32,
    speed: f32,
    yaw: f32,
    rigid: u32,
    maneuver: u32,      // MANEUVER_* constants
    steer_input: f32,   // [rad], before the steering ratio
    steer_start: f32,
    steer_b: f32,       // step: ramp [s]; sine with dwell: frequency [Hz]
    steer_c: f32,       // sine with dwell: dwell [s]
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
    pad0: f32,
    v_crit_lat: vec4<f32>, // per detector slot [m/s]
    effects: GpuEffects,
}

// One threshold setting of one detector (src/physics/detectors.rs Setting).
struct DetectorSetting {
    kind: u32,
    slot: u32,
    a: f32,
    b: f32,
}

// Per-instance outcome of a sensing run: the run's bookkeeping, the deadline,
// the unit's state between dispatches and the fire time per setting (-1: none).
struct SensingOutcome {
    run: InstanceOutcome,
    t_deadline: f32,
    phi_hat: f32,
    rate_f: f32,
    acc_f: f32,
    fire: array<vec4<f32>, MAX_FIRE_VEC4S>,
}
