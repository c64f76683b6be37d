//! Velocity-level linearly-implicit treatment of stiff contact forces
//! (docs/model.md "Integration").
//!
//! Near standstill a TMeasy tire acts like a damper of dF0 / v_N (75 000 N s/m
//! for the scaled SUV's lateral data), far too stiff for an explicit step. A
//! contact force F(v) of slope -k along a sliding velocity v = J u (u the
//! velocities of the bodies) is evaluated at the next velocity instead:
//! F(v + J du) ~ F(v) - k J du, with du solved from
//! (M + h K) du = h M a, K = sum k J^T J and a the explicit accelerations.
//! At a steady state a = 0, so du = 0 and every contact gives its own force
//! law's force: the steady creep of a loaded tire follows TMeasy, whatever h.
//! (Scaling the force itself by 1 / (1 + h k / m), as before, made the
//! steady force v m / h: set by the step, not by the tire.)
//!
//! The force stays explicit up to x = h k / m_eff = X_EXPLICIT and only the
//! excess of the slope is treated implicitly: applying it everywhere would be
//! an O(h) change even where explicit Euler is stable and accurate (sliding,
//! where x ~ 1e-3), which at the knife edge of a soil trip moved the
//! critical speed by 5 % when h was halved.
//!
//! M is block-diagonal in the coordinates the models use here: the chassis,
//! and per wheel its velocity along its suspension guide (which a contact
//! force's part along the guide moves alone; `travel` below) and its spin.
//! The system only predicts du; the forces at the predicted velocities then
//! go through the full equations of motion, so an approximate M changes how
//! fast a stiff contact settles, never where it settles. Each wheel's own
//! rates are eliminated first (a 2x2 Schur complement), the chassis' six
//! rates solved in 3x3 blocks.
//!
//! `shaders/implicit.wgsl` mirrors this file function by function.

use crate::physics::real::Real;
use nalgebra::{Matrix3, Vector3};

/// Largest h k / m_eff integrated explicitly (explicit Euler of v' = -k v / m
/// is monotone below 1 and stable below 2; m_eff counts four contacts in parallel).
pub const X_EXPLICIT: f64 = 0.5;

/// Over how many steps h the stage of full.rs `full_step` (and simplified.rs') predicts its stiff
/// contacts' velocities (implicit.rs): 2, so that the half step moves a
/// stiff contact at most a quarter of the way to its equilibrium (with h:
/// half). The implicit slope is a secant, below the tangent where the force
/// saturates, and with h a half step could land on the equilibrium from a
/// state that is not one, where the step then stood still: the vehicle at
/// rest under 0.1 g held its tires' lateral forces 30 % off TMeasy's shares
/// (tests/roll_gradient.rs). The midpoint's own evaluation keeps h.
pub const STAGE_IMPLICIT_STEPS: f64 = 2.0;

/// Share of a contact's slope k treated implicitly at stiffness ratio
/// x = h k m_eff^-1 >= 0: none up to X_EXPLICIT, then the excess (x - X) / x.
#[inline]
pub fn implicit_share<T: Real>(x: T) -> T {
    let excess = x - T::c(X_EXPLICIT);
    if excess > T::zero() {
        excess / x
    } else {
        T::zero()
    }
}

/// One stiff contact direction: the implicit share of its slope k [N s/m]
/// and how its sliding velocity depends on the velocities: the chassis'
/// (chassis-frame linear `lin`, angular `ang`), its wheel's velocity along
/// its guide (`travel`) and spin.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StiffDirection<T> {
    pub k: T,
    pub lin: Vector3<T>,
    pub ang: Vector3<T>,
    pub travel: T,
    pub spin: T,
}

impl<T: Real> Default for StiffDirection<T> {
    fn default() -> Self {
        StiffDirection { k: T::zero(), lin: Vector3::zeros(), ang: Vector3::zeros(), travel: T::zero(), spin: T::zero() }
    }
}

/// The predicted change of the velocities over the step: chassis-frame
/// linear and angular [m/s, rad/s].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VelocityChange<T> {
    pub lin: Vector3<T>,
    pub ang: Vector3<T>,
}

