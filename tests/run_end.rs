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
