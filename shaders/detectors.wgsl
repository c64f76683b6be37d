// Rollover detectors as an airbag control unit runs them: mirror of
// src/physics/detectors.rs (same functions, same order).
#define_import_path rollmap::detectors
#import rollmap::bindings
#import rollmap::noise

struct UnitState {
    phi_hat: f32,
    rate: f32,
    rate_f: f32,
    acc_f: f32,
    sink: f32,     // soil observer: window mean of g - acc_z [m/s^2]
    shear: f32,    // ... of |acc_y| [m/s^2]
    tilt: f32,     // ... |phi_hat| at the tilt sample [rad]
    observed: f32, // 1 once the window and the tilt sample have passed
    barrier_pos: f32, // derived per sample (unit_derive): dH on each side [m]
    barrier_neg: f32,
    ln_v_y: f32,      // ln |v_y_hat|, set once at event start
}

fn imu_gyro_x(true_rate: f32, bias: f32, sigma: f32, range: f32, seed: u32, n: u32) -> f32 {
    let g = true_rate + bias + sigma * gaussian(seed, n);
    return min(max(g, -range), range);
}

fn imu_acc(true_acc: f32, bias: f32, sigma: f32, seed: u32, n: u32, channel: u32) -> f32 {
    return true_acc + bias + sigma * gaussian(seed ^ acc_stream(channel), n);
}

fn acc_stream(channel: u32) -> u32 {
    return 0x85ebca6bu * (channel + 1u);
}

fn observer_update(u: ptr<function, UnitState>, acc_y: f32, acc_z: f32, gravity: f32, n: u32, window: u32, tilt: u32) {
    if (n <= window) {
        let w = f32(window);
        (*u).sink += (gravity - acc_z) / w;
        (*u).shear += abs(acc_y) / w;
    }
    if (n == tilt) {
        (*u).tilt = abs((*u).phi_hat);
    }
    if (n == max(window, tilt)) {
        (*u).observed = 1.0;
    }
}

fn unit_update(u: ptr<function, UnitState>, measured: f32, bias_hat: f32, dt: f32, alpha: f32) {
    let rate = measured - bias_hat;
    (*u).phi_hat += rate * dt;
    (*u).rate = rate;
    let prev = (*u).rate_f;
    (*u).rate_f += alpha * (rate - (*u).rate_f);
    (*u).acc_f += alpha * (((*u).rate_f - prev) / dt - (*u).acc_f);
}

struct Tip {
    b: f32,
    h: f32,
    phi_tip: f32,
    i_e: f32,
    weight: f32,
}

fn tip_geometry() -> Tip {
    let b = 0.5 * vehicle.track;
    let h = vehicle.cog_height;
    let m = vehicle.mass;
    return Tip(b, h, atan2(b, h), vehicle.inertia_xx + m * (b * b + h * h), m * vehicle.gravity);
}

fn barrier_height(tip: Tip, phi: f32) -> f32 {
    if (phi >= tip.phi_tip) {
        return 0.0;
    }
    return sqrt(tip.b * tip.b + tip.h * tip.h) - (tip.h * cos(phi) + tip.b * sin(phi));
}

fn unit_derive(u: ptr<function, UnitState>, tip: Tip) {
    (*u).barrier_pos = barrier_height(tip, (*u).phi_hat);
    (*u).barrier_neg = barrier_height(tip, -(*u).phi_hat);
}

fn phase_plane_fires(p0: f32, phi0: f32, rate: f32, phi: f32) -> bool {
    return rate > 0.0 && phi >= 0.0 && rate >= p0 * (1.0 - phi / phi0);
}

fn energy_fires(tip: Tip, k: f32, rate: f32, barrier: f32) -> bool {
    return rate > 0.0 && 0.5 * tip.i_e * rate * rate >= k * tip.weight * barrier;
}

fn map_precrash_fires(v_y_hat: f32, v_crit_lat: f32, margin: f32, confirm: f32, rate: f32) -> bool {
    return abs(v_y_hat) >= v_crit_lat - margin && rate >= confirm;
}

fn observer_precrash_fires(s: DetectorSetting, arm_ref: f32, u: UnitState, rate: f32, phi: f32) -> bool {
    if (phase_plane_fires(s.fallback_p0, s.fallback_phi0, rate, phi)) {
        return true;
    }
    if (u.observed < 0.5) {
        return false;
    }
    if (u.sink >= s.sink_lo && u.sink <= s.sink_hi && phase_plane_fires(s.soil_p0, s.soil_phi0, rate, phi)) {
        return true;
    }
    return u.ln_v_y - arm_ref >= s.a && rate >= s.b;
}

fn time_to_rollover_fires(tip: Tip, horizon: f32, phi: f32, rate: f32, acc: f32) -> bool {
    if (rate <= 0.0) {
        return false;
    }
    var reach = phi + rate * horizon + 0.5 * acc * horizon * horizon;
    if (acc < 0.0) {
        let tau = -rate / acc;
        if (tau < horizon) {
            reach = max(reach, phi + rate * tau + 0.5 * acc * tau * tau);
        }
    }
    return reach >= tip.phi_tip;
}

// Only the side the rate points to can fire (see the Rust twin).
fn setting_fires(s: DetectorSetting, tip: Tip, v_y_hat: f32, v_crit_lat: f32, u: UnitState) -> bool {
    var towards = u.rate;
    if (s.kind == KIND_TIME_TO_ROLLOVER) {
        towards = u.rate_f;
    }
    var d = 1.0;
    var barrier = u.barrier_pos;
    if (towards < 0.0) {
        d = -1.0;
        barrier = u.barrier_neg;
    }
    let phi = d * u.phi_hat;
    let rate = d * u.rate;
    if (s.kind == KIND_PHASE_PLANE) {
        return phase_plane_fires(s.a, s.b, rate, phi);
    }
    if (s.kind == KIND_ENERGY) {
        return energy_fires(tip, s.a, rate, barrier);
    }
    if (s.kind == KIND_MAP_PRECRASH) {
        return map_precrash_fires(v_y_hat, v_crit_lat, s.a, s.b, rate);
    }
    if (s.kind == KIND_OBSERVER_PRECRASH) {
        return observer_precrash_fires(s, v_crit_lat, u, rate, phi);
    }
    return time_to_rollover_fires(tip, s.a, phi, d * u.rate_f, d * u.acc_f);
}

fn sweep_fires_prefix(kind: u32) -> bool {
    return kind != KIND_MAP_PRECRASH && kind != KIND_TIME_TO_ROLLOVER;
}

fn sweep_index(first: u32, n: u32, k: u32, prefix: bool) -> u32 {
    if (prefix) {
        return first + k;
    }
    return first + n - 1u - k;
}

// The settings live in binding 5 (`samples`).
fn sweep_fired_count(first: u32, n: u32, fired: u32, tip: Tip, v_y_hat: f32, arm: f32, u: UnitState) -> u32 {
    if (fired >= n) {
        return n;
    }
    let prefix = sweep_fires_prefix(samples[first].kind);
    if (!setting_fires(samples[sweep_index(first, n, fired, prefix)], tip, v_y_hat, arm, u)) {
        return fired;
    }
    var lo = fired + 1u;
    var hi = n;
    while (lo < hi) {
        let mid = (lo + hi + 1u) / 2u;
        if (setting_fires(samples[sweep_index(first, n, mid - 1u, prefix)], tip, v_y_hat, arm, u)) {
            lo = mid;
        } else {
            hi = mid - 1u;
        }
    }
    return lo;
}
