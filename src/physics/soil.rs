//! Soft-soil extension of the tire contact (docs/model.md S1-S4, the paper's section 4.2).
//!
//! The soil under a wheel is a spring c_S and damper d_S in series with the
//! tire's vertical spring-damper (S1, S2); its shear force grows with the
//! deformation (S3) and acts below the contact point (S4).

pub use super::effects::Effects;
use crate::physics::real::Real;

/// Regularisation speed of S3's direction [m/s] where no soil file gives one.
pub const DEFAULT_V_EPS_MPS: f64 = 0.01;

/// Soil parameters of one bed (the study and calibration variables).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SoilParams<T> {
    /// Rigid ground: no soil deformation and no soil shear (c_S -> infinity).
    pub rigid: bool,
    /// Soil stiffness c_S [N/m].
    pub c_s: T,
    /// Soil damping d_S [N s/m].
    pub d_s: T,
    /// Shear number mu_SN [-].
    pub mu_sn: T,
    /// Regularisation speed of the shear direction (S3) [m/s].
    pub v_eps: T,
    /// S3 opposes the patch's sliding velocity instead of the contact
    /// point's (soil file `shear_velocity = "slip"`; docs/model.md S3).
    pub shear_on_slip: bool,
    /// Effects the baseline lacks (all off by default).
    pub effects: Effects<T>,
}

impl<T: Real> SoilParams<T> {
    /// Rigid pavement (road maneuvers and the rigid trip): no soil
    /// deformation and no soil shear, the one definition every path uses.
    pub fn rigid_road() -> Self {
        SoilParams {
            rigid: true,
            c_s: T::zero(),
            d_s: T::zero(),
            mu_sn: T::zero(),
            v_eps: T::c(DEFAULT_V_EPS_MPS),
            shear_on_slip: false,
            effects: Effects::default(),
        }
    }

    /// The same soil in another precision.
    pub fn cast<U: Real>(&self) -> SoilParams<U> {
        SoilParams {
            rigid: self.rigid,
            c_s: U::c(self.c_s.f64()),
            d_s: U::c(self.d_s.f64()),
            mu_sn: U::c(self.mu_sn.f64()),
            v_eps: U::c(self.v_eps.f64()),
            shear_on_slip: self.shear_on_slip,
            effects: self.effects.cast(),
        }
    }
}

/// The virgin loading curve of S1's soil spring and its stiffness: c_S z_S,
/// or with nonlinear_soil c_S z_ref (z_S / z_ref)^n with stiffness
/// n c_S (z_S / z_ref)^(n-1).
#[inline]
pub fn virgin_spring<T: Real>(soil: &SoilParams<T>, z_s: T) -> (T, T) {
    let e = &soil.effects;
    if e.soil_n == T::one() {
        return (soil.c_s * z_s, soil.c_s);
    }
    let x = (z_s / e.z_ref_m).max(T::c(1e-6));
    let p = x.powf(e.soil_n - T::one());
    (soil.c_s * e.z_ref_m * p * x, soil.c_s * e.soil_n * p)
}

/// S1's soil spring at sinkage z_S after the largest sinkage z_max: the
/// virgin curve, or with soil_plasticity below z_max the unloading line from
/// the plastic sinkage z_p = (1 - e) z_max (no force) to the virgin force at
/// z_max, so unloaded soil springs back only to z_p (as in Chrono's SCM).
#[inline]
pub fn soil_spring<T: Real>(soil: &SoilParams<T>, z_s: T, z_max: T) -> (T, T) {
    let e = soil.effects.elastic_share;
    if e == T::one() || z_s >= z_max || z_max <= T::zero() {
        return virgin_spring(soil, z_s);
    }
    let (f_max, _) = virgin_spring(soil, z_max);
    let z_p = (T::one() - e) * z_max;
    let k = f_max / (e * z_max);
    (k * (z_s - z_p).max(T::zero()), k)
}

/// Vertical state of one tire-soil contact after S1/S2.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SoilContact<T> {
    /// Wheel load F_z [N] (>= 0).
    pub fz: T,
    /// Tire deflection against the deformed surface dz = dz_geo - z_S [m].
    pub dz: T,
    /// Rate of the soil deformation dz_S/dt [m/s].
    pub zs_rate: T,
    /// Rate constant lambda of the z_S mode [1/s] for the linearly-implicit update.
    pub lambda: T,
}

