//! Chassis-to-ground contact (docs/model.md "Full model", shared by both models):
//! penalty spring-damper normal force and regularised Coulomb friction of a
//! body point against rigid ground Z = 0. The paper's chassis stops on rigid
//! ground near 90 deg of roll; these points make that happen.

use super::implicit::{implicit_share, StiffDirection};
use super::params::VehicleParams;
use super::rigid_body::{quat_rotate_inv, Quat};
use crate::physics::real::Real;
use nalgebra::Vector3;

/// A chassis point's contact: its force on the body and the implicit share
/// of its friction's secant slope k [N s/m] (implicit.rs; 0 where explicit).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PointContact<T> {
    pub force: Vector3<T>,
    pub k: T,
}

/// Force on the body at a point of ground-frame height `z` moving with
/// velocity `v` (ground frame). Zero above the ground. The friction's slope
/// is treated implicitly where it is stiff (full_rates, simplified_rates).
#[inline]
pub fn chassis_point_contact<T: Real>(p: &VehicleParams<T>, z: T, v: &Vector3<T>, h: T) -> PointContact<T> {
    let zero = T::zero();
    if z >= zero {
        return PointContact { force: Vector3::zeros(), k: zero };
    }
    let f_n = (-p.contact_stiffness * z - p.contact_damping * v.z).max(zero);
    let k = p.contact_friction * f_n / (v.x * v.x + v.y * v.y + p.contact_v_eps * p.contact_v_eps).sqrt();
    PointContact { force: Vector3::new(-k * v.x, -k * v.y, f_n), k: k * implicit_share(h * k * p.contact_inv_m) }
}

/// The friction of the chassis point `point` (chassis frame) along the
/// ground direction `e` as a stiff direction of slope `k` (full model).
#[inline]
pub fn point_direction<T: Real>(q: &Quat<T>, point: &Vector3<T>, k: T, e: &Vector3<T>) -> StiffDirection<T> {
    let lin = quat_rotate_inv(q, e);
    StiffDirection { k, lin, ang: point.cross(&lin), ..StiffDirection::default() }
}

/// The slide reported when nothing touches the ground (airborne): above any
/// settling threshold, so an airborne vehicle never counts as settled.
pub const AIRBORNE_SLIDE_MPS: f64 = 1.0e30;

/// What "settled" reads (docs/scenario.md "Outcomes of one run"): the
/// fastest of the sliding of the contacts that touch (`contacts`, 0 where
/// none) and of the CoG across its heading (`v_across`); with nothing
/// touching, AIRBORNE_SLIDE_MPS.
#[inline]
pub fn settle_slide<T: Real>(contacts: T, touching: bool, v_across: T) -> T {
    if touching {
        contacts.max(v_across.abs())
    } else {
        T::c(AIRBORNE_SLIDE_MPS)
    }
}
