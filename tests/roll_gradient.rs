//! The body roll gradient and the jacking lift of both models under a static
//! lateral load, against the formula the roll stiffness, roll centre heights
//! and CoG heights imply (issue 13 item 3; src/analysis/roll_gradient.rs).

mod common;
use rollmap::analysis::roll_gradient::{formula_static_load, simulate_static_load};
use rollmap::physics::params::VehicleParams;
use rollmap::simulation::soil_trip::ModelKind;

fn check(p: &VehicleParams<f64>, label: &str) {
    let g = p.gravity;
    for a_g in [0.1, 0.3] {
        let f = formula_static_load(p, a_g * g, None);
        for model in [ModelKind::Full, ModelKind::Simplified] {
            let s = simulate_static_load(model, p, a_g * g, 4.0);
            let (gs, gf) = (s.roll_gradient_deg_per_g(g), f.roll_gradient_deg_per_g(g));
            // The tires creep at a slip the implicit friction update sets, which
            // shares the load almost equally (not by TMeasy's load sensitivity):
            // the jacking is checked on the tire forces the simulation has.
            let j = formula_static_load(p, a_g * g, Some(&s.tire_fy_n));
            println!(
                "{label} {model:?} a_y {a_g} g: roll gradient {gs:.4} deg/g (formula {gf:.4}), lift {:.5} mm (formula {:.5}), outer/inner tire force {:.3}",
                1e3 * s.lift_m,
                1e3 * j.lift_m,
                s.tire_fy_n[0] / s.tire_fy_n[1]
            );
            let sum: f64 = s.tire_fy_n.iter().sum();
            assert!((sum / (-p.mass * a_g * g) - 1.0).abs() < 1e-3, "the tires carry m a_y: {sum}");
            // The formula is linear in the roll angle (up to 3 deg here) and
            // leaves out the O(theta^2) terms of the guides' tilt: 1 %.
            assert!((gs / gf - 1.0).abs() < 0.01, "{label} {model:?} at {a_g} g: roll gradient {gs} vs formula {gf}");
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
