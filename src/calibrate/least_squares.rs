//! Levenberg-Marquardt on the residual vector: the last stage of the search.
//!
//! Why: the soil parameters trade off along narrow curved valleys (c_S
//! against mu_SN and d_S). The population stages find the valley and
//! Nelder-Mead walks along it, but slowly: measured on ten seeds of the
//! project's own generator, four ended 27 to 520 units of chi2 above the
//! generator's own parameters, which made the posterior (sampled around the
//! end point) miss the truth. A Gauss-Newton step uses the residuals'
//! Jacobian, so it follows the valley in a few iterations; the damping
//! (Marquardt's diagonal scaling) keeps it safe far from the minimum.
//!
//! The residual vector is the objective's (src/calibrate/objective.rs
//! `residual_vector`: the biases eliminated at every point, a variable
//! projection), the coordinates are the search's unit cube (log parameters
//! in log space), the Jacobian forward differences evaluated in parallel
//! and, between them, updated by Broyden's rank-one formula from each
//! accepted step (one simulation where differencing takes d); a step that
//! fails on an updated Jacobian differences it again, so the iteration ends
//! where the differenced one would.

use super::objective::Problem;
use super::space::Family;
use super::tempering::tempering_of;
use rayon::prelude::*;

/// Step of the forward differences in unit coordinates (a relative
/// change of about 7e-4 in a log-searched parameter over three decades).
const STEP_UNIT: f64 = 1e-4;
/// Iterations at most, and the decrease of chi2 that ends them: a
/// hundredth of a unit (the posterior is some units wide); from an optimum
/// ([`levenberg_marquardt_near`]) a hundredth of a unit of the tempered
/// chi2, chi2 / s (tempering.rs: s = 1 for a model at the noise level,
/// where a hundredth of a plain unit is 0.0003 tempered units at s = 35, a
/// baseline that misses an effect).
const MAX_ITERATIONS: usize = 25;
const TOLERANCE_CHI2: f64 = 1e-2;
/// A step that gains less than this share of the way to a target has
/// stalled ([`levenberg_marquardt_towards`]).
const STALLED_SHARE: f64 = 0.1;
/// Broyden updates (per coordinate) of the Jacobian before it is differenced
/// again: an accepted step updates it at one simulation where differencing
/// costs d; a step that fails on an updated Jacobian differences it at once.
const BROYDEN_UPDATES_PER_DIM: usize = 1;

/// The result: the end point (unit coordinates), its chi2, and simulations spent.
pub struct Minimum {
    pub u: Vec<f64>,
    pub chi2: f64,
    pub evaluations: usize,
    /// It ended on a step (from a differenced Jacobian) that gained less
    /// than its tolerance, not at its iteration limit or by giving up.
    pub converged: bool,
}

fn sum_sq(r: &[f64]) -> f64 {
    r.iter().map(|v| v * v).sum()
}

/// The residuals' Jacobian at `u` (columns, one per coordinate) by forward
/// differences (backward at the upper bound), the columns in parallel: d
/// simulations where central ones took 2d; Gauss-Newton needs the Jacobian
/// only to a fraction, and the truncation error of a 1e-4 step is far below
/// that. `r`: the residuals at `u`.
fn jacobian(res: &(dyn Fn(&[f64]) -> Option<Vec<f64>> + Sync), u: &[f64], r: &[f64]) -> Option<Vec<Vec<f64>>> {
    let cols: Vec<Option<Vec<f64>>> = (0..u.len())
        .into_par_iter()
        .map(|k| {
            let step = if u[k] + STEP_UNIT <= 1.0 { STEP_UNIT } else { -STEP_UNIT };
            let mut w = u.to_vec();
            w[k] += step;
            let b = res(&w)?;
            (b.len() == r.len()).then(|| b.iter().zip(r).map(|(q, p)| (q - p) / step).collect())
        })
        .collect();
    cols.into_iter().collect()
}

fn normal_matrix_of(cols: &[Vec<f64>]) -> nalgebra::DMatrix<f64> {
    let d = cols.len();
    nalgebra::DMatrix::from_fn(d, d, |i, j| cols[i].iter().zip(&cols[j]).map(|(a, b)| a * b).sum::<f64>())
}

/// Gauss-Newton's normal matrix J^T J of the objective of `family` at `u`
/// (unit coordinates) and the chi2 there: chi2 near `u` is about
/// chi2(u) + 2 r^T J du + du^T J^T J du. d + 1 simulations.
pub fn normal_matrix(problem: &Problem, family: &Family, u: &[f64]) -> Option<(nalgebra::DMatrix<f64>, f64)> {
    let res = |u: &[f64]| problem.residual_vector(&family.candidate(&family.at_unit(u)));
    let r = res(u)?;
    let cols = jacobian(&res, u, &r)?;
    Some((normal_matrix_of(&cols), sum_sq(&r)))
}

