// Velocity-level linearly-implicit treatment of stiff contact forces:
// mirror of src/physics/implicit.rs (same functions, same order).
#define_import_path rollmap::implicit

fn implicit_share(x: f32) -> f32 {
    let excess = x - X_EXPLICIT;
    if (excess > 0.0) {
        return excess / x;
    }
    return 0.0;
}

// A stiff contact direction: implicit slope k and its sliding velocity's
// Jacobian (chassis-frame linear, angular; its wheel's travel rate, spin).
struct StiffDirection {
    k: f32,
    lin: vec3<f32>,
    ang: vec3<f32>,
    travel: f32,
    spin: f32,
}

fn no_stiff_direction() -> StiffDirection {
    return StiffDirection(0.0, vec3<f32>(0.0), vec3<f32>(0.0), 0.0, 0.0);
}

struct VelocityChange {
    lin: vec3<f32>,
    ang: vec3<f32>,
}

fn stiff_correction(d: StiffDirection, du: VelocityChange, dz: f32, dw: f32) -> f32 {
    return -d.k * (dot(d.lin, du.lin) + dot(d.ang, du.ang) + d.travel * dz + d.spin * dw);
}

struct ImplicitSystem {
    ll: mat3x3<f32>,
    la: mat3x3<f32>,
    aa: mat3x3<f32>,
    bl: vec3<f32>,
    ba: vec3<f32>,
}

fn implicit_system(mass_lin: vec3<f32>, inertia: mat3x3<f32>, acc: vec3<f32>, alpha: vec3<f32>, h: f32) -> ImplicitSystem {
    let ll = mat3x3<f32>(vec3<f32>(mass_lin.x, 0.0, 0.0), vec3<f32>(0.0, mass_lin.y, 0.0), vec3<f32>(0.0, 0.0, mass_lin.z));
    return ImplicitSystem(ll, mat3x3<f32>(vec3<f32>(0.0), vec3<f32>(0.0), vec3<f32>(0.0)), inertia, mass_lin * acc * h, (inertia * alpha) * h);
}

// a b^T.
fn outer(a: vec3<f32>, b: vec3<f32>) -> mat3x3<f32> {
    return mat3x3<f32>(a * b.x, a * b.y, a * b.z);
}

fn add_stiff(sys: ptr<function, ImplicitSystem>, d: StiffDirection, h: f32) {
    let hk = h * d.k;
    (*sys).ll += outer(d.lin, d.lin) * hk;
    (*sys).la += outer(d.lin, d.ang) * hk;
    (*sys).aa += outer(d.ang, d.ang) * hk;
}

struct WheelBlock {
    zz: f32,
    zw: f32,
    ww: f32,
    cz_l: vec3<f32>,
    cz_a: vec3<f32>,
    cw_l: vec3<f32>,
    cw_a: vec3<f32>,
    bz: f32,
    bw: f32,
}

fn wheel_block(m_travel: f32, i_spin: f32, z_ddot: f32, spin_dot: f32, h: f32) -> WheelBlock {
    let z = vec3<f32>(0.0);
    return WheelBlock(m_travel, 0.0, i_spin, z, z, z, z, h * m_travel * z_ddot, h * i_spin * spin_dot);
}

fn add_wheel_stiff(sys: ptr<function, ImplicitSystem>, wb: ptr<function, WheelBlock>, d: StiffDirection, h: f32) {
    add_stiff(sys, d, h);
    let hk = h * d.k;
    (*wb).zz += hk * d.travel * d.travel;
    (*wb).zw += hk * d.travel * d.spin;
    (*wb).ww += hk * d.spin * d.spin;
    (*wb).cz_l += d.lin * (hk * d.travel);
    (*wb).cz_a += d.ang * (hk * d.travel);
    (*wb).cw_l += d.lin * (hk * d.spin);
    (*wb).cw_a += d.ang * (hk * d.spin);
}

// C W^-1 C^T's block of the columns (u_z, u_w) against (v_z, v_w), W^-1 = [a b; b c].
fn cwc(u_z: vec3<f32>, u_w: vec3<f32>, v_z: vec3<f32>, v_w: vec3<f32>, a: f32, b: f32, c: f32) -> mat3x3<f32> {
    return outer(u_z, v_z) * a + (outer(u_z, v_w) + outer(u_w, v_z)) * b + outer(u_w, v_w) * c;
}

fn eliminate_wheel(sys: ptr<function, ImplicitSystem>, wb: WheelBlock) {
    let inv_det = 1.0 / (wb.zz * wb.ww - wb.zw * wb.zw);
    let a = wb.ww * inv_det;
    let b = -wb.zw * inv_det;
    let c = wb.zz * inv_det;
    (*sys).ll -= cwc(wb.cz_l, wb.cw_l, wb.cz_l, wb.cw_l, a, b, c);
    (*sys).la -= cwc(wb.cz_l, wb.cw_l, wb.cz_a, wb.cw_a, a, b, c);
    (*sys).aa -= cwc(wb.cz_a, wb.cw_a, wb.cz_a, wb.cw_a, a, b, c);
    let gz = a * wb.bz + b * wb.bw;
    let gw = b * wb.bz + c * wb.bw;
    (*sys).bl -= wb.cz_l * gz + wb.cw_l * gw;
    (*sys).ba -= wb.cz_a * gz + wb.cw_a * gw;
}

fn inverse3(m: mat3x3<f32>) -> mat3x3<f32> {
    let r0 = cross(m[1], m[2]);
    let r1 = cross(m[2], m[0]);
    let r2 = cross(m[0], m[1]);
    let inv_det = 1.0 / dot(m[0], r0);
    return transpose(mat3x3<f32>(r0, r1, r2)) * inv_det;
}

fn solve_chassis(sys: ImplicitSystem) -> VelocityChange {
    let p_inv = inverse3(sys.ll);
    let qt = transpose(sys.la);
    let s = sys.aa - qt * p_inv * sys.la;
    let ang = inverse3(s) * (sys.ba - qt * (p_inv * sys.bl));
    let lin = p_inv * (sys.bl - sys.la * ang);
    return VelocityChange(lin, ang);
}

fn wheel_change(wb: WheelBlock, du: VelocityChange) -> vec2<f32> {
    let rz = wb.bz - dot(wb.cz_l, du.lin) - dot(wb.cz_a, du.ang);
    let rw = wb.bw - dot(wb.cw_l, du.lin) - dot(wb.cw_a, du.ang);
    let inv_det = 1.0 / (wb.zz * wb.ww - wb.zw * wb.zw);
    return vec2<f32>((wb.ww * rz - wb.zw * rw) * inv_det, (wb.zz * rw - wb.zw * rz) * inv_det);
}
