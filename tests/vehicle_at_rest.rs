//! A vehicle at rest on rigid ground stays at rest with the static wheel loads
//! (docs/model.md "Reference figures").

mod common;
use rollmap::io::SoilFile;
use rollmap::physics::full::{full_initial_state, full_step};
use rollmap::physics::rigid_body::roll_angle;
use rollmap::physics::simplified::{simplified_initial_state, simplified_step};

#[test]
fn static_stability_factor_from_the_data_is_1_18() {
    let ssf = common::suv().static_stability_factor();
    assert!((ssf - 1.18).abs() < 0.005, "SSF = {ssf}");
}

#[test]
fn full_model_stays_at_rest_with_wheel_loads_summing_to_m_g() {
    let v = common::suv();
    let p = common::params::<f64>(&v);
    let s = common::soil::<f64>(&SoilFile::rigid());
    let mut st = full_initial_state(&p, 0.0, 0.0);
    let start = st;
    let h = 2.5e-4;
    let mut loads = [0.0; 4];
    for _ in 0..(2.0 / h) as usize {
        let r = full_step(&p, &s, &mut st, &rollmap::physics::driver::Driver::none(), h);
        loads = std::array::from_fn(|i| r.soil[i].fz);
    }
    let mg = v.body.mass_kg * 9.81;
    let sum: f64 = loads.iter().sum();
    assert!((sum - mg).abs() / mg < 1e-3, "sum of wheel loads {sum} N, m g = {mg} N");
    for (i, f) in loads.iter().enumerate() {
        assert!((f - mg / 4.0).abs() < 0.01 * mg / 4.0, "wheel {i} carries {f} N, want about {} N", mg / 4.0);
        assert!((f - 40.0).abs() < 1.0, "about the paper's 40 N");
    }
    assert!((st.pos - start.pos).norm() < 1e-4, "drifted by {} m", (st.pos - start.pos).norm());
    assert!(st.vel.norm() < 1e-4 && st.omega.norm() < 1e-4, "still moving: v {} omega {}", st.vel.norm(), st.omega.norm());
    assert!(roll_angle(&st.q).abs() < 1e-5);
    for i in 0..4 {
        assert!((st.wz[i] - p.corners[i].z0).abs() < 1e-4, "wheel {i} left its static position");
    }
}

#[test]
fn simplified_model_stays_at_rest() {
    let v = common::suv();
    let p = common::params::<f64>(&v);
    let s = common::soil::<f64>(&SoilFile::rigid());
    let mut st = simplified_initial_state(&p, 0.0, 0.0);
    let h = 2.5e-4;
    let mut sum = 0.0;
    for _ in 0..(2.0 / h) as usize {
        let r = simplified_step(&p, &s, &mut st, h);
        sum = 2.0 * (r.soil[0].fz + r.soil[1].fz);
    }
    let mg = v.body.mass_kg * 9.81;
    assert!((sum - mg).abs() / mg < 1e-3, "sum of wheel loads {sum} N, m g = {mg} N");
    // The chassis stays at its static height, the wheel pairs at their static travel.
    assert!((st.z - p.chassis_cog_height).abs() < 1e-4 && st.phi.abs() < 1e-6 && st.vy.abs() < 1e-6);
    for j in 0..2 {
        let z0 = 0.5 * (p.corners[j].z0 + p.corners[j + 2].z0);
        assert!((st.wz[j] - z0).abs() < 1e-4 && st.wz_dot[j].abs() < 1e-6, "wheel pair {j} left its static position");
    }
}

#[test]
fn on_soil_the_vehicle_sinks_to_the_static_soil_deformation_and_rests() {
    let v = common::suv();
    let p = common::params::<f64>(&v);
    let sf = common::sandbed();
    let s = common::soil::<f64>(&sf);
    let mut st = full_initial_state(&p, 0.0, 0.0);
    let h = 2.5e-4;
    for _ in 0..(3.0 / h) as usize {
        full_step(&p, &s, &mut st, &rollmap::physics::driver::Driver::none(), h);
    }
    let mg = v.body.mass_kg * 9.81;
    for i in 0..4 {
        let want = mg / 4.0 / sf.c_s_npm; // S1 steady state: z_S = F_z / c_S
        assert!((st.z_s[i] - want).abs() / want < 0.01, "z_S[{i}] = {}, want {want}", st.z_s[i]);
    }
}
