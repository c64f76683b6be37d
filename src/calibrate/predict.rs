//! From a calibration to predictions at conditions it has not seen: the
//! rollover outcome at the point estimate and P(rollover) over the posterior,
//! for every (sled speed, yaw) of a grid, and per yaw the critical speed's
//! median and 5 % / 95 % quantiles. One batch: (estimate + posterior samples)
//! x conditions, on any backend.

use super::model_error::ModelError;
use super::predictive::{Atom, Predictive};
use crate::engine::{Backend, Batch, Instance, ProgressFn};
use crate::io::{SoilFile, VehicleFile};
use crate::simulation::soil_trip::{Integration, ModelKind};
use crate::study::search::{bisect_step, classify_ladder, finish_if_resolved, CellState, Status};
use anyhow::{Context, Result};
use serde::Serialize;
use std::path::Path;

/// What a calibration folder gives a prediction.
#[derive(Clone, Debug)]
pub struct CalibrationFolder {
    pub series: String,
    pub vehicle: VehicleFile,
    /// The point estimate (OUT/soil.toml).
    pub estimate: SoilFile,
    /// Posterior samples (OUT/posterior.csv) as soils, with their weights.
    pub samples: Vec<(f64, SoilFile)>,
    /// The measured runs: id, sled speed [m/s], yaw [deg], measured outcome.
    pub runs: Vec<(String, f64, f64, Option<bool>)>,
    pub adequate: bool,
    pub adequacy_reasons: Vec<String>,
    /// The final model's demonstrated error (report.json `model_error`), None from an older calibration.
    pub model_error: Option<ModelError>,
}

/// Rungs of the ladder each sample's critical speed is searched on.
pub const SEARCH_RUNGS: usize = 17;

/// A measured run bounds the critical speed at a yaw within this of its own [deg].
pub const YAW_MATCH_DEG: f64 = 0.5;

/// Reads OUT/report.json, OUT/soil.toml and OUT/posterior.csv; keeps at
/// most `max_samples` posterior samples (evenly thinned).
pub fn load(dir: &Path, max_samples: usize) -> Result<CalibrationFolder> {
    let report_path = dir.join("report.json");
    let text = std::fs::read_to_string(&report_path)
        .with_context(|| format!("{}: not a calibration folder (run `rollmap calibrate --out`)", report_path.display()))?;
    let j: serde_json::Value = serde_json::from_str(&text).with_context(|| format!("{}: not JSON", report_path.display()))?;
    let field =
        |k: &str| j.get(k).with_context(|| format!("{}: no `{k}` (made by an older rollmap? calibrate again)", report_path.display()));
    let vehicle_ref = field("vehicle_ref")?.as_str().context("report.json: `vehicle_ref` is not a string")?;
    let vehicle = VehicleFile::load(vehicle_ref)?;
    let estimate = SoilFile::load_file(&dir.join("soil.toml"))?;
    let mut runs = vec![];
    for r in field("runs")?.as_array().context("report.json: `runs` is not a list")? {
        runs.push((
            r["id"].as_str().unwrap_or("?").to_string(),
            r["sled_speed_mps"].as_f64().context("report.json: a run without sled_speed_mps")?,
            r["yaw_deg"].as_f64().context("report.json: a run without yaw_deg")?,
            r["rolled_over"].as_bool(),
        ));
    }
    let samples = match std::fs::read_to_string(dir.join("posterior.csv")) {
        Ok(csv) => posterior_soils(&csv, &estimate, max_samples).with_context(|| format!("{}", dir.join("posterior.csv").display()))?,
        Err(_) => vec![],
    };
    Ok(CalibrationFolder {
        series: j["series"].as_str().unwrap_or("?").to_string(),
        vehicle,
        estimate,
        samples,
        runs,
        adequate: j["adequate"].as_bool().unwrap_or(true),
        adequacy_reasons: j["adequacy_reasons"]
            .as_array()
            .map(|a| a.iter().filter_map(|v| v.as_str().map(String::from)).collect())
            .unwrap_or_default(),
        model_error: match j.get("model_error") {
            Some(v) if !v.is_null() => Some(
                serde_json::from_value(v.clone()).with_context(|| format!("{}: `model_error` is not readable", report_path.display()))?,
            ),
            _ => None,
        },
    })
}

