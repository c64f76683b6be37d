// Kernel: a sensing run (src/simulation/sensing_run.rs run_sensing): a soil
// trip or a road maneuver of the full model with the simulated airbag control
// unit evaluating every detector setting at every IMU sample. Only the label,
// the deadline and one fire time per setting come back.

#import rollmap::full
#import rollmap::driver
#import rollmap::scenario
#import rollmap::detectors

alias KernelParams = SensingParams;
alias KernelOutcome = SensingOutcome;
alias KernelSample = DetectorSetting;

fn road_steer(p: SensingParams, t: f32) -> f32 {
    if (p.maneuver == MANEUVER_STEP_STEER) {
        return p.steer_input * smoothed_step(t, p.steer_start, p.steer_start + p.steer_ramp);
    }
    if (p.maneuver == MANEUVER_SINE_WITH_DWELL) {
        return p.steer_input * sine_with_dwell(t, p.steer_start, p.sine_frequency, p.steer_dwell);
    }
    if (p.maneuver == MANEUVER_FISHHOOK) {
        return p.steer_input * fishhook(t, p.steer_start, p.steer_ramp, p.steer_dwell);
    }
    return 0.0;
}

// A road maneuver's end: rollover, or its end step upright (a misuse run).
fn record_road_step(o: ptr<function, InstanceOutcome>, obs: Observation, end_step: u32) -> bool {
    (*o).step += 1u;
    let t = f32((*o).step) * vehicle.dt;
    if (obs.diverged) {
        (*o).status = STATUS_DIVERGED;
        return true;
    }
    if (abs(obs.phi) > abs((*o).phi_max)) {
        (*o).phi_max = obs.phi;
        (*o).t_phi_max = t;
    }
    if (abs(obs.phi) >= vehicle.phi_roll) {
        (*o).status = STATUS_ROLLED_OVER;
        (*o).t_rollover = t;
        return true;
    }
    if ((*o).step >= end_step) {
        (*o).status = STATUS_SETTLED;
        return true;
    }
    return false;
}

@compute @workgroup_size(WORKGROUP_SIZE)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i >= control.n_instances) {
        return;
    }
    var o = outcomes[i];
    if (o.run.status != STATUS_RUNNING && o.run.status != STATUS_NEW) {
        return;
    }
    let p = params[i];
    let road = p.maneuver != MANEUVER_SOIL_TRIP;
    var soil = instance_soil(p.instance);
    var st: FullState;
    if (o.run.status == STATUS_NEW) {
        if (road) {
            st = full_driving_state(p.instance.speed);
        } else {
            st = full_initial_state(p.instance.speed, p.instance.yaw);
        }
        o.run = new_outcome(p.instance.speed);
        o.t_deadline = -1.0;
        o.phi_hat = 0.0;
        o.rate_f = 0.0;
        o.acc_f = 0.0;
        o.sink = 0.0;
        o.shear = 0.0;
        o.tilt = 0.0;
        o.observed = 0.0;
        for (var j = 0u; j < MAX_FIRE_VEC4S; j++) {
            o.fire[j] = vec4<f32>(-1.0);
        }
    } else {
        st = load_full(states[i]);
    }
    // The run's bookkeeping in its own variable: naga's SPIR-V writer fails on
    // a pointer to a member of `o` passed to a function ("not cached").
    var run = o.run;
    var u = UnitState(o.phi_hat, 0.0, o.rate_f, o.acc_f, o.sink, o.shear, o.tilt, o.observed, 0.0, 0.0, log(abs(p.v_y_hat)));
    let tip = tip_geometry();
    // Each detector's sweep (settings in slot order, ascending swept value)
    // and how many of it have fired: the fired ones are its firing end
    // (sweep_fires_prefix), so a count says which.
    var first: array<u32, MAX_DETECTORS>;
    var count: array<u32, MAX_DETECTORS>;
    var fired: array<u32, MAX_DETECTORS>;
    var n_slots = 0u;
    for (var j = 0u; j < p.n_settings; j++) {
        let slot = samples[j].slot;
        if (count[slot] == 0u) {
            first[slot] = j;
        }
        count[slot] += 1u;
        n_slots = max(n_slots, slot + 1u);
        if (o.fire[j / 4u][j % 4u] >= 0.0) {
            fired[slot] += 1u;
        }
    }
    let h = vehicle.dt;
    let dt = f32(p.sample_every) * h;
    for (var k = 0u; k < control.steps_this_dispatch; k++) {
        let t_prev = f32(run.step) * h;
        var drv = driver_none();
        if (road) {
            let v_c = quat_rotate_inv(st.q, st.vel);
            let ctl = speed_controller(p.instance.speed, v_c.x, st.drive_int, h);
            st.drive_int = ctl.y;
            drv = Driver(road_steer(p, t_prev) * vehicle.steering_ratio, ctl.x);
        }
        let r = full_step(soil, &st, drv, h);
        let obs = full_observe(st, r);
        var done = false;
        if (road) {
            done = record_road_step(&run, obs, p.end_step);
        } else {
            done = record_step(&run, obs);
            if (!done && run.step >= p.end_step) {
                run.status = STATUS_END_TIME;
                done = true;
            }
        }
        if (obs.diverged) {
            break;
        }
        let t = f32(run.step) * h;
        if (o.t_deadline < 0.0 && abs(obs.phi) >= p.deadline) {
            o.t_deadline = t;
        }
        if (run.step % p.sample_every == 0u) {
            let n = run.step / p.sample_every;
            let g = imu_gyro_x(obs.gyro.x, p.gyro_bias, p.gyro_sigma, p.gyro_range, p.seed, n);
            unit_update(&u, g, p.bias_hat, dt, p.alpha);
            // The accelerometer is read only while the observer's window lasts.
            if (n <= max(p.observer_window, p.observer_tilt)) {
                var a_y = 0.0;
                var a_z = 0.0;
                if (n <= p.observer_window) {
                    a_y = imu_acc(obs.acc.y, p.acc_bias_y, p.acc_sigma, p.seed, n, 1u);
                    a_z = imu_acc(obs.acc.z, p.acc_bias_z, p.acc_sigma, p.seed, n, 2u);
                }
                observer_update(&u, a_y, a_z, vehicle.gravity, n, p.observer_window, p.observer_tilt);
            }
            unit_derive(&u, tip);
            for (var slot = 0u; slot < n_slots; slot++) {
                if (count[slot] == 0u) {
                    continue;
                }
                let arm = p.v_crit_lat[slot / 4u][slot % 4u];
                let now = sweep_fired_count(first[slot], count[slot], fired[slot], tip, p.v_y_hat, arm, u);
                let prefix = sweep_fires_prefix(samples[first[slot]].kind);
                for (var k = fired[slot]; k < now; k++) {
                    let j = sweep_index(first[slot], count[slot], k, prefix);
                    o.fire[j / 4u][j % 4u] = t;
                }
                fired[slot] = now;
            }
        }
        if (done) {
            break;
        }
    }
    o.run = run;
    o.phi_hat = u.phi_hat;
    o.rate_f = u.rate_f;
    o.acc_f = u.acc_f;
    o.sink = u.sink;
    o.shear = u.shear;
    o.tilt = u.tilt;
    o.observed = u.observed;
    states[i] = store_full(st);
    outcomes[i] = o;
}
