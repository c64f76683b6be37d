//! `rollmap predict`'s critical-speed search: each posterior sample's
//! threshold by the study's ladder and bisection over the speeds asked for.

mod common;

use rollmap::calibrate::predict::{predict, CalibrationFolder};
use rollmap::engine::Backend;
use rollmap::simulation::soil_trip::{Critical, Integration, ModelKind};

/// At yaw 20 deg the paper's vehicle on the paper's bed rolls over from
/// about 28.8 km/h up to 46 km/h and no longer at 50 (it slides through):
/// a threshold inside the grid asked for (8-36 km/h) is reported, not
/// called non-monotone because of what happens far above the grid. (With
/// the ladder reaching 1.5 times the grid's top, 54 km/h, every sample read
/// non-monotone and the prediction had no threshold.)
#[test]
fn a_threshold_inside_the_grid_is_found_whatever_happens_far_above_it() {
    let backend = common::gpu().unwrap_or(Backend::Cpu { f64: true });
    let (v, soil) = (common::suv(), common::sandbed());
    let integ = Integration::default();
    let reference = Backend::Cpu { f64: true };
    let truth = match reference.critical_speed(ModelKind::Full, &v, &soil, 20f64.to_radians(), 2.0, 10.0, 0.01, &integ) {
        Ok(Critical::Threshold { v_crit_mps }) => v_crit_mps * 3.6,
        other => panic!("no threshold at yaw 20 deg up to 10 m/s: {other:?}"),
    };
    let c = CalibrationFolder {
        series: "paper-sandbed".into(),
        vehicle: v,
        estimate: soil.clone(),
        samples: vec![(0.5, soil.clone()), (0.5, soil)],
        runs: vec![],
        adequate: true,
        adequacy_reasons: vec![],
        model_error: None,
    };
    let speeds: Vec<f64> = (8..=36).map(f64::from).collect();
    let p = predict(&c, &speeds, &[20.0], &backend, None).unwrap();
    let vc = &p.v_crit[0];
    println!(
        "truth {truth:.3} km/h; predicted {:?} [{:?}, {:?}], samples without a threshold {}",
        vc.median_kmh, vc.p05_kmh, vc.p95_kmh, vc.no_threshold
    );
    assert_eq!(vc.no_threshold, 0, "samples without a threshold");
    let median = vc.median_kmh.expect("a critical speed at yaw 20 deg");
    assert!((median - truth).abs() < 0.2, "predicted {median:.3} km/h against the reference's {truth:.3}");
}
