// Full model, spatial multibody: mirror of src/physics/full.rs, same functions
// in the same order. Corners: 0 front-left, 1 front-right, 2 rear-left, 3 rear-right.
#define_import_path rollmap::full
#import rollmap::bindings
#import rollmap::tmeasy
#import rollmap::soil
#import rollmap::implicit
#import rollmap::rigid_body
#import rollmap::chassis_contact
#import rollmap::driver

struct FullState {
    pos: vec3<f32>,
    vel: vec3<f32>,
    q: vec4<f32>,
    omega: vec3<f32>,
    wz: vec4<f32>,
    wz_dot: vec4<f32>,
    spin: vec4<f32>,
    z_s: vec4<f32>,
    z_max: vec4<f32>,
    x_e: vec4<f32>,
    y_e: vec4<f32>,
    drive_int: f32,
    // The compensations of the integrated states (compensated_add3/4).
    c_pos: vec3<f32>,
    c_vel: vec3<f32>,
    c_q: vec4<f32>,
    c_omega: vec3<f32>,
    c_wz: vec4<f32>,
    c_wz_dot: vec4<f32>,
    c_spin: vec4<f32>,
    c_z_s: vec4<f32>,
}

struct FullRates {
    acc: vec3<f32>,
    alpha: vec3<f32>,
    wz_ddot: vec4<f32>,
    spin_dot: vec4<f32>,
    soil: array<SoilContact, 4>,
    relax: array<TireRelax, 4>,
    slide: f32,
    stiff_points: bool,
}

// tire_relaxation of one wheel (Rill 2006): x_e' = lambda (x_ss - x_e).
struct TireRelax {
    x_ss: f32,
    y_ss: f32,
    lambda_x: f32,
    lambda_y: f32,
}

struct WheelContact {
    force: vec3<f32>,
    moment: vec3<f32>,
    arm: vec3<f32>,
    centre: vec3<f32>, // wheel centre relative to the CoG, ground frame
    guide: vec3<f32>,  // guide per unit of z travel, ground frame
    spin_torque: f32,
    axis: vec3<f32>,
    soil: SoilContact,
    relax: TireRelax,
    slide: f32,
    e_x: vec3<f32>,
    e_y: vec3<f32>,
    stiff_y: StiffDirection,
    stiff_xt: StiffDirection,
    stiff_xs: StiffDirection,
    depth_y: f32,
    depth_xs: f32,
}

// The full state in the shared per-instance buffer (the controller integral in pos.w).
fn load_full(s: InstanceState) -> FullState {
    return FullState(s.pos.xyz, s.vel.xyz, s.q, s.omega.xyz, s.wz, s.wz_dot, s.spin, s.z_s, s.z_max, s.x_e, s.y_e, s.pos.w,
        s.c_pos.xyz, s.c_vel.xyz, s.c_q, s.c_omega.xyz, s.c_wz, s.c_wz_dot, s.c_spin, s.c_z_s);
}

fn store_full(st: FullState) -> InstanceState {
    return InstanceState(vec4<f32>(st.pos, st.drive_int), vec4<f32>(st.vel, 0.0), st.q, vec4<f32>(st.omega, 0.0), st.wz, st.wz_dot, st.spin, st.z_s, st.z_max, st.x_e, st.y_e,
        vec4<f32>(st.c_pos, 0.0), vec4<f32>(st.c_vel, 0.0), st.c_q, vec4<f32>(st.c_omega, 0.0), st.c_wz, st.c_wz_dot, st.c_spin, st.c_z_s);
}

fn full_initial_state(speed: f32, yaw: f32) -> FullState {
    let q = quat_identity();
    let dir_chassis = vec3<f32>(sin(yaw), -cos(yaw), 0.0);
    var st: FullState;
    st.pos = vec3<f32>(0.0, 0.0, vehicle.chassis_cog_height);
    st.vel = quat_rotate(q, dir_chassis) * speed;
    st.q = q;
    st.omega = vec3<f32>(0.0);
    st.wz = vec4<f32>(vehicle.corners[0].z0, vehicle.corners[1].z0, vehicle.corners[2].z0, vehicle.corners[3].z0);
    st.wz_dot = vec4<f32>(0.0);
    st.spin = vec4<f32>(0.0);
    st.z_s = vec4<f32>(0.0);
    st.z_max = vec4<f32>(0.0);
    st.x_e = vec4<f32>(0.0);
    st.y_e = vec4<f32>(0.0);
    st.drive_int = 0.0;
    // The compensations start at zero: `var st` is zero-initialised.
    return st;
}

// On-road start: driving straight ahead at `speed`, wheels rolling at speed / r_D.
fn full_driving_state(speed: f32) -> FullState {
    var st = full_initial_state(speed, 1.5707963267948966);
    for (var i = 0u; i < 4u; i++) {
        st.spin[i] = speed / dynamic_radius(vehicle.corners[i].dz0);
    }
    return st;
}

