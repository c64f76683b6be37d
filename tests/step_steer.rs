//! On-road verification maneuvers (paper section 5.1): step steer on dry
//! pavement with the full model, on the CPU reference and the GPU kernel.

mod common;

use rollmap::physics::params::{VehicleParams, GRAVITY_MPS2};
use rollmap::physics::tmeasy::curve_at_load;
use rollmap::simulation::soil_trip::Integration;
use rollmap::simulation::step_steer::{run_step_steer, SteerOutcome, StepSteer};

fn steer(v: &rollmap::io::VehicleFile, speed: f64, input_deg: f64) -> SteerOutcome {
    run_step_steer(&VehicleParams::<f64>::from_file(v), &StepSteer::new(speed, input_deg), &Integration::default(), false).0
}

#[test]
fn low_speed_small_steer_yaw_rate_is_kinematic() {
    let v = common::suv();
    for (speed, input) in [(0.5, 4.0), (1.0, -4.0)] {
        let o = steer(&v, speed, input);
        let kin = speed * o.wheel_steer_rad / v.geometry.wheel_base_m;
        let err = (o.yaw_rate_ss_radps - kin).abs() / kin.abs();
        println!("{speed} m/s, {input} deg: yaw rate {:.5} vs v delta / l {kin:.5} ({:.2}%)", o.yaw_rate_ss_radps, 100.0 * err);
        // Stated tolerance: 2% (tire slip angles are small but not zero at 1 m/s).
        assert!(err < 0.02, "yaw rate {} vs kinematic {kin}", o.yaw_rate_ss_radps);
        assert!(o.yaw_rate_ripple_radps.unwrap() < 1e-3 * kin.abs().max(0.01), "not steady");
    }
}

/// Understeer gradient K = (delta - l r / v) / a_y from a steady state.
fn understeer(v: &rollmap::io::VehicleFile, speed: f64, input: f64) -> f64 {
    let o = steer(v, speed, input);
    let l = v.geometry.wheel_base_m;
    (o.wheel_steer_rad - l * o.yaw_rate_ss_radps / speed) / (speed * o.yaw_rate_ss_radps)
}

/// The bicycle-model gradient the tire data imply: K = m/l (b/C_f - a/C_r),
/// axle cornering stiffness C = 2 dF0_y at the static wheel load (T2).
fn implied(v: &rollmap::io::VehicleFile) -> f64 {
    let p = VehicleParams::<f64>::from_file(v);
    let (m, l, a) = (v.body.mass_kg, v.geometry.wheel_base_m, v.body.cog_to_front_axle_m);
    let b = l - a;
    let fz = |share: f64| m * GRAVITY_MPS2 * share / 2.0 / v.tire.fz_nom_n;
    let cf = 2.0 * curve_at_load(&p.tire.y, fz(b / l)).df0;
    let cr = 2.0 * curve_at_load(&p.tire.y, fz(a / l)).df0;
    m / l * (b / cf - a / cr)
}

#[test]
fn understeer_gradient_has_the_sign_the_tire_data_imply() {
    let mut ks = vec![];
    for a in [0.20, 0.36] {
        let mut v = common::suv();
        v.body.cog_to_front_axle_m = a;
        let (k, want) = (understeer(&v, 2.5, 6.0), implied(&v));
        println!("CoG {a} m behind the front axle: K = {k:.5} rad/(m/s^2), implied by the tires {want:.5}");
        assert!(k.signum() == want.signum() && want.abs() > 5e-4, "a = {a}: K {k} vs implied {want}");
        ks.push(k);
    }
    let k0 = understeer(&common::suv(), 2.5, 6.0);
    println!("scaled-suv (CoG at mid wheel base): K = {k0:.5}, implied {:.5}", implied(&common::suv()));
    assert!(ks[0] > k0 && k0 > ks[1], "front-heavy {} > mid {k0} > rear-heavy {}", ks[0], ks[1]);
}

#[test]
fn lateral_acceleration_stays_within_tire_friction_and_paper_inputs_neither_spin_nor_roll() {
    let v = common::suv();
    let p = VehicleParams::<f64>::from_file(&v);
    // The most friction the tire data allow at any load: F_M(q) / (q F_zN), largest as q -> 0.
    let mu_max = (1..=300).map(|k| k as f64 * 0.01).map(|q| curve_at_load(&p.tire.y, q).fm / (q * v.tire.fz_nom_n)).fold(0.0, f64::max);
    for (speed, input) in [(3.0, 40.0), (5.0, 40.0), (6.0, -60.0), (8.0, 30.0)] {
        let o = steer(&v, speed, input);
        println!("{speed} m/s, {input} deg: a_y {:.3} m/s^2 (CoG), limit {:.3}", o.ay_ground_ss_mps2, mu_max * GRAVITY_MPS2);
        assert!(!o.diverged);
        if !o.spun_out && !o.rolled_over {
            assert!(o.ay_ground_ss_mps2.abs() <= mu_max * GRAVITY_MPS2, "a_y {} above the friction limit", o.ay_ground_ss_mps2);
        }
    }
    for (speed, input) in [(2.63, 25.0), (3.75, -19.0)] {
        let o = steer(&v, speed, input);
        println!("paper input {input} deg at {speed} m/s: yaw rate {:.3} rad/s, a_y {:.3} m/s^2", o.yaw_rate_ss_radps, o.ay_ss_mps2);
        assert!(!o.spun_out && !o.rolled_over && !o.diverged, "{o:?}");
        assert_eq!(o.yaw_rate_ss_radps.signum(), input.signum(), "turns the wrong way");
    }
}

#[test]
fn gpu_and_cpu_agree_on_the_step_steer() {
    let Some(g) = common::gpu() else { return };
    let v = common::suv();
    let maneuvers: Vec<StepSteer> =
        [(2.63, 25.0), (3.75, -19.0), (1.0, 10.0), (5.0, 30.0)].iter().map(|&(s, d)| StepSteer::new(s, d)).collect();
    let integ = Integration::default();
    let r = g.run(&rollmap::engine::SteerBatch { vehicle: v.clone(), integ, maneuvers: maneuvers.clone(), trace: true }).unwrap();
    let (gpu, traces) = (r.outcomes, r.traces);
    let p32 = VehicleParams::<f32>::from_file(&v);
    for (k, (m, o)) in maneuvers.iter().zip(&gpu).enumerate() {
        let (c, rows) = run_step_steer(&p32, m, &Integration { t_end_s: m.t_end_s, ..integ }, true);
        assert_eq!((o.spun_out, o.rolled_over), (c.spun_out, c.rolled_over), "{m:?}");
        assert!(
            (o.yaw_rate_ss_radps - c.yaw_rate_ss_radps).abs() < 1e-3,
            "{m:?}: yaw rate GPU {} CPU {}",
            o.yaw_rate_ss_radps,
            c.yaw_rate_ss_radps
        );
        assert!((o.ay_ss_mps2 - c.ay_ss_mps2).abs() < 1e-2, "{m:?}: a_y GPU {} CPU {}", o.ay_ss_mps2, c.ay_ss_mps2);
        assert_eq!(traces[k].len(), rows.len());
        let worst = traces[k].iter().zip(&rows).map(|(a, b)| (a.gyro_z_radps - b.gyro_z_radps).abs()).fold(0.0, f64::max);
        assert!(worst < 1e-3, "{m:?}: yaw-rate traces differ by {worst} rad/s");
    }
}