/// The correction of a stiff direction's force for the predicted change:
/// -k J du (`dz`, `dw`: its wheel's change of velocity along its guide and of spin).
#[inline]
pub fn stiff_correction<T: Real>(d: &StiffDirection<T>, du: &VelocityChange<T>, dz: T, dw: T) -> T {
    -d.k * (d.lin.dot(&du.lin) + d.ang.dot(&du.ang) + d.travel * dz + d.spin * dw)
}

/// The chassis block of (M + h K) du = h M a: linear-linear, linear-angular
/// and angular-angular blocks, and the right-hand side.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImplicitSystem<T: Real> {
    pub ll: Matrix3<T>,
    pub la: Matrix3<T>,
    pub aa: Matrix3<T>,
    pub bl: Vector3<T>,
    pub ba: Vector3<T>,
}

/// The system without stiffness: mass diag(`mass_lin`) and `inertia`, the
/// explicit accelerations `acc` (chassis frame) and `alpha`.
#[inline]
pub fn implicit_system<T: Real>(
    mass_lin: &Vector3<T>,
    inertia: &Matrix3<T>,
    acc: &Vector3<T>,
    alpha: &Vector3<T>,
    h: T,
) -> ImplicitSystem<T> {
    ImplicitSystem {
        ll: Matrix3::from_diagonal(mass_lin),
        la: Matrix3::zeros(),
        aa: *inertia,
        bl: mass_lin.component_mul(acc) * h,
        ba: (inertia * alpha) * h,
    }
}

/// a b^T.
#[inline]
fn outer<T: Real>(a: &Vector3<T>, b: &Vector3<T>) -> Matrix3<T> {
    a * b.transpose()
}

/// A direction that acts on the chassis alone (a chassis point): h k J^T J.
#[inline]
pub fn add_stiff<T: Real>(sys: &mut ImplicitSystem<T>, d: &StiffDirection<T>, h: T) {
    let hk = h * d.k;
    sys.ll += outer(&d.lin, &d.lin) * hk;
    sys.la += outer(&d.lin, &d.ang) * hk;
    sys.aa += outer(&d.ang, &d.ang) * hk;
}

/// A wheel's own rates (velocity along its guide, spin) in the system: their 2x2 block
/// (zz, zw, ww), their coupling to the chassis (columns cz, cw) and their
/// right-hand side (bz, bw).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WheelBlock<T: Real> {
    pub zz: T,
    pub zw: T,
    pub ww: T,
    pub cz_l: Vector3<T>,
    pub cz_a: Vector3<T>,
    pub cw_l: Vector3<T>,
    pub cw_a: Vector3<T>,
    pub bz: T,
    pub bw: T,
}

/// A wheel's block without stiffness: its mass along the guide `m_travel`,
/// spin inertia, explicit accelerations along the guide and of the spin.
#[inline]
pub fn wheel_block<T: Real>(m_travel: T, i_spin: T, z_ddot: T, spin_dot: T, h: T) -> WheelBlock<T> {
    WheelBlock {
        zz: m_travel,
        zw: T::zero(),
        ww: i_spin,
        cz_l: Vector3::zeros(),
        cz_a: Vector3::zeros(),
        cw_l: Vector3::zeros(),
        cw_a: Vector3::zeros(),
        bz: h * m_travel * z_ddot,
        bw: h * i_spin * spin_dot,
    }
}

/// A direction of a wheel's contact: h k J^T J over the chassis and the wheel's rates.
#[inline]
pub fn add_wheel_stiff<T: Real>(sys: &mut ImplicitSystem<T>, wb: &mut WheelBlock<T>, d: &StiffDirection<T>, h: T) {
    add_stiff(sys, d, h);
    let hk = h * d.k;
    wb.zz += hk * d.travel * d.travel;
    wb.zw += hk * d.travel * d.spin;
    wb.ww += hk * d.spin * d.spin;
    wb.cz_l += d.lin * (hk * d.travel);
    wb.cz_a += d.ang * (hk * d.travel);
    wb.cw_l += d.lin * (hk * d.spin);
    wb.cw_a += d.ang * (hk * d.spin);
}

