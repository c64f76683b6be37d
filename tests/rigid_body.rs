//! The integrator on a free rigid body (no ground, no gravity): energy and
//! angular momentum are kept (docs/model.md "Integration").

mod common;
use nalgebra::Vector3;
use rollmap::physics::rigid_body::{angular_acceleration, quat_identity, quat_integrate, quat_rotate};

#[test]
fn free_rigid_body_keeps_energy_and_angular_momentum_over_2_s() {
    let p = common::params::<f64>(&common::suv());
    let inertia = p.inertia;
    let h = 2.5e-4;
    // A tumbling motion about all three axes (rollover-like rates).
    let mut omega = Vector3::new(4.0, 1.0, 2.0);
    let mut q = quat_identity::<f64>();
    let energy = |w: &Vector3<f64>| 0.5 * w.dot(&inertia.apply(w));
    let momentum = |q: &_, w: &Vector3<f64>| quat_rotate(q, &inertia.apply(w));
    let (e0, l0) = (energy(&omega), momentum(&q, &omega));
    let (mut de, mut dl) = (0.0f64, 0.0f64);
    for _ in 0..(2.0 / h) as usize {
        // The same two updates as full_step: velocities first, then orientation.
        omega += angular_acceleration(&inertia, &omega, &Vector3::zeros()) * h;
        q = quat_integrate(&q, &omega, h);
        de = de.max((energy(&omega) - e0).abs() / e0);
        dl = dl.max((momentum(&q, &omega) - l0).norm() / l0.norm());
    }
    println!("free rigid body over 2 s: max relative energy error {de:.2e}, angular momentum error {dl:.2e}");
    // Stated bounds: 0.5% of energy and of angular momentum at h = 2.5e-4 s.
    assert!(de < 5e-3, "energy drifted by {de}");
    assert!(dl < 5e-3, "angular momentum drifted by {dl}");
}

#[test]
fn quaternion_rotation_matches_its_inverse_and_stays_unit() {
    let mut q = quat_identity::<f64>();
    for k in 0..1000 {
        q = quat_integrate(&q, &Vector3::new(1.0, -2.0, 0.5 + k as f64 * 1e-3), 1e-3);
    }
    assert!((q.norm() - 1.0).abs() < 1e-12);
    let v = Vector3::new(0.3, -0.2, 0.9);
    let back = rollmap::physics::rigid_body::quat_rotate_inv(&q, &quat_rotate(&q, &v));
    assert!((back - v).norm() < 1e-12);
}

/// The compensated updates of full_step in f32 (Real::COMPENSATED): a
/// tumbling orientation integrated over 2 s stays with the f64 one where the
/// plain f32 update drifts away from it (the GPU's state updates are these).
#[test]
fn compensated_f32_orientation_tracks_f64_where_the_plain_f32_update_drifts() {
    use rollmap::physics::rigid_body::quat_integrate_compensated;
    let h = 2.5e-4;
    let omega64 = Vector3::new(4.0, 1.0, 2.0);
    let omega32 = omega64.cast::<f32>();
    let (mut q64, mut q32, mut qc) = (quat_identity::<f64>(), quat_identity::<f32>(), quat_identity::<f32>());
    let mut c = nalgebra::Vector4::<f32>::zeros();
    for _ in 0..(2.0 / h) as usize {
        q64 = quat_integrate(&q64, &omega64, h);
        q32 = quat_integrate(&q32, &omega32, h as f32);
        quat_integrate_compensated(&mut qc, &mut c, &omega32, h as f32);
    }
    let err = |q: &nalgebra::Vector4<f32>| (q.cast::<f64>() - q64).norm();
    let (plain, comp) = (err(&q32), err(&(qc - c)));
    println!("orientation after 8000 steps, |q - q_f64|: plain f32 {plain:.2e}, compensated f32 {comp:.2e}");
    assert!(comp < 1e-6, "compensated f32 orientation off by {comp}");
    assert!(plain > 20.0 * comp, "plain {plain} vs compensated {comp}: the compensation is not what keeps f32 on track");
}

/// Both models' soil trip in f32 on the CPU (the GPU kernels' mirror)
/// against f64: with the compensated state updates the roll-rate trace
/// stays within common::F32_GYRO_BOUND_RADPS of f64 up to 60 deg of roll (measured: full
/// 4.6e-4 rad/s at 20 km/h, 1.1e-4 at 24 km/h, simplified 1.8e-4 and
/// 2.7e-5; the plain f32 update, f32's COMPENSATED set false once: full
/// 8.8e-3 at 20 km/h, and this test failed).
/// The calibration's residual chi2 is built from such traces, at a gyro
/// noise of 0.02 rad/s.
#[test]
fn soil_trips_in_f32_stay_on_the_f64_trace() {
    use rollmap::simulation::soil_trip::{run_soil_trip, Integration, ModelKind};
    let v = common::suv();
    let s = common::sandbed();
    let integ = Integration { t_end_s: 1.5, ..Integration::default() };
    for (model, kmh) in [(ModelKind::Full, 20.0), (ModelKind::Full, 24.0), (ModelKind::Simplified, 20.0), (ModelKind::Simplified, 24.0)] {
        let speed = kmh / 3.6;
        let (_, a) = run_soil_trip(model, &common::params::<f64>(&v), &common::soil::<f64>(&s), speed, 0.0, &integ, true);
        let (_, b) = run_soil_trip(model, &common::params::<f32>(&v), &common::soil::<f32>(&s), speed, 0.0, &integ, true);
        // Up to 60 deg of roll (beyond it a rollover's timing, not the trip, differs).
        let (n, d) = rollmap::analysis::crosscheck::max_gyro_x_diff(&b, &a, 60.0);
        let dphi = (0..n).map(|k| (a[k].roll_deg - b[k].roll_deg).abs()).fold(0.0, f64::max);
        println!("{model:?} {kmh} km/h, {n} samples: f32 vs f64 max |d gyro x| {d:.2e} rad/s, max |d roll| {dphi:.2e} deg");
        assert!(d < common::F32_GYRO_BOUND_RADPS, "{model:?} {kmh} km/h: f32 roll rate off f64 by {d} rad/s");
    }
}

/// quat_rotate_z, which decides whether a chassis point touches, is
/// quat_rotate's z component to the bit (the contact force then uses the
/// same height as before it existed), in f64 and f32.
#[test]
fn the_height_alone_is_the_rotations_z_to_the_bit() {
    use rollmap::physics::rigid_body::quat_rotate_z;
    let mut q = quat_identity::<f64>();
    for k in 0..500 {
        q = quat_integrate(&q, &Vector3::new(1.0 + k as f64 * 1e-2, -2.0, 0.5), 7e-3);
        let v = Vector3::new(0.47 - k as f64 * 1e-3, -0.2, 0.224);
        assert_eq!(quat_rotate_z(&q, &v).to_bits(), quat_rotate(&q, &v).z.to_bits(), "step {k}");
        let (qf, vf) = (q.map(|x| x as f32), v.map(|x| x as f32));
        assert_eq!(quat_rotate_z(&qf, &vf).to_bits(), quat_rotate(&qf, &vf).z.to_bits(), "f32, step {k}");
    }
}
