// Kernel: the step steer on dry pavement (src/simulation/step_steer.rs run_step_steer):
// speed controller, smoothed steering step, full model, steady-state means.

#import rollmap::full
#import rollmap::driver
#import rollmap::trace

// Per-instance inputs of a step steer (src/simulation/step_steer.rs StepSteer).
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

alias KernelParams = SteerParams;
alias KernelOutcome = SteerOutcome;
alias KernelSample = TraceSample;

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
    let soil = rigid_road();
    var st: FullState;
    if (o.status == STATUS_NEW) {
        st = full_driving_state(p.speed);
        o = SteerOutcome(STATUS_RUNNING, 0u, 0.0, 0.0, 0.0, 0.0, 0u, 0u, 0.0, 0.0, 0.0, 0.0);
    } else {
        st = load_full(states[i]);
    }
    let h = vehicle.dt;
    for (var k = 0u; k < control.steps_this_dispatch; k++) {
        let t_prev = f32(o.step) * h;
        let v_c = quat_rotate_inv(st.q, st.vel);
        let ctl = speed_controller(p.speed, v_c.x, st.drive_int, h);
        st.drive_int = ctl.y;
        let drv = Driver(steer_angle(p.steer_input, t_prev, p.steer_start, p.steer_end), ctl.x);
        let r = full_step(soil, &st, drv, h);
        let obs = full_observe(st, r);
        o.step += 1u;
        let t = f32(o.step) * h;
        if (obs.diverged) {
            o.status = STATUS_DIVERGED;
            break;
        }
        let vc = quat_rotate_inv(st.q, st.vel);
        let beta = abs(atan2(vc.y, vc.x));
        o.max_sideslip = max(o.max_sideslip, beta);
        if (beta > SPIN_SIDESLIP_RAD) {
            o.spun_out = 1u;
        }
        if (abs(obs.phi) > abs(o.phi_max)) {
            o.phi_max = obs.phi;
        }
        if (abs(obs.phi) >= vehicle.phi_roll) {
            o.status = STATUS_ROLLED_OVER;
            break;
        }
        if (t > p.window_start) {
            let ex = quat_rotate(st.q, vec3<f32>(1.0, 0.0, 0.0));
            let norm = sqrt(ex.x * ex.x + ex.y * ex.y);
            o.sum_yaw_rate += obs.gyro.z;
            o.sum_ay += obs.acc.y;
            o.sum_ay_ground += (r.acc.y * ex.x - r.acc.x * ex.y) / norm;
            o.sum_speed += vc.x;
            o.n_window += 1u;
        }
        record_trace(p.trace_slot, o.step, obs);
        if (o.step >= control.total_steps) {
            o.status = STATUS_END_TIME;
            break;
        }
    }
    states[i] = store_full(st);
    outcomes[i] = o;
}