// The guide of corner i in the chassis frame per unit of z travel: (0, tan theta, 1).
fn guide(i: u32) -> vec3<f32> {
    return vec3<f32>(0.0, vehicle.corners[i].guide_tan, 1.0);
}

// Wheel centre of corner i in the chassis frame at centre height wz, on its guide.
fn wheel_centre(i: u32, wz: f32) -> vec3<f32> {
    let c = vehicle.corners[i];
    return vec3<f32>(c.x, c.y + c.guide_tan * (wz - c.z0), wz);
}

// Gravity and the lateral field (ground frame).
fn gravity_vector() -> vec3<f32> {
    return vec3<f32>(0.0, vehicle.lateral_field, -vehicle.gravity);
}

// T1-T7 and S1-S4 at corner i.
fn wheel_contact(soil: SoilParams, st: FullState, drv: Driver, i: u32, h: f32) -> WheelContact {
    let corner = vehicle.corners[i];
    let fz_nom = vehicle.fz_nom;
    let r0 = vehicle.r0;
    let a1 = vehicle.a1;
    let a2 = vehicle.a2;
    let d_z = vehicle.tire_damping;
    let rg = quat_rotate(st.q, wheel_centre(i, st.wz[i]));
    let centre = st.pos + rg;
    let omega_g = quat_rotate(st.q, st.omega);
    let guide_g = quat_rotate(st.q, guide(i));
    let v_centre = st.vel + cross(omega_g, rg) + guide_g * st.wz_dot[i];
    let e_n = vec3<f32>(0.0, 0.0, 1.0);
    var delta = 0.0;
    if (i < 2u) {
        delta = drv.steer;
    }
    let e_yr = quat_rotate(st.q, vec3<f32>(-sin(delta), cos(delta), 0.0));
    let ex_raw = cross(e_yr, e_n);
    let ex_len = length(ex_raw);
    let e_x = ex_raw / max(ex_len, 1e-9);
    let e_zr = cross(e_x, e_yr);
    let cos_g = e_zr.z;
    var out: WheelContact;
    out.force = vec3<f32>(0.0);
    out.moment = vec3<f32>(0.0);
    out.arm = vec3<f32>(0.0);
    out.centre = rg;
    out.guide = guide_g;
    out.axis = e_yr;
    let rc = soil.effects.c_patch_npm;
    let rd = soil.effects.d_patch_nspm;
    out.relax = TireRelax(0.0, 0.0, rc / rd, rc / rd);
    out.slide = 0.0;
    out.e_x = vec3<f32>(0.0);
    out.e_y = vec3<f32>(0.0);
    out.stiff_y = no_stiff_direction();
    out.stiff_xt = no_stiff_direction();
    out.stiff_xs = no_stiff_direction();
    out.depth_y = 0.0;
    out.depth_xs = 0.0;
    var drive = 0.0;
    if (i >= 2u) {
        drive = drv.drive_torque * 0.5;
    }
    out.spin_torque = drive;
    if (cos_g < MIN_WHEEL_COS) {
        out.soil = soil_contact(soil, a1, a2, d_z, st.z_s[i], st.z_max[i], -1.0, 0.0);
        return out;
    }
    let dz_geo = r0 - centre.z / cos_g;
    let dz_geo_rate = -v_centre.z / cos_g;
    let sc = soil_contact(soil, a1, a2, d_z, st.z_s[i], st.z_max[i], dz_geo, dz_geo_rate); // S1, S2, T5
    out.soil = sc;
    if (sc.fz <= 0.0) {
        return out;
    }
    let z_s = st.z_s[i];
    let r_s = (centre.z + z_s) / cos_g;
    let contact = centre - e_zr * r_s;
    let arm = contact - st.pos;
    let e_y = cross(e_n, e_x);
    let v_c = st.vel + cross(omega_g, arm) + guide_g * st.wz_dot[i];
    let vx = dot(v_c, e_x);
    let vy = dot(v_c, e_y);
    let r_d = dynamic_radius(sc.dz); // T6
    let q_load = sc.fz / fz_nom;
    let cx = curve_at_load(0u, q_load); // T2
    let cy = curve_at_load(1u, q_load);
    let sl = slips(vx, vy, st.spin[i], r_d, vehicle.v_n); // T1
    let v_t = sl.z;
    let f = combined_force(sl.x, sl.y, cx, cy); // T3, T4
    let sh = shear_force(soil, z_s, sc.fz, fz_nom, shear_velocity_x(soil, vx, r_d * st.spin[i]), vy); // S3
    let ks = sh.z;
    let bd = bulldozing_force(soil, z_s, vy); // effect: bulldozing
    if (soil.effects.c_patch_npm != 0.0) {
        out.relax = tire_relax_lag(soil, f.fx, f.fy, f.kx / v_t, f.ky / v_t); // effect: tire_relaxation
    }
    let tr = tire_relaxation(soil, out.relax, st.x_e[i], st.y_e[i], f.fx, f.fy, f.kx / v_t, f.ky / v_t);
    let inv_spin = r_d * r_d / vehicle.wheel_spin_inertia;
    let g_c = guide(i);
    let m_travel = vehicle.wheel_mass * dot(g_c, g_c);
    let gx = dot(guide_g, e_x);
    let gy = dot(guide_g, e_y);
    let inv_x = corner.inv_m_x + gx * gx / m_travel;
    let inv_y = corner.inv_m_y + gy * gy / m_travel;
    let share_x = implicit_share(h * (tr.z * (inv_x + inv_spin) + ks * inv_x));
    let share_y = implicit_share(h * (tr.w + ks + bd.y) * inv_y);
    let fx = tr.x;
    let fy = tr.y;
    let mz = aligning_torque(sl.y, fy, cy.ss); // T7
    let my = rolling_resistance(sc.fz, st.spin[i]);
    let depth = shear_depths(z_s); // S4
    let f_tire = e_x * fx + e_y * fy + e_n * sc.fz;
    let f_soil_x = e_x * sh.x;
    let f_soil_y = e_y * sh.y;
    let f_bull = e_y * bd.x; // at depth z_S / 2
    out.force = f_tire + f_soil_x + f_soil_y + f_bull;
    out.moment = cross(arm, f_tire) + cross(arm - e_n * depth.x, f_soil_x) + cross(arm - e_n * depth.y, f_soil_y)
        + cross(arm - e_n * depth.x, f_bull) + e_n * mz;
    out.arm = arm;
    out.spin_torque = drive - r_d * fx + my;
    out.e_x = e_x;
    out.e_y = e_y;
    if (share_x > 0.0 || share_y > 0.0) {
        let e_g = guide_g / length(guide_g);
        let rho = arm - rg;
        out.stiff_y = stiff_direction(st.q, (tr.w + ks + bd.y) * share_y, e_y, e_g, rg, rho, 0.0);
        out.stiff_xt = stiff_direction(st.q, tr.z * share_x, e_x, e_g, rg, rho, -r_d);
        out.stiff_xs = stiff_direction(st.q, ks * share_x, e_x, e_g, rg, rho, 0.0);
    }
    let k_y = tr.w + ks + bd.y;
    if (k_y > 0.0) {
        out.depth_y = (ks * depth.y + bd.y * depth.x) / k_y;
    }
    out.depth_xs = depth.x;
    out.slide = abs(vy);
    return out;
}

