// Simplified model, roll plane: mirror of src/physics/simplified.rs, same
// functions in the same order.
#define_import_path rollmap::simplified
#import rollmap::bindings
#import rollmap::tmeasy
#import rollmap::soil
#import rollmap::implicit
#import rollmap::rigid_body
#import rollmap::chassis_contact

struct SimplifiedState {
    y: f32,
    z: f32,
    phi: f32,
    vy: f32,
    vz: f32,
    wx: f32,
    u: f32,
    z_s: vec2<f32>,
    z_max: vec2<f32>,
    wz: vec2<f32>,
    wz_dot: vec2<f32>,
    // The compensations of the integrated states (compensated_add3/4):
    // of (y, z, phi), (vy, vz, wx, u), and (wz, wz_dot) and (z_S, -).
    c_pos: vec3<f32>,
    c_vel: vec4<f32>,
    c_w: vec4<f32>,
    c_z_s: vec2<f32>,
}

struct SimplifiedRates {
    ax: f32,
    ay: f32,
    az: f32,
    alpha: f32,
    wz_ddot: vec2<f32>,
    soil: array<SoilContact, 2>,
    slide: f32,
    stiff_points: bool,
}

// (Y, Z, v_Y, v_Z) of a chassis-frame roll-plane point relative to the CoG.
// s, c: sin and cos of the roll angle, computed once per step.
fn point_kinematics(st: SimplifiedState, s: f32, c: f32, yc: f32, zc: f32) -> vec4<f32> {
    let ry = yc * c - zc * s;
    let rz = yc * s + zc * c;
    return vec4<f32>(ry, rz, st.vy - st.wx * rz, st.vz + st.wx * ry);
}

fn side_z0(j: u32) -> f32 {
    return (vehicle.corners[j].z0 + vehicle.corners[j + 2u].z0) * 0.5;
}

fn side_guide_tan(j: u32) -> f32 {
    return (vehicle.corners[j].guide_tan + vehicle.corners[j + 2u].guide_tan) * 0.5;
}

fn side_centre(st: SimplifiedState, j: u32) -> vec2<f32> {
    var side = 1.0;
    if (j == 1u) {
        side = -1.0;
    }
    return vec2<f32>(side * vehicle.track * 0.5 + side_guide_tan(j) * (st.wz[j] - side_z0(j)), st.wz[j]);
}

fn simplified_initial_state(speed: f32, yaw: f32) -> SimplifiedState {
    return SimplifiedState(0.0, vehicle.chassis_cog_height, 0.0, -speed * cos(yaw), 0.0, 0.0, speed * sin(yaw), vec2<f32>(0.0), vec2<f32>(0.0), vec2<f32>(side_z0(0u), side_z0(1u)), vec2<f32>(0.0), vec3<f32>(0.0), vec4<f32>(0.0), vec4<f32>(0.0), vec2<f32>(0.0));
}

fn side_suspension_force(st: SimplifiedState, j: u32) -> f32 {
    let other = 1u - j;
    var f = 0.0;
    for (var n = 0u; n < 2u; n++) {
        let i = j + 2u * n;
        let travel = st.wz[j] - vehicle.corners[i].z0;
        f += vehicle.corners[i].preload + vehicle.spring * travel + vehicle.damper * st.wz_dot[j];
        if (travel > vehicle.bump_travel) {
            f += vehicle.stop_stiffness * (travel - vehicle.bump_travel);
        } else if (travel < -vehicle.rebound_travel) {
            f += vehicle.stop_stiffness * (travel + vehicle.rebound_travel);
        }
        f += vehicle.corners[i].arb * (travel - (st.wz[other] - vehicle.corners[i ^ 1u].z0));
    }
    return f;
}

struct SideContact {
    fy: f32,
    fz: f32,
    moment: f32,
    soil: SoilContact,
    slide: f32, // |v_Y| of the loaded patch, 0 unloaded
    fx: f32,
    centre: vec2<f32>, // wheel-pair centre relative to the CoG, ground frame
    arm_z: f32,        // contact point's height relative to the CoG
    stiff_y: StiffDirection,
    k_x: f32,
}

