//! The paper's soil-trip outcome on the default soil (issue: physics core,
//! item 5) and the step-size convergence of the default cell.

mod common;
use rollmap::simulation::soil_trip::{critical_speed, run_soil_trip, Critical, Integration, ModelKind};

fn kmh(v: f64) -> f64 {
    v / 3.6
}

#[test]
fn full_model_rolls_over_at_24_kmh_and_not_at_20_kmh() {
    let p = common::params::<f64>(&common::suv());
    let s = common::soil::<f64>(&common::sandbed());
    let integ = Integration::default();
    let (o24, _) = run_soil_trip(ModelKind::Full, &p, &s, kmh(24.0), 0.0, &integ, false);
    assert!(o24.rolled_over && !o24.diverged, "24 km/h: {o24:?}");
    let (o20, trace) = run_soil_trip(ModelKind::Full, &p, &s, kmh(20.0), 0.0, &integ, true);
    assert!(!o20.rolled_over && !o20.diverged, "20 km/h: {o20:?}");
    // It reaches its maximum roll angle (to the right side, positive) and rolls back.
    assert!(o20.phi_max_deg > 10.0 && o20.phi_max_deg < 80.0, "phi_max {}", o20.phi_max_deg);
    let last = trace.last().unwrap();
    assert!(o20.t_phi_max_s < last.t_s - 0.2, "maximum at the end of the run: {o20:?}");
    let after: Vec<f64> = trace.iter().filter(|r| r.t_s > o20.t_phi_max_s).map(|r| r.roll_deg).collect();
    let min_after = after.iter().cloned().fold(f64::INFINITY, f64::min);
    assert!(min_after < 0.25 * o20.phi_max_deg, "did not roll back: min after the maximum {min_after} deg");
}

#[test]
fn simplified_model_on_the_same_runs_rolls_at_24_not_at_20_and_stays_close_to_the_full_model() {
    // With its suspension, the roll-plane model is a stand-in for the full
    // one (issue 13): the same outcome at both speeds, the same peak roll at
    // 20 km/h within 3 deg and the same critical speed within 0.1 m/s.
    let p = common::params::<f64>(&common::suv());
    let s = common::soil::<f64>(&common::sandbed());
    let integ = Integration::default();
    for (v, rolls) in [(20.0, false), (24.0, true)] {
        let (o, _) = run_soil_trip(ModelKind::Simplified, &p, &s, kmh(v), 0.0, &integ, false);
        let (f, _) = run_soil_trip(ModelKind::Full, &p, &s, kmh(v), 0.0, &integ, false);
        println!(
            "{v} km/h: simplified rolled_over {} phi_max {:.1} deg; full rolled_over {} phi_max {:.1} deg",
            o.rolled_over, o.phi_max_deg, f.rolled_over, f.phi_max_deg
        );
        assert!(!o.diverged);
        assert_eq!(o.rolled_over, rolls, "simplified at {v} km/h: {o:?}");
        if !rolls {
            assert!((o.phi_max_deg - f.phi_max_deg).abs() < 3.0, "phi_max simplified {} full {}", o.phi_max_deg, f.phi_max_deg);
        }
    }
    let vc = |m| match critical_speed(m, &p, &s, 0.0, 3.0, 10.0, 0.01, &integ) {
        Critical::Threshold { v_crit_mps } => v_crit_mps,
        other => panic!("{m:?}: no threshold: {other:?}"),
    };
    let (vs, vf) = (vc(ModelKind::Simplified), vc(ModelKind::Full));
    println!("paper cell v_crit: simplified {vs:.3} m/s, full {vf:.3} m/s");
    assert!((vs - vf).abs() < 0.1, "v_crit simplified {vs} full {vf}");
}

