//! Rigid-body kinematics shared by the models: unit quaternions stored as
//! (x, y, z, w), rotations of vectors, the exponential-map update.
//! Written with plain component arithmetic so that `shaders/rigid_body.wgsl`
//! mirrors it line by line.

use crate::physics::real::Real;
use nalgebra::{Vector3, Vector4};

pub type Quat<T> = Vector4<T>;

pub fn quat_identity<T: Real>() -> Quat<T> {
    Vector4::new(T::zero(), T::zero(), T::zero(), T::one())
}

/// Rotates a chassis-frame vector into the ground frame: R v.
#[inline]
pub fn quat_rotate<T: Real>(q: &Quat<T>, v: &Vector3<T>) -> Vector3<T> {
    let u = Vector3::new(q.x, q.y, q.z);
    let t = u.cross(v) * T::c(2.0);
    v + t * q.w + u.cross(&t)
}

/// The ground-frame z of R v alone: quat_rotate's z component by the same
/// operations (a chassis point's height, before the rest of its rotation
/// is known to be needed).
#[inline]
pub fn quat_rotate_z<T: Real>(q: &Quat<T>, v: &Vector3<T>) -> T {
    let two = T::c(2.0);
    let tx = (q.y * v.z - q.z * v.y) * two;
    let ty = (q.z * v.x - q.x * v.z) * two;
    let tz = (q.x * v.y - q.y * v.x) * two;
    v.z + tz * q.w + (q.x * ty - q.y * tx)
}

/// Rotates a ground-frame vector into the chassis frame: R^T v.
#[inline]
pub fn quat_rotate_inv<T: Real>(q: &Quat<T>, v: &Vector3<T>) -> Vector3<T> {
    let qc = Vector4::new(-q.x, -q.y, -q.z, q.w);
    quat_rotate(&qc, v)
}

/// Hamilton product a * b.
#[inline]
pub fn quat_mul<T: Real>(a: &Quat<T>, b: &Quat<T>) -> Quat<T> {
    Vector4::new(
        a.w * b.x + a.x * b.w + a.y * b.z - a.z * b.y,
        a.w * b.y - a.x * b.z + a.y * b.w + a.z * b.x,
        a.w * b.z + a.x * b.y - a.y * b.x + a.z * b.w,
        a.w * b.w - a.x * b.x - a.y * b.y - a.z * b.z,
    )
}

/// Orientation update by the exponential map of a chassis-frame angular
/// velocity over one step: q <- q * exp(omega h / 2), renormalised (the
/// f64 reference's plain update; the WGSL has only the compensated one).
#[inline]
pub fn quat_integrate<T: Real>(q: &Quat<T>, omega: &Vector3<T>, h: T) -> Quat<T> {
    let half = omega * (h * T::c(0.5));
    let a = half.norm();
    let (s, c) = if a > T::c(1e-12) { (a.sin() / a, a.cos()) } else { (T::one(), T::one()) };
    let dq = Vector4::new(half.x * s, half.y * s, half.z * s, c);
    let r = quat_mul(q, &dq);
    r / r.norm()
}

/// q * (exp(omega h / 2) - 1), the exponential map's increment to q, with
/// the scalar part's cos a - 1 as -2 sin^2(a / 2) (no cancellation): shared
/// by [`quat_stage`] and [`quat_integrate_compensated`].
#[inline]
pub fn quat_increment<T: Real>(q: &Quat<T>, omega: &Vector3<T>, h: T) -> Quat<T> {
    let half = omega * (h * T::c(0.5));
    let a = half.norm();
    let (s, cm1) = if a > T::c(1e-12) {
        let sh = (a * T::c(0.5)).sin();
        (a.sin() / a, -T::c(2.0) * sh * sh)
    } else {
        (T::one(), T::zero())
    };
    quat_mul(q, &Vector4::new(half.x * s, half.y * s, half.z * s, cm1))
}

/// The midpoint stage's orientation (full.rs `full_half_step`): q plus
/// [`quat_increment`], renormalised by the increment -q (|q|^2 - 1) / 2 as
/// quat_integrate_compensated does, without a square root (a GPU's is not
/// correctly rounded, and an orientation off unit length scales every
/// contact arm).
#[inline]
pub fn quat_stage<T: Real>(q: &Quat<T>, omega: &Vector3<T>, h: T) -> Quat<T> {
    let r = q + quat_increment(q, omega, h);
    r - r * ((r.norm_squared() - T::one()) * T::c(0.5))
}

