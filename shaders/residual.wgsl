// Kernel: the calibration residual (issue 5, item 2). Each instance is one
// (candidate soil, measured run) pair: it steps the full model as the soil
// trip kernel does and, at every measured time stamp, adds the residual
// measured - simulated of each sensor channel to its sums, so that only the
// sums come back, never traces. Mirror of src/calibrate/objective.rs
// `simulate` (a sample is taken once the time is within half a step of it)
// and `fit_of` (sums per channel; the biases are solved on the host).

#import rollmap::full
#import rollmap::scenario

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

alias KernelParams = InstanceParams;
alias KernelOutcome = ResidualOutcome;
alias KernelSample = MeasuredSample;

fn present(mask: u32, first_bit: u32) -> vec3<f32> {
    return vec3<f32>(f32((mask >> first_bit) & 1u), f32((mask >> (first_bit + 1u)) & 1u), f32((mask >> (first_bit + 2u)) & 1u));
}

// Adds the residuals of every sample whose time stamp time t has reached.
fn accumulate_residual(o: ptr<function, ResidualOutcome>, obs: Observation, t: f32) {
    let h = vehicle.dt;
    loop {
        if ((*o).next >= (*o).count) {
            break;
        }
        let m = samples[(*o).first + (*o).next];
        if (t + 0.5 * h < m.t) {
            break;
        }
        let pg = present(m.mask, 0u);
        let pa = present(m.mask, 3u);
        let rg = (m.gyro.xyz - obs.gyro) * pg;
        let ra = (m.acc.xyz - obs.acc) * pa;
        (*o).sum_gyro += vec4<f32>(rg, 0.0);
        (*o).sum_acc += vec4<f32>(ra, 0.0);
        (*o).sq_gyro += vec4<f32>(rg * rg, 0.0);
        (*o).sq_acc += vec4<f32>(ra * ra, 0.0);
        (*o).n_gyro += vec4<f32>(pg, 0.0);
        (*o).n_acc += vec4<f32>(pa, 0.0);
        if ((m.mask & 64u) != 0u) {
            let r = m.roll_deg - degrees(obs.phi);
            (*o).roll += vec4<f32>(r * r, 1.0, 0.0, 0.0);
        }
        (*o).next += 1u;
    }
}

@compute @workgroup_size(WORKGROUP_SIZE)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i >= control.n_instances) {
        return;
    }
    var o = outcomes[i];
    if (o.status != STATUS_RUNNING && o.status != STATUS_NEW) {
        return;
    }
    let p = params[i];
    let soil = instance_soil(p);
    let h = vehicle.dt;
    var st: FullState;
    if (o.status == STATUS_NEW) {
        st = full_initial_state(p.speed, p.yaw);
        o.status = STATUS_RUNNING;
        // Samples within half a step of first contact see the initial state.
        accumulate_residual(&o, full_observe(st, full_rates(soil, st, driver_none(), h)), 0.0);
    } else {
        st = load_full(states[i]);
    }
    for (var k = 0u; k < control.steps_this_dispatch; k++) {
        if (o.next >= o.count) {
            break;
        }
        let r = full_step(soil, &st, driver_none(), h);
        o.step += 1u;
        let obs = full_observe(st, r);
        if (obs.diverged) {
            o.status = STATUS_DIVERGED;
            break;
        }
        accumulate_residual(&o, obs, f32(o.step) * h);
    }
    if (o.status == STATUS_RUNNING && o.next >= o.count) {
        o.status = STATUS_END_TIME;
    }
    states[i] = store_full(st);
    outcomes[i] = o;
}
