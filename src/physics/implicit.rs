//! Linearly-implicit treatment of stiff friction-like contact forces.
//!
//! Near standstill a TMeasy tire acts like a damper of dF0 / v_N (75 000 N s/m
//! for the scaled SUV's lateral data), far too stiff for an explicit step. A
//! force F = -k v on an effective mass m_eff, integrated by implicit Euler with
//! a diagonal Jacobian, becomes F / (1 + h k / m_eff). Applied everywhere, that
//! factor is an O(h) error even where explicit Euler is stable and accurate
//! (sliding, where h k / m_eff ~ 1e-3): at the knife edge of a soil trip that
//! small error alone moved the critical speed by 5% when h was halved. So the
//! force stays explicit up to x = h k / m_eff = X_EXPLICIT and only the excess
//! is treated implicitly; the factor is continuous in x and tends to the
//! implicit one (1/x) for stiff contacts.

use crate::physics::real::Real;

/// Largest h k / m_eff integrated explicitly (explicit Euler of v' = -k v / m
/// is monotone below 1 and stable below 2).
pub const X_EXPLICIT: f64 = 0.5;

/// Scale factor of a contact force with stiffness ratio x = h k m_eff^-1 >= 0.
#[inline]
pub fn implicit_scale<T: Real>(x: T) -> T {
    let excess = x - T::c(X_EXPLICIT);
    if excess > T::zero() {
        T::one() / (T::one() + excess)
    } else {
        T::one()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A point mass on a stiff linear damper: with the factor the velocity
    /// decays monotonically for any step, and it is exact (1) where explicit.
    #[test]
    fn stiff_damper_decays_without_overshoot_for_any_step() {
        for x in [0.01, 0.5, 1.0, 10.0, 1e3, 1e6] {
            let mut v = 1.0f64;
            for _ in 0..50 {
                let f = -v; // k = 1, m = 1 in units where h k / m = x
                v += x * f * implicit_scale(x);
                assert!(v.is_finite() && (-1e-12..=1.0).contains(&v), "x = {x}: v = {v}");
            }
        }
        assert_eq!(implicit_scale(0.3f64), 1.0);
        assert!((implicit_scale(1e6f64) * 1e6 - 1.0).abs() < 1e-5);
    }
}