// Contact of side j (0 left, 1 right), one wheel's tire and soil times two.
fn side_contact(soil: SoilParams, st: SimplifiedState, s: f32, c: f32, j: u32, h: f32) -> SideContact {
    let fz_nom = vehicle.fz_nom;
    let centre = side_centre(st, j);
    let k = point_kinematics(st, s, c, centre.x, centre.y);
    let gt = side_guide_tan(j);
    let vy_w = k.z + (c * gt - s) * st.wz_dot[j];
    let vz_w = k.w + (s * gt + c) * st.wz_dot[j];
    let centre_z = st.z + k.y;
    if (c < MIN_WHEEL_COS) {
        let sc = soil_contact(soil, vehicle.a1, vehicle.a2, vehicle.tire_damping, st.z_s[j], st.z_max[j], -1.0, 0.0);
        return SideContact(0.0, 0.0, 0.0, sc, 0.0, 0.0, k.xy, 0.0, no_stiff_direction(), 0.0);
    }
    let dz_geo = vehicle.r0 - centre_z / c;
    let sc = soil_contact(soil, vehicle.a1, vehicle.a2, vehicle.tire_damping, st.z_s[j], st.z_max[j], dz_geo, -vz_w / c); // S1, S2, T5
    if (sc.fz <= 0.0) {
        return SideContact(0.0, 0.0, 0.0, sc, 0.0, 0.0, k.xy, 0.0, no_stiff_direction(), 0.0);
    }
    let r_s = (centre_z + st.z_s[j]) / c;
    let ay_arm = k.x + s * r_s;
    let az_arm = k.y - c * r_s;
    let vy = vy_w - st.wx * (az_arm - k.y);
    let q_load = sc.fz / fz_nom;
    let cy = curve_at_load(1u, q_load); // T2
    let v_t = abs(st.u) + vehicle.v_n;
    let j_travel = c * gt - s;
    let inv_m = 4.0 * (1.0 / vehicle.mass + vehicle.cog_height * vehicle.cog_height / vehicle.inertia_xx) + j_travel * j_travel / ((1.0 + gt * gt) * 2.0 * vehicle.wheel_mass);
    let f = lateral_force(-vy / v_t, cy); // T3, T4 at s_x = 0
    // The wheels roll freely (s_x = 0): their sliding velocity has no x part.
    let sh = shear_force(soil, st.z_s[j], sc.fz, fz_nom, shear_velocity_x(soil, st.u, st.u), vy); // S3
    let bd = bulldozing_force(soil, st.z_s[j], vy); // effect: bulldozing
    let share = implicit_share(h * 2.0 * (f.y / v_t + sh.z + bd.y) * inv_m);
    let fy_tire = 2.0 * f.x;
    let fy_soil = 2.0 * sh.y;
    let fy_bull = 2.0 * bd.x;
    let fz = 2.0 * sc.fz;
    let depth = shear_depths(st.z_s[j]);
    let moment = ay_arm * fz - az_arm * fy_tire - (az_arm - depth.y) * fy_soil - (az_arm - depth.x) * fy_bull;
    let r0 = vehicle.r0;
    let f_roll = 2.0 * rolling_resistance(sc.fz, st.u / r0) / r0;
    let fx = 2.0 * sh.x + f_roll;
    let len = sqrt(1.0 + gt * gt);
    let ey = j_travel / len;
    let ez = (s * gt + c) / len;
    let py = 1.0 - ey * ey;
    let pz = -ez * ey;
    let lin = vec3<f32>(c * py + s * pz, -s * py + c * pz, k.x * pz - k.y * py - (az_arm - k.y));
    let stiff_y = StiffDirection(2.0 * (f.y / v_t + sh.z + bd.y) * share, lin, vec3<f32>(0.0), ey, 0.0);
    let k_x = 2.0 * sh.z * implicit_share(h * 4.0 * sh.z / vehicle.mass);
    return SideContact(fy_tire + fy_soil + fy_bull, fz, moment, sc, abs(vy), fx, k.xy, az_arm, stiff_y, k_x);
}

