//! The IMU's mount angles: a sensor fixed a few degrees off the body axes.
//!
//! Why: a sensor turned by R reads R^T v. Level and at rest that is only a
//! constant (gravity leaking into the lateral and longitudinal
//! accelerometers), which the biases absorb; in the trip, where the body
//! rolls by tens of degrees and the rates are large, the leak changes with
//! the motion and becomes a systematic misfit. Measured on the velocity-shear
//! series with the IMU 2 deg off in roll and pitch: the autocorrelation
//! time of the residuals rose from 1.1 to 7 samples and the 90 % intervals
//! held none of the four true parameters.
//!
//! What: three nuisance angles. For small angles the reading is
//! v + v x d + b (d the angles, b the biases), linear in d and b, so at a
//! candidate both are solved by weighted linear least squares over every
//! compared sample of the gyro and the accelerometer; the measured vectors
//! are turned back by the estimate, the baseline is recalibrated, and the
//! estimate repeated until it stays (src/calibrate/nuisance.rs `mount_rounds`).

use super::objective::{Candidate, Problem};

/// Angles below this are taken as none [rad] (0.1 deg).
pub const MIN_ANGLE_RAD: f64 = 1.745e-3;
/// Rounds of estimate and recalibration at most.
pub const ROUNDS: usize = 4;

/// The mount angles (roll, pitch, yaw [rad]) at candidate `c`: the problem's
/// current ones composed with the further turn the residuals ask for.
pub fn estimate_mount(problem: &Problem, c: &Candidate) -> [f64; 3] {
    let sims = problem.simulate_window(c);
    if sims.iter().any(|s| s.diverged) {
        return problem.mount_rad;
    }
    // Unknowns: the turn d (3) and the six biases.
    let mut ata = nalgebra::SMatrix::<f64, 9, 9>::zeros();
    let mut atb = nalgebra::SVector::<f64, 9>::zeros();
    for (&i, sim) in problem.runs.iter().zip(&sims) {
        let run = &problem.series.runs[i];
        let n = problem.lens[i].min(sim.channels[0].len());
        for k in 0..n {
            for s in [0, 3] {
                let v = [sim.channels[s][k], sim.channels[s + 1][k], sim.channels[s + 2][k]];
                // d(v x d)/dd, row by component.
                let jac = [[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]];
                for j in 0..3 {
                    let Some(m) = run.channels[s + j][k] else { continue };
                    let w = 1.0 / (problem.sigma[s + j] * problem.sigma[s + j]);
                    let mut a = nalgebra::SVector::<f64, 9>::zeros();
                    a.fixed_rows_mut::<3>(0).copy_from_slice(&jac[j]);
                    a[3 + s + j] = 1.0;
                    ata += w * a * a.transpose();
                    atb += w * (m - v[j]) * a;
                }
            }
        }
    }
    let Some(x) = ata.lu().solve(&atb) else { return problem.mount_rad };
    let rot = |a: [f64; 3]| nalgebra::Rotation3::from_euler_angles(a[0], a[1], a[2]);
    let (r, p, y) = (rot([x[0], x[1], x[2]]) * rot(problem.mount_rad)).euler_angles();
    [r, p, y]
}

/// Whether mount angles are worth applying: any of them at least `MIN_ANGLE_RAD`.
pub fn any_angle(a: &[f64; 3]) -> bool {
    a.iter().any(|v| v.abs() >= MIN_ANGLE_RAD)
}