/// Minimises the objective of `family` from `u0` (unit coordinates, kept
/// within [0, 1]). Never ends worse than it started.
pub fn levenberg_marquardt(problem: &Problem, family: &Family, u0: &[f64]) -> Minimum {
    levenberg_marquardt_towards(problem, family, u0, f64::NEG_INFINITY).0
}

/// [`levenberg_marquardt`] from a point near the optimum (an optimum that a
/// small change moved: a fold without one run, a new alignment, the end of
/// a Nelder-Mead walk), which ends once a step gains less than a hundredth
/// of the tempering scale s there, the start's standing for the optimum's.
/// (Not from a far start: there chi2 and with it s are many times the
/// optimum's, and so would the tolerance be; from starts 50 % off in c_S
/// it stopped on plateaus at 50 times the minimum's chi2.)
pub fn levenberg_marquardt_near(problem: &Problem, family: &Family, u0: &[f64]) -> Minimum {
    descend(problem, family, u0, f64::NEG_INFINITY, BROYDEN_UPDATES_PER_DIM, true).0
}

/// [`levenberg_marquardt`] that gives up once it cannot get below `target`:
/// when, for two iterations in a row, even the undamped Gauss-Newton model
/// of the objective there (chi2 - J^T r (J^T J)^-1 J^T r, the least chi2 of
/// the residuals' local linearisation, unbounded steps) stays above it and
/// the last step gained less than STALLED_SHARE of the way to it. (The
/// model alone is not enough: far from the minimum the linearisation does
/// not see the valley, and a start at 80 times the minimum's chi2 reaches
/// 1.5 times it although the model said no for its first two steps.)
/// Returns whether it gave up.
///
/// With a target the Jacobian is differenced at every iteration: giving up
/// is decided on differenced Jacobians only, and with Broyden updates in
/// between, the effect search's descents gave up later and cost more
/// simulations than they saved (on the `own` series of docs/calibration.md).
pub fn levenberg_marquardt_towards(problem: &Problem, family: &Family, u0: &[f64], target: f64) -> (Minimum, bool) {
    descend(problem, family, u0, target, if target.is_finite() { 0 } else { BROYDEN_UPDATES_PER_DIM }, false)
}

/// [`levenberg_marquardt`] with the Jacobian differenced at every
/// iteration (no Broyden updates): the reference the updates are tested against.
pub fn levenberg_marquardt_differenced(problem: &Problem, family: &Family, u0: &[f64]) -> Minimum {
    descend(problem, family, u0, f64::NEG_INFINITY, 0, false).0
}

