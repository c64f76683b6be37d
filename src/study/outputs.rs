//! Study outputs: `map.csv` (one row per cell and model), heatmap PNGs (per
//! model, and the simplified - full difference), `summary.md`, `shard.json`.
//! Every file is written atomically.

use super::heatmap::{Heatmap, MapCell};
use super::search::{Cell, CellResult, CellState, Checkpoint, Shard, Status};
use super::shard::{check_shard_set, ShardPart};
use super::spec::{AxisName, Study};
use crate::io::output::{with_atomic_path, write_atomic};
use crate::simulation::soil_trip::ModelKind;
use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// One row of map.csv.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct MapRow {
    pub model: ModelKind,
    pub cell: usize,
    pub c_s_npm: f64,
    pub d_s_nspm: f64,
    pub mu_sn: f64,
    pub yaw_deg: f64,
    pub status: Status,
    pub v_crit_mps: Option<f64>,
    pub v_crit_kmh: Option<f64>,
    pub v_below_mps: Option<f64>,
    pub phi_max_deg: Option<f64>,
    pub t_rollover_s: Option<f64>,
    pub peak_roll_rate_radps: Option<f64>,
    pub ladder: String,
}

impl MapRow {
    pub fn new(c: &Cell, r: &CellResult) -> Self {
        MapRow {
            model: c.model,
            cell: c.index,
            c_s_npm: c.c_s_npm,
            d_s_nspm: c.d_s_nspm,
            mu_sn: c.mu_sn,
            yaw_deg: c.yaw_deg,
            status: r.status,
            v_crit_mps: r.v_crit_mps,
            v_crit_kmh: r.v_crit_mps.map(|v| v * 3.6),
            v_below_mps: r.v_below_mps,
            phi_max_deg: r.at.map(|a| a.phi_max_deg),
            t_rollover_s: r.at.and_then(|a| a.t_rollover_s),
            peak_roll_rate_radps: r.at.map(|a| a.peak_roll_rate_radps),
            ladder: r.ladder.clone(),
        }
    }
    pub fn axis(&self, a: AxisName) -> f64 {
        match a {
            AxisName::CSNpm => self.c_s_npm,
            AxisName::DSNspm => self.d_s_nspm,
            AxisName::MuSn => self.mu_sn,
            AxisName::YawDeg => self.yaw_deg,
        }
    }
}

pub fn rows_of(cp: &Checkpoint) -> Vec<MapRow> {
    cp.cells
        .iter()
        .zip(&cp.states)
        .filter_map(|(c, s)| match s {
            CellState::Done(r) => Some(MapRow::new(c, r)),
            _ => None,
        })
        .collect()
}

pub fn write_map_csv(dir: &Path, rows: &[MapRow]) -> Result<()> {
    let mut rows = rows.to_vec();
    rows.sort_by_key(|r| r.cell);
    crate::io::output::write_csv(&dir.join("map.csv"), &rows)
}

pub fn read_map_csv(file: &Path) -> Result<Vec<MapRow>> {
    let mut r = csv::Reader::from_path(file).with_context(|| format!("reading {}", file.display()))?;
    let mut out = vec![];
    for (k, row) in r.deserialize().enumerate() {
        out.push(row.with_context(|| format!("{}: row {}", file.display(), k + 2))?);
    }
    Ok(out)
}

/// What a study or shard folder says about itself.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct ShardInfo {
    pub study: String,
    pub study_file: PathBuf,
    pub fingerprint: String,
    pub shard: Shard,
    pub cells: usize,
    pub complete: bool,
    pub compute_s: f64,
    pub instance_steps: u64,
    pub backend: String,
}

pub fn write_shard_info(dir: &Path, info: &ShardInfo) -> Result<()> {
    write_atomic(&dir.join("shard.json"), &serde_json::to_vec_pretty(info)?)
}

