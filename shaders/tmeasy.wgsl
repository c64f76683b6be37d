// TMeasy tire model (docs/model.md T1-T7): mirror of src/physics/tmeasy.rs, same
// functions in the same order.
#define_import_path rollmap::tmeasy
#import rollmap::bindings

struct Curve {
    df0: f32,
    fm: f32,
    sm: f32,
    fs: f32,
    ss: f32,
}

struct CombinedForce {
    fx: f32,
    fy: f32,
    kx: f32,
    ky: f32,
}

// T1: (s_x, s_y, v_T).
fn slips(vx: f32, vy: f32, omega: f32, r_d: f32, v_n: f32) -> vec3<f32> {
    let v_t = r_d * abs(omega) + v_n;
    let sx = -(vx - r_d * omega) / v_t;
    let sy = -vy / v_t;
    return vec3<f32>(sx, sy, v_t);
}

fn load_force(y1: f32, y2: f32, q: f32) -> f32 {
    return q * (2.0 * y1 - y2 * 0.5 - (y1 - y2 * 0.5) * q);
}

fn load_slip(y1: f32, y2: f32, q: f32) -> f32 {
    return y1 + (y2 - y1) * (q - 1.0);
}

// T2: the characteristic of direction `dir` (0: x, 1: y) at load ratio q.
fn curve_at_load(dir: u32, q_in: f32) -> Curve {
    let q = min(max(q_in, 0.0), 3.0);
    let c = vehicle.curves[dir];
    return Curve(
        load_force(c.df0_nom, c.df0_2nom, q),
        load_force(c.fm_nom, c.fm_2nom, q),
        load_slip(c.sm_nom, c.sm_2nom, q),
        load_force(c.fs_nom, c.fs_2nom, q),
        load_slip(c.ss_nom, c.ss_2nom, q),
    );
}

// Rill's consistency rule for T3: s_M >= 2 F_M / dF0.
fn consistent_curve(c: Curve) -> Curve {
    let sm_min = 2.0 * c.fm / max(c.df0, 1e-12);
    if (c.sm < sm_min) {
        let shift = sm_min - c.sm;
        return Curve(c.df0, c.fm, sm_min, c.fs, c.ss + shift);
    }
    return c;
}

// T3: (F, F/s).
fn characteristic(s: f32, c: Curve) -> vec2<f32> {
    if (s <= c.sm) {
        let sigma = s / c.sm;
        let den = 1.0 + sigma * (sigma + c.df0 * c.sm / c.fm - 2.0);
        let f_over_s = c.df0 / den;
        return vec2<f32>(f_over_s * s, f_over_s);
    }
    var f: f32;
    if (s <= c.ss) {
        let a = (c.fm / c.sm) * (c.fm / c.sm) / (c.df0 * c.sm);
        let s_star = c.sm + (c.fm - c.fs) / (a * (c.ss - c.sm));
        if (s_star <= c.ss) {
            if (s <= s_star) {
                f = c.fm - a * (s - c.sm) * (s - c.sm);
            } else {
                let b = a * (s_star - c.sm) / (c.ss - s_star);
                f = c.fs + b * (c.ss - s) * (c.ss - s);
            }
        } else {
            let tau = (s - c.sm) / (c.ss - c.sm);
            f = c.fm - (c.fm - c.fs) * tau * tau * (3.0 - 2.0 * tau);
        }
    } else {
        f = c.fs;
    }
    return vec2<f32>(f, f / s);
}

// T4: combined slip.
fn combined_force(sx: f32, sy: f32, cx: Curve, cy: Curve) -> CombinedForce {
    let xr = cx.fm / cx.df0;
    let yr = cy.fm / cy.df0;
    let sx_hat = cx.sm / (cx.sm + cy.sm) + xr / (xr + yr);
    let sy_hat = cy.sm / (cx.sm + cy.sm) + yr / (xr + yr);
    let sxn = sx / sx_hat;
    let syn = sy / sy_hat;
    let s = sqrt(sxn * sxn + syn * syn);
    var cphi = 0.70710678118654752;
    var sphi = 0.70710678118654752;
    if (s > 1e-9) {
        cphi = sxn / s;
        sphi = syn / s;
    }
    let g = consistent_curve(Curve(
        length(vec2<f32>(cx.df0 * sx_hat * cphi, cy.df0 * sy_hat * sphi)),
        length(vec2<f32>(cx.fm * cphi, cy.fm * sphi)),
        length(vec2<f32>(cx.sm * cphi / sx_hat, cy.sm * sphi / sy_hat)),
        length(vec2<f32>(cx.fs * cphi, cy.fs * sphi)),
        length(vec2<f32>(cx.ss * cphi / sx_hat, cy.ss * sphi / sy_hat)),
    ));
    let fs = characteristic(s, g);
    return CombinedForce(fs.x * cphi, fs.x * sphi, fs.y / sx_hat, fs.y / sy_hat);
}

// T4 at s_x = 0: T3 of the consistent lateral curve at |s_y|: (F_y, F_y / s_y).
fn lateral_force(sy: f32, cy: Curve) -> vec2<f32> {
    let f = characteristic(abs(sy), consistent_curve(cy));
    return vec2<f32>(sign(sy) * f.x, f.y);
}

// T6: dynamic rolling radius.
fn dynamic_radius(dz: f32) -> f32 {
    let r0 = vehicle.r0;
    let r_s = r0 - dz;
    return (2.0 * r0 + r_s) / 3.0;
}

// T7: aligning torque.
fn aligning_torque(sy: f32, fy: f32, syss: f32) -> f32 {
    let n = vehicle.trail0 * (1.0 - min(abs(sy) / syss, 1.0));
    return -n * fy;
}

// T7: rolling resistance torque.
fn rolling_resistance(fz: f32, omega: f32) -> f32 {
    return -vehicle.f_r * fz * vehicle.r0 * tanh(omega);
}