/// The posterior's rows as soils: the estimate with each row's parameters.
fn posterior_soils(csv: &str, estimate: &SoilFile, max_samples: usize) -> Result<Vec<(f64, SoilFile)>> {
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().context("empty")?.split(',').collect();
    anyhow::ensure!(header.first() == Some(&"weight"), "the first column must be `weight`");
    let rows: Vec<&str> = lines.filter(|l| !l.trim().is_empty()).collect();
    let stride = rows.len().div_ceil(max_samples.max(1)).max(1);
    let mut out = vec![];
    for (n, line) in rows.iter().enumerate().step_by(stride) {
        let vals: Vec<f64> = line
            .split(',')
            .map(|v| v.trim().parse::<f64>())
            .collect::<Result<_, _>>()
            .with_context(|| format!("row {}: not numbers", n + 2))?;
        anyhow::ensure!(vals.len() == header.len(), "row {}: {} values for {} columns", n + 2, vals.len(), header.len());
        let mut s = estimate.clone();
        for (name, &v) in header.iter().zip(&vals).skip(2) {
            match *name {
                "c_s_npm" => s.c_s_npm = v,
                "d_s_nspm" => s.d_s_nspm = v,
                "mu_sn" => s.mu_sn = v,
                other => anyhow::ensure!(s.effects.set(other, v), "row {}: unknown parameter `{other}`", n + 2),
            }
        }
        out.push((vals[0], s));
    }
    Ok(out)
}

/// One condition of the grid.
#[derive(Clone, Debug, Serialize)]
pub struct Cell {
    pub speed_kmh: f64,
    pub yaw_deg: f64,
    pub rolled_over_at_estimate: Option<bool>,
    /// Predictive P(rollover): the posterior samples' critical speeds widened
    /// by the model error and bounded by the measured outcomes (predictive.rs).
    pub p_rollover: Option<f64>,
    /// The share of posterior samples that roll over here, the model taken as
    /// right (the estimate alone without a posterior).
    pub p_rollover_posterior: Option<f64>,
    pub samples: usize,
    pub diverged: usize,
    /// Samples cut at the cap still moving (neither outcome; left out of P).
    pub undecided: usize,
}

/// The critical speed at one yaw: predictive quantiles (posterior widened by
/// the model error, bounded by the measured outcomes) and those of the
/// posterior alone; None where a quantile lies outside the grid.
#[derive(Clone, Debug, Serialize)]
pub struct VCrit {
    pub yaw_deg: f64,
    pub median_kmh: Option<f64>,
    pub p05_kmh: Option<f64>,
    pub p95_kmh: Option<f64>,
    /// The posterior alone (the model taken as right).
    pub posterior_p05_kmh: Option<f64>,
    pub posterior_median_kmh: Option<f64>,
    pub posterior_p95_kmh: Option<f64>,
    pub at_estimate_kmh: Option<f64>,
    /// The model error carried at this yaw [km/h] (grows with the distance to the nearest measured yaw).
    pub model_error_sd_kmh: Option<f64>,
    /// The measured outcomes at this yaw: the critical speed lies above the
    /// fastest run that did not roll over and at or below the slowest that did.
    pub measured_bounds_kmh: [Option<f64>; 2],
    /// False when the model's predictive leaves no mass within those bounds
    /// (then they are not applied: the model contradicts the measurements).
    pub outcomes_consistent: bool,
    /// Shares of the samples that roll over already at the lowest grid speed
    /// and that do not roll over within the grid (a quantile there is null).
    pub below_grid: f64,
    pub above_grid: f64,
    /// Samples whose search gave no threshold (an undecided or diverged run,
    /// or a ladder that is not monotone): left out of the distribution.
    pub no_threshold: usize,
}