/// The wheel's rates eliminated from the chassis block (Schur complement:
/// A -= C W^-1 C^T, b -= C W^-1 b_w).
#[inline]
pub fn eliminate_wheel<T: Real>(sys: &mut ImplicitSystem<T>, wb: &WheelBlock<T>) {
    let inv_det = T::one() / (wb.zz * wb.ww - wb.zw * wb.zw);
    let (a, b, c) = (wb.ww * inv_det, -wb.zw * inv_det, wb.zz * inv_det); // W^-1 = [a b; b c]
    let cwc = |u_z: &Vector3<T>, u_w: &Vector3<T>, v_z: &Vector3<T>, v_w: &Vector3<T>| {
        outer(u_z, v_z) * a + (outer(u_z, v_w) + outer(u_w, v_z)) * b + outer(u_w, v_w) * c
    };
    sys.ll -= cwc(&wb.cz_l, &wb.cw_l, &wb.cz_l, &wb.cw_l);
    sys.la -= cwc(&wb.cz_l, &wb.cw_l, &wb.cz_a, &wb.cw_a);
    sys.aa -= cwc(&wb.cz_a, &wb.cw_a, &wb.cz_a, &wb.cw_a);
    let (gz, gw) = (a * wb.bz + b * wb.bw, b * wb.bz + c * wb.bw);
    sys.bl -= wb.cz_l * gz + wb.cw_l * gw;
    sys.ba -= wb.cz_a * gz + wb.cw_a * gw;
}

/// Inverse of a 3x3 matrix by its adjugate (columns' cross products).
#[inline]
pub fn inverse3<T: Real>(m: &Matrix3<T>) -> Matrix3<T> {
    let (c0, c1, c2) = (m.column(0).into_owned(), m.column(1).into_owned(), m.column(2).into_owned());
    let (r0, r1, r2) = (c1.cross(&c2), c2.cross(&c0), c0.cross(&c1));
    let inv_det = T::one() / c0.dot(&r0);
    Matrix3::from_rows(&[r0.transpose(), r1.transpose(), r2.transpose()]) * inv_det
}

/// The chassis' velocity change: [P Q; Q^T R] du = b by the Schur complement of P.
#[inline]
pub fn solve_chassis<T: Real>(sys: &ImplicitSystem<T>) -> VelocityChange<T> {
    let p_inv = inverse3(&sys.ll);
    let qt = sys.la.transpose();
    let s = sys.aa - qt * p_inv * sys.la;
    let ang = inverse3(&s) * (sys.ba - qt * (p_inv * sys.bl));
    let lin = p_inv * (sys.bl - sys.la * ang);
    VelocityChange { lin, ang }
}