/// S1 + S2 (+ T5): load and soil-deformation rate of one wheel.
///
/// `dz_geo` is the tire deflection against the undeformed surface, `dz_geo_rate`
/// its rate. Tire stiffness a1 + 2 a2 dz, damping d_z. With the tire damping,
/// S1 becomes an algebraic loop that is solved in closed form:
/// z_S' = (a1 dz + a2 dz^2 + d_z dz_geo' - c_S z_S) / (d_S + d_z).
#[inline]
#[allow(clippy::too_many_arguments)]
pub fn soil_contact<T: Real>(soil: &SoilParams<T>, a1: T, a2: T, d_z: T, z_s: T, z_max: T, dz_geo: T, dz_geo_rate: T) -> SoilContact<T> {
    let zero = T::zero();
    if soil.rigid {
        // T5 against rigid ground.
        let fz = if dz_geo > zero { (a1 * dz_geo + a2 * dz_geo * dz_geo + d_z * dz_geo_rate).max(zero) } else { zero };
        return SoilContact { fz, dz: dz_geo, zs_rate: zero, lambda: zero };
    }
    let dz = dz_geo - z_s; // S2
    let (spring, k_s) = soil_spring(soil, z_s, z_max);
    // Unloaded soil springs back elastically (S1 with F_z = 0).
    let relax = SoilContact { fz: zero, dz, zs_rate: -spring / soil.d_s, lambda: k_s / soil.d_s };
    if dz <= zero {
        return relax;
    }
    let tire_spring = a1 * dz + a2 * dz * dz;
    let zs_rate = (tire_spring + d_z * dz_geo_rate - spring) / (soil.d_s + d_z);
    let fz = spring + soil.d_s * zs_rate; // S1
    if fz <= zero {
        return relax;
    }
    let c_z = a1 + T::c(2.0) * a2 * dz;
    SoilContact { fz, dz, zs_rate, lambda: (k_s + c_z) / (soil.d_s + d_z) }
}

/// Step of the stiff z_S mode, kept non-negative. The mode is linear in z_S
/// with rate constant lambda, so it is integrated exactly for frozen inputs:
/// z_S += f (1 - exp(-h lambda)) / lambda (the linearly-implicit form
/// h f / (1 + h lambda) of docs/model.md to first order, without its O(h) lag).
#[inline]
pub fn advance_deformation<T: Real>(z_s: T, c: &SoilContact<T>, h: T) -> T {
    (z_s + deformation_increment(c, h)).max(T::zero())
}

/// The z_S increment of one step, f (1 - exp(-h lambda)) / lambda
/// (advance_deformation's, for the compensated update).
#[inline]
pub fn deformation_increment<T: Real>(c: &SoilContact<T>, h: T) -> T {
    let x = h * c.lambda;
    let gain = if x > T::c(0.1) { (T::one() - (-x).exp()) / c.lambda } else { h * exp_gain_series(x) };
    c.zs_rate * gain
}

/// (1 - exp(-x)) / x for 0 <= x <= 0.1 by its series to x^6 (error below
/// x^7 / 40320, 2.5e-12). Written as 1 - exp(-x) it cancels: at the
/// sand bed's x = h lambda = 0.014 an exp accurate to 1 ulp gives the gain
/// 4e-6 off, one sign for every step, and on lavapipe that bias alone held
/// the GPU's roll rate about 2e-3 rad/s off f64 on the paper runs (with the
/// series 2.0e-4 full and 1.5e-4 simplified: `rollmap crosscheck`'s f32
/// precision line).
#[inline]
pub fn exp_gain_series<T: Real>(x: T) -> T {
    let k = |n: f64| T::c(1.0 / n);
    T::one()
        - x * k(2.0)
            * (T::one()
                - x * k(3.0) * (T::one() - x * k(4.0) * (T::one() - x * k(5.0) * (T::one() - x * k(6.0) * (T::one() - x * k(7.0))))))
}

/// The z_S mode at the step's start with the inputs of its midpoint, which
/// lies `ahead` = z_S(mid) - z_S further: the midpoint's rate plus lambda
/// times that (the rate is linear in z_S with slope -lambda). The exact step
/// from the start with the midpoint's rate itself would count the mode's own
/// relaxation twice, a first-order error that made the midpoint rule first
/// order.
#[inline]
pub fn deformation_from_midpoint<T: Real>(c: &SoilContact<T>, ahead: T) -> SoilContact<T> {
    SoilContact { zs_rate: c.zs_rate + c.lambda * ahead, ..*c }
}

/// soil_plasticity's memory: the largest sinkage so far.
#[inline]
pub fn track_max_sinkage<T: Real>(z_max: T, z_s: T) -> T {
    z_max.max(z_s)
}