#[derive(Clone, Debug, Serialize)]
pub struct Prediction {
    pub cells: Vec<Cell>,
    pub v_crit: Vec<VCrit>,
    /// The model error carried (the calibration's model_error, km/h), and its degrees of freedom.
    pub model_error_sd_kmh: Option<f64>,
    pub model_error_dof: Option<usize>,
    pub adequate: bool,
    pub adequacy_reasons: Vec<String>,
    pub backend: String,
    pub instance_steps: u64,
    pub elapsed_s: f64,
}

/// Predicts every (speed, yaw) of the grid with the full model.
pub fn predict(
    c: &CalibrationFolder,
    speeds_kmh: &[f64],
    yaws_deg: &[f64],
    backend: &Backend,
    progress: Option<ProgressFn>,
) -> Result<Prediction> {
    predict_with(c, ModelKind::Full, &Integration::default(), speeds_kmh, yaws_deg, 6, backend, progress)
}

/// [`predict`] with a model, integration settings and `rounds` of bisection
/// of each sample's critical speed (grid step / 2^rounds).
#[allow(clippy::too_many_arguments)]
pub fn predict_with(
    c: &CalibrationFolder,
    model: ModelKind,
    integ: &Integration,
    speeds_kmh: &[f64],
    yaws_deg: &[f64],
    rounds: usize,
    backend: &Backend,
    progress: Option<ProgressFn>,
) -> Result<Prediction> {
    let soils: Vec<(f64, &SoilFile)> = std::iter::once((0.0, &c.estimate)).chain(c.samples.iter().map(|(w, s)| (*w, s))).collect();
    let mut instances = vec![];
    for (_, soil) in &soils {
        for &yaw in yaws_deg {
            for &v in speeds_kmh {
                instances.push(Instance::new(soil, v / 3.6, yaw.to_radians()));
            }
        }
    }
    let t0 = std::time::Instant::now();
    let batch = Batch { model, vehicle: c.vehicle.clone(), integ: *integ, instances, trace: vec![] };
    let r = backend.soil_trips(&batch, progress)?;
    let (ns, ny) = (speeds_kmh.len(), yaws_deg.len());
    let at = |s: usize, iy: usize, iv: usize| &r.outcomes[(s * ny + iy) * ns + iv];
    // The critical speed of each soil at each yaw by the study's search
    // (src/study/search.rs): a ladder of SEARCH_RUNGS speeds over the grid
    // and the measured runs, as a study's ladder spans the study's speed
    // range, then bisection to the grid step / 2^rounds; a threshold beyond
    // the range counts as below or above the grid. A ladder with an
    // undecided or diverged run, or that is not monotone, gives no
    // threshold: that sample is counted apart, never as "no rollover".
    // (The ladder once reached from half the slowest to 1.5 times the
    // fastest speed: at yaw 20 deg the paper's vehicle rolls over from 28.8
    // to 46 km/h and no longer at 50, so every sample's ladder read
    // non-monotone and a threshold inside the grid asked for, 8-36 km/h,
    // went unreported.)
    let grid_mps: Vec<f64> = speeds_kmh.iter().map(|v| v / 3.6).collect();
    let run_speeds = c.runs.iter().map(|r| r.1);
    let lo = grid_mps.iter().copied().chain(run_speeds.clone()).fold(f64::INFINITY, f64::min).max(0.05);
    let hi = grid_mps.iter().copied().chain(run_speeds).fold(0.0, f64::max);
    // One speed asked for and no run elsewhere: a ladder around it.
    let (lo, hi) = if hi > lo * 1.01 { (lo, hi) } else { (0.5 * lo, 1.5 * hi) };
    let ladder: Vec<f64> = (0..SEARCH_RUNGS).map(|k| lo + (hi - lo) * k as f64 / (SEARCH_RUNGS - 1) as f64).collect();
    let step_mps = grid_mps.windows(2).map(|w| w[1] - w[0]).fold(ladder[1] - ladder[0], f64::min);
    let resolution = step_mps / 2f64.powi(rounds as i32);
    let mut instances = vec![];
    for (_, soil) in &soils {
        for &yaw in yaws_deg {
            instances.extend(ladder.iter().map(|&v| Instance::new(soil, v, yaw.to_radians())));
        }
    }
    let lb = Batch { model, vehicle: c.vehicle.clone(), integ: *integ, instances, trace: vec![] };
    let lr = backend.soil_trips(&lb, None)?;
    let nl = ladder.len();
    let mut states: Vec<Vec<CellState>> = (0..soils.len())
        .map(|s| {
            (0..ny)
                .map(|iy| {
                    let outs = &lr.outcomes[(s * ny + iy) * nl..(s * ny + iy + 1) * nl];
                    finish_if_resolved(classify_ladder(&ladder, outs), resolution)
                })
                .collect()
        })
        .collect();
    let mut steps = r.instance_steps + lr.instance_steps;
    loop {
        let pending: Vec<(usize, usize, f64)> = states
            .iter()
            .enumerate()
            .flat_map(|(s, row)| {
                row.iter().enumerate().filter_map(move |(iy, st)| match st {
                    CellState::Bisect { lo, hi, .. } => Some((s, iy, 0.5 * (lo + hi))),
                    _ => None,
                })
            })
            .collect();
        if pending.is_empty() {
            break;
        }
        let instances: Vec<Instance> =
            pending.iter().map(|&(s, iy, mid)| Instance::new(soils[s].1, mid, yaws_deg[iy].to_radians())).collect();
        let b = Batch { model, vehicle: c.vehicle.clone(), integ: *integ, instances, trace: vec![] };
        let rr = backend.soil_trips(&b, None)?;
        steps += rr.instance_steps;
        for (&(s, iy, _), o) in pending.iter().zip(&rr.outcomes) {
            states[s][iy] = bisect_step(&states[s][iy], o, resolution);
        }
    }
    // In km/h, the bisection's last bracket (lo, hi]: the critical speed
    // lies in it, and hi is the cell's v_crit; -inf rolls over at the lowest
    // grid speed, +inf not within the grid, NaN no threshold (undecided,
    // diverged or not monotone).
    let bracket = |x: f64| (x, x);
    let brackets: Vec<Vec<(f64, f64)>> = states
        .iter()
        .map(|row| {
            row.iter()
                .map(|st| match st {
                    CellState::Done(r) => match (r.status, r.v_crit_mps) {
                        (Status::Threshold, Some(hi)) => (r.v_below_mps.unwrap_or(hi) * 3.6, hi * 3.6),
                        (Status::RollsAtMin, _) => bracket(f64::NEG_INFINITY),
                        (Status::NoneInRange, _) => bracket(f64::INFINITY),
                        _ => bracket(f64::NAN),
                    },
                    _ => bracket(f64::NAN),
                })
                .collect()
        })
        .collect();
    let me = c.model_error.as_ref();
    let mut cells = vec![];
    let mut v_crit = vec![];
    for (iy, &yaw) in yaws_deg.iter().enumerate() {
        // The measured outcomes at this yaw bound the critical speed.
        let at_yaw = c.runs.iter().filter(|r| (r.2 - yaw).abs() < YAW_MATCH_DEG);
        let lower = at_yaw.clone().filter(|r| r.3 == Some(false)).map(|r| r.1 * 3.6).fold(f64::NEG_INFINITY, f64::max);
        let upper = at_yaw.filter(|r| r.3 == Some(true)).map(|r| r.1 * 3.6).fold(f64::INFINITY, f64::min);
        let atom = |s: usize, weight: f64| Atom { lo: brackets[s][iy].0, hi: brackets[s][iy].1, weight };
        let atoms: Vec<Atom> = if soils.len() > 1 {
            (1..soils.len()).map(|s| atom(s, soils[s].0)).filter(|a| !a.hi.is_nan()).collect()
        } else {
            [atom(0, 1.0)].into_iter().filter(|a| !a.hi.is_nan()).collect()
        };
        let no_threshold = if soils.len() > 1 { (1..soils.len()).filter(|&s| brackets[s][iy].1.is_nan()).count() } else { 0 };
        let posterior = Predictive { atoms: atoms.clone(), scale: 0.0, dof: 1.0, lower: f64::NEG_INFINITY, upper: f64::INFINITY };
        // The model error grows with the distance to the nearest measured yaw.
        let yaw_distance = c.runs.iter().map(|r| (r.2 - yaw).abs()).fold(f64::INFINITY, f64::min);
        let yaw_distance = if yaw_distance.is_finite() { yaw_distance } else { 0.0 };
        let predictive = Predictive {
            atoms: atoms.clone(),
            scale: me.map_or(0.0, |m| m.sd_at_mps(yaw_distance) * 3.6),
            dof: me.map_or(1.0, |m| m.dof.max(1) as f64),
            lower,
            upper,
        };
        let consistent = predictive.mass_within_outcomes() > 1e-9;
        for (iv, &v) in speeds_kmh.iter().enumerate() {
            let e = at(0, iy, iv);
            let (mut wr, mut wt, mut n, mut div, mut und) = (0.0, 0.0, 0, 0, 0);
            for (s, (w, _)) in soils.iter().enumerate().skip(1) {
                let o = at(s, iy, iv);
                if o.diverged {
                    div += 1;
                    continue;
                }
                if !o.decided() {
                    und += 1;
                    continue;
                }
                n += 1;
                wt += w;
                if o.rolled_over {
                    wr += w;
                }
            }
            let p_post =
                if soils.len() > 1 { (wt > 0.0).then(|| wr / wt) } else { e.decided().then_some(if e.rolled_over { 1.0 } else { 0.0 }) };
            let p = (!atoms.is_empty()).then(|| predictive.cdf(v)).filter(|p| p.is_finite());
            cells.push(Cell {
                speed_kmh: v,
                yaw_deg: yaw,
                rolled_over_at_estimate: e.decided().then_some(e.rolled_over),
                p_rollover: p,
                p_rollover_posterior: p_post,
                samples: n,
                diverged: div,
                undecided: und,
            });
        }
        let wsum: f64 = atoms.iter().map(|p| p.weight).sum::<f64>().max(1e-300);
        let share = |f: fn(f64) -> bool| atoms.iter().filter(|p| f(p.hi)).map(|p| p.weight).sum::<f64>() / wsum;
        let (below_grid, above_grid) = (share(|v| v == f64::NEG_INFINITY), share(|v| v == f64::INFINITY));
        let fin = |x: f64| x.is_finite().then_some(x);
        let q = |d: &Predictive, p: f64| if atoms.is_empty() { None } else { fin(d.quantile(p)) };
        let est = brackets[0][iy].1;
        v_crit.push(VCrit {
            yaw_deg: yaw,
            median_kmh: q(&predictive, 0.5),
            p05_kmh: q(&predictive, 0.05),
            p95_kmh: q(&predictive, 0.95),
            posterior_p05_kmh: q(&posterior, 0.05),
            posterior_median_kmh: q(&posterior, 0.5),
            posterior_p95_kmh: q(&posterior, 0.95),
            at_estimate_kmh: fin(est),
            model_error_sd_kmh: me.map(|m| m.sd_at_mps(yaw_distance) * 3.6),
            measured_bounds_kmh: [fin(lower), fin(upper)],
            outcomes_consistent: consistent,
            below_grid,
            above_grid,
            no_threshold,
        });
    }
    Ok(Prediction {
        cells,
        v_crit,
        model_error_sd_kmh: me.map(|m| m.vcrit_sd_mps * 3.6),
        model_error_dof: me.map(|m| m.dof),
        adequate: c.adequate,
        adequacy_reasons: c.adequacy_reasons.clone(),
        backend: r.backend,
        instance_steps: steps,
        elapsed_s: t0.elapsed().as_secs_f64(),
    })
}

