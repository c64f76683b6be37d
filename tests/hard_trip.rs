//! Hard-trip limit (docs/model.md "Reference figures"): with very stiff soil, a
//! very high shear number and stiff tires and suspension, the critical sled
//! speed comes close to the critical sliding velocity of a rigid vehicle
//! tripped instantaneously at its outer contact line (about 2.30 m/s).

mod common;
use rollmap::io::SoilFile;
use rollmap::physics::params::GRAVITY_MPS2;
use rollmap::simulation::soil_trip::{critical_speed, rigid_trip_speed, Critical, Integration, ModelKind};

/// Accepted band of v_crit / v_c. The tripped vehicle is not perfectly rigid
/// and the trip not instantaneous (soil and tire compliance absorb part of
/// the impact, the trip line lies 2 z_S / 3 below the ground), so a ratio a
/// little away from 1 is expected; README reports the measured ratios.
const RATIO_BAND: (f64, f64) = (0.85, 1.20);

pub fn hard_trip_ratio(model: ModelKind) -> (f64, f64) {
    let mut v = common::suv();
    v.tire.vertical_stiffness_at_nom_npm = 1.0e6;
    v.tire.vertical_stiffness_at_2nom_npm = 1.0e6;
    v.tire.vertical_damping_nspm = 200.0;
    v.suspension.spring_npm = 1.0e5;
    v.suspension.damper_nspm = 500.0;
    v.suspension.anti_roll_front_nmprad = 2000.0;
    v.suspension.anti_roll_rear_nmprad = 2000.0;
    v.validate(std::path::Path::new("hard-trip vehicle")).unwrap();
    let soil = SoilFile { c_s_npm: 1.0e7, d_s_nspm: 1.0e4, mu_sn: 10.0, ..common::sandbed() };
    let p = common::params::<f64>(&v);
    let s = common::soil::<f64>(&soil);
    let integ = Integration { dt_s: 1e-4, ..Default::default() };
    let vc = rigid_trip_speed(v.body.mass_kg, v.body.inertia_xx_kgm2, v.body.cog_height_m, v.geometry.track_m, GRAVITY_MPS2);
    match critical_speed(model, &p, &s, 0.0, 0.5, 8.0, 0.005, &integ) {
        Critical::Threshold { v_crit_mps } => (v_crit_mps, vc),
        other => panic!("{model:?}: no threshold in the hard-trip limit: {other:?}"),
    }
}

#[test]
fn critical_sliding_velocity_formula_gives_2_30_mps() {
    let v = common::suv();
    let vc = rigid_trip_speed(v.body.mass_kg, v.body.inertia_xx_kgm2, v.body.cog_height_m, v.geometry.track_m, GRAVITY_MPS2);
    assert!((vc - 2.30).abs() < 0.01, "v_c = {vc}");
}

#[test]
fn hard_trip_critical_speed_approaches_the_rigid_trip_limit() {
    for model in [ModelKind::Simplified, ModelKind::Full] {
        let (v, vc) = hard_trip_ratio(model);
        let ratio = v / vc;
        println!("hard trip, {} model: v_crit = {v:.3} m/s, v_c = {vc:.3} m/s, ratio {ratio:.3}", model.name());
        assert!(ratio > RATIO_BAND.0 && ratio < RATIO_BAND.1, "{model:?}: ratio {ratio}");
    }
}
