//! TMeasy tire model (docs/model.md T1-T7), steady-state form.
//!
//! Everything here is a pure function of the contact kinematics and the tire
//! data, so each equation can be tested on its own and mirrored one-to-one in
//! `shaders/tmeasy.wgsl`.

use crate::physics::real::Real;

/// Characteristic parameters of one direction (x or y) at one wheel load.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Curve<T> {
    /// Initial slope dF0 [N per unit slip].
    pub df0: T,
    /// Maximum force F_M [N].
    pub fm: T,
    /// Slip at the maximum s_M [-].
    pub sm: T,
    /// Sliding force F_S [N].
    pub fs: T,
    /// Slip where sliding starts s_S [-].
    pub ss: T,
}

/// One direction's data at the two load levels F_zN (index 0) and 2 F_zN (index 1).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CurvePair<T> {
    pub at_nom: Curve<T>,
    pub at_2nom: Curve<T>,
}

/// Everything TMeasy needs about one tire.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TireParams<T> {
    /// Nominal load F_zN [N].
    pub fz_nom: T,
    pub x: CurvePair<T>,
    pub y: CurvePair<T>,
    /// Unloaded radius r_0 [m].
    pub r0: T,
    /// T5 coefficients a1 [N/m], a2 [N/m^2] from the stiffnesses at F_zN and 2 F_zN.
    pub a1: T,
    pub a2: T,
    /// Vertical damping d_z [N s/m].
    pub dz: T,
    /// Numerical velocity v_N of T1 [m/s].
    pub v_n: T,
    /// Pneumatic trail at zero lateral slip n_0 [m] (T7).
    pub trail0: T,
    /// Rolling-resistance coefficient f_r [-] (T7).
    pub f_r: T,
}

/// Result of the combined-slip evaluation (T4).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CombinedForce<T> {
    pub fx: T,
    pub fy: T,
    /// Secant slopes F_x/s_x and F_y/s_y [N per unit slip]; the integrator
    /// uses them for its linearly-implicit treatment of the tire forces.
    pub kx: T,
    pub ky: T,
}

/// T1: longitudinal and lateral slip, and the transport velocity v_T.
/// Returns (s_x, s_y, v_T).
#[inline]
pub fn slips<T: Real>(vx: T, vy: T, omega: T, r_d: T, v_n: T) -> (T, T, T) {
    let v_t = r_d * omega.abs() + v_n;
    let sx = -(vx - r_d * omega) / v_t;
    let sy = -vy / v_t;
    (sx, sy, v_t)
}

/// T2: the characteristic of one direction at load ratio q = F_z/F_zN.
/// Forces follow the degressive parabola through both load levels, slips the
/// straight line; q is clamped to [0, 3] for the characteristic only.
#[inline]
pub fn curve_at_load<T: Real>(p: &CurvePair<T>, q: T) -> Curve<T> {
    let q = q.max(T::zero()).min(T::c(3.0));
    let force = |y1: T, y2: T| q * (T::c(2.0) * y1 - y2 * T::c(0.5) - (y1 - y2 * T::c(0.5)) * q);
    let slip = |y1: T, y2: T| y1 + (y2 - y1) * (q - T::one());
    let (a, b) = (&p.at_nom, &p.at_2nom);
    Curve { df0: force(a.df0, b.df0), fm: force(a.fm, b.fm), sm: slip(a.sm, b.sm), fs: force(a.fs, b.fs), ss: slip(a.ss, b.ss) }
}

/// Rill's consistency rule for T3: the rational part needs dF0 >= 2 F_M / s_M.
/// Where data violate it, s_M is raised to 2 F_M / dF0 and s_S shifted by the
/// same amount. Returns the curve unchanged when it already holds.
#[inline]
pub fn consistent_curve<T: Real>(c: Curve<T>) -> Curve<T> {
    let sm_min = T::c(2.0) * c.fm / c.df0.max(T::c(1e-12));
    if c.sm < sm_min {
        let shift = sm_min - c.sm;
        Curve { sm: sm_min, ss: c.ss + shift, ..c }
    } else {
        c
    }
}

/// T3: the generalised characteristic F(s) for s >= 0 (Rill's own form).
/// Returns (F, F/s); F/s tends to dF0 as s -> 0.
#[inline]
pub fn characteristic<T: Real>(s: T, c: &Curve<T>) -> (T, T) {
    let two = T::c(2.0);
    if s <= c.sm {
        let sigma = s / c.sm;
        let den = T::one() + sigma * (sigma + c.df0 * c.sm / c.fm - two);
        let f_over_s = c.df0 / den;
        (f_over_s * s, f_over_s)
    } else {
        let f = if s <= c.ss {
            let a = (c.fm / c.sm) * (c.fm / c.sm) / (c.df0 * c.sm);
            let s_star = c.sm + (c.fm - c.fs) / (a * (c.ss - c.sm));
            if s_star <= c.ss {
                if s <= s_star {
                    c.fm - a * (s - c.sm) * (s - c.sm)
                } else {
                    let b = a * (s_star - c.sm) / (c.ss - s_star);
                    c.fs + b * (c.ss - s) * (c.ss - s)
                }
            } else {
                let tau = (s - c.sm) / (c.ss - c.sm);
                c.fm - (c.fm - c.fs) * tau * tau * (T::c(3.0) - two * tau)
            }
        } else {
            c.fs
        };
        (f, f / s)
    }
}