pub fn read_shard_info(dir: &Path) -> Result<ShardInfo> {
    let f = dir.join("shard.json");
    let bytes = std::fs::read(&f).with_context(|| format!("{}: not a study output folder (no shard.json)", dir.display()))?;
    serde_json::from_slice(&bytes).with_context(|| format!("{}: unreadable", f.display()))
}

fn fmt_value(a: AxisName, v: f64) -> String {
    match a {
        AxisName::MuSn if v < 0.01 => format!("{v:.4}"),
        AxisName::MuSn => format!("{v:.3}"),
        AxisName::YawDeg => format!("{v:.0}"),
        _ if v >= 1000.0 => format!("{:.0}", v),
        _ => format!("{v:.1}"),
    }
}

fn letter(s: Status) -> &'static str {
    match s {
        Status::Threshold => "v",
        Status::NoneInRange => "n",
        Status::RollsAtMin => "<",
        Status::NonMonotone => "~",
        Status::Undecided => "?",
        Status::Diverged => "x",
    }
}

fn short(s: Status) -> &'static str {
    match s {
        Status::Threshold => "",
        Status::NoneInRange => "none",
        Status::RollsAtMin => "<min",
        Status::NonMonotone => "n-m",
        Status::Undecided => "undec",
        Status::Diverged => "div",
    }
}

