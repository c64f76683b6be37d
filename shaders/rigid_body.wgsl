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

fn quat_integrate(q: vec4<f32>, omega: vec3<f32>, h: f32) -> vec4<f32> {
    let half = omega * (h * 0.5);
    let a = length(half);
    var s = 1.0;
    var c = 1.0;
    if (a > 1e-12) {
        s = sin(a) / a;
        c = cos(a);
    }
    let r = quat_mul(q, vec4<f32>(half * s, c));
    return r / length(r);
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
