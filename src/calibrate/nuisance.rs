//! The recording's nuisance parameters (trigger offsets per run, trigger.rs;
//! the IMU's mount angles, mount.rs): estimated at a family's optimum,
//! alternated with the family's calibration on the data so corrected, and
//! kept only when they pay for themselves by the one rule of selection.rs.

use super::objective::{self, Problem};
use super::search::{polish_from, Calibrated};
use super::space::{unit_of, Budget, Family};
use super::{mount, posterior, selection, trigger};

/// Trigger offsets (trigger.rs) for a family from `start` ([`nuisance`]);
/// None when no run's offset reaches `trigger::MIN_OFFSET_S`.
pub fn trigger_rounds<'a>(
    problem: &Problem<'a>,
    fam: &Family,
    start: &Calibrated,
    budget: &Budget,
) -> anyhow::Result<Option<(Problem<'a>, Calibrated)>> {
    nuisance(
        problem,
        fam,
        start,
        budget,
        trigger::ROUNDS,
        trigger::estimate_offsets,
        |p, o| p.with_time_offsets(o),
        |a, b, p| a.iter().zip(b).any(|(x, y)| (x - y).abs() > 0.5 * p.integ.dt_s),
        |o| trigger::any_offset(o),
    )
}

/// The IMU's mount angles (mount.rs) for a family from `start`; None when
/// no angle reaches `mount::MIN_ANGLE_RAD`.
pub fn mount_rounds<'a>(
    problem: &Problem<'a>,
    fam: &Family,
    start: &Calibrated,
    budget: &Budget,
) -> anyhow::Result<Option<(Problem<'a>, Calibrated)>> {
    nuisance(
        problem,
        fam,
        start,
        budget,
        mount::ROUNDS,
        mount::estimate_mount,
        |p, a| p.with_mount(*a),
        |a, b, _| a.iter().zip(b).any(|(x, y)| (x - y).abs() >= 0.5 * mount::MIN_ANGLE_RAD),
        mount::any_angle,
    )
}

/// The corrected problem of `rounds` (one kind of nuisance, `params`
/// parameters, found from `cal` on `problem`) when it pays for itself
/// ([`keep_if_it_pays`], in units of `cal`'s tempering); then `cal` becomes
/// its calibration.
pub fn keep_nuisance<'a>(
    problem: &Problem<'a>,
    fam: &Family,
    cal: &mut Calibrated,
    params: usize,
    rounds: Option<(Problem<'a>, Calibrated)>,
) -> Option<Problem<'a>> {
    let (p, c) = rounds?;
    let t = posterior::tempering(problem, fam, &cal.x);
    keep_if_it_pays(params, &t, cal, p, c)
}

/// The recording's nuisance parameters decided again for the family of
/// `current`, from the data as recorded (`problem0`: no offsets, no mount):
/// the family polished there, then trigger offsets (one per run), then
/// mount angles (three), each kept only when it pays for itself.
pub fn nuisances_again<'a>(
    problem0: &Problem<'a>,
    fam: &Family,
    current: &Calibrated,
    budget: &Budget,
) -> anyhow::Result<(Problem<'a>, Calibrated)> {
    let mut p = problem0.clone();
    let here = Calibrated { fit: p.assess(&current.candidate), ..current.clone() };
    let mut c = polish_from(&p, fam, here, &[unit_of(fam, &current.x)], &lm_only(budget));
    let rounds = trigger_rounds(&p, fam, &c, budget)?;
    if let Some(pt) = keep_nuisance(&p, fam, &mut c, p.runs.len(), rounds) {
        p = pt;
    }
    let rounds = mount_rounds(&p, fam, &c, budget)?;
    if let Some(pm) = keep_nuisance(&p, fam, &mut c, 3, rounds) {
        p = pm;
    }
    Ok((p, c))
}

/// A polish by Levenberg-Marquardt alone (no Nelder-Mead steps): near an
/// optimum that only a small correction moved, it converges in a few
/// iterations.
pub fn lm_only(budget: &Budget) -> Budget {
    Budget { polish_evals: 0, ..*budget }
}

/// The aligned problem when its calibration `c` beats `baseline` by the one
/// rule of selection.rs (`params` parameters, in units of `t`, the tempering
/// of the fit without the nuisance) and matches as many outcomes (then
/// `baseline` becomes `c`).
fn keep_if_it_pays<'a>(
    params: usize,
    t: &posterior::Tempering,
    baseline: &mut Calibrated,
    p: Problem<'a>,
    c: Calibrated,
) -> Option<Problem<'a>> {
    let pays = selection::tempered_gain(baseline.fit.objective, c.fit.objective, params, baseline.fit.samples, t) > 0.0
        && Problem::outcome_mismatches(&c.fit) <= Problem::outcome_mismatches(&baseline.fit);
    pays.then(|| {
        *baseline = c;
        p
    })
}

/// Nuisance parameters of the recording (trigger offsets, mount angles):
/// alternates their estimate at a family's optimum and the family's
/// calibration on the data so corrected, from `start`, until the estimate
/// stays (`moved` false) or `rounds` are done. None when the first estimate
/// is not `worth` applying.
#[allow(clippy::too_many_arguments)]
fn nuisance<'a, A>(
    problem: &Problem<'a>,
    fam: &Family,
    start: &Calibrated,
    budget: &Budget,
    rounds: usize,
    estimate: impl Fn(&Problem, &objective::Candidate) -> A,
    apply: impl Fn(&Problem<'a>, &A) -> Problem<'a>,
    moved: impl Fn(&A, &A, &Problem) -> bool,
    worth: impl Fn(&A) -> bool,
) -> anyhow::Result<Option<(Problem<'a>, Calibrated)>> {
    let mut value = estimate(problem, &start.candidate);
    if !worth(&value) {
        return Ok(None);
    }
    let mut best: Option<(Problem<'a>, Calibrated)> = None;
    for round in 0..rounds {
        let p = apply(problem, &value);
        // Each round polishes from the last optimum (Nelder-Mead and
        // Levenberg-Marquardt): the correction moves the optimum along its valley.
        let prev = best.as_ref().map_or(start, |b| &b.1);
        let here = Calibrated { fit: p.assess(&prev.candidate), ..prev.clone() };
        let c = polish_from(&p, fam, here, &[unit_of(fam, &prev.x)], &lm_only(budget));
        let next = estimate(&p, &c.candidate);
        let again = moved(&next, &value, &p);
        best = Some((p, c));
        if !again || round + 1 == rounds {
            break;
        }
        value = next;
    }
    Ok(best)
}
