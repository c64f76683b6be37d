//! Sensing-study outputs: events.csv (one row per instance), summary.md,
//! report.json, roc.png, margin.png and detector-NAME.toml per tuned
//! detector (with the map it reads copied beside it). Written atomically.

use super::detector::DetectorKind;
use super::evaluate::{evaluate, label_counts, lead, DetectorReport, Event, LabelCounts, Lead};
use super::map_lookup::Lookup;
use super::plots;
use super::run::SensingCheckpoint;
use super::spec::SensingStudy;
use crate::io::output::write_atomic;
use anyhow::Result;
use serde::Serialize;
use std::fmt::Write as _;
use std::path::Path;

/// What the outputs say, for the CLI and tests.
#[derive(Clone, Debug, Serialize)]
pub struct SensingSummary {
    pub study: String,
    pub instances: usize,
    pub labels: LabelCounts,
    pub instance_steps: u64,
    pub elapsed_s: f64,
    pub backend: String,
    pub detectors: Vec<DetectorReport>,
    pub lead: Option<Lead>,
}

/// Each detector's setting columns in the events' fire times, with their swept values.
pub fn columns(study: &SensingStudy) -> Vec<Vec<(usize, f64)>> {
    let mut cols = vec![vec![]; study.detectors.len()];
    for (c, (slot, v, _)) in study.settings().into_iter().enumerate() {
        cols[slot].push((c, v));
    }
    cols
}

fn opt(v: Option<f64>) -> String {
    v.map(|x| format!("{x}")).unwrap_or_default()
}

/// events.csv: the conditions, the label and the fire time per detector and setting.
pub fn write_events(dir: &Path, study: &SensingStudy, events: &[Event]) -> Result<()> {
    let mut w = csv::Writer::from_writer(vec![]);
    let mut header: Vec<String> = [
        "index",
        "maneuver",
        "c_s_npm",
        "d_s_nspm",
        "mu_sn",
        "speed_mps",
        "yaw_deg",
        "steer_deg",
        "gyro_bias_radps",
        "bias_hat_radps",
        "v_y_hat_mps",
        "yaw_hat_deg",
        "label",
        "t_end_s",
        "t_rollover_s",
        "t_deadline_s",
        "phi_max_deg",
    ]
    .map(String::from)
    .to_vec();
    for (slot, d) in study.detectors.iter().enumerate() {
        for (k, _) in columns(study)[slot].iter().enumerate() {
            header.push(format!("fire_s_{}_{k}", d.name()));
        }
    }
    w.write_record(&header)?;
    for e in events {
        let c = &e.condition;
        let mut rec = vec![
            c.index.to_string(),
            c.maneuver.clone(),
            opt(c.c_s_npm),
            opt(c.d_s_nspm),
            opt(c.mu_sn),
            format!("{}", c.speed_mps),
            opt(c.yaw_deg),
            opt(c.steer_deg),
            format!("{:.6}", c.gyro_bias_radps),
            format!("{:.6}", c.bias_hat_radps),
            format!("{:.4}", c.v_y_hat_mps),
            format!("{:.3}", c.yaw_hat_deg),
            serde_json::to_value(e.label)?.as_str().unwrap_or_default().to_string(),
            format!("{:.4}", e.t_end_s),
            e.t_rollover_s.map(|t| format!("{t:.4}")).unwrap_or_default(),
            e.t_deadline_s.map(|t| format!("{t:.4}")).unwrap_or_default(),
            format!("{:.2}", e.phi_max_deg),
        ];
        rec.extend(e.fire_s.iter().map(|f| f.map(|t| format!("{t:.4}")).unwrap_or_default()));
        w.write_record(&rec)?;
    }
    write_atomic(&dir.join("events.csv"), &w.into_inner()?)
}

fn ms(v: Option<f64>) -> String {
    v.map(|x| format!("{:.0}", x * 1000.0)).unwrap_or("-".into())
}

