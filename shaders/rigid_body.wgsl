// Rigid-body kinematics: mirror of src/physics/rigid_body.rs. Quaternions (x, y, z, w).
#define_import_path rollmap::rigid_body
#import rollmap::bindings

fn quat_identity() -> vec4<f32> {
    return vec4<f32>(0.0, 0.0, 0.0, 1.0);
}

fn quat_rotate(q: vec4<f32>, v: vec3<f32>) -> vec3<f32> {
    let u = q.xyz;
    let t = cross(u, v) * 2.0;
    return v + t * q.w + cross(u, t);
}

// quat_rotate's z component alone, by the same operations (a chassis point's height).
fn quat_rotate_z(q: vec4<f32>, v: vec3<f32>) -> f32 {
    let tx = (q.y * v.z - q.z * v.y) * 2.0;
    let ty = (q.z * v.x - q.x * v.z) * 2.0;
    let tz = (q.x * v.y - q.y * v.x) * 2.0;
    return v.z + tz * q.w + (q.x * ty - q.y * tx);
}

fn quat_rotate_inv(q: vec4<f32>, v: vec3<f32>) -> vec3<f32> {
    return quat_rotate(vec4<f32>(-q.xyz, q.w), v);
}

fn quat_mul(a: vec4<f32>, b: vec4<f32>) -> vec4<f32> {
    return vec4<f32>(
        a.w * b.x + a.x * b.w + a.y * b.z - a.z * b.y,
        a.w * b.y - a.x * b.z + a.y * b.w + a.z * b.x,
        a.w * b.z + a.x * b.y - a.y * b.x + a.z * b.w,
        a.w * b.w - a.x * b.x - a.y * b.y - a.z * b.z,
    );
}

// Compensated (Kahan) summation x += d (rigid_body.rs `compensated_add`),
// component by component: (x, c) after the update. The sum t passes through
// `opaque3/4` (bit-or with control.exact_zero, 0 at run time): a shader
// compiler that sees t = x + y folds (t - x) - y to 0 (Mesa's does, so the
// compensation was lost on lavapipe; tests/gpu_crosscheck.rs
// `gpu_soil_trips_stay_on_the_f64_trace` fails then), and WGSL cannot mark
// an operation exact.
struct Compensated3 {
    x: vec3<f32>,
    c: vec3<f32>,
}

struct Compensated4 {
    x: vec4<f32>,
    c: vec4<f32>,
}

fn opaque3(v: vec3<f32>) -> vec3<f32> {
    return bitcast<vec3<f32>>(bitcast<vec3<u32>>(v) | vec3<u32>(control.exact_zero));
}

fn opaque4(v: vec4<f32>) -> vec4<f32> {
    return bitcast<vec4<f32>>(bitcast<vec4<u32>>(v) | vec4<u32>(control.exact_zero));
}

fn compensated_add3(x: vec3<f32>, c: vec3<f32>, d: vec3<f32>) -> Compensated3 {
    let y = d - c;
    let t = opaque3(x + y);
    return Compensated3(t, (t - x) - y);
}

fn compensated_add4(x: vec4<f32>, c: vec4<f32>, d: vec4<f32>) -> Compensated4 {
    let y = d - c;
    let t = opaque4(x + y);
    return Compensated4(t, (t - x) - y);
}

// q (exp(omega h / 2) - 1), cos a - 1 as -2 sin^2(a / 2) (rigid_body.rs
// `quat_increment`): shared by quat_stage and quat_integrate_compensated.
fn quat_increment(q: vec4<f32>, omega: vec3<f32>, h: f32) -> vec4<f32> {
    let half = omega * (h * 0.5);
    let a = length(half);
    var s = 1.0;
    var cm1 = 0.0;
    if (a > 1e-12) {
        let sh = sin(a * 0.5);
        s = sin(a) / a;
        cm1 = -2.0 * sh * sh;
    }
    return quat_mul(q, vec4<f32>(half * s, cm1));
}

// The midpoint stage's orientation: q plus quat_increment, renormalised by
// -q (|q|^2 - 1) / 2 (no square root). A plain update (full_half_step),
// rigid_body.rs `quat_stage`.
fn quat_stage(q: vec4<f32>, omega: vec3<f32>, h: f32) -> vec4<f32> {
    let r = q + quat_increment(q, omega, h);
    return r - r * ((dot(r, r) - 1.0) * 0.5);
}

// quat_integrate as a compensated update: q + q * (exp(omega h / 2) - 1),
// cos a - 1 as -2 sin^2(a / 2), then the renormalisation -q (|q - c|^2 - 1) / 2.
fn quat_integrate_compensated(q: vec4<f32>, c: vec4<f32>, omega: vec3<f32>, h: f32) -> Compensated4 {
    let inc = quat_increment(q, omega, h);
    let r = compensated_add4(q, c, inc);
    let e = (dot(r.x, r.x) - 2.0 * dot(r.x, r.c) - 1.0) * 0.5;
    return compensated_add4(r.x, r.c, -r.x * e);
}

fn roll_angle(q: vec4<f32>) -> f32 {
    let ey = quat_rotate(q, vec3<f32>(0.0, 1.0, 0.0));
    let ez = quat_rotate(q, vec3<f32>(0.0, 0.0, 1.0));
    return atan2(ey.z, ez.z);
}

fn inertia_apply(w: vec3<f32>) -> vec3<f32> {
    let xx = vehicle.inertia_xx;
    let yy = vehicle.inertia_yy;
    let zz = vehicle.inertia_zz;
    let xz = vehicle.inertia_xz;
    return vec3<f32>(xx * w.x - xz * w.z, yy * w.y, zz * w.z - xz * w.x);
}

// The tensor as a matrix (Inertia::matrix).
fn inertia_matrix() -> mat3x3<f32> {
    let xz = vehicle.inertia_xz;
    return mat3x3<f32>(vec3<f32>(vehicle.inertia_xx, 0.0, -xz), vec3<f32>(0.0, vehicle.inertia_yy, 0.0), vec3<f32>(-xz, 0.0, vehicle.inertia_zz));
}

fn inertia_solve(b: vec3<f32>) -> vec3<f32> {
    let xx = vehicle.inertia_xx;
    let yy = vehicle.inertia_yy;
    let zz = vehicle.inertia_zz;
    let xz = vehicle.inertia_xz;
    let det = xx * zz - xz * xz;
    return vec3<f32>((zz * b.x + xz * b.z) / det, b.y / yy, (xx * b.z + xz * b.x) / det);
}

// Euler's equations: I omega' = tau - omega x (I omega).
fn angular_acceleration(omega: vec3<f32>, tau: vec3<f32>) -> vec3<f32> {
    let l = inertia_apply(omega);
    return inertia_solve(tau - cross(omega, l));
}