/// Writes the heatmaps; returns their file names.
pub fn write_heatmaps(dir: &Path, study: &Study, rows: &[MapRow]) -> Result<Vec<String>> {
    let (ax, ay) = (study.spec.plot.x, study.spec.plot.y);
    let others: Vec<AxisName> = AxisName::ALL.iter().copied().filter(|a| *a != ax && *a != ay).collect();
    let xs = &study.axes[ax.index()];
    let ys = &study.axes[ay.index()];
    let s = &study.spec.search;
    let mut files = vec![];
    let by_key: BTreeMap<(ModelKind, u64, u64, u64, u64), &MapRow> =
        rows.iter().map(|r| ((r.model, r.c_s_npm.to_bits(), r.d_s_nspm.to_bits(), r.mu_sn.to_bits(), r.yaw_deg.to_bits()), r)).collect();
    let lookup = |model: ModelKind, vals: [f64; 4]| {
        by_key.get(&(model, vals[0].to_bits(), vals[1].to_bits(), vals[2].to_bits(), vals[3].to_bits())).copied()
    };
    let combos: Vec<(f64, f64)> = {
        let (a, b) = (&study.axes[others[0].index()], &study.axes[others[1].index()]);
        a.iter().flat_map(|&u| b.iter().map(move |&w| (u, w))).collect()
    };
    let legend = || {
        vec![
            format!("search {:.1}-{:.1} m/s,", s.speed_min_mps, s.speed_max_mps),
            format!("resolution {} m/s", s.resolution_mps),
            String::new(),
            "none: no rollover in range".into(),
            "<min: rolls at the lowest speed".into(),
            "n-m: non-monotone in speed".into(),
            "undec: a run still moving at the cap".into(),
            "div: diverged (no number)".into(),
        ]
    };
    let vals = |x: f64, y: f64, (u, w): (f64, f64)| {
        let mut v = [0.0; 4];
        v[ax.index()] = x;
        v[ay.index()] = y;
        v[others[0].index()] = u;
        v[others[1].index()] = w;
        v
    };
    let tag =
        |(u, w): (f64, f64)| format!("{}, {}", others[0].describe(&fmt_value(others[0], u)), others[1].describe(&fmt_value(others[1], w)));
    let file_tag =
        |(u, w): (f64, f64)| format!("{}-{}_{}-{}", others[0].key(), fmt_value(others[0], u), others[1].key(), fmt_value(others[1], w));
    for &model in &study.spec.models {
        for &combo in &combos {
            let cells: Vec<Vec<MapCell>> = ys
                .iter()
                .map(|&y| {
                    xs.iter()
                        .map(|&x| match lookup(model, vals(x, y, combo)) {
                            Some(r) if r.status == Status::Threshold => MapCell::Value(r.v_crit_mps.unwrap()),
                            Some(r) => MapCell::Marked { label: short(r.status).into(), kind: r.status },
                            None => MapCell::Missing,
                        })
                        .collect()
                })
                .collect();
            let name = format!("vcrit_{}_{}.png", serde_json::to_value(model)?.as_str().unwrap(), file_tag(combo));
            let hm = Heatmap {
                title: format!("{}: critical sled speed, {}", serde_json::to_value(model)?.as_str().unwrap(), tag(combo)),
                x_label: ax.label(),
                y_label: ay.label(),
                x_values: xs.iter().map(|&v| fmt_value(ax, v)).collect(),
                y_values: ys.iter().map(|&v| fmt_value(ay, v)).collect(),
                cells,
                bar_label: "v_crit [m/s]".into(),
                range: (s.speed_min_mps, s.speed_max_mps),
                diverging: false,
                legend: legend(),
                points: vec![],
            };
            with_atomic_path(&dir.join(&name), |p| hm.draw(p))?;
            files.push(name);
        }
    }
    if study.spec.models.len() == 2 {
        for &combo in &combos {
            let mut max_abs: f64 = 0.1;
            let cells: Vec<Vec<MapCell>> = ys
                .iter()
                .map(|&y| {
                    xs.iter()
                        .map(|&x| {
                            let v = vals(x, y, combo);
                            match (lookup(ModelKind::Simplified, v), lookup(ModelKind::Full, v)) {
                                (Some(a), Some(b)) if a.status == Status::Threshold && b.status == Status::Threshold => {
                                    let d = a.v_crit_mps.unwrap() - b.v_crit_mps.unwrap();
                                    max_abs = max_abs.max(d.abs());
                                    MapCell::Value(d)
                                }
                                (Some(a), Some(b)) => {
                                    let label = if a.status == b.status {
                                        short(a.status).to_string()
                                    } else {
                                        format!("{}|{}", letter(a.status), letter(b.status))
                                    };
                                    let kind = if a.status == b.status { a.status } else { Status::Threshold };
                                    MapCell::Marked { label, kind }
                                }
                                _ => MapCell::Missing,
                            }
                        })
                        .collect()
                })
                .collect();
            let name = format!("diff_simplified_minus_full_{}.png", file_tag(combo));
            let hm = Heatmap {
                title: format!("simplified - full: difference of v_crit, {}", tag(combo)),
                x_label: ax.label(),
                y_label: ay.label(),
                x_values: xs.iter().map(|&v| fmt_value(ax, v)).collect(),
                y_values: ys.iter().map(|&v| fmt_value(ay, v)).collect(),
                cells,
                bar_label: "v_crit simplified - full [m/s]".into(),
                range: (-max_abs, max_abs),
                diverging: true,
                legend: vec![
                    format!("search {:.1}-{:.1} m/s,", s.speed_min_mps, s.speed_max_mps),
                    format!("resolution {} m/s", s.resolution_mps),
                    String::new(),
                    "a|b: statuses differ,".into(),
                    "  a simplified, b full:".into(),
                    "  v threshold, n none in range,".into(),
                    "  < rolls at min, ~ non-monotone,".into(),
                    "  x diverged".into(),
                    "none, <min, n-m, div: both".into(),
                ],
                points: vec![],
            };
            with_atomic_path(&dir.join(&name), |p| hm.draw(p))?;
            files.push(name);
        }
    }
    Ok(files)
}

/// A sample of threshold cells re-run on a second backend at v_crit (must
/// roll) and at v_below (must not).
#[derive(Clone, Debug, Serialize)]
pub struct SampleCheck {
    pub backend: String,
    pub checked: usize,
    pub agreed: usize,
    pub disagreements: Vec<String>,
}

