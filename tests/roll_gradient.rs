//! The body roll gradient and the jacking lift of both models under a static
//! lateral load, against the formula the roll stiffness, roll centre heights
//! and CoG heights imply (issue 13 item 3; src/analysis/roll_gradient.rs).

mod common;
use rollmap::analysis::roll_gradient::{formula_static_load, simulate_static_load, simulate_static_load_with_step, tmeasy_axle_shares};
use rollmap::physics::params::VehicleParams;
use rollmap::simulation::soil_trip::ModelKind;

fn check(p: &VehicleParams<f64>, label: &str) {
    let g = p.gravity;
    for a_g in [0.1, 0.3] {
        let f = formula_static_load(p, a_g * g, None);
        for model in [ModelKind::Full, ModelKind::Simplified] {
            let s = simulate_static_load(model, p, a_g * g, 4.0);
            let (gs, gf) = (s.roll_gradient_deg_per_g(g), f.roll_gradient_deg_per_g(g));
            // The jacking is checked on the tire forces the simulation has,
            // and those against TMeasy: at each axle's common creep slip the
            // outer tire carries 1.14x the inner at 0.1 g, 1.5x at 0.3 g (the
            // degressive load sensitivity). The creep does not depend on the
            // step (src/physics/implicit.rs).
            let j = formula_static_load(p, a_g * g, Some(&s.tire_fy_n));
            let tm = tmeasy_axle_shares(p, &s.tire_fz_n, &s.tire_fy_n);
            println!(
                "{label} {model:?} a_y {a_g} g: roll gradient {gs:.4} deg/g (formula {gf:.4}), lift {:.5} mm (formula {:.5}), outer/inner tire force {:.3} (TMeasy {:.3})",
                1e3 * s.lift_m,
                1e3 * j.lift_m,
                s.tire_fy_n[0] / s.tire_fy_n[1],
                tm[0] / tm[1]
            );
            for (i, (fs, ft)) in s.tire_fy_n.iter().zip(&tm).enumerate() {
                assert!((fs / ft - 1.0).abs() < 0.005, "{label} {model:?} at {a_g} g: tire {i} force {fs} vs TMeasy {ft}");
            }
            let sum: f64 = s.tire_fy_n.iter().sum();
            assert!((sum / (-p.mass * a_g * g) - 1.0).abs() < 1e-3, "the tires carry m a_y: {sum}");
            // The formula is linear in the roll angle (up to 3 deg here) and
            // leaves out the O(theta^2) terms of the guides' tilt: 0.5 %
            // (0.16 % at most; without the guides' turn with the body under
            // the tires' unequal shares it was 1.1 % at 0.3 g).
            assert!((gs / gf - 1.0).abs() < 0.005, "{label} {model:?} at {a_g} g: roll gradient {gs} vs formula {gf}");
            // The lift: the guides' tilt (roll centre) and the body's roll
            // turn the link forces along the guides; the formula takes the
            // loads from the linear load transfer: 2 %.
            assert!((s.lift_m / j.lift_m - 1.0).abs() < 0.02, "{label} {model:?} at {a_g} g: lift {} vs formula {}", s.lift_m, j.lift_m);
            assert!(s.lift_m > 0.0, "the lateral load lifts the body");
        }
    }
}

#[test]
fn roll_gradient_and_jacking_lift_match_the_formula_for_both_models() {
    let p = common::params::<f64>(&common::suv());
    check(&p, "scaled-suv");
}

#[test]
fn without_roll_centre_height_the_roll_gradient_is_the_springs_and_tires_alone() {
    let mut v = common::suv();
    v.suspension.roll_centre_height_front_m = 0.0;
    v.suspension.roll_centre_height_rear_m = 0.0;
    let p = common::params::<f64>(&v);
    check(&p, "roll centres on the ground");
    // And the roll centre above the ground stiffens the body in roll.
    let base = common::params::<f64>(&common::suv());
    let g = p.gravity;
    let (with, without) = (formula_static_load(&base, 0.3 * g, None), formula_static_load(&p, 0.3 * g, None));
    assert!(with.roll_rad < without.roll_rad, "{with:?} vs {without:?}");
}