/// predict.csv and predict.png (P(rollover) over speed x yaw, the measured runs marked).
pub fn write(dir: &Path, c: &CalibrationFolder, p: &Prediction, speeds_kmh: &[f64], yaws_deg: &[f64]) -> Result<()> {
    use crate::io::output::{with_atomic_path, write_atomic};
    use crate::study::heatmap::{Heatmap, MapCell};
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let mut csv = String::from("speed_kmh,yaw_deg,rolled_over_at_estimate,p_rollover,p_rollover_posterior,samples,diverged,undecided\n");
    for cell in &p.cells {
        let opt = |v: Option<f64>| v.map(|x| format!("{x}")).unwrap_or_default();
        csv += &format!(
            "{},{},{},{},{},{},{},{}\n",
            cell.speed_kmh,
            cell.yaw_deg,
            cell.rolled_over_at_estimate.map(|b| b.to_string()).unwrap_or_else(|| "undecided".into()),
            opt(cell.p_rollover),
            opt(cell.p_rollover_posterior),
            cell.samples,
            cell.diverged,
            cell.undecided
        );
    }
    write_atomic(&dir.join("predict.csv"), csv.as_bytes())?;
    let ns = speeds_kmh.len();
    let cells: Vec<Vec<MapCell>> = (0..yaws_deg.len())
        .map(|iy| (0..ns).map(|iv| p.cells[iy * ns + iv].p_rollover.map(MapCell::Value).unwrap_or(MapCell::Missing)).collect())
        .collect();
    // A run's position in cell coordinates, interpolated along each axis.
    let pos = |axis: &[f64], v: f64| -> Option<f64> {
        if axis.len() == 1 {
            return ((v - axis[0]).abs() < 1e-9).then_some(0.5);
        }
        let k = axis.windows(2).position(|w| (w[0]..=w[1]).contains(&v))?;
        Some(k as f64 + 0.5 + (v - axis[k]) / (axis[k + 1] - axis[k]))
    };
    let points = c
        .runs
        .iter()
        .filter_map(|(id, v, yaw, rolled)| Some((pos(speeds_kmh, v * 3.6)?, pos(yaws_deg, *yaw)?, rolled.unwrap_or(false), id.clone())))
        .collect();
    let hm = Heatmap {
        title: format!("P(rollover), calibrated to `{}`{}", c.series, if c.adequate { "" } else { " (MODEL NOT ADEQUATE)" }),
        x_label: "sled speed [km/h]",
        y_label: "yaw orientation [deg]",
        x_values: speeds_kmh.iter().map(|v| format!("{v}")).collect(),
        y_values: yaws_deg.iter().map(|v| format!("{v}")).collect(),
        cells,
        bar_label: "predictive P(rollover)".into(),
        range: (0.0, 1.0),
        diverging: true,
        legend: vec![
            "measured runs:".into(),
            "  filled: rolled over".into(),
            "  open: did not".into(),
            format!("{} posterior samples", c.samples.len()),
            match &c.model_error {
                Some(m) => format!("model error +-{:.2} km/h", m.vcrit_sd_mps * 3.6),
                None => "no model error known".into(),
            },
        ],
        points,
    };
    with_atomic_path(&dir.join("predict.png"), |path| hm.draw(path))?;
    Ok(())
}