// A contact direction d's Jacobian in the block-diagonal coordinates (the
// CPU wheel_contact's closure): across the guide e on the chassis, along it
// the wheel alone.
fn stiff_direction(q: vec4<f32>, k: f32, d: vec3<f32>, e_g: vec3<f32>, rg: vec3<f32>, rho: vec3<f32>, spin: f32) -> StiffDirection {
    let along = dot(e_g, d);
    let perp = d - e_g * along;
    return StiffDirection(k, quat_rotate_inv(q, perp), quat_rotate_inv(q, cross(rg, perp) + cross(rho, d)), along, spin);
}

// tire_relaxation's lag of a loaded wheel.
fn tire_relax_lag(soil: SoilParams, fx: f32, fy: f32, kx: f32, ky: f32) -> TireRelax {
    let c = soil.effects.c_patch_npm;
    let d = soil.effects.d_patch_nspm;
    return TireRelax(fx / c, fy / c, c / (kx + d), c / (ky + d));
}

// tire_relaxation: the patch force c x_e + d x_e' in place of the steady
// force; returns (F_x, F_y, k_x d / (k_x + d), k_y d / (k_y + d)).
fn tire_relaxation(soil: SoilParams, relax: TireRelax, x_e: f32, y_e: f32, fx: f32, fy: f32, kx: f32, ky: f32) -> vec4<f32> {
    let c = soil.effects.c_patch_npm;
    let d = soil.effects.d_patch_nspm;
    if (c == 0.0) {
        return vec4<f32>(fx, fy, kx, ky);
    }
    let fxr = c * x_e + d * relax.lambda_x * (relax.x_ss - x_e);
    let fyr = c * y_e + d * relax.lambda_y * (relax.y_ss - y_e);
    return vec4<f32>(fxr, fyr, kx * d / (kx + d), ky * d / (ky + d));
}

// Exact step of a first-order lag for frozen inputs.
fn advance_lag(x: f32, x_ss: f32, lambda: f32, h: f32) -> f32 {
    return x_ss + (x - x_ss) * exp(-(h * lambda));
}

