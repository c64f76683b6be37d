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
