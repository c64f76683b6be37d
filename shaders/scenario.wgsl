// The soil-trip run loop's bookkeeping: mirror of src/simulation/soil_trip.rs `run_soil_trip` and `EndCheck`
// (outcome accumulation and end conditions after each step).
#define_import_path rollmap::scenario
#import rollmap::bindings
#import rollmap::soil

fn instance_soil(p: InstanceParams) -> SoilParams {
    return SoilParams(p.rigid != 0u, p.c_s, p.d_s, p.mu_sn, p.v_eps, p.shear_on_slip != 0u, unpack_effects(p.effects));
}

fn new_outcome(speed: f32) -> InstanceOutcome {
    return InstanceOutcome(STATUS_RUNNING, 0u, 0.0, 0.0, -1.0, 0.0, 0.0, speed, -1.0, -1.0, 0.0, 0.0);
}

// Since when a condition has held (-1: it does not now), as the CPU
// EndCheck's `held`: kept while it holds, reset when it breaks.
fn held_since(since: f32, now: bool, t: f32) -> f32 {
    if (!now) {
        return -1.0;
    }
    if (since < 0.0) {
        return t;
    }
    return since;
}

// Records one step's observation; returns true when the run has ended.
fn record_step(o: ptr<function, InstanceOutcome>, obs: Observation) -> bool {
    (*o).step += 1u;
    let t = f32((*o).step) * vehicle.dt;
    if (obs.diverged) {
        (*o).status = STATUS_DIVERGED;
        return true;
    }
    (*o).lateral = obs.lateral;
    (*o).final_speed = obs.speed;
    if (abs(obs.phi) > abs((*o).phi_max)) {
        (*o).phi_max = obs.phi;
        (*o).t_phi_max = t;
    }
    (*o).peak_roll_rate = max((*o).peak_roll_rate, abs(obs.gyro.x));
    if (abs(obs.phi) >= vehicle.phi_roll) {
        (*o).status = STATUS_ROLLED_OVER;
        (*o).t_rollover = t;
        return true;
    }
    let resting = obs.speed < vehicle.rest_speed && length(obs.gyro) < vehicle.rest_omega;
    (*o).rest_since = held_since((*o).rest_since, resting, t);
    if ((*o).rest_since >= 0.0 && t - (*o).rest_since >= vehicle.rest_time) {
        (*o).status = STATUS_AT_REST;
        return true;
    }
    // Settled: no patch sliding sideways, roll angle and rate small (rolling
    // forward on its wheels counts), for the rest time.
    let settled = obs.slide < vehicle.settle_slide && abs(obs.phi) < vehicle.settle_roll && abs(obs.gyro.x) < vehicle.settle_roll_rate;
    (*o).settled_since = held_since((*o).settled_since, settled, t);
    if ((*o).settled_since >= 0.0 && t - (*o).settled_since >= vehicle.rest_time) {
        (*o).status = STATUS_SETTLED;
        return true;
    }
    if ((*o).step >= control.total_steps) {
        (*o).status = STATUS_END_TIME;
        return true;
    }
    return false;
}