/// T4: combined slip. Normalises both slips, builds the generalised curve in
/// the direction phi of the normalised slip, evaluates T3 and splits the force.
#[inline]
pub fn combined_force<T: Real>(sx: T, sy: T, cx: &Curve<T>, cy: &Curve<T>) -> CombinedForce<T> {
    let (xr, yr) = (cx.fm / cx.df0, cy.fm / cy.df0);
    let sx_hat = cx.sm / (cx.sm + cy.sm) + xr / (xr + yr);
    let sy_hat = cy.sm / (cx.sm + cy.sm) + yr / (xr + yr);
    let sxn = sx / sx_hat;
    let syn = sy / sy_hat;
    let s = (sxn * sxn + syn * syn).sqrt();
    let (cphi, sphi) = if s > T::c(1e-9) {
        (sxn / s, syn / s)
    } else {
        let r = T::c(std::f64::consts::FRAC_1_SQRT_2);
        (r, r)
    };
    let hyp = |a: T, b: T| (a * a + b * b).sqrt();
    let g = consistent_curve(Curve {
        df0: hyp(cx.df0 * sx_hat * cphi, cy.df0 * sy_hat * sphi),
        fm: hyp(cx.fm * cphi, cy.fm * sphi),
        sm: hyp(cx.sm * cphi / sx_hat, cy.sm * sphi / sy_hat),
        fs: hyp(cx.fs * cphi, cy.fs * sphi),
        ss: hyp(cx.ss * cphi / sx_hat, cy.ss * sphi / sy_hat),
    });
    let (f, f_over_s) = characteristic(s, &g);
    CombinedForce {
        fx: f * cphi,
        fy: f * sphi,
        // F_x / s_x = (F/s) / sx_hat, likewise for y.
        kx: f_over_s / sx_hat,
        ky: f_over_s / sy_hat,
    }
}

/// T4 at s_x = 0 (a wheel rolling freely with side slip s_y only): the
/// generalised curve is the lateral one scaled by sy_hat, which T3 undoes
/// exactly, so this is T3 of the consistent lateral curve at |s_y|.
/// Returns (F_y, F_y / s_y).
#[inline]
pub fn lateral_force<T: Real>(sy: T, cy: &Curve<T>) -> (T, T) {
    let (f, f_over_s) = characteristic(sy.abs(), &consistent_curve(*cy));
    (if sy < T::zero() { -f } else { f }, f_over_s)
}

/// T5 coefficients from the vertical stiffnesses at F_zN and 2 F_zN: (a1, a2).
pub fn vertical_coefficients(c_n: f64, c_2n: f64, fz_nom: f64) -> (f64, f64) {
    let a1 = (2.0 * c_n * c_n - c_2n * c_2n).sqrt();
    let a2 = (c_2n * c_2n - c_n * c_n) / (4.0 * fz_nom);
    (a1, a2)
}

/// T5: vertical tire force from the deflection dz and its rate; zero without contact.
#[inline]
pub fn vertical_force<T: Real>(p: &TireParams<T>, dz: T, dz_rate: T) -> T {
    if dz <= T::zero() {
        return T::zero();
    }
    (p.a1 * dz + p.a2 * dz * dz + p.dz * dz_rate).max(T::zero())
}

/// Static deflection of T5 under a load F_z (the root of a1 dz + a2 dz^2 = F_z).
pub fn static_deflection(a1: f64, a2: f64, fz: f64) -> f64 {
    if a2.abs() < 1e-12 {
        fz / a1
    } else {
        (-a1 + (a1 * a1 + 4.0 * a2 * fz).sqrt()) / (2.0 * a2)
    }
}

/// T6: dynamic rolling radius r_D from the deflection.
#[inline]
pub fn dynamic_radius<T: Real>(p: &TireParams<T>, dz: T) -> T {
    let r_s = p.r0 - dz;
    (T::c(2.0) * p.r0 + r_s) / T::c(3.0)
}

/// T7: aligning torque M_z = -n F_y with a trail that falls linearly from n_0
/// at s_y = 0 to zero where lateral sliding starts (s_yS at this load).
#[inline]
pub fn aligning_torque<T: Real>(p: &TireParams<T>, sy: T, fy: T, syss: T) -> T {
    let n = p.trail0 * (T::one() - (sy.abs() / syss).min(T::one()));
    -n * fy
}