// One side's share of the chassis' forces and moment, and what its wheel
// pair's own equation needs (the loop body of the CPU simplified_rates).
struct SideTerms {
    fy: f32,
    fz: f32,
    mx: f32,
    fx: f32,
    along: f32,
    susp: f32,
    e: vec2<f32>,
    len: f32,
    centre: vec2<f32>,
    soil: SoilContact,
    slide: f32,
}

fn side_terms(st: SimplifiedState, sc: SideContact, s: f32, c: f32, j: u32) -> SideTerms {
    let g_y = vehicle.lateral_field;
    let g_z = -vehicle.gravity;
    let m_pair = 2.0 * vehicle.wheel_mass;
    let kin = sc.centre;
    let gt = side_guide_tan(j);
    let len = sqrt(1.0 + gt * gt);
    let e = vec2<f32>(c * gt - s, s * gt + c) / len;
    let fs_e = side_suspension_force(st, j) / len;
    let f_along = e.x * sc.fy + e.y * sc.fz;
    let g_along = g_y * e.x + g_z * e.y;
    let gy = (g_y - e.x * g_along) * m_pair;
    let gz = (g_z - e.y * g_along) * m_pair;
    let g_cz = -s * gy + c * gz;
    let fy = sc.fy + e.x * (fs_e - f_along) - s * g_cz;
    let fz = sc.fz + e.y * (fs_e - f_along) + c * g_cz;
    let mx = sc.moment + (kin.x * e.y - kin.y * e.x) * (fs_e - f_along) + kin.x * gz - kin.y * gy;
    return SideTerms(fy, fz, mx, sc.fx, f_along, fs_e, e, len, kin, sc.soil, sc.slide);
}

fn side_travel_acc(st: SimplifiedState, r: SimplifiedRates, t: SideTerms) -> f32 {
    let g_y = vehicle.lateral_field;
    let g_z = -vehicle.gravity;
    let m_pair = 2.0 * vehicle.wheel_mass;
    let kin = t.centre;
    let w2 = st.wx * st.wx;
    let a_ty = r.ay - r.alpha * kin.y - w2 * kin.x;
    let a_tz = r.az + r.alpha * kin.x - w2 * kin.y;
    let rel = t.e.x * (g_y - a_ty) + t.e.y * (g_z - a_tz);
    return ((t.along - t.susp) / m_pair + rel) / t.len;
}

fn simplified_rates(soil: SoilParams, st: SimplifiedState, h: f32) -> SimplifiedRates {
    let s = sin(st.phi);
    let c = cos(st.phi);
    let left = side_contact(soil, st, s, c, 0u, h);
    let right = side_contact(soil, st, s, c, 1u, h);
    let none = VelocityChange(vec3<f32>(0.0), vec3<f32>(0.0));
    let r = plane_rates(st, left, right, s, c, false, none, 0.0, h);
    if (!(r.stiff_points || left.stiff_y.k > 0.0 || right.stiff_y.k > 0.0 || left.k_x > 0.0 || right.k_x > 0.0)) {
        return r;
    }
    let p = predict_plane_change(st, left, right, r, s, c, h);
    return plane_rates(st, fix_side(left, p.du, p.dz.x, p.d_u), fix_side(right, p.du, p.dz.y, p.d_u), s, c, true, p.du, p.d_u, h);
}

// A side's contact with its stiff directions' forces at the predicted velocities.
fn fix_side(sc: SideContact, du: VelocityChange, dz: f32, d_u: f32) -> SideContact {
    let dy = stiff_correction(sc.stiff_y, du, dz, 0.0);
    var out = sc;
    out.fy = sc.fy + dy;
    out.moment = sc.moment - sc.arm_z * dy;
    out.fx = sc.fx - sc.k_x * d_u;
    return out;
}