/// The roll centres as the vehicle file gives them: the model's guides tilt
/// by tan theta = h_rc / (s/2) of the file's heights, and the jacking lift
/// is the difference the roll centres make: the lift under the lateral load
/// less the lift of the same vehicle with its roll centres on the ground,
/// against the same difference of the formula (each with the tire forces of
/// its own run). The first-order jacking of the textbook, sum over wheels of
/// (outer +1, inner -1) (-F_y - m_w a_y) h_rc / (s/2) over the four springs,
/// is printed beside it: it leaves out that the roll centres also cut the
/// roll, and with it the lift the roll makes (0.040 against 0.025 mm at 0.3 g).
#[test]
fn the_jacking_lift_is_the_difference_the_roll_centres_make() {
    let v = common::suv();
    let (h_f, h_r) = (v.suspension.roll_centre_height_front_m, v.suspension.roll_centre_height_rear_m);
    assert!(h_f > 0.0 && h_r > 0.0, "the scaled SUV's file gives roll centres above the ground");
    let p = common::params::<f64>(&v);
    for (i, c) in p.corners.iter().enumerate() {
        let want = if i < 2 { h_f } else { h_r };
        assert!((c.guide_tan.abs() * p.track / 2.0 - want).abs() < 1e-12, "corner {i}: guide tilt is not the file's roll centre");
    }
    let mut v0 = v.clone();
    v0.suspension.roll_centre_height_front_m = 0.0;
    v0.suspension.roll_centre_height_rear_m = 0.0;
    let p0 = common::params::<f64>(&v0);
    let g = p.gravity;
    for a_g in [0.1, 0.3] {
        let a_y = a_g * g;
        for model in [ModelKind::Full, ModelKind::Simplified] {
            let (s, s0) = (simulate_static_load(model, &p, a_y, 4.0), simulate_static_load(model, &p0, a_y, 4.0));
            let jack = s.lift_m - s0.lift_m;
            let jack_formula =
                formula_static_load(&p, a_y, Some(&s.tire_fy_n)).lift_m - formula_static_load(&p0, a_y, Some(&s0.tire_fy_n)).lift_m;
            let textbook: f64 = (0..4)
                .map(|i| {
                    let out = if i % 2 == 0 { 1.0 } else { -1.0 };
                    let h_rc = if i < 2 { h_f } else { h_r };
                    out * (-s.tire_fy_n[i] - p.wheel_mass * a_y) * h_rc / (p.track / 2.0)
                })
                .sum::<f64>()
                / (4.0 * p.spring);
            println!(
                "{model:?} at {a_g} g: jacking {:.4} mm (formula {:.4}, first order {:.4}); lift with roll centres on the ground {:.5} mm (formula {:.5})",
                1e3 * jack,
                1e3 * jack_formula,
                1e3 * textbook,
                1e3 * s0.lift_m,
                1e3 * formula_static_load(&p0, a_y, Some(&s0.tire_fy_n)).lift_m
            );
            // The formula is linear in the roll angle: 5 % of the jacking, or
            // half a percent of the whole lift where the jacking is near 0
            // (at 0.1 g the roll centres' lift and their smaller roll nearly cancel).
            let tol = (0.05 * jack_formula.abs()).max(0.005 * s.lift_m);
            assert!((jack - jack_formula).abs() <= tol, "{model:?} at {a_g} g: jacking {jack} vs formula {jack_formula}");
            if a_g > 0.2 {
                assert!(jack > 0.0, "{model:?} at {a_g} g: the roll centres above the ground lift the body");
            }
        }
    }
}

/// The steady creep under a lateral load is the tires' own force law's,
/// not the step's: halving h leaves the creep speed within 1 % and every
/// tire force within 0.1 % (the force-scaling update made the steady force
/// m_eff v / h, so the creep halved with h).
#[test]
fn static_creep_does_not_depend_on_the_step() {
    let p = common::params::<f64>(&common::suv());
    let a_y = 0.3 * p.gravity;
    for model in [ModelKind::Full, ModelKind::Simplified] {
        let (a, b) =
            (simulate_static_load_with_step(model, &p, a_y, 3.0, 2.5e-4), simulate_static_load_with_step(model, &p, a_y, 3.0, 1.25e-4));
        println!(
            "{model:?}: creep {:.3e} m/s at h, {:.3e} m/s at h/2; tire forces at h {:?} N, at h/2 {:?} N",
            a.creep_mps, b.creep_mps, a.tire_fy_n, b.tire_fy_n
        );
        assert!((a.creep_mps / b.creep_mps - 1.0).abs() < 0.01, "{model:?}: creep {} at h, {} at h/2", a.creep_mps, b.creep_mps);
        for (i, (fa, fb)) in a.tire_fy_n.iter().zip(&b.tire_fy_n).enumerate() {
            assert!((fa / fb - 1.0).abs() < 1e-3, "{model:?} tire {i}: {fa} at h, {fb} at h/2");
        }
    }
}
