//! Chassis-to-ground contact (docs/model.md "Full model", shared by both models):
//! penalty spring-damper normal force and regularised Coulomb friction of a
//! body point against rigid ground Z = 0. The paper's chassis stops on rigid
//! ground near 90 deg of roll; these points make that happen.

use super::implicit::implicit_scale;
use super::params::VehicleParams;
use crate::physics::real::Real;
use nalgebra::Vector3;

/// Force on the body at a point of ground-frame height `z` moving with
/// velocity `v` (ground frame). Zero above the ground. The friction force is
/// scaled by [`implicit_scale`] of its secant slope k, so that it cannot
/// reverse the point's sliding in one step.
#[inline]
pub fn chassis_point_force<T: Real>(p: &VehicleParams<T>, z: T, v: &Vector3<T>, h: T) -> Vector3<T> {
    let zero = T::zero();
    if z >= zero {
        return Vector3::zeros();
    }
    let f_n = (-p.contact_stiffness * z - p.contact_damping * v.z).max(zero);
    let k = p.contact_friction * f_n / (v.x * v.x + v.y * v.y + p.contact_v_eps * p.contact_v_eps).sqrt();
    let scale = implicit_scale(h * k * p.contact_inv_m);
    Vector3::new(-k * v.x * scale, -k * v.y * scale, f_n)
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
