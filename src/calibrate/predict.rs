//! From a calibration to predictions at conditions it has not seen: the
//! rollover outcome at the point estimate and P(rollover) over the posterior,
//! for every (sled speed, yaw) of a grid, and per yaw the critical speed's
//! median and 5 % / 95 % quantiles. One batch: (estimate + posterior samples)
//! x conditions, on any backend.

use crate::engine::{Backend, Batch, Instance, ProgressFn};
use crate::io::{SoilFile, VehicleFile};
use crate::simulation::soil_trip::{Integration, ModelKind};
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
}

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
    /// Over the posterior samples that decided their outcome (the estimate alone without a posterior).
    pub p_rollover: Option<f64>,
    pub samples: usize,
    pub diverged: usize,
    /// Samples cut at the cap still moving (neither outcome; left out of P).
    pub undecided: usize,
}

/// The critical speed at one yaw over the posterior: for each sample the
/// lowest grid speed at which it rolls over, refined by bisection towards the
/// grid speed below; None where a quantile lies above the grid.
#[derive(Clone, Debug, Serialize)]
pub struct VCrit {
    pub yaw_deg: f64,
    pub median_kmh: Option<f64>,
    pub p05_kmh: Option<f64>,
    pub p95_kmh: Option<f64>,
    pub at_estimate_kmh: Option<f64>,
    /// Shares of the samples that roll over already at the lowest grid speed
    /// and that do not roll over within the grid (a quantile there is null).
    pub below_grid: f64,
    pub above_grid: f64,
}

#[derive(Clone, Debug, Serialize)]
pub struct Prediction {
    pub cells: Vec<Cell>,
    pub v_crit: Vec<VCrit>,
    pub adequate: bool,
    pub adequacy_reasons: Vec<String>,
    pub backend: String,
    pub instance_steps: u64,
    pub elapsed_s: f64,
}

fn weighted_quantile(mut v: Vec<(f64, f64)>, q: f64) -> Option<f64> {
    v.sort_by(|a, b| a.0.partial_cmp(&b.0).unwrap_or(std::cmp::Ordering::Equal));
    let total: f64 = v.iter().map(|p| p.1).sum();
    let mut acc = 0.0;
    for (x, w) in v {
        acc += w / total.max(1e-300);
        if acc >= q - 1e-12 {
            return x.is_finite().then_some(x);
        }
    }
    None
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
    let mut cells = vec![];
    let mut v_crit = vec![];
    for (iy, &yaw) in yaws_deg.iter().enumerate() {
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
            let p =
                if soils.len() > 1 { (wt > 0.0).then(|| wr / wt) } else { e.decided().then_some(if e.rolled_over { 1.0 } else { 0.0 }) };
            cells.push(Cell {
                speed_kmh: v,
                yaw_deg: yaw,
                rolled_over_at_estimate: e.decided().then_some(e.rolled_over),
                p_rollover: p,
                samples: n,
                diverged: div,
                undecided: und,
            });
        }
    }
    // The critical speed of each soil at each yaw: the lowest grid speed that
    // rolls over, refined by bisection between it and the grid speed below
    // (all soils and yaws in one batch per round), to 1/64 of the grid step.
    let first = |s: usize, iy: usize| (0..ns).find(|&iv| at(s, iy, iv).rolled_over && !at(s, iy, iv).diverged);
    let mut brackets: Vec<(usize, usize, f64, f64)> = vec![]; // (soil, yaw, lo (no roll), hi (roll))
    let mut vc = vec![vec![f64::INFINITY; ny]; soils.len()];
    for (s, row) in vc.iter_mut().enumerate() {
        for (iy, v) in row.iter_mut().enumerate() {
            match first(s, iy) {
                Some(0) => *v = f64::NEG_INFINITY, // rolls over already at the lowest speed

                Some(k) => brackets.push((s, iy, speeds_kmh[k - 1], speeds_kmh[k])),
                None => {}
            }
        }
    }
    let mut steps = r.instance_steps;
    for _ in 0..if ns > 1 { rounds } else { 0 } {
        let instances: Vec<Instance> =
            brackets.iter().map(|&(s, iy, lo, hi)| Instance::new(soils[s].1, 0.5 * (lo + hi) / 3.6, yaws_deg[iy].to_radians())).collect();
        if instances.is_empty() {
            break;
        }
        let b = Batch { model, vehicle: c.vehicle.clone(), integ: *integ, instances, trace: vec![] };
        let rr = backend.soil_trips(&b, None)?;
        steps += rr.instance_steps;
        for (br, o) in brackets.iter_mut().zip(&rr.outcomes) {
            let mid = 0.5 * (br.2 + br.3);
            if o.rolled_over && !o.diverged {
                br.3 = mid;
            } else {
                br.2 = mid;
            }
        }
    }
    for &(s, iy, _, hi) in &brackets {
        vc[s][iy] = hi;
    }
    for (iy, &yaw) in yaws_deg.iter().enumerate() {
        let per_sample: Vec<(f64, f64)> =
            if soils.len() > 1 { (1..soils.len()).map(|s| (vc[s][iy], soils[s].0)).collect() } else { vec![(vc[0][iy], 1.0)] };
        let est = vc[0][iy];
        let wsum: f64 = per_sample.iter().map(|p| p.1).sum::<f64>().max(1e-300);
        let share = |f: fn(f64) -> bool| per_sample.iter().filter(|p| f(p.0)).map(|p| p.1).sum::<f64>() / wsum;
        let (below_grid, above_grid) = (share(|v| v == f64::NEG_INFINITY), share(|v| v == f64::INFINITY));
        v_crit.push(VCrit {
            yaw_deg: yaw,
            median_kmh: weighted_quantile(per_sample.clone(), 0.5),
            p05_kmh: weighted_quantile(per_sample.clone(), 0.05),
            p95_kmh: weighted_quantile(per_sample, 0.95),
            at_estimate_kmh: est.is_finite().then_some(est),
            below_grid,
            above_grid,
        });
    }
    Ok(Prediction {
        cells,
        v_crit,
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
    let mut csv = String::from("speed_kmh,yaw_deg,rolled_over_at_estimate,p_rollover,samples,diverged,undecided\n");
    for cell in &p.cells {
        let opt = |v: Option<f64>| v.map(|x| format!("{x}")).unwrap_or_default();
        csv += &format!(
            "{},{},{},{},{},{},{}\n",
            cell.speed_kmh,
            cell.yaw_deg,
            cell.rolled_over_at_estimate.map(|b| b.to_string()).unwrap_or_else(|| "undecided".into()),
            opt(cell.p_rollover),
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
        bar_label: "P(rollover) over the posterior".into(),
        range: (0.0, 1.0),
        diverging: true,
        legend: vec![
            "measured runs:".into(),
            "  filled: rolled over".into(),
            "  open: did not".into(),
            format!("{} posterior samples", c.samples.len()),
        ],
        points,
    };
    with_atomic_path(&dir.join("predict.png"), |path| hm.draw(path))?;
    Ok(())
}