/// T7: rolling resistance torque about the wheel axle, smoothed around
/// Omega = 0 with tanh(Omega / 1 rad/s).
#[inline]
pub fn rolling_resistance<T: Real>(p: &TireParams<T>, fz: T, omega: T) -> T {
    -p.f_r * fz * p.r0 * omega.tanh()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table2_lateral() -> CurvePair<f64> {
        CurvePair {
            at_nom: Curve { df0: 750.0, fm: 35.0, sm: 0.15, fs: 34.0, ss: 0.60 },
            at_2nom: Curve { df0: 1000.0, fm: 60.0, sm: 0.18, fs: 59.0, ss: 0.70 },
        }
    }
    fn assumed_longitudinal() -> CurvePair<f64> {
        CurvePair {
            at_nom: Curve { df0: 1000.0, fm: 38.0, sm: 0.10, fs: 35.0, ss: 0.50 },
            at_2nom: Curve { df0: 1600.0, fm: 66.0, sm: 0.11, fs: 62.0, ss: 0.60 },
        }
    }

    #[test]
    fn lateral_force_is_combined_slip_at_zero_longitudinal_slip() {
        // Both the simplified model's shortcut and T4 at s_x = 0, at three
        // loads, from pure adhesion to full sliding, both signs.
        for q in [0.5, 1.0, 1.7] {
            let (cx, cy) = (curve_at_load(&assumed_longitudinal(), q), curve_at_load(&table2_lateral(), q));
            for sy in [-2.0, -0.4, -0.16, -0.01, 0.0, 1e-6, 0.05, 0.15, 0.3, 0.65, 1.5] {
                // At s = 0 T4 takes the slope of its 45 deg curve (a convention:
                // no direction); the shortcut takes the limit s_y -> 0, the lateral one.
                let sy_t4 = if sy == 0.0 { 1e-8 } else { sy };
                let c = combined_force(0.0, sy_t4, &cx, &cy);
                let (fy, ky) = lateral_force(sy_t4, &cy);
                assert!((fy - c.fy).abs() < 1e-9 * (1.0 + c.fy.abs()), "q {q} s_y {sy}: {fy} vs {}", c.fy);
                if sy == 0.0 {
                    let (f0, k0) = lateral_force(0.0, &cy);
                    assert!(f0 == 0.0 && (k0 - ky).abs() < 1e-6 * ky, "zero slip: no force ({f0}), the limit slope ({k0} vs {ky})");
                }
                assert!((ky - c.ky).abs() < 1e-9 * (1.0 + c.ky.abs()), "q {q} s_y {sy}: {ky} vs {}", c.ky);
            }
        }
    }

    #[test]
    fn characteristic_passes_through_table2_points_at_both_loads() {
        let p = table2_lateral();
        for c in [p.at_nom, p.at_2nom] {
            let (f_m, _) = characteristic(c.sm, &c);
            let (f_s, _) = characteristic(c.ss, &c);
            assert!((f_m - c.fm).abs() < 1e-9, "F(s_M) = {f_m}, want {}", c.fm);
            assert!((f_s - c.fs).abs() < 1e-9, "F(s_S) = {f_s}, want {}", c.fs);
            let e = 1e-7;
            let slope0 = characteristic(e, &c).0 / e;
            assert!((slope0 - c.df0).abs() / c.df0 < 1e-5, "slope at 0 {slope0}");
            // Continuity of F and F' at s_M and s_S (and at s*, inside).
            for s0 in [c.sm, c.ss] {
                let d = 1e-6;
                let (fl, fr) = (characteristic(s0 - d, &c).0, characteristic(s0 + d, &c).0);
                assert!((fl - fr).abs() < 1e-4, "F jumps at {s0}: {fl} vs {fr}");
                let dl = (characteristic(s0 - d, &c).0 - characteristic(s0 - 2.0 * d, &c).0) / d;
                let dr = (characteristic(s0 + 2.0 * d, &c).0 - characteristic(s0 + d, &c).0) / d;
                assert!((dl - dr).abs() < 1e-2, "F' jumps at {s0}: {dl} vs {dr}");
            }
        }
    }

    #[test]
    fn force_never_exceeds_the_maximum() {
        let p = table2_lateral();
        for c in [p.at_nom, p.at_2nom] {
            for i in 0..=2000 {
                let s = i as f64 * 0.001;
                let (f, _) = characteristic(s, &c);
                assert!(f <= c.fm + 1e-9 && f >= 0.0, "F({s}) = {f}");
            }
        }
        let (cx, cy) = (assumed_longitudinal().at_nom, p.at_nom);
        for i in -40..=40 {
            for j in -40..=40 {
                let f = combined_force(i as f64 * 0.03, j as f64 * 0.03, &cx, &cy);
                let fmax = cx.fm.max(cy.fm);
                assert!(f.fx.hypot(f.fy) <= fmax + 1e-9);
            }
        }
    }

    #[test]
    fn load_interpolation_reproduces_both_load_levels() {
        let p = table2_lateral();
        assert_eq!(curve_at_load(&p, 1.0), p.at_nom);
        let c2 = curve_at_load(&p, 2.0);
        for (a, b) in [(c2.df0, p.at_2nom.df0), (c2.fm, p.at_2nom.fm), (c2.sm, p.at_2nom.sm), (c2.fs, p.at_2nom.fs), (c2.ss, p.at_2nom.ss)]
        {
            assert!((a - b).abs() < 1e-9, "{a} vs {b}");
        }
        // Degressive: the friction coefficient falls with load.
        let mu = |q: f64| curve_at_load(&p, q).fm / (40.0 * q);
        assert!(mu(0.5) > mu(1.0) && mu(1.0) > mu(2.0));
        // Zero load, zero force; clamped above q = 3.
        assert_eq!(curve_at_load(&p, 0.0).fm, 0.0);
        assert_eq!(curve_at_load(&p, 5.0), curve_at_load(&p, 3.0));
    }

    #[test]
    fn combined_slip_reduces_to_the_pure_cases() {
        let (cx, cy) = (assumed_longitudinal().at_nom, table2_lateral().at_nom);
        for s in [0.01, 0.05, 0.1, 0.15, 0.3, 0.6, 1.0, 5.0] {
            let fy = combined_force(0.0, s, &cx, &cy);
            assert!(fy.fx.abs() < 1e-12);
            assert!((fy.fy - characteristic(s, &cy).0).abs() < 1e-9, "pure lateral at {s}");
            let fy_neg = combined_force(0.0, -s, &cx, &cy);
            assert!((fy_neg.fy + fy.fy).abs() < 1e-12, "odd in s_y");
            let fx = combined_force(s, 0.0, &cx, &cy);
            assert!(fx.fy.abs() < 1e-12);
            assert!((fx.fx - characteristic(s, &cx).0).abs() < 1e-9, "pure longitudinal at {s}");
        }
        // Combined slip lowers each component below its pure value.
        let both = combined_force(0.1, 0.1, &cx, &cy);
        assert!(both.fx < characteristic(0.1, &cx).0 && both.fy < characteristic(0.1, &cy).0);
    }

    #[test]
    fn slips_have_the_documented_signs() {
        // Wheel rolling forward freely: no longitudinal slip.
        let (sx, sy, _) = slips(2.0f64, 0.0, 2.0 / 0.07, 0.07, 0.01);
        assert!(sx.abs() < 1e-12 && sy == 0.0);
        // Driving (spinning faster than it moves): positive s_x, positive F_x.
        let (sx, _, _) = slips(1.0f64, 0.0, 2.0 / 0.07, 0.07, 0.01);
        assert!(sx > 0.0);
        // Sliding left: negative s_y, so the force points right.
        let (_, sy, _) = slips(0.0f64, 1.0, 0.0, 0.07, 0.01);
        assert!(sy < 0.0);
    }

    #[test]
    fn rill_rule_raises_sm_when_the_rational_part_is_inconsistent() {
        let bad: Curve<f64> = Curve { df0: 100.0, fm: 35.0, sm: 0.15, fs: 34.0, ss: 0.6 };
        let fixed = consistent_curve(bad);
        assert!((fixed.sm - 0.7).abs() < 1e-12 && (fixed.ss - 1.15).abs() < 1e-12);
        let (f, _) = characteristic(fixed.sm, &fixed);
        assert!((f - 35.0).abs() < 1e-9);
    }

    #[test]
    fn vertical_force_is_linear_for_equal_stiffnesses_and_zero_without_contact() {
        let (a1, a2) = vertical_coefficients(10_000.0, 10_000.0, 40.0);
        assert!((a1 - 10_000.0).abs() < 1e-9 && a2.abs() < 1e-12);
        let (a1, a2) = vertical_coefficients(10_000.0, 12_000.0, 40.0);
        // Stiffness a1 + 2 a2 dz equals c_N at F_zN and c_2N at 2 F_zN.
        let d1 = static_deflection(a1, a2, 40.0);
        let d2 = static_deflection(a1, a2, 80.0);
        assert!((a1 * d1 + a2 * d1 * d1 - 40.0).abs() < 1e-9);
        assert!((a1 + 2.0 * a2 * d1 - 10_000.0).abs() < 1.0, "{}", a1 + 2.0 * a2 * d1);
        assert!((a1 + 2.0 * a2 * d2 - 12_000.0).abs() < 1.0, "{}", a1 + 2.0 * a2 * d2);
    }
}