fn suspension_force(st: FullState, i: u32) -> f32 {
    let corner = vehicle.corners[i];
    let travel = st.wz[i] - corner.z0;
    var f = corner.preload + vehicle.spring * travel + vehicle.damper * st.wz_dot[i];
    if (travel > vehicle.bump_travel) {
        f += vehicle.stop_stiffness * (travel - vehicle.bump_travel);
    } else if (travel < -vehicle.rebound_travel) {
        f += vehicle.stop_stiffness * (travel + vehicle.rebound_travel);
    }
    let other = i ^ 1u;
    return f + vehicle.corners[i].arb * (travel - (st.wz[other] - vehicle.corners[other].z0));
}

// One wheel's force and moment on the chassis, and what its own travel
// equation needs (the loop body of the CPU full_rates).
struct WheelTerms {
    force: vec3<f32>,
    moment: vec3<f32>,
    e: vec3<f32>,
    len: f32,
    susp: f32,
    wc: WheelContact,
}

fn wheel_terms(st: FullState, wc: WheelContact, i: u32) -> WheelTerms {
    let ez_g = quat_rotate(st.q, vec3<f32>(0.0, 0.0, 1.0));
    let g_vec = gravity_vector();
    let wheel_mass = vehicle.wheel_mass;
    let rg = wc.centre;
    let len = length(guide(i));
    let e = wc.guide / len;
    let fs = suspension_force(st, i);
    let fs_e = fs / len;
    let f_along = dot(wc.force, e);
    let g_perp = (g_vec - e * dot(g_vec, e)) * wheel_mass;
    let force = wc.force - e * f_along + e * fs_e + ez_g * dot(g_perp, ez_g);
    let moment = wc.moment + cross(rg, e * (fs_e - f_along)) + cross(rg, g_perp) - wc.axis * wc.spin_torque;
    return WheelTerms(force, moment, e, len, fs, wc);
}

fn wheel_travel_acc(t: WheelTerms, acc: vec3<f32>, alpha_g: vec3<f32>, omega_g: vec3<f32>, g_vec: vec3<f32>) -> f32 {
    let wheel_mass = vehicle.wheel_mass;
    let rg = t.wc.centre;
    let a_att = acc + cross(alpha_g, rg) + cross(omega_g, cross(omega_g, rg));
    let f_e = dot(t.wc.force, t.e) - t.susp / t.len + wheel_mass * dot(g_vec - a_att, t.e);
    return f_e / (wheel_mass * t.len);
}

fn full_rates(soil: SoilParams, st: FullState, drv: Driver, h: f32) -> FullRates {
    let c0 = wheel_contact(soil, st, drv, 0u, h);
    let c1 = wheel_contact(soil, st, drv, 1u, h);
    let c2 = wheel_contact(soil, st, drv, 2u, h);
    let c3 = wheel_contact(soil, st, drv, 3u, h);
    let r = contact_rates(st, c0, c1, c2, c3, h);
    if (!(r.stiff_points || wheel_is_stiff(c0) || wheel_is_stiff(c1) || wheel_is_stiff(c2) || wheel_is_stiff(c3))) {
        return r;
    }
    let p = predict_velocity_change(st, c0, c1, c2, c3, r, h);
    return corrected_rates(
        st,
        r,
        contact_correction(c0, p.du, p.dzw[0].x, p.dzw[0].y),
        contact_correction(c1, p.du, p.dzw[1].x, p.dzw[1].y),
        contact_correction(c2, p.du, p.dzw[2].x, p.dzw[2].y),
        contact_correction(c3, p.du, p.dzw[3].x, p.dzw[3].y),
        p.du,
        h,
    );
}

fn wheel_is_stiff(w: WheelContact) -> bool {
    return w.stiff_y.k > 0.0 || w.stiff_xt.k > 0.0 || w.stiff_xs.k > 0.0;
}