fn plane_rates(st: SimplifiedState, left_c: SideContact, right_c: SideContact, s: f32, c: f32, corrected: bool, du: VelocityChange, d_u: f32, h: f32) -> SimplifiedRates {
    let g_y = vehicle.lateral_field;
    let g_z = -vehicle.gravity;
    var rates: SimplifiedRates;
    let left = side_terms(st, left_c, s, c, 0u);
    let right = side_terms(st, right_c, s, c, 1u);
    var fy = left.fy + right.fy;
    var fz = left.fz + right.fz;
    var mx = left.mx + right.mx;
    var fx = left.fx + right.fx;
    rates.soil[0] = left.soil;
    rates.soil[1] = right.soil;
    var slide = max(left.slide, right.slide);
    var touching = left.soil.fz > 0.0 || right.soil.fz > 0.0;
    var stiff_points = false;
    // A constant trip count (the pipeline's PLANE_POINTS, the vehicle's
    // outline; MAX_PLANE_POINTS with weight-0 padding in the generic kernel):
    // the compiler unrolls it, 2x cheaper on llvmpipe than a loop to a count in the uniform.
    for (var k = 0u; k < PLANE_POINTS; k++) {
        let pt = vehicle.plane[k];
        let kin = point_kinematics(st, s, c, pt.y, pt.z);
        let pc = chassis_point_contact(st.z + kin.y, vec3<f32>(st.u, kin.z, kin.w), h);
        var f = pc.force;
        stiff_points = stiff_points || pc.k * pt.weight > 0.0;
        if (corrected) {
            // Friction at the predicted velocity (implicit.wgsl).
            f.x -= pc.k * d_u;
            f.y -= pc.k * (c * du.lin.x - s * du.lin.y - kin.y * du.lin.z);
        }
        f = f * pt.weight;
        fx += f.x;
        fy += f.y;
        fz += f.z;
        mx += kin.x * f.z - kin.y * f.y;
        if (pt.weight != 0.0 && st.z + kin.y < 0.0) {
            touching = true;
            slide = max(slide, sqrt(st.u * st.u + kin.z * kin.z));
        }
    }
    // The roll plane's heading is x: the CoG's speed across it is v_y.
    rates.slide = settle_slide(slide, touching, st.vy);
    rates.stiff_points = stiff_points;
    let f_cy = c * fy + s * fz;
    let f_cz = -s * fy + c * fz;
    let a_cy = f_cy / vehicle.mass + c * g_y + s * g_z;
    let a_cz = f_cz / vehicle.mass_chassis - s * g_y + c * g_z;
    rates.ay = c * a_cy - s * a_cz;
    rates.az = s * a_cy + c * a_cz;
    rates.alpha = mx / vehicle.inertia_xx;
    rates.ax = fx / vehicle.mass;
    rates.wz_ddot = vec2<f32>(side_travel_acc(st, rates, left), side_travel_acc(st, rates, right));
    return rates;
}

// The predicted change: roll plane (in the linear block), pairs' travel rates, forward speed.
struct PlaneChange {
    du: VelocityChange,
    dz: vec2<f32>,
    d_u: f32,
}

// Side j's wheel pair's explicit acceleration along its guide (absolute).
fn side_along_acc(st: SimplifiedState, sc: SideContact, r: SimplifiedRates, s: f32, c: f32, j: u32) -> f32 {
    let gt = side_guide_tan(j);
    let len = sqrt(1.0 + gt * gt);
    let kin = sc.centre;
    let w2 = st.wx * st.wx;
    let a_ty = r.ay - r.alpha * kin.y - w2 * kin.x;
    let a_tz = r.az + r.alpha * kin.x - w2 * kin.y;
    return (a_ty * (c * gt - s) + a_tz * (s * gt + c)) / len + len * r.wz_ddot[j];
}

// One side's block with its lateral stiff direction, eliminated from the system.
fn side_stiff_block(sys: ptr<function, ImplicitSystem>, sc: SideContact, a_along: f32, h: f32) -> WheelBlock {
    var b = wheel_block(2.0 * vehicle.wheel_mass, 1.0, a_along, 0.0, h);
    add_wheel_stiff(sys, &b, sc.stiff_y, h);
    eliminate_wheel(sys, b);
    return b;
}