/// S3: soil shear force in the contact plane, (F_Sx, F_Sy) and its secant
/// slope |F_S| / sqrt(|v_t|^2 + v_eps^2) [N s/m] for the implicit treatment.
/// mu_S = mu_SN c_S z_S / F_zN; the direction opposes (v_x, v_y),
/// regularised near standstill: the contact point's velocity (the paper's
/// eq. 6), or with `shear_on_slip` the patch's sliding velocity (the caller
/// passes which; `shear_velocity_x`).
#[inline]
pub fn shear_force<T: Real>(soil: &SoilParams<T>, z_s: T, fz: T, fz_nom: T, vx: T, vy: T) -> (T, T, T) {
    if soil.rigid {
        return (T::zero(), T::zero(), T::zero());
    }
    let speed2 = vx * vx + vy * vy;
    let e = &soil.effects;
    // velocity_shear (off: factor 1): linear and logarithmic rate laws.
    let v = speed2.sqrt();
    let mut rate = T::one() + e.k_v_spm * v;
    if e.k_log != T::zero() {
        rate += e.k_log * (T::one() + v / e.v0_mps).ln(); // the log only where it counts
    }
    let mu_s = soil.mu_sn * soil.c_s * z_s / fz_nom * rate;
    let f_s = mu_s * fz;
    let k = f_s / (speed2 + soil.v_eps * soil.v_eps).sqrt();
    (-k * vx, -k * vy, k)
}

/// The longitudinal velocity S3 opposes: the contact point's v_x, or with
/// `shear_on_slip` the sliding velocity v_x - r_D omega (`rolling` = r_D omega).
#[inline]
pub fn shear_velocity_x<T: Real>(soil: &SoilParams<T>, vx: T, rolling: T) -> T {
    if soil.shear_on_slip {
        vx - rolling
    } else {
        vx
    }
}

/// bulldozing: lateral resistance of soil piled up ahead of a sliding wheel,
/// k_b z_S^2 against the lateral contact velocity, regularised like S3.
/// Returns (F_By, its secant slope k). Acts at depth z_S / 2.
#[inline]
pub fn bulldozing_force<T: Real>(soil: &SoilParams<T>, z_s: T, vy: T) -> (T, T) {
    if soil.rigid || soil.effects.k_b_npm2 == T::zero() {
        return (T::zero(), T::zero());
    }
    let k = soil.effects.k_b_npm2 * z_s * z_s / (vy * vy + soil.v_eps * soil.v_eps).sqrt();
    (-k * vy, k)
}