fn contact_rates(st: FullState, c0: WheelContact, c1: WheelContact, c2: WheelContact, c3: WheelContact, h: f32) -> FullRates {
    let omega_g = quat_rotate(st.q, st.omega);
    let g_vec = gravity_vector();
    let w0 = wheel_terms(st, c0, 0u);
    let w1 = wheel_terms(st, c1, 1u);
    let w2 = wheel_terms(st, c2, 2u);
    let w3 = wheel_terms(st, c3, 3u);
    var force = w0.force + w1.force + w2.force + w3.force;
    var moment = w0.moment + w1.moment + w2.moment + w3.moment;
    var slide = max(max(w0.wc.slide, w1.wc.slide), max(w2.wc.slide, w3.wc.slide));
    var touching = w0.wc.soil.fz > 0.0 || w1.wc.soil.fz > 0.0 || w2.wc.soil.fz > 0.0 || w3.wc.soil.fz > 0.0;
    var stiff_points = false;
    let n_points = vehicle.n_points;
    for (var j = 0u; j < n_points; j++) {
        // A point above the ground does nothing: its height first.
        let point = vehicle.points[j].pos;
        let z = st.pos.z + quat_rotate_z(st.q, point);
        if (z >= 0.0) {
            continue;
        }
        let rp = quat_rotate(st.q, point);
        let v = st.vel + cross(omega_g, rp);
        let pc = chassis_point_contact(z, v, h);
        let f = pc.force;
        stiff_points = stiff_points || pc.k > 0.0;
        force += f;
        moment += cross(rp, f);
        // A chassis point on the ground slides with its horizontal speed.
        touching = true;
        slide = max(slide, sqrt(v.x * v.x + v.y * v.y));
    }
    // The CoG's speed across its heading (the chassis x axis in the ground plane).
    let ex = quat_rotate(st.q, vec3<f32>(1.0, 0.0, 0.0));
    let across = (ex.x * st.vel.y - ex.y * st.vel.x) / max(sqrt(ex.x * ex.x + ex.y * ex.y), 1e-6);
    let f_c = quat_rotate_inv(st.q, force);
    let g_c = quat_rotate_inv(st.q, g_vec);
    let acc_c = vec3<f32>(f_c.x / vehicle.mass + g_c.x, f_c.y / vehicle.mass + g_c.y, f_c.z / vehicle.mass_chassis + g_c.z);
    var rates: FullRates;
    rates.acc = quat_rotate(st.q, acc_c);
    let tau = quat_rotate_inv(st.q, moment);
    rates.alpha = angular_acceleration(st.omega, tau);
    let alpha_g = quat_rotate(st.q, rates.alpha);
    rates.wz_ddot = vec4<f32>(
        wheel_travel_acc(w0, rates.acc, alpha_g, omega_g, g_vec),
        wheel_travel_acc(w1, rates.acc, alpha_g, omega_g, g_vec),
        wheel_travel_acc(w2, rates.acc, alpha_g, omega_g, g_vec),
        wheel_travel_acc(w3, rates.acc, alpha_g, omega_g, g_vec),
    );
    rates.spin_dot = vec4<f32>(w0.wc.spin_torque, w1.wc.spin_torque, w2.wc.spin_torque, w3.wc.spin_torque) / vehicle.wheel_spin_inertia;
    rates.soil = array<SoilContact, 4>(w0.wc.soil, w1.wc.soil, w2.wc.soil, w3.wc.soil);
    rates.relax = array<TireRelax, 4>(w0.wc.relax, w1.wc.relax, w2.wc.relax, w3.wc.relax);
    rates.slide = settle_slide(slide, touching, across);
    rates.stiff_points = stiff_points;
    return rates;
}

// The predicted change: chassis and each wheel's (travel rate, spin).
struct PredictedChange {
    du: VelocityChange,
    dzw: array<vec2<f32>, 4>,
}

// How many chassis points the implicit update visits (all where one was stiff).
fn stiff_point_count(r: FullRates) -> u32 {
    if (r.stiff_points) {
        return vehicle.n_points;
    }
    return 0u;
}

// A wheel's explicit acceleration along its guide (absolute).
fn wheel_along_acc(wc: WheelContact, r: FullRates, omega_g: vec3<f32>, alpha_g: vec3<f32>, z_ddot: f32, i: u32) -> f32 {
    let len = length(guide(i));
    let rg = wc.centre;
    let a_att = r.acc + cross(alpha_g, rg) + cross(omega_g, cross(omega_g, rg));
    return dot(a_att, wc.guide / len) + len * z_ddot;
}

// One wheel's block with its three stiff directions, eliminated from the system.
fn wheel_stiff_block(sys: ptr<function, ImplicitSystem>, w: WheelContact, a_along: f32, spin_dot: f32, h: f32) -> WheelBlock {
    var b = wheel_block(vehicle.wheel_mass, vehicle.wheel_spin_inertia, a_along, spin_dot, h);
    if (!wheel_is_stiff(w)) {
        return b;
    }
    add_wheel_stiff(sys, &b, w.stiff_y, h);
    add_wheel_stiff(sys, &b, w.stiff_xt, h);
    add_wheel_stiff(sys, &b, w.stiff_xs, h);
    eliminate_wheel(sys, b);
    return b;
}