fn predict_plane_change(st: SimplifiedState, left: SideContact, right: SideContact, r: SimplifiedRates, s: f32, c: f32, h: f32) -> PlaneChange {
    let mass = vec3<f32>(vehicle.mass, vehicle.mass_chassis, vehicle.inertia_xx);
    let acc = vec3<f32>(c * r.ay + s * r.az, -s * r.ay + c * r.az, r.alpha);
    let eye = mat3x3<f32>(vec3<f32>(1.0, 0.0, 0.0), vec3<f32>(0.0, 1.0, 0.0), vec3<f32>(0.0, 0.0, 1.0));
    var sys = implicit_system(mass, eye, acc, vec3<f32>(0.0), h);
    var k_u = left.k_x + right.k_x;
    for (var k = 0u; k < PLANE_POINTS; k++) {
        let pt = vehicle.plane[k];
        let kin = point_kinematics(st, s, c, pt.y, pt.z);
        let pc = chassis_point_contact(st.z + kin.y, vec3<f32>(st.u, kin.z, kin.w), h);
        if (r.stiff_points && pc.k * pt.weight > 0.0) {
            k_u += pc.k * pt.weight;
            add_stiff(&sys, StiffDirection(pc.k * pt.weight, vec3<f32>(c, -s, -kin.y), vec3<f32>(0.0), 0.0, 0.0), h);
        }
    }
    let bl = side_stiff_block(&sys, left, side_along_acc(st, left, r, s, c, 0u), h);
    let br = side_stiff_block(&sys, right, side_along_acc(st, right, r, s, c, 1u), h);
    let du = solve_chassis(sys);
    let d_u = h * vehicle.mass * r.ax / (vehicle.mass + h * k_u);
    return PlaneChange(du, vec2<f32>(wheel_change(bl, du).x, wheel_change(br, du).x), d_u);
}

// One step: the explicit midpoint rule (simplified.rs `simplified_step`).
fn simplified_step(soil: SoilParams, st: ptr<function, SimplifiedState>, h: f32) -> SimplifiedRates {
    let r0 = simplified_rates(soil, *st, STAGE_IMPLICIT_STEPS * h);
    let mid = simplified_half_step(*st, r0, 0.5 * h);
    let r = simplified_rates(soil, mid, h);
    simplified_advance(st, mid, r, h);
    return r;
}

// The state half a step on at the step start's rates (full.wgsl `full_half_step`).
fn simplified_half_step(st: SimplifiedState, r: SimplifiedRates, half: f32) -> SimplifiedState {
    var m = st;
    m.u = st.u + r.ax * half;
    m.vy = st.vy + r.ay * half;
    m.vz = st.vz + r.az * half;
    m.wx = st.wx + r.alpha * half;
    m.y = st.y + st.vy * half;
    m.z = st.z + st.vz * half;
    m.phi = st.phi + st.wx * half;
    m.wz_dot = st.wz_dot + r.wz_ddot * half;
    m.wz = st.wz + st.wz_dot * half;
    m.z_s = vec2<f32>(advance_deformation(st.z_s.x, r.soil[0], half), advance_deformation(st.z_s.y, r.soil[1], half));
    m.z_max = vec2<f32>(track_max_sinkage(st.z_max.x, m.z_s.x), track_max_sinkage(st.z_max.y, m.z_s.y));
    return m;
}

// The whole step from the midpoint's rates and velocities (simplified.rs `simplified_advance`).
fn simplified_advance(st: ptr<function, SimplifiedState>, mid: SimplifiedState, r: SimplifiedRates, h: f32) {
    simplified_integrate_compensated(st, mid, r, h);
    (*st).z_max = vec2<f32>(track_max_sinkage((*st).z_max.x, (*st).z_s.x), track_max_sinkage((*st).z_max.y, (*st).z_s.y));
}