/// Compensated (Kahan) summation of one state update x += d: the running
/// compensation `c` holds what the last rounded sums added in excess, and is
/// taken off the next increment, so that over many steps the state keeps
/// the increments' low bits instead of losing them step by step. Returns
/// (x, c) after the update.
#[inline]
pub fn compensated_add<T: Real>(x: T, c: T, d: T) -> (T, T) {
    let y = d - c;
    let t = x + y;
    (t, (t - x) - y)
}

/// [`compensated_add`] component by component.
#[inline]
pub fn compensated_add3<T: Real>(x: &mut Vector3<T>, c: &mut Vector3<T>, d: &Vector3<T>) {
    for k in 0..3 {
        (x[k], c[k]) = compensated_add(x[k], c[k], d[k]);
    }
}

/// [`quat_integrate`] as a compensated update: q * exp(omega h / 2) written
/// as q + q * (exp(omega h / 2) - 1) (the scalar part's cos a - 1 as
/// -2 sin^2(a / 2), without cancellation), added to q with its compensation
/// `c`; the renormalisation too, as the increment -q (|q|^2 - 1) / 2.
#[inline]
pub fn quat_integrate_compensated<T: Real>(q: &mut Quat<T>, c: &mut Quat<T>, omega: &Vector3<T>, h: T) {
    let inc = quat_increment(q, omega, h);
    for k in 0..4 {
        (q[k], c[k]) = compensated_add(q[k], c[k], inc[k]);
    }
    // |q|^2 of the compensated value q - c, to first order in c.
    let e = (q.norm_squared() - T::c(2.0) * q.dot(c) - T::one()) * T::c(0.5);
    let qq = *q;
    for k in 0..4 {
        (q[k], c[k]) = compensated_add(q[k], c[k], -qq[k] * e);
    }
}

/// Rotation about the ground Z axis by psi (the yaw orientation).
pub fn quat_from_yaw<T: Real>(psi: T) -> Quat<T> {
    let h = psi * T::c(0.5);
    Vector4::new(T::zero(), T::zero(), h.sin(), h.cos())
}

/// Roll angle phi about the chassis x axis (ZYX Euler angles), positive when
/// the left side lifts: atan2 of the ground-Z components of chassis y and z.
#[inline]
pub fn roll_angle<T: Real>(q: &Quat<T>) -> T {
    let ey = quat_rotate(q, &Vector3::y());
    let ez = quat_rotate(q, &Vector3::z());
    ey.z.atan2(ez.z)
}

/// Euler's equations in the chassis frame: I omega' = tau - omega x (I omega),
/// for an inertia tensor with the xz product (symmetric vehicle).
#[inline]
pub fn angular_acceleration<T: Real>(inertia: &Inertia<T>, omega: &Vector3<T>, tau: &Vector3<T>) -> Vector3<T> {
    let l = inertia.apply(omega);
    inertia.solve(&(tau - omega.cross(&l)))
}

/// Inertia tensor of a left-right symmetric body: diagonal plus I_xz.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Inertia<T> {
    pub xx: T,
    pub yy: T,
    pub zz: T,
    pub xz: T,
}

impl<T: Real> Inertia<T> {
    #[inline]
    pub fn apply(&self, w: &Vector3<T>) -> Vector3<T> {
        Vector3::new(self.xx * w.x - self.xz * w.z, self.yy * w.y, self.zz * w.z - self.xz * w.x)
    }
    /// The tensor as a matrix.
    #[inline]
    pub fn matrix(&self) -> nalgebra::Matrix3<T> {
        let z = T::zero();
        nalgebra::Matrix3::new(self.xx, z, -self.xz, z, self.yy, z, -self.xz, z, self.zz)
    }
    /// Solves I w = b (the x-z block is 2 x 2).
    #[inline]
    pub fn solve(&self, b: &Vector3<T>) -> Vector3<T> {
        let det = self.xx * self.zz - self.xz * self.xz;
        Vector3::new((self.zz * b.x + self.xz * b.z) / det, b.y / self.yy, (self.xx * b.z + self.xz * b.x) / det)
    }
}