fn predict_velocity_change(st: FullState, c0: WheelContact, c1: WheelContact, c2: WheelContact, c3: WheelContact, r: FullRates, h: f32) -> PredictedChange {
    let mass = vec3<f32>(vehicle.mass, vehicle.mass, vehicle.mass_chassis);
    var sys = implicit_system(mass, inertia_matrix(), quat_rotate_inv(st.q, r.acc), r.alpha, h);
    let omega_g = quat_rotate(st.q, st.omega);
    let n_points = stiff_point_count(r);
    for (var j = 0u; j < n_points; j++) {
        let point = vehicle.points[j].pos;
        let z = st.pos.z + quat_rotate_z(st.q, point);
        if (z >= 0.0) {
            continue;
        }
        let rp = quat_rotate(st.q, point);
        let pc = chassis_point_contact(z, st.vel + cross(omega_g, rp), h);
        if (pc.k > 0.0) {
            add_stiff(&sys, point_direction(st.q, point, pc.k, vec3<f32>(1.0, 0.0, 0.0)), h);
            add_stiff(&sys, point_direction(st.q, point, pc.k, vec3<f32>(0.0, 1.0, 0.0)), h);
        }
    }
    let alpha_g = quat_rotate(st.q, r.alpha);
    let b0 = wheel_stiff_block(&sys, c0, wheel_along_acc(c0, r, omega_g, alpha_g, r.wz_ddot.x, 0u), r.spin_dot.x, h);
    let b1 = wheel_stiff_block(&sys, c1, wheel_along_acc(c1, r, omega_g, alpha_g, r.wz_ddot.y, 1u), r.spin_dot.y, h);
    let b2 = wheel_stiff_block(&sys, c2, wheel_along_acc(c2, r, omega_g, alpha_g, r.wz_ddot.z, 2u), r.spin_dot.z, h);
    let b3 = wheel_stiff_block(&sys, c3, wheel_along_acc(c3, r, omega_g, alpha_g, r.wz_ddot.w, 3u), r.spin_dot.w, h);
    let du = solve_chassis(sys);
    return PredictedChange(du, array<vec2<f32>, 4>(wheel_change(b0, du), wheel_change(b1, du), wheel_change(b2, du), wheel_change(b3, du)));
}

fn contact_correction(wc: WheelContact, du: VelocityChange, dz: f32, dw: f32) -> WheelContact {
    let fy = wc.e_y * stiff_correction(wc.stiff_y, du, dz, dw);
    let dxt = stiff_correction(wc.stiff_xt, du, dz, dw);
    let fxt = wc.e_x * dxt;
    let fxs = wc.e_x * stiff_correction(wc.stiff_xs, du, dz, dw);
    let e_n = vec3<f32>(0.0, 0.0, 1.0);
    var out = wc;
    out.force = fy + fxt + fxs;
    out.moment = cross(wc.arm - e_n * wc.depth_y, fy) + cross(wc.arm, fxt) + cross(wc.arm - e_n * wc.depth_xs, fxs);
    out.spin_torque = wc.stiff_xt.spin * dxt;
    return out;
}

// One wheel's correction on the chassis (force, moment) and along its unit guide.
struct CorrectionTerms {
    force: vec3<f32>,
    moment: vec3<f32>,
    along: f32,
}

fn correction_terms(dc: WheelContact, i: u32) -> CorrectionTerms {
    let e = dc.guide / length(guide(i));
    let along = dot(dc.force, e);
    return CorrectionTerms(dc.force - e * along, dc.moment - cross(dc.centre, e * along) - dc.axis * dc.spin_torque, along);
}

// The wheel's travel acceleration change: its own share along the guide
// less its attachment's change.
fn travel_correction(dc: WheelContact, t: CorrectionTerms, d_acc: vec3<f32>, d_alpha_g: vec3<f32>, i: u32) -> f32 {
    let len = length(guide(i));
    let e = dc.guide / len;
    return (t.along / vehicle.wheel_mass - dot(d_acc + cross(d_alpha_g, dc.centre), e)) / len;
}

fn corrected_rates(st: FullState, r: FullRates, d0: WheelContact, d1: WheelContact, d2: WheelContact, d3: WheelContact, du: VelocityChange, h: f32) -> FullRates {
    let t0 = correction_terms(d0, 0u);
    let t1 = correction_terms(d1, 1u);
    let t2 = correction_terms(d2, 2u);
    let t3 = correction_terms(d3, 3u);
    var force = t0.force + t1.force + t2.force + t3.force;
    var moment = t0.moment + t1.moment + t2.moment + t3.moment;
    let omega_g = quat_rotate(st.q, st.omega);
    let n_points = stiff_point_count(r);
    for (var j = 0u; j < n_points; j++) {
        let point = vehicle.points[j].pos;
        let z = st.pos.z + quat_rotate_z(st.q, point);
        if (z >= 0.0) {
            continue;
        }
        let rp = quat_rotate(st.q, point);
        let pc = chassis_point_contact(z, st.vel + cross(omega_g, rp), h);
        // Friction at the predicted velocity (implicit.wgsl), ground X and Y.
        let dv = quat_rotate(st.q, du.lin + cross(du.ang, point));
        let f = vec3<f32>(-pc.k * dv.x, -pc.k * dv.y, 0.0);
        force += f;
        moment += cross(rp, f);
    }
    let f_c = quat_rotate_inv(st.q, force);
    let d_acc = quat_rotate(st.q, vec3<f32>(f_c.x / vehicle.mass, f_c.y / vehicle.mass, f_c.z / vehicle.mass_chassis));
    let d_alpha = inertia_solve(quat_rotate_inv(st.q, moment));
    let d_alpha_g = quat_rotate(st.q, d_alpha);
    var out = r;
    out.acc = r.acc + d_acc;
    out.alpha = r.alpha + d_alpha;
    out.wz_ddot = r.wz_ddot + vec4<f32>(
        travel_correction(d0, t0, d_acc, d_alpha_g, 0u),
        travel_correction(d1, t1, d_acc, d_alpha_g, 1u),
        travel_correction(d2, t2, d_acc, d_alpha_g, 2u),
        travel_correction(d3, t3, d_acc, d_alpha_g, 3u),
    );
    out.spin_dot = r.spin_dot + vec4<f32>(d0.spin_torque, d1.spin_torque, d2.spin_torque, d3.spin_torque) / vehicle.wheel_spin_inertia;
    return out;
}