/// Evaluates the events and writes every output of a whole study.
pub fn write_outputs(dir: &Path, study: &SensingStudy, cp: &SensingCheckpoint) -> Result<SensingSummary> {
    let events = &cp.events;
    write_events(dir, study, events)?;
    let reports = evaluate(events, &study.detectors, &columns(study));
    let cols = columns(study);
    let find = |k: DetectorKind| study.detectors.iter().position(|d| d.spec.kind == k);
    let lead = match (find(DetectorKind::MapPrecrash), find(DetectorKind::PhasePlane)) {
        (Some(m), Some(p)) => Some(lead(
            events,
            (study.detectors[m].name(), cols[m][reports[m].tuned].0),
            (study.detectors[p].name(), cols[p][reports[p].tuned].0),
        )),
        _ => None,
    };
    let summary = SensingSummary {
        study: study.spec.name.clone(),
        instances: events.len(),
        labels: label_counts(events),
        instance_steps: cp.instance_steps,
        elapsed_s: cp.elapsed_s,
        backend: cp.backend.clone(),
        detectors: reports.clone(),
        lead: lead.clone(),
    };
    // Tuned detectors, loadable back; a map-based one gets its map beside it.
    for (d, r) in study.detectors.iter().zip(&reports) {
        let s = &r.settings[r.tuned];
        let map_ref = match &d.map {
            Some(m) => {
                let name = format!("{}-map.csv", d.name());
                write_atomic(&dir.join(&name), &std::fs::read(&m.file)?)?;
                Some(name)
            }
            None => None,
        };
        let tuned = d.tuned(s.value, map_ref);
        let text = format!(
            "# Tuned by `rollmap sensing {}` ({}): {} of {} rollovers in time ({:.1} %), {} of {} misuse runs fired on ({:.1} %){}; margin median {} ms, 5th percentile {} ms.\n{}",
            study.file.display(),
            s.setting,
            s.in_time,
            s.rollovers,
            100.0 * s.detection_rate(),
            s.misuse_fires,
            s.misuse_runs,
            100.0 * s.misuse_rate(),
            if r.clean { "" } else { " (NO setting of the sweep was free of misuse fires: the fewest is shown)" },
            ms(s.margin_quantile_s(0.5)),
            ms(s.margin_quantile_s(0.05)),
            toml::to_string(&tuned)?
        );
        write_atomic(&dir.join(format!("detector-{}.toml", d.name())), text.as_bytes())?;
    }
    plots::roc(&dir.join("roc.png"), &format!("{}: in-time detection vs misuse fires over each sweep", study.spec.name), &reports)?;
    plots::margins(&dir.join("margin.png"), &format!("{}: time margins of the tuned settings", study.spec.name), &reports)?;
    write_atomic(&dir.join("summary.md"), summary_md(study, &summary, events).as_bytes())?;
    write_atomic(&dir.join("report.json"), serde_json::to_string_pretty(&summary)?.as_bytes())?;
    Ok(summary)
}