#[allow(clippy::too_many_arguments)]
pub fn write_summary(
    dir: &Path,
    study: &Study,
    rows: &[MapRow],
    wall_s: f64,
    compute_s: f64,
    instance_steps: u64,
    backend: &str,
    images: &[String],
    check: Option<&SampleCheck>,
    shards: usize,
    run_ends: Option<&super::search::RunEnds>,
) -> Result<()> {
    use std::fmt::Write;
    let mut md = String::new();
    let sp = &study.spec;
    writeln!(md, "# Rollover-threshold map: {}\n", sp.name)?;
    if !sp.description.is_empty() {
        writeln!(md, "{}\n", sp.description)?;
    }
    writeln!(md, "## What was run\n")?;
    writeln!(md, "- study file: `{}` (fingerprint `{}`)", study.file.display(), study.fingerprint())?;
    writeln!(
        md,
        "- vehicle: `{}`; models: {}",
        study.vehicle.name,
        sp.models.iter().map(|m| format!("{m:?}").to_lowercase()).collect::<Vec<_>>().join(", ")
    )?;
    for a in AxisName::ALL {
        let v = &study.axes[a.index()];
        writeln!(md, "- {}: {} values, {} .. {}", a.label(), v.len(), fmt_value(a, v[0]), fmt_value(a, *v.last().unwrap()))?;
    }
    writeln!(
        md,
        "- search: ladder of {} speeds from {} to {} m/s, bisection to {} m/s; integration h = {} s, t_end = {} s, rollover at {} deg",
        sp.search.ladder_steps,
        sp.search.speed_min_mps,
        sp.search.speed_max_mps,
        sp.search.resolution_mps,
        study.integ.dt_s,
        study.integ.t_end_s,
        study.integ.phi_roll_deg
    )?;
    writeln!(md, "- backend: {backend}{}", if shards > 1 { format!(" ({shards} shards merged)") } else { String::new() })?;
    writeln!(
        md,
        "- time: {wall_s:.1} s wall for this command, {compute_s:.1} s of batch compute in all; {instance_steps} instance-steps, **{:.3e} instance-steps/s**\n",
        instance_steps as f64 / compute_s.max(1e-9)
    )?;
    if let Some(e) = run_ends {
        writeln!(
            md,
            "- runs: {} rolled over, {} settled, {} at rest, {} undecided (cut at the {} s cap still moving), {} diverged; {} decided runs needed more than 1.5 s, the longest {:.2} s\n",
            e.rolled_over, e.settled, e.at_rest, e.undecided, study.integ.t_end_s, e.diverged, e.decided_after_1_5_s, e.longest_decided_s
        )?;
    }
    writeln!(md, "## Cells by status\n")?;
    writeln!(md, "| model | threshold | none_in_range | rolls_at_min | non_monotone | undecided | diverged | v_crit min .. max [m/s] |")?;
    writeln!(md, "| --- | --- | --- | --- | --- | --- | --- | --- |")?;
    for &m in &sp.models {
        let mr: Vec<&MapRow> = rows.iter().filter(|r| r.model == m).collect();
        let count = |s: Status| mr.iter().filter(|r| r.status == s).count();
        let v: Vec<f64> = mr.iter().filter_map(|r| r.v_crit_mps).collect();
        let range = if v.is_empty() {
            "-".into()
        } else {
            format!("{:.2} .. {:.2}", v.iter().cloned().fold(f64::INFINITY, f64::min), v.iter().cloned().fold(0.0, f64::max))
        };
        writeln!(
            md,
            "| {} | {} | {} | {} | {} | {} | {} | {range} |",
            format!("{m:?}").to_lowercase(),
            count(Status::Threshold),
            count(Status::NoneInRange),
            count(Status::RollsAtMin),
            count(Status::NonMonotone),
            count(Status::Undecided),
            count(Status::Diverged)
        )?;
    }
    if sp.models.len() == 2 {
        writeln!(md, "\n## Where the two models disagree most\n")?;
        let mut pairs: Vec<(f64, String)> = vec![];
        let full: BTreeMap<usize, &MapRow> =
            rows.iter().filter(|r| r.model == ModelKind::Full).map(|r| (r.cell % study.cells_per_model(), r)).collect();
        for a in rows.iter().filter(|r| r.model == ModelKind::Simplified) {
            if let Some(b) = full.get(&(a.cell % study.cells_per_model())) {
                let desc = format!(
                    "c_S {} N/m, d_S {} N s/m, mu_SN {}, yaw {} deg",
                    a.c_s_npm,
                    a.d_s_nspm,
                    fmt_value(AxisName::MuSn, a.mu_sn),
                    a.yaw_deg
                );
                match (a.v_crit_mps, b.v_crit_mps) {
                    (Some(x), Some(y)) => pairs.push(((x - y).abs(), format!("{desc}: simplified {x:.2} m/s, full {y:.2} m/s"))),
                    _ if a.status != b.status => {
                        pairs.push((f64::INFINITY, format!("{desc}: simplified {}, full {}", a.status.name(), b.status.name())))
                    }
                    _ => {}
                }
            }
        }
        let mismatched = pairs.iter().filter(|p| p.0.is_infinite()).count();
        let cells = rows.iter().filter(|r| r.model == ModelKind::Simplified).count();
        let mut diffs: Vec<f64> = pairs.iter().map(|p| p.0).filter(|d| d.is_finite()).collect();
        diffs.sort_by(|a, b| a.partial_cmp(b).unwrap());
        let median = diffs.get(diffs.len() / 2).map_or("-".to_string(), |d| format!("{d:.2} m/s"));
        writeln!(
            md,
            "**Simplified against full**: the cell status agrees in {} of {cells} cells ({:.1} %); where both have a threshold ({} cells) the median |v_crit difference| is {median}.\n",
            cells - mismatched,
            100.0 * (cells - mismatched) as f64 / cells.max(1) as f64,
            diffs.len()
        )?;
        writeln!(md, "{mismatched} cells differ in status between the models.\n")?;
        pairs.sort_by(|a, b| b.0.partial_cmp(&a.0).unwrap());
        for (d, line) in pairs.iter().take(8) {
            writeln!(md, "- {line}{}", if d.is_finite() { format!(" (difference {d:.2} m/s)") } else { String::new() })?;
        }
    }
    if let Some(c) = check {
        writeln!(md, "\n## Cross-check of a sample of cells\n")?;
        writeln!(
            md,
            "{} threshold cells re-run on {} at v_crit (must roll over) and at the highest non-rolling speed below it (must not): {} of {} agree.",
            c.checked, c.backend, c.agreed, c.checked
        )?;
        for d in &c.disagreements {
            writeln!(md, "- disagreement (a finding, not noise): {d}")?;
        }
    }
    writeln!(md, "\n## Maps\n")?;
    for f in images {
        writeln!(md, "![{f}]({f})\n")?;
    }
    write_atomic(&dir.join("summary.md"), md.as_bytes())
}

/// Merges shard folders: checks they are all of one study and that every shard
/// is there exactly once and complete. Returns their infos and all rows.
pub fn collect_shards(dirs: &[PathBuf]) -> Result<(Vec<ShardInfo>, Vec<MapRow>)> {
    let mut infos = vec![];
    for d in dirs {
        infos.push(read_shard_info(d)?);
    }
    let parts: Vec<ShardPart> = dirs
        .iter()
        .zip(&infos)
        .map(|(d, i)| ShardPart {
            dir: d.clone(),
            study: i.study.clone(),
            fingerprint: i.fingerprint.clone(),
            shard: i.shard,
            complete: i.complete,
            progress: String::new(),
        })
        .collect();
    check_shard_set(&parts)?;
    let mut rows = vec![];
    for (d, info) in dirs.iter().zip(&infos) {
        let r = read_map_csv(&d.join("map.csv"))?;
        if r.len() != info.cells {
            bail!("{}: map.csv has {} rows, shard.json says {} cells", d.display(), r.len(), info.cells);
        }
        rows.extend(r);
    }
    Ok((infos, rows))
}