// One step: the explicit midpoint rule (full.rs `full_step`; the stage's
// stiff contacts predicted over STAGE_IMPLICIT_STEPS h).
fn full_step(soil: SoilParams, st: ptr<function, FullState>, drv: Driver, h: f32) -> FullRates {
    // The two evaluations as one call in a loop: written out, the kernel
    // holds two copies of full_rates (slower on llvmpipe).
    var at = *st;
    var tau = STAGE_IMPLICIT_STEPS * h;
    var r: FullRates;
    for (var stage = 0u; stage < 2u; stage++) {
        r = full_rates(soil, at, drv, tau);
        if (stage == 0u) {
            at = full_half_step(soil, *st, r, 0.5 * h);
            tau = h;
        }
    }
    full_advance(soil, st, at, r, h);
    return r;
}

// The state half a step on at the step start's rates: explicit Euler, plain sums.
fn full_half_step(soil: SoilParams, st: FullState, r: FullRates, half: f32) -> FullState {
    var m = st;
    m.vel = st.vel + r.acc * half;
    m.omega = st.omega + r.alpha * half;
    m.pos = st.pos + st.vel * half;
    m.q = quat_stage(st.q, st.omega, half);
    m.wz_dot = st.wz_dot + r.wz_ddot * half;
    m.spin = st.spin + r.spin_dot * half;
    m.wz = st.wz + st.wz_dot * half;
    m.z_s = vec4<f32>(
        advance_deformation(st.z_s.x, r.soil[0], half),
        advance_deformation(st.z_s.y, r.soil[1], half),
        advance_deformation(st.z_s.z, r.soil[2], half),
        advance_deformation(st.z_s.w, r.soil[3], half),
    );
    m.z_max = vec4<f32>(
        track_max_sinkage(st.z_max.x, m.z_s.x),
        track_max_sinkage(st.z_max.y, m.z_s.y),
        track_max_sinkage(st.z_max.z, m.z_s.z),
        track_max_sinkage(st.z_max.w, m.z_s.w),
    );
    if (soil.effects.c_patch_npm != 0.0) {
        m.x_e = vec4<f32>(
            advance_lag(st.x_e.x, r.relax[0].x_ss, r.relax[0].lambda_x, half),
            advance_lag(st.x_e.y, r.relax[1].x_ss, r.relax[1].lambda_x, half),
            advance_lag(st.x_e.z, r.relax[2].x_ss, r.relax[2].lambda_x, half),
            advance_lag(st.x_e.w, r.relax[3].x_ss, r.relax[3].lambda_x, half),
        );
        m.y_e = vec4<f32>(
            advance_lag(st.y_e.x, r.relax[0].y_ss, r.relax[0].lambda_y, half),
            advance_lag(st.y_e.y, r.relax[1].y_ss, r.relax[1].lambda_y, half),
            advance_lag(st.y_e.z, r.relax[2].y_ss, r.relax[2].lambda_y, half),
            advance_lag(st.y_e.w, r.relax[3].y_ss, r.relax[3].lambda_y, half),
        );
    }
    return m;
}