/// The iteration, the Jacobian differenced again after `updates_per_dim`
/// times d Broyden updates; `tempered`: the tolerance in units of the
/// start's tempering scale ([`levenberg_marquardt_near`]).
fn descend(problem: &Problem, family: &Family, u0: &[f64], target: f64, updates_per_dim: usize, tempered: bool) -> (Minimum, bool) {
    let d = u0.len();
    let res = |u: &[f64]| problem.residual_vector(&family.candidate(&family.at_unit(u)));
    let mut u = u0.to_vec();
    // The start's simulation gives its residuals and the tempering scale.
    let sims = problem.simulate_window(&family.candidate(&family.at_unit(&u)));
    let Some(mut r) = problem.residual_vector_of(&sims) else {
        return (Minimum { u, chi2: f64::INFINITY, evaluations: 1, converged: false }, false);
    };
    let tolerance = if tempered { TOLERANCE_CHI2 * tempering_of(problem, &sims).scale } else { TOLERANCE_CHI2 };
    let (mut out_of_reach, mut last_gain, mut gain_before) = (0, f64::INFINITY, f64::INFINITY);
    let mut chi2 = sum_sq(&r);
    let mut evaluations = 1;
    let mut lambda = 1e-3;
    // The Jacobian and how many Broyden updates it has had since its
    // forward differences (None: to be differenced).
    let mut jac: Option<(Vec<Vec<f64>>, usize)> = None;
    let mut converged = false;
    for iteration in 0..MAX_ITERATIONS {
        if jac.as_ref().is_none_or(|j| j.1 >= updates_per_dim * d) {
            evaluations += d;
            let Some(cols) = jacobian(&res, &u, &r) else { break };
            jac = Some((cols, 0));
        }
        let (cols, updates) = jac.as_ref().expect("a Jacobian");
        let fresh = *updates == 0;
        let jtj = normal_matrix_of(cols);
        let jtr = nalgebra::DVector::from_fn(d, |i, _| cols[i].iter().zip(&r).map(|(a, b)| a * b).sum::<f64>());
        // Giving up is decided on differenced Jacobians only.
        if target.is_finite() && fresh {
            let mut a = jtj.clone();
            for i in 0..d {
                a[(i, i)] += 1e-12 * jtj[(i, i)].max(1e-12);
            }
            let reach = a.lu().solve(&jtr).map_or(f64::INFINITY, |s| jtr.dot(&s));
            let stalled = last_gain < STALLED_SHARE * (chi2 - target);
            // The pace: at the better of its last two gains, the iterations
            // left do not close the gap (gains shrink as a descent goes on).
            let slow = last_gain.max(gain_before) * ((MAX_ITERATIONS - iteration) as f64) < chi2 - target;
            out_of_reach = if (chi2 - reach > target && stalled) || slow { out_of_reach + 1 } else { 0 };
            if out_of_reach >= 2 {
                return (Minimum { u, chi2, evaluations, converged: false }, true);
            }
        }
        // Damped steps, the damping raised until chi2 falls.
        let (mut improved, lambda_before) = (false, lambda);
        let mut accepted: Option<(Vec<f64>, Vec<f64>)> = None;
        for _ in 0..8 {
            let mut a = jtj.clone();
            for i in 0..d {
                a[(i, i)] += lambda * jtj[(i, i)].max(1e-12);
            }
            let Some(step) = a.lu().solve(&-&jtr) else {
                lambda *= 10.0;
                continue;
            };
            let trial: Vec<f64> = (0..d).map(|i| (u[i] + step[i]).clamp(0.0, 1.0)).collect();
            evaluations += 1;
            match res(&trial) {
                Some(rt) if rt.len() == r.len() && sum_sq(&rt) < chi2 => {
                    let c = sum_sq(&rt);
                    let gain = chi2 - c;
                    gain_before = last_gain;
                    last_gain = gain;
                    accepted = Some((trial.iter().zip(&u).map(|(a, b)| a - b).collect(), rt.iter().zip(&r).map(|(a, b)| a - b).collect()));
                    u = trial;
                    r = rt;
                    chi2 = c;
                    lambda = (lambda / 3.0).max(1e-9);
                    improved = gain > tolerance;
                    break;
                }
                _ => lambda *= 4.0,
            }
        }
        if !improved {
            if fresh {
                converged = true;
                break;
            }
            // An updated Jacobian may be what failed: difference it again
            // (from the damping it had), so the end is decided as without updates.
            jac = None;
            lambda = lambda_before;
            continue;
        }
        if let (Some((cols, updates)), Some((du, dr))) = (jac.as_mut(), accepted) {
            broyden_update(cols, &du, &dr);
            *updates += 1;
        }
    }
    (Minimum { u, chi2, evaluations, converged }, false)
}

/// Broyden's rank-one update of the Jacobian (columns `cols`) after a step
/// `du` changed the residuals by `dr`: J + (dr - J du) du^T / (du^T du),
/// the least change that makes J du = dr (Madsen, Nielsen and Tingleff,
/// "Methods for non-linear least squares problems", 2004, sec. 3.4).
fn broyden_update(cols: &mut [Vec<f64>], du: &[f64], dr: &[f64]) {
    let norm2: f64 = du.iter().map(|v| v * v).sum();
    if norm2 <= 0.0 || !norm2.is_finite() {
        return;
    }
    let mut miss = dr.to_vec();
    for (c, &s) in cols.iter().zip(du) {
        for (m, &j) in miss.iter_mut().zip(c) {
            *m -= j * s;
        }
    }
    for (c, &s) in cols.iter_mut().zip(du) {
        for (j, &m) in c.iter_mut().zip(&miss) {
            *j += m * s / norm2;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::broyden_update;

    #[test]
    fn a_broyden_update_maps_the_step_onto_the_residual_change_and_leaves_the_rest() {
        // J = [[1, 2], [3, 4], [5, 6]] as columns; a step along (1, 0).
        let mut cols = vec![vec![1.0, 3.0, 5.0], vec![2.0, 4.0, 6.0]];
        let (du, dr) = ([0.5, 0.0], [1.0, 1.0, 1.0]);
        broyden_update(&mut cols, &du, &dr);
        for i in 0..3 {
            let jdu = cols[0][i] * du[0] + cols[1][i] * du[1];
            assert!((jdu - dr[i]).abs() < 1e-12, "row {i}: J du {jdu} vs dr {}", dr[i]);
        }
        // Orthogonal to the step the Jacobian is unchanged.
        assert_eq!(cols[1], vec![2.0, 4.0, 6.0]);
        // A zero step changes nothing.
        let before = cols.clone();
        broyden_update(&mut cols, &[0.0, 0.0], &dr);
        assert_eq!(cols, before);
    }
}