/// S4: depths below the contact point at which the soil force acts:
/// (longitudinal z_S/2, lateral 2 z_S/3).
#[inline]
pub fn shear_depths<T: Real>(z_s: T) -> (T, T) {
    (z_s * T::c(0.5), z_s * T::c(2.0 / 3.0))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sand() -> SoilParams<f64> {
        SoilParams { rigid: false, c_s: 4000.0, d_s: 500.0, mu_sn: 0.05, v_eps: 0.01, shear_on_slip: false, effects: Effects::default() }
    }

    #[test]
    fn constant_load_reaches_fz_over_cs_with_time_constant_ds_over_cs() {
        // A dead load on the soil: a very soft tire spring (1 N/m) pre-deflected
        // by 40 m carries F_z = 40 N whatever the sinkage, so d_S z_S' = F_z - c_S z_S.
        let s = sand();
        let fz = 40.0;
        let (a1, a2, dzd) = (1.0, 0.0, 0.0);
        let h = 2.5e-4;
        let tau = s.d_s / s.c_s;
        let (mut z_s, mut t) = (0.0, 0.0);
        let mut z_at_tau = None;
        while t < 10.0 * tau {
            let dz_geo = z_s + fz / a1;
            let c = soil_contact(&s, a1, a2, dzd, z_s, 0.0, dz_geo, 0.0);
            assert!((c.fz - (s.c_s * z_s + s.d_s * c.zs_rate)).abs() < 1e-9);
            z_s = advance_deformation(z_s, &c, h);
            t += h;
            if z_at_tau.is_none() && t >= tau - 1e-12 {
                z_at_tau = Some(z_s);
            }
        }
        let z_inf = fz / s.c_s;
        assert!((z_s - z_inf).abs() / z_inf < 1e-3, "z_S = {z_s}, want {z_inf}");
        let frac = z_at_tau.unwrap() / z_inf;
        let want = 1.0 - (-1.0f64).exp();
        assert!((frac - want).abs() < 0.005, "z_S(tau)/z_inf = {frac}, want {want}");
    }

    #[test]
    fn shear_is_zero_at_zero_sinkage_and_opposes_sliding() {
        let s = sand();
        let (fx, fy, _) = shear_force(&s, 0.0, 40.0, 40.0, 1.0, -2.0);
        assert_eq!((fx, fy), (0.0, 0.0));
        let (fx, fy, k) = shear_force(&s, 0.01, 40.0, 40.0, 1.0, -2.0);
        assert!(fx < 0.0 && fy > 0.0 && k > 0.0);
        // Anti-parallel to the velocity.
        assert!((fx * -2.0 - fy * 1.0).abs() < 1e-12);
        // Steady state: F_S = mu_SN F_z^2 / F_zN once c_S z_S = F_z.
        let z = 40.0 / s.c_s;
        let (fx, fy, _) = shear_force(&s, z, 40.0, 40.0, 0.0, -100.0);
        assert!((fx.hypot(fy) - s.mu_sn * 40.0).abs() < 1e-6);
        assert_eq!(shear_force(&SoilParams { rigid: true, ..s }, z, 40.0, 40.0, 0.0, 1.0).1, 0.0);
    }

    #[test]
    fn unloaded_soil_springs_back_and_never_goes_negative() {
        let s = sand();
        let c = soil_contact(&s, 1e4, 0.0, 20.0, 0.01, 0.0, -0.01, 0.0);
        assert_eq!(c.fz, 0.0);
        assert!(c.zs_rate < 0.0);
        let mut z = 0.01;
        for _ in 0..100_000 {
            let c = soil_contact(&s, 1e4, 0.0, 20.0, z, 0.0, -0.01, 0.0);
            z = advance_deformation(z, &c, 1e-3);
            assert!(z >= 0.0);
        }
        assert!(z < 1e-9);
    }

    #[test]
    fn effects_are_neutral_when_off_and_act_as_their_laws_say() {
        let s = sand();
        let base = shear_force(&s, 0.01, 40.0, 40.0, 0.0, -2.0).1;
        let lin = SoilParams { effects: Effects { k_v_spm: 0.5, ..Effects::default() }, ..s };
        assert!((shear_force(&lin, 0.01, 40.0, 40.0, 0.0, -2.0).1 / base - 2.0).abs() < 1e-3, "1 + 0.5 * 2 m/s");
        let log = SoilParams { effects: Effects { k_log: 1.0, v0_mps: 1.0, ..Effects::default() }, ..s };
        assert!((shear_force(&log, 0.01, 40.0, 40.0, 0.0, -2.0).1 / base - (1.0 + 3.0f64.ln())).abs() < 1e-3);
        // Nonlinear soil: the spring passes through c_S z_ref at z_ref and is stiffer below it for n < 1.
        let nl = SoilParams { effects: Effects { soil_n: 0.5, z_ref_m: 0.01, ..Effects::default() }, ..s };
        assert!((soil_spring(&nl, 0.01, 0.0).0 - 40.0).abs() < 1e-9);
        assert!(soil_spring(&nl, 0.0025, 0.0).0 > soil_spring(&s, 0.0025, 0.0).0);
        assert_eq!(soil_spring(&s, 0.003, 0.0), (12.0, 4000.0));
        // Plasticity: below the largest sinkage the unloading line runs from
        // z_p = (1 - e) z_max (no force) to the virgin force at z_max.
        let pl = SoilParams { effects: Effects { elastic_share: 0.25, ..Effects::default() }, ..s };
        assert_eq!(soil_spring(&pl, 0.02, 0.01), soil_spring(&s, 0.02, 0.0), "above z_max: the virgin curve");
        assert!((soil_spring(&pl, 0.01, 0.01).0 - 40.0).abs() < 1e-9);
        assert_eq!(soil_spring(&pl, 0.0075, 0.01).0, 0.0, "z_p = 0.75 z_max carries nothing");
        let (f, k) = soil_spring(&pl, 0.00875, 0.01);
        assert!((f - 20.0).abs() < 1e-9 && (k - 16000.0).abs() < 1e-6, "half way up the unloading line: {f} N, {k} N/m");
        assert_eq!(soil_spring(&s, 0.005, 0.01), soil_spring(&s, 0.005, 0.0), "fully elastic soil has no memory");
        let bd = SoilParams { effects: Effects { k_b_npm2: 1.0e5, ..Effects::default() }, ..s };
        let (f, _) = bulldozing_force(&bd, 0.01, -3.0);
        assert!((f - 10.0).abs() < 1e-3, "k_b z^2 = 10 N, against the sliding: {f}");
        assert_eq!(bulldozing_force(&s, 0.01, -3.0).0, 0.0);
        assert!(Effects::<f64>::default().is_off() && !bd.effects.is_off() && !pl.effects.is_off());
    }

    #[test]
    fn shear_depths_follow_s4() {
        let (dx, dy) = shear_depths(0.03f64);
        assert!((dx - 0.015).abs() < 1e-15 && (dy - 0.02).abs() < 1e-15);
    }
}