// The whole step from the midpoint's rates and velocities (full.rs `full_advance`).
fn full_advance(soil: SoilParams, st: ptr<function, FullState>, mid: FullState, r: FullRates, h: f32) {
    integrate_compensated(st, mid, r, h);
    let zm = (*st).z_max;
    let zn = (*st).z_s;
    (*st).z_max = vec4<f32>(track_max_sinkage(zm.x, zn.x), track_max_sinkage(zm.y, zn.y), track_max_sinkage(zm.z, zn.z), track_max_sinkage(zm.w, zn.w));
    if (soil.effects.c_patch_npm != 0.0) {
        let xe = (*st).x_e;
        let ye = (*st).y_e;
        (*st).x_e = vec4<f32>(
            advance_lag(xe.x, r.relax[0].x_ss, r.relax[0].lambda_x, h),
            advance_lag(xe.y, r.relax[1].x_ss, r.relax[1].lambda_x, h),
            advance_lag(xe.z, r.relax[2].x_ss, r.relax[2].lambda_x, h),
            advance_lag(xe.w, r.relax[3].x_ss, r.relax[3].lambda_x, h),
        );
        (*st).y_e = vec4<f32>(
            advance_lag(ye.x, r.relax[0].y_ss, r.relax[0].lambda_y, h),
            advance_lag(ye.y, r.relax[1].y_ss, r.relax[1].lambda_y, h),
            advance_lag(ye.z, r.relax[2].y_ss, r.relax[2].lambda_y, h),
            advance_lag(ye.w, r.relax[3].y_ss, r.relax[3].lambda_y, h),
        );
    }
}

// full_advance's updates of the bodies and of z_S as compensated sums (f32:
// always; the CPU reference in f64 keeps the plain sums).
fn integrate_compensated(st: ptr<function, FullState>, mid: FullState, r: FullRates, h: f32) {
    let v = compensated_add3((*st).vel, (*st).c_vel, r.acc * h);
    (*st).vel = v.x;
    (*st).c_vel = v.c;
    let w = compensated_add3((*st).omega, (*st).c_omega, r.alpha * h);
    (*st).omega = w.x;
    (*st).c_omega = w.c;
    let p = compensated_add3((*st).pos, (*st).c_pos, mid.vel * h);
    (*st).pos = p.x;
    (*st).c_pos = p.c;
    let q = quat_integrate_compensated((*st).q, (*st).c_q, mid.omega, h);
    (*st).q = q.x;
    (*st).c_q = q.c;
    let wd = compensated_add4((*st).wz_dot, (*st).c_wz_dot, r.wz_ddot * h);
    (*st).wz_dot = wd.x;
    (*st).c_wz_dot = wd.c;
    let sp = compensated_add4((*st).spin, (*st).c_spin, r.spin_dot * h);
    (*st).spin = sp.x;
    (*st).c_spin = sp.c;
    let wz = compensated_add4((*st).wz, (*st).c_wz, mid.wz_dot * h);
    (*st).wz = wz.x;
    (*st).c_wz = wz.c;
    // Corner by corner, written out: a loop index into the rates' arrays
    // would put them in per-lane scratch memory on llvmpipe.
    let ahead = mid.z_s - (*st).z_s;
    let dz = vec4<f32>(
        deformation_increment(deformation_from_midpoint(r.soil[0], ahead.x), h),
        deformation_increment(deformation_from_midpoint(r.soil[1], ahead.y), h),
        deformation_increment(deformation_from_midpoint(r.soil[2], ahead.z), h),
        deformation_increment(deformation_from_midpoint(r.soil[3], ahead.w), h),
    );
    let z = compensated_add4((*st).z_s, (*st).c_z_s, dz);
    let on = z.x > vec4<f32>(0.0);
    (*st).z_s = select(vec4<f32>(0.0), z.x, on);
    (*st).c_z_s = select(vec4<f32>(0.0), z.c, on);
}

fn all_finite4(v: vec4<f32>) -> bool {
    return all(abs(v) < vec4<f32>(3.0e38));
}

fn full_observe(st: FullState, r: FullRates) -> Observation {
    let g_vec = gravity_vector();
    let ps = vec3<f32>(vehicle.sensor_x, vehicle.sensor_y, vehicle.sensor_z);
    let acc = quat_rotate_inv(st.q, r.acc - g_vec) + cross(r.alpha, ps) + cross(st.omega, cross(st.omega, ps));
    let finite = all_finite4(vec4<f32>(st.pos, 0.0)) && all_finite4(vec4<f32>(st.vel, 0.0)) && all_finite4(st.q)
        && all_finite4(vec4<f32>(st.omega, 0.0)) && all_finite4(st.wz) && all_finite4(st.wz_dot) && all_finite4(st.spin)
        && all_finite4(st.z_s) && all_finite4(st.x_e) && all_finite4(st.y_e);
    let z0 = vec4<f32>(vehicle.corners[0].z0, vehicle.corners[1].z0, vehicle.corners[2].z0, vehicle.corners[3].z0);
    let travel_ok = all(abs(st.wz - z0) < vec4<f32>(0.5));
    let physical = length(st.vel) < 100.0 && length(st.omega) < 500.0 && abs(st.pos.z) < 10.0 && travel_ok;
    return Observation(roll_angle(st.q), st.omega, acc, length(st.vel), st.pos.y, r.slide, !(finite && physical));
}
