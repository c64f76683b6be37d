//! Every outcome decided (docs/scenario.md "Outcomes of one run"): a run ends
//! when it has rolled over or settled (no patch sliding sideways, roll angle
//! and rate small; rolling forward on its wheels counts), and one cut at the
//! cap still moving is `undecided`, never "no rollover" — in a run, in a
//! study cell, in `critical`, on the GPU as on the CPU.

mod common;
use rollmap::engine::{Backend, Batch, Instance};
use rollmap::simulation::soil_trip::{critical_speed, run_soil_trip, Critical, EndReason, Integration, ModelKind};

/// The yawed case that used to be cut at 1.5 s still moving (c_S 4416 N/m,
/// mu_SN 0.011, yaw 45 deg, 12 m/s): it slides off, settles while still
/// rolling forward, and ends there, before the cap.
#[test]
fn a_yawed_run_that_slid_off_ends_settled_not_cut() {
    let v = common::suv();
    let mut s = common::sandbed();
    s.c_s_npm = 4416.0;
    s.mu_sn = 0.011;
    let integ = Integration::default();
    let (o, rows) =
        run_soil_trip(ModelKind::Full, &common::params::<f64>(&v), &common::soil::<f64>(&s), 12.0, 45f64.to_radians(), &integ, true);
    println!("end {:?} at {:.3} s, final speed {:.2} m/s, phi_max {:.1} deg", o.end, o.t_end_s, o.final_speed_mps, o.phi_max_deg);
    assert!(!o.rolled_over);
    assert_eq!(o.end, EndReason::Settled, "ended {:?} at {} s", o.end, o.t_end_s);
    assert!(o.t_end_s < integ.t_end_s, "settled only at the cap");
    assert!(o.final_speed_mps > 1.0, "settled while still rolling forward ({} m/s)", o.final_speed_mps);
    // At the end it is level and calm: the criterion held for the rest time.
    let last = rows.last().unwrap();
    assert!(last.roll_deg.abs() < integ.settle_roll_deg && last.gyro_x_radps.abs() < integ.settle_roll_rate_radps);
}

/// A cap shorter than the slide: undecided, and a cell of such runs is
/// neither a threshold nor "none in range".
#[test]
fn a_run_cut_at_the_cap_is_undecided_and_so_is_its_cell() {
    let v = common::suv();
    let s = common::sandbed();
    let integ = Integration { t_end_s: 0.2, ..Integration::default() };
    let (vp, soil) = (common::params::<f64>(&v), common::soil::<f64>(&s));
    let (o, _) = run_soil_trip(ModelKind::Full, &vp, &soil, 4.0, 0.0, &integ, false);
    assert_eq!(o.end, EndReason::Undecided);
    assert!(!o.decided());
    let c = critical_speed(ModelKind::Full, &vp, &soil, 0.0, 3.0, 8.0, 0.1, &integ);
    assert!(matches!(c, Critical::Undecided { .. }), "{c:?}");
}

/// The GPU kernels end the same runs for the same reason at nearly the same
/// time as the CPU reference, both models.
#[test]
fn gpu_and_cpu_end_runs_alike() {
    let Some(gpu) = common::gpu() else { return };
    let v = common::suv();
    let mut instances = vec![];
    for (c_s, mu) in [(4416.0, 0.011), (4000.0, 0.0098), (20000.0, 0.005)] {
        let mut s = common::sandbed();
        s.c_s_npm = c_s;
        s.mu_sn = mu;
        for yaw in [0.0f64, 30.0, 45.0] {
            for speed in [3.0, 5.0, 12.0] {
                instances.push(Instance::new(&s, speed, yaw.to_radians()));
            }
        }
    }
    for model in ModelKind::ALL {
        let batch = Batch { model, vehicle: v.clone(), integ: Integration::default(), instances: instances.clone(), trace: vec![] };
        let a = Backend::Cpu { f64: true }.soil_trips(&batch, None).unwrap();
        let b = gpu.soil_trips(&batch, None).unwrap();
        let mut same = 0;
        for (k, (x, y)) in a.outcomes.iter().zip(&b.outcomes).enumerate() {
            println!("{model:?} {k}: cpu {:?} {:.3} s, gpu {:?} {:.3} s", x.end, x.t_end_s, y.end, y.t_end_s);
            if x.end == y.end && (x.t_end_s - y.t_end_s).abs() <= 0.05 * x.t_end_s.max(0.1) {
                same += 1;
            }
            assert!(x.end != EndReason::Undecided, "{model:?} {k}: undecided at the 5 s cap");
        }
        // f32 against f64 near a criterion's edge may end a step or a
        // rocking cycle apart; the reasons must agree for nearly all.
        assert!(same * 10 >= 9 * a.outcomes.len(), "{model:?}: {same} of {} end alike", a.outcomes.len());
    }
}

/// What settling reads: a vehicle in the air (nothing touches the ground)
/// is never settled, however calm; one lowered onto its chassis points,
/// wheels lifted off, that slides sideways at 0.5 m/s reads that slide
/// (before, an unloaded patch read 0 and chassis points were not counted).
#[test]
fn an_airborne_vehicle_or_one_sliding_on_its_sills_is_not_settled() {
    use rollmap::physics::chassis_contact::AIRBORNE_SLIDE_MPS;
    use rollmap::physics::driver::Driver;
    use rollmap::physics::full::{full_initial_state, full_rates};
    use rollmap::physics::simplified::{simplified_initial_state, simplified_rates};
    let v = common::suv();
    let (vp, soil) = (common::params::<f64>(&v), common::soil::<f64>(&common::sandbed()));
    let h = Integration::default().dt_s;
    // Airborne, at rest: 1 m above the bed.
    let mut st = full_initial_state(&vp, 0.0, 0.0);
    st.vel = nalgebra::Vector3::zeros();
    st.pos.z += 1.0;
    assert_eq!(full_rates(&vp, &soil, &st, &Driver::none(), h).slide, AIRBORNE_SLIDE_MPS, "full model in the air");
    let mut ss = simplified_initial_state(&vp, 0.0, 0.0);
    ss.vy = 0.0;
    ss.z += 1.0;
    assert_eq!(simplified_rates(&vp, &soil, &ss, h).slide, AIRBORNE_SLIDE_MPS, "simplified model in the air");
    // On its sills: the body 0.2 m lower than at rest (chassis points in the
    // ground), the wheels pulled up into the body out of contact, sliding sideways.
    let mut st = full_initial_state(&vp, 0.0, 0.0);
    st.pos.z -= 0.2;
    for i in 0..4 {
        st.wz[i] += 0.4;
    }
    st.vel = nalgebra::Vector3::new(0.0, 0.5, 0.0);
    let r = full_rates(&vp, &soil, &st, &Driver::none(), h);
    println!("full model on its sills: slide {:.3} m/s", r.slide);
    assert!(r.soil.iter().all(|s| s.fz == 0.0), "the wheels should be off the ground here");
    assert!(r.slide >= 0.5 - 1e-9 && r.slide < AIRBORNE_SLIDE_MPS, "sliding on the sills reads {} m/s", r.slide);
}