fn summary_md(study: &SensingStudy, s: &SensingSummary, events: &[Event]) -> String {
    let mut o = String::new();
    let l = &s.labels;
    let _ = writeln!(o, "# Sensing study `{}`\n\n{}\n", s.study, study.spec.description);
    let _ = writeln!(
        o,
        "{} instances: {} rollovers, {} misuse runs ({} soil trips that did not roll over, {} road maneuvers), {} undecided and {} diverged (in neither rate). Deadline: |roll| reaches {} deg. Unit: IMU at {:.0} Hz, gyro noise {} rad/s, bias within +-{} rad/s known to +-{} rad/s, range +-{} rad/s; observer errors {} m/s, {} deg (1 sigma). Backend {}: {:.3e} instance-steps in {:.1} s ({:.3e} instance-steps/s).\n",
        s.instances,
        l.rollovers,
        l.misuse_soil_trips + l.misuse_road,
        l.misuse_soil_trips,
        l.misuse_road,
        l.undecided,
        l.diverged,
        study.unit.deadline_roll_deg,
        study.spec.unit.sample_rate_hz,
        study.spec.unit.gyro_noise_radps,
        study.spec.unit.gyro_bias_radps,
        study.spec.unit.bias_estimate_error_radps,
        study.spec.unit.gyro_range_radps,
        study.spec.unit.v_y_error_mps,
        study.spec.unit.yaw_error_deg,
        s.backend,
        s.instance_steps as f64,
        s.elapsed_s,
        s.instance_steps as f64 / s.elapsed_s.max(1e-9)
    );
    let _ = writeln!(o, "## Tuned settings (no misuse fire, most in-time detections)\n");
    let _ = writeln!(o, "| detector | setting | in time | detection rate | late | missed | misuse fires | misuse rate | margin median [ms] | margin 5 % [ms] |");
    let _ = writeln!(o, "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |");
    for r in &s.detectors {
        let t = &r.settings[r.tuned];
        let _ = writeln!(
            o,
            "| {}{} | {} | {} / {} | {:.1} % | {} | {} | {} / {} | {:.1} % | {} | {} |",
            r.name,
            if r.clean { "" } else { " (none clean)" },
            t.setting,
            t.in_time,
            t.rollovers,
            100.0 * t.detection_rate(),
            t.late,
            t.missed,
            t.misuse_fires,
            t.misuse_runs,
            100.0 * t.misuse_rate(),
            ms(t.margin_quantile_s(0.5)),
            ms(t.margin_quantile_s(0.05))
        );
    }
    if let Some(ld) = &s.lead {
        let med_fire = {
            let mut v: Vec<f64> = ld.leads_s.clone();
            v.sort_by(f64::total_cmp);
            v
        };
        let _ = writeln!(
            o,
            "\n## Lead of `{}` over `{}` (tuned settings)\n\nOn the {} rollovers both detect in time, `{}` fires a median {} ms earlier (5th-95th percentile {} to {} ms), a median {:.0} % of the phase-plane fire time earlier (lead = (t_B - t_A) / t_B). In time by `{}` only: {}; by `{}` only: {}.",
            ld.early,
            ld.late,
            ld.both,
            ld.early,
            ms(super::evaluate::quantile(&med_fire, 0.5)),
            ms(super::evaluate::quantile(&med_fire, 0.05)),
            ms(super::evaluate::quantile(&med_fire, 0.95)),
            100.0 * super::evaluate::quantile(&ld.shares, 0.5).unwrap_or(f64::NAN),
            ld.early,
            ld.early_only,
            ld.late,
            ld.late_only
        );
    }
    for (slot, d) in study.detectors.iter().enumerate() {
        if let Some(m) = &d.map {
            let members = super::ensemble::ensemble(study);
            let (mut th, mut always, mut never) = (0, 0, 0);
            for mb in members.iter().filter(|mb| mb.condition.maneuver == "soil_trip") {
                match mb.lookups[slot] {
                    Some(Lookup::Threshold(_)) => th += 1,
                    Some(Lookup::AlwaysArms) => always += 1,
                    _ => never += 1,
                }
            }
            let _ = writeln!(
                o,
                "\nMap of `{}`: {} ({} model, soil class c_S {} N/m, d_S {} N s/m, mu_SN {}). At the observed yaw of the soil trips it had a threshold for {th}, always armed (rolls at the lowest speed) for {always} and never armed (no threshold, or the yaw beyond the map) for {never}.",
                d.name(),
                m.file.display(),
                m.model.name(),
                m.soil.c_s_npm,
                m.soil.d_s_nspm,
                m.soil.mu_sn
            );
        }
    }
    let _ = writeln!(o, "\n## Every setting\n");
    for r in &s.detectors {
        let _ = writeln!(
            o,
            "### {}\n\n| setting | in time | late | missed | misuse fires | margin median [ms] |\n| --- | --- | --- | --- | --- | --- |",
            r.name
        );
        for (k, t) in r.settings.iter().enumerate() {
            let _ = writeln!(
                o,
                "| {}{} | {} / {} | {} | {} | {} / {} | {} |",
                t.setting,
                if k == r.tuned { " **(tuned)**" } else { "" },
                t.in_time,
                t.rollovers,
                t.late,
                t.missed,
                t.misuse_fires,
                t.misuse_runs,
                ms(t.margin_quantile_s(0.5))
            );
        }
        let _ = writeln!(o);
    }
    let tip_deg = crate::physics::detectors::tip_geometry(&crate::physics::params::VehicleParams::<f64>::from_file(&study.vehicle))
        .phi_tip
        .to_degrees();
    let misuse =
        |lo: f64| events.iter().filter(|e| e.label == crate::simulation::sensing_run::Label::Misuse && e.phi_max_deg.abs() >= lo).count();
    let _ = writeln!(
        o,
        "The hard misuse cases: {} runs that did not roll over tipped beyond 20 deg, {} beyond the rigid tipping angle atan(b/h) = {tip_deg:.1} deg and fell back (a criterion that fires at the tipping angle, as the energy and time-to-rollover criteria do, cannot stay silent on those).",
        misuse(20.0),
        misuse(tip_deg)
    );
    let _ = writeln!(o, "\nPictures: roc.png (in-time detection vs misuse fires over each sweep), margin.png (margins of the tuned settings). Tuned detectors: detector-NAME.toml.");
    o
}