#[test]
fn paper_cell_threshold_lies_between_20_and_24_kmh_and_halving_the_step_changes_it_by_under_half_a_percent() {
    let p = common::params::<f64>(&common::suv());
    let s = common::soil::<f64>(&common::sandbed());
    let base = Integration::default();
    let half = Integration { dt_s: base.dt_s / 2.0, ..base };
    let vc = |integ: &Integration| match critical_speed(ModelKind::Full, &p, &s, 0.0, 3.0, 10.0, 0.002, integ) {
        Critical::Threshold { v_crit_mps } => v_crit_mps,
        other => panic!("no threshold: {other:?}"),
    };
    let (v1, v2) = (vc(&base), vc(&half));
    let change = (v1 - v2).abs() / v2;
    // h/4 only for the order of convergence docs/physics-checks.md reports.
    let v4 = vc(&Integration { dt_s: base.dt_s / 4.0, ..base });
    println!(
        "default cell: v_crit {v1:.4} m/s at h = {}, {v2:.4} m/s at h/2, {v4:.4} m/s at h/4: change {:.2}%",
        base.dt_s,
        100.0 * change
    );
    assert!(v1 > kmh(20.0) && v1 <= kmh(24.0), "v_crit {v1} m/s not in (20, 24] km/h");
    assert!(change < 0.005, "step halving changed v_crit by {:.2}%", 100.0 * change);
}

#[test]
fn f32_and_f64_agree_on_the_paper_runs() {
    let p32 = common::params::<f32>(&common::suv());
    let s32 = common::soil::<f32>(&common::sandbed());
    let p64 = common::params::<f64>(&common::suv());
    let s64 = common::soil::<f64>(&common::sandbed());
    let integ = Integration::default();
    for v in [20.0, 24.0] {
        let (a, _) = run_soil_trip(ModelKind::Full, &p32, &s32, kmh(v), 0.0, &integ, false);
        let (b, _) = run_soil_trip(ModelKind::Full, &p64, &s64, kmh(v), 0.0, &integ, false);
        assert_eq!(a.rolled_over, b.rolled_over, "{v} km/h: f32 {a:?} vs f64 {b:?}");
        assert!((a.phi_max_deg - b.phi_max_deg).abs() < 2.0, "{v} km/h: phi_max f32 {} f64 {}", a.phi_max_deg, b.phi_max_deg);
    }
}

/// The integrator is second order (docs/model.md "Integration"): over the
/// first 0.4 s of the 20 km/h run (smooth: every wheel on the soil, no
/// contact opens or closes) halving the step cuts the roll-angle change
/// about fourfold in both models. Semi-implicit Euler, or the midpoint
/// rule with z_S stepped from the midpoint's own rate, halve it (first
/// order).
#[test]
fn halving_the_step_quarters_the_trajectory_change() {
    let s = common::soil::<f64>(&common::sandbed());
    let p = common::params::<f64>(&common::suv());
    for model in [ModelKind::Full, ModelKind::Simplified] {
        let roll = |h: f64| -> Vec<f64> {
            let integ = Integration { dt_s: h, t_end_s: 0.4, ..Integration::default() };
            run_soil_trip(model, &p, &s, kmh(20.0), 0.0, &integ, true).1.iter().map(|r| r.roll_deg).collect()
        };
        let (a, b, c) = (roll(1e-3), roll(5e-4), roll(2.5e-4));
        let diff = |x: &[f64], y: &[f64]| x.iter().zip(y).map(|(u, v)| (u - v).abs()).fold(0.0, f64::max);
        let (d1, d2) = (diff(&a, &b), diff(&b, &c));
        println!("{model:?}: max |d roll| h = 1e-3 vs 5e-4 {d1:.2e} deg, 5e-4 vs 2.5e-4 {d2:.2e} deg: ratio {:.2}", d1 / d2);
        assert!(
            a.len() >= 399 && b.len() == a.len() && c.len() == a.len(),
            "{model:?}: traces of {} {} {} samples",
            a.len(),
            b.len(),
            c.len()
        );
        assert!(d1 / d2 > 3.0, "{model:?}: halving the step cut the change only {:.2}-fold (second order: 4)", d1 / d2);
    }
}
