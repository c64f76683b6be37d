// The driver of the on-road maneuvers: mirror of src/physics/driver.rs.
#define_import_path rollmap::driver
#import rollmap::bindings

struct Driver {
    steer: f32,
    drive_torque: f32,
}

fn driver_none() -> Driver {
    return Driver(0.0, 0.0);
}

fn smoothed_step(t: f32, t0: f32, t1: f32) -> f32 {
    if (t <= t0) {
        return 0.0;
    }
    if (t >= t1) {
        return 1.0;
    }
    let x = (t - t0) / (t1 - t0);
    return x * x * (3.0 - 2.0 * x);
}

fn steer_angle(input: f32, t: f32, t0: f32, t1: f32) -> f32 {
    return input * vehicle.steering_ratio * smoothed_step(t, t0, t1);
}

fn sine_with_dwell(t: f32, t0: f32, freq: f32, dwell: f32) -> f32 {
    let tau = t - t0;
    let period = 1.0 / freq;
    let w = 6.283185307179586 * freq;
    if (tau <= 0.0 || tau >= period + dwell) {
        return 0.0;
    }
    if (tau < 0.75 * period) {
        return sin(w * tau);
    }
    if (tau < 0.75 * period + dwell) {
        return -1.0;
    }
    return sin(w * (tau - dwell));
}

fn fishhook(t: f32, t0: f32, ramp: f32, dwell: f32) -> f32 {
    let tau = t - t0;
    if (tau <= 0.0) {
        return 0.0;
    }
    if (tau < ramp) {
        return tau / ramp;
    }
    if (tau < ramp + dwell) {
        return 1.0;
    }
    if (tau < 3.0 * ramp + dwell) {
        return 1.0 - (tau - ramp - dwell) / ramp;
    }
    return -1.0;
}

// (drive torque, new error integral), anti-windup.
fn speed_controller(v_set: f32, v_forward: f32, integral: f32, h: f32) -> vec2<f32> {
    let e = v_set - v_forward;
    let raw = vehicle.drive_kp * e + vehicle.drive_ki * integral;
    let torque = min(max(raw, -vehicle.drive_max_torque), vehicle.drive_max_torque);
    var next = integral;
    if (abs(raw) < vehicle.drive_max_torque) {
        next = integral + e * h;
    }
    return vec2<f32>(torque, next);
}
