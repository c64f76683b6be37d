//! A study over a calibration's posterior (`posterior = "CALIBRATION_OUT"` in
//! a study file): for each model and yaw of the study, P(rollover) at every
//! speed of the study's ladder and the critical speed's median and 5 % / 95 %
//! quantiles (each sample's threshold bisected to the study's resolution).

use super::predict::{self, Prediction};
use crate::engine::{Backend, ProgressFn};
use crate::io::output::{with_atomic_path, write_atomic};
use crate::study::heatmap::{Heatmap, MapCell};
use crate::study::spec::Study;
use anyhow::{Context, Result};
use serde::Serialize;
use std::path::{Path, PathBuf};

#[derive(Clone, Debug, Serialize)]
pub struct PosteriorStudyReport {
    pub out: PathBuf,
    pub cells: usize,
    pub samples: usize,
    pub adequate: bool,
    pub images: Vec<String>,
    pub wall_s: f64,
    pub instance_steps: u64,
    pub backend: String,
}

/// Runs the study and writes posterior_map.csv, vcrit.csv, summary.md and per
/// model a P(rollover) and a critical-speed heatmap into `dir`.
pub fn run(study: &Study, backend: &Backend, dir: &Path, max_samples: usize, progress: Option<ProgressFn>) -> Result<PosteriorStudyReport> {
    let t0 = std::time::Instant::now();
    let cal_dir = study.posterior_dir().context("not a posterior study")?;
    let c = predict::load(&cal_dir, max_samples).with_context(|| format!("{}: posterior", study.file.display()))?;
    anyhow::ensure!(
        c.vehicle.name == study.vehicle.name,
        "{}: the study's vehicle `{}` is not the calibration's `{}`",
        study.file.display(),
        study.vehicle.name,
        c.vehicle.name
    );
    let c = predict::CalibrationFolder { vehicle: study.vehicle.clone(), ..c };
    let s = &study.spec.search;
    let ladder = study.ladder();
    let speeds_kmh: Vec<f64> = ladder.iter().map(|v| v * 3.6).collect();
    let yaws = &study.axes[3];
    let step = ladder.get(1).map_or(s.speed_max_mps - s.speed_min_mps, |v| v - ladder[0]);
    let rounds = (step / s.resolution_mps).log2().ceil().max(0.0) as usize;
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let mut map = String::from("model,yaw_deg,speed_mps,p_rollover,rolled_over_at_estimate,samples,diverged,undecided\n");
    let mut vc =
        String::from("model,yaw_deg,v_crit_median_mps,v_crit_p05_mps,v_crit_p95_mps,v_crit_at_estimate_mps,below_grid,above_grid,posterior_p05_mps,posterior_p95_mps,model_error_sd_mps,no_threshold\n");
    let mut images = vec![];
    let mut steps = 0;
    let mut results: Vec<(&'static str, Prediction)> = vec![];
    let opt = |v: Option<f64>| v.map(|x| format!("{}", x / 3.6)).unwrap_or_default();
    for &model in &study.spec.models {
        let p = predict::predict_with(&c, model, &study.integ, &speeds_kmh, yaws, rounds, backend, progress)?;
        steps += p.instance_steps;
        for cell in &p.cells {
            map += &format!(
                "{},{},{},{},{},{},{},{}\n",
                model.name(),
                cell.yaw_deg,
                cell.speed_kmh / 3.6,
                cell.p_rollover.map(|x| x.to_string()).unwrap_or_default(),
                cell.rolled_over_at_estimate.map(|b| b.to_string()).unwrap_or_else(|| "undecided".into()),
                cell.samples,
                cell.diverged,
                cell.undecided
            );
        }
        for v in &p.v_crit {
            vc += &format!(
                "{},{},{},{},{},{},{},{},{},{},{},{}\n",
                model.name(),
                v.yaw_deg,
                opt(v.median_kmh),
                opt(v.p05_kmh),
                opt(v.p95_kmh),
                opt(v.at_estimate_kmh),
                v.below_grid,
                v.above_grid,
                opt(v.posterior_p05_kmh),
                opt(v.posterior_p95_kmh),
                opt(v.model_error_sd_kmh),
                v.no_threshold
            );
        }
        let ns = speeds_kmh.len();
        let warn = if c.adequate { "" } else { " (MODEL NOT ADEQUATE)" };
        let p_map = Heatmap {
            title: format!("{}: P(rollover), {} model, posterior of `{}`{warn}", study.spec.name, model.name(), c.series),
            x_label: "sled speed [m/s]",
            y_label: "yaw orientation [deg]",
            x_values: ladder.iter().map(|v| format!("{v:.2}")).collect(),
            y_values: yaws.iter().map(|v| format!("{v}")).collect(),
            cells: (0..yaws.len())
                .map(|iy| (0..ns).map(|iv| p.cells[iy * ns + iv].p_rollover.map(MapCell::Value).unwrap_or(MapCell::Missing)).collect())
                .collect(),
            bar_label: "predictive P(rollover)".into(),
            range: (0.0, 1.0),
            diverging: true,
            legend: vec![format!("{} posterior samples", c.samples.len())],
            points: vec![],
        };
        let name = format!("p_rollover_{}.png", model.name());
        with_atomic_path(&dir.join(&name), |path| p_map.draw(path))?;
        images.push(name);
        let vals: Vec<f64> = p.v_crit.iter().flat_map(|v| [v.p05_kmh, v.median_kmh, v.p95_kmh]).flatten().map(|x| x / 3.6).collect();
        let (lo, hi) = vals.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |a, &v| (a.0.min(v), a.1.max(v)));
        let v_map = Heatmap {
            title: format!("{}: critical sled speed, {} model, posterior of `{}`{warn}", study.spec.name, model.name(), c.series),
            x_label: "quantile over the posterior",
            y_label: "yaw orientation [deg]",
            x_values: vec!["5 %".into(), "median".into(), "95 %".into()],
            y_values: yaws.iter().map(|v| format!("{v}")).collect(),
            cells: p
                .v_crit
                .iter()
                .map(|v| {
                    [v.p05_kmh, v.median_kmh, v.p95_kmh]
                        .iter()
                        .map(|q| q.map(|x| MapCell::Value(x / 3.6)).unwrap_or(MapCell::Missing))
                        .collect()
                })
                .collect(),
            bar_label: "v_crit [m/s]".into(),
            range: if lo.is_finite() { (lo, hi) } else { (0.0, 1.0) },
            diverging: false,
            legend: vec!["blank: outside the".into(), format!("  search range {:.1}-{:.1} m/s", s.speed_min_mps, s.speed_max_mps)],
            points: vec![],
        };
        let name = format!("vcrit_{}.png", model.name());
        with_atomic_path(&dir.join(&name), |path| v_map.draw(path))?;
        images.push(name);
        results.push((model.name(), p));
    }
    write_atomic(&dir.join("posterior_map.csv"), map.as_bytes())?;
    write_atomic(&dir.join("vcrit.csv"), vc.as_bytes())?;
    let mut md = format!(
        "# {}: over the posterior of `{}`\n\n{} posterior samples from {}; speeds {:.2}-{:.2} m/s ({} ladder steps, each sample's critical speed bisected to {} m/s).\n\n",
        study.spec.name,
        c.series,
        c.samples.len(),
        cal_dir.display(),
        s.speed_min_mps,
        s.speed_max_mps,
        ladder.len(),
        s.resolution_mps
    );
    if !c.adequate {
        md += "**Warning: the calibration says its model is not adequate for its series:**\n\n";
        for r in &c.adequacy_reasons {
            md += &format!("- {r}\n");
        }
        md += "\n";
    }
    match &c.model_error {
        Some(m) => {
            md += &format!(
                "Critical speeds carry the calibration's model error: +-{:.3} m/s at a measured yaw ({} degrees of freedom), growing away from the measured yaws (docs/calibration.md \"Predictive uncertainty\"). The intervals below are predictive (the posterior widened by it, bounded by the measured outcomes); vcrit.csv has the posterior's alone beside them.\n\n",
                m.vcrit_sd_mps, m.dof
            );
        }
        None => md += "The calibration carries no model error (made by an older rollmap): the intervals are the posterior's alone.\n\n",
    }
    md += "| model | yaw [deg] | v_crit median [m/s] | 5 % | 95 % | at the estimate | model error [m/s] |\n| --- | --- | --- | --- | --- | --- | --- |\n";
    let f = |v: Option<f64>| v.map(|x| format!("{:.3}", x / 3.6)).unwrap_or_else(|| "outside".into());
    for (m, p) in &results {
        for v in &p.v_crit {
            md += &format!(
                "| {m} | {} | {} | {} | {} | {} | {} |\n",
                v.yaw_deg,
                f(v.median_kmh),
                f(v.p05_kmh),
                f(v.p95_kmh),
                f(v.at_estimate_kmh),
                f(v.model_error_sd_kmh)
            );
        }
    }
    for i in &images {
        md += &format!("\n![{i}]({i})\n");
    }
    write_atomic(&dir.join("summary.md"), md.as_bytes())?;
    Ok(PosteriorStudyReport {
        out: dir.to_path_buf(),
        cells: yaws.len() * study.spec.models.len(),
        samples: c.samples.len(),
        adequate: c.adequate,
        images,
        wall_s: t0.elapsed().as_secs_f64(),
        instance_steps: steps,
        backend: backend.name(),
    })
}