/// The wheel's change of velocity along its guide and of spin once the chassis' is known:
/// W^-1 (b_w - C^T du).
#[inline]
pub fn wheel_change<T: Real>(wb: &WheelBlock<T>, du: &VelocityChange<T>) -> (T, T) {
    let rz = wb.bz - wb.cz_l.dot(&du.lin) - wb.cz_a.dot(&du.ang);
    let rw = wb.bw - wb.cw_l.dot(&du.lin) - wb.cw_a.dot(&du.ang);
    let inv_det = T::one() / (wb.zz * wb.ww - wb.zw * wb.zw);
    ((wb.ww * rz - wb.zw * rw) * inv_det, (wb.zz * rw - wb.zw * rz) * inv_det)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A point mass on a stiff linear damper under a steady load F: the
    /// velocity settles, without overshoot, on F / k, for any step (the
    /// force-scaling update settled on F h / m instead).
    #[test]
    fn stiff_damper_settles_on_its_own_force_law_for_any_step() {
        let (m, k, f_ext) = (1.0f64, 1.0e4, 2.0);
        for h in [1e-5, 1e-4, 1e-3, 1e-2, 1e-1] {
            let mut v = 0.0f64;
            for _ in 0..2000 {
                let x = h * k / m;
                let d = StiffDirection { k: k * implicit_share(x), lin: Vector3::x(), ..Default::default() };
                let a = Vector3::new((f_ext - k * v) / m, 0.0, 0.0);
                let mut sys = implicit_system(&Vector3::new(m, m, m), &Matrix3::identity(), &a, &Vector3::zeros(), h);
                add_stiff(&mut sys, &d, h);
                let du = solve_chassis(&sys);
                let f = f_ext - k * v + stiff_correction(&d, &du, 0.0, 0.0);
                let v_new = v + h * f / m;
                assert!(v_new.is_finite() && v_new <= f_ext / k * (1.0 + 1e-9), "h = {h}: v = {v_new}");
                v = v_new;
            }
            assert!((v / (f_ext / k) - 1.0).abs() < 1e-6, "h = {h}: steady v {v} against {}", f_ext / k);
        }
        assert_eq!(implicit_share(0.3f64), 0.0);
        assert!((implicit_share(1e6f64) - 1.0).abs() < 1e-6);
    }

    /// The block solve and the wheel elimination against a dense solve of the same 8x8 system.
    #[test]
    fn block_solve_matches_a_dense_solve() {
        let h = 2.5e-4;
        let inertia = Matrix3::new(0.5, 0.0, 0.05, 0.0, 0.9, 0.0, 0.05, 0.0, 1.1);
        let (acc, alpha) = (Vector3::new(0.3, -1.2, 0.4), Vector3::new(2.0, -0.5, 0.7));
        let mass = Vector3::new(7.0, 7.0, 5.8);
        let mut sys = implicit_system(&mass, &inertia, &acc, &alpha, h);
        let mut wb = wheel_block(0.3, 1.0e-3, 5.0, -40.0, h);
        let dirs = [
            StiffDirection { k: 5.0e4, lin: Vector3::new(0.0, 1.0, 0.0), ang: Vector3::new(0.1, 0.0, 0.4), travel: 0.09, spin: 0.0 },
            StiffDirection { k: 3.0e4, lin: Vector3::new(1.0, 0.0, 0.0), ang: Vector3::new(0.0, -0.1, -0.2), travel: 0.0, spin: -0.05 },
        ];
        for d in &dirs {
            add_wheel_stiff(&mut sys, &mut wb, d, h);
        }
        let wb0 = wb;
        eliminate_wheel(&mut sys, &wb);
        let du = solve_chassis(&sys);
        let (dz, dw) = wheel_change(&wb0, &du);
        // Dense: unknowns (lin, ang, travel, spin).
        let mut a = nalgebra::DMatrix::<f64>::zeros(8, 8);
        for i in 0..3 {
            a[(i, i)] = mass[i];
            for j in 0..3 {
                a[(3 + i, 3 + j)] = inertia[(i, j)];
            }
        }
        a[(6, 6)] = 0.3;
        a[(7, 7)] = 1.0e-3;
        let mut b = nalgebra::DVector::<f64>::zeros(8);
        for i in 0..3 {
            b[i] = h * mass[i] * acc[i];
        }
        let ia = inertia * alpha;
        for i in 0..3 {
            b[3 + i] = h * ia[i];
        }
        b[6] = h * 0.3 * 5.0;
        b[7] = h * 1.0e-3 * -40.0;
        for d in &dirs {
            let j = nalgebra::DVector::from_vec(vec![d.lin.x, d.lin.y, d.lin.z, d.ang.x, d.ang.y, d.ang.z, d.travel, d.spin]);
            a += &j * j.transpose() * (h * d.k);
        }
        let x = a.lu().solve(&b).unwrap();
        for i in 0..3 {
            assert!((du.lin[i] - x[i]).abs() < 1e-9 * x.amax(), "lin {i}: {} vs {}", du.lin[i], x[i]);
            assert!((du.ang[i] - x[3 + i]).abs() < 1e-9 * x.amax(), "ang {i}: {} vs {}", du.ang[i], x[3 + i]);
        }
        assert!((dz - x[6]).abs() < 1e-9 * x.amax() && (dw - x[7]).abs() < 1e-9 * x.amax(), "{dz} {dw} vs {} {}", x[6], x[7]);
    }
}