// simplified_advance's updates as compensated sums (f32: always).
fn simplified_integrate_compensated(st: ptr<function, SimplifiedState>, mid: SimplifiedState, r: SimplifiedRates, h: f32) {
    let v = compensated_add4(vec4<f32>((*st).vy, (*st).vz, (*st).wx, (*st).u), (*st).c_vel, vec4<f32>(r.ay, r.az, r.alpha, r.ax) * h);
    (*st).vy = v.x.x;
    (*st).vz = v.x.y;
    (*st).wx = v.x.z;
    (*st).u = v.x.w;
    (*st).c_vel = v.c;
    let p = compensated_add3(vec3<f32>((*st).y, (*st).z, (*st).phi), (*st).c_pos, vec3<f32>(mid.vy, mid.vz, mid.wx) * h);
    (*st).y = p.x.x;
    (*st).z = p.x.y;
    (*st).phi = p.x.z;
    (*st).c_pos = p.c;
    let wd = compensated_add4(vec4<f32>((*st).wz_dot, 0.0, 0.0), vec4<f32>((*st).c_w.zw, 0.0, 0.0), vec4<f32>(r.wz_ddot * h, 0.0, 0.0));
    (*st).wz_dot = wd.x.xy;
    let w = compensated_add4(vec4<f32>((*st).wz, 0.0, 0.0), vec4<f32>((*st).c_w.xy, 0.0, 0.0), vec4<f32>(mid.wz_dot * h, 0.0, 0.0));
    (*st).wz = w.x.xy;
    (*st).c_w = vec4<f32>(w.c.xy, wd.c.xy);
    let ahead = mid.z_s - (*st).z_s;
    let dz = vec4<f32>(
        deformation_increment(deformation_from_midpoint(r.soil[0], ahead.x), h),
        deformation_increment(deformation_from_midpoint(r.soil[1], ahead.y), h),
        0.0,
        0.0,
    );
    let z = compensated_add4(vec4<f32>((*st).z_s, 0.0, 0.0), vec4<f32>((*st).c_z_s, 0.0, 0.0), dz);
    let on = z.x.xy > vec2<f32>(0.0);
    (*st).z_s = select(vec2<f32>(0.0), z.x.xy, on);
    (*st).c_z_s = select(vec2<f32>(0.0), z.c.xy, on);
}

fn simplified_observe(st: SimplifiedState, r: SimplifiedRates) -> Observation {
    let s = sin(st.phi);
    let c = cos(st.phi);
    let ps = vec3<f32>(vehicle.sensor_x, vehicle.sensor_y, vehicle.sensor_z);
    let ay_g = r.ay - vehicle.lateral_field;
    let az_g = r.az + vehicle.gravity;
    let w2 = st.wx * st.wx;
    let acc = vec3<f32>(
        0.0,
        ay_g * c + az_g * s - r.alpha * ps.z - w2 * ps.y,
        -ay_g * s + az_g * c + r.alpha * ps.y - w2 * ps.z,
    );
    let v = vec4<f32>(st.y, st.z, st.phi, st.vy);
    let w = vec4<f32>(st.vz, st.wx, st.z_s.x, st.z_s.y);
    let wv = vec4<f32>(st.wz, st.wz_dot);
    let finite = all(abs(v) < vec4<f32>(3.0e38)) && all(abs(w) < vec4<f32>(3.0e38)) && all(abs(wv) < vec4<f32>(3.0e38));
    let travel_ok = abs(st.wz.x - side_z0(0u)) < 0.5 && abs(st.wz.y - side_z0(1u)) < 0.5;
    let physical = abs(st.vy) < 100.0 && abs(st.wx) < 500.0 && abs(st.z) < 10.0 && travel_ok;
    let speed = sqrt(st.vy * st.vy + st.vz * st.vz + st.u * st.u);
    return Observation(st.phi, vec3<f32>(st.wx, 0.0, 0.0), acc, speed, st.y, r.slide, !(finite && physical));
}
