//! Sensing-study outputs: events.csv (one row per instance), summary.md,
//! report.json, roc.png, margin.png, lead.png and detector-NAME.toml per tuned
//! detector (with the map it reads copied beside it). Written atomically.

use super::detector::DetectorKind;
use super::evaluate::{evaluate, label_counts, lead, quantile, split_parts, DetectorReport, Event, LabelCounts, Lead};
use super::map_lookup::Lookup;
use super::observer::{fit_sample, observer_errors, FitSample, ObserverErrors};
use super::plots;
use super::run::SensingCheckpoint;
use super::spec::{SensingStudy, SplitMethod};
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
    pub split: SplitMethod,
    pub tuning_events: usize,
    pub evaluation_events: usize,
    pub detectors: Vec<DetectorReport>,
    /// Each pre-crash detector's lead over the phase plane (tuned settings, evaluation part).
    pub leads: Vec<Lead>,
    /// Each fitted soil observer's errors on the evaluation part's soil trips.
    pub observers: Vec<ObserverErrors>,
}

/// The observer's fit samples of the events of one part (soil trips that outlasted its window).
pub fn observer_samples(d: &super::detector::Detector, events: &[&Event]) -> Vec<FitSample> {
    let (Some(map), Some(censor)) = (&d.soil_map, d.spec.map_speed_max_mps) else { return vec![] };
    events.iter().filter_map(|e| fit_sample(map, censor, &e.condition, e.features)).collect()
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
        "part",
        "label",
        "t_end_s",
        "t_rollover_s",
        "t_deadline_s",
        "phi_max_deg",
        "obs_sink_mps2",
        "obs_shear_mps2",
        "obs_tilt_deg",
    ]
    .map(String::from)
    .to_vec();
    let observers: Vec<_> = study.detectors.iter().filter_map(|d| Some((d.name(), d.observer()?, d.soil_map.as_ref()?))).collect();
    for (name, _, _) in &observers {
        for col in ["v_crit_hat_mps", "c_s_hat_npm", "d_s_hat_nspm", "mu_sn_hat"] {
            header.push(format!("{col}_{name}"));
        }
    }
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
            c.part.name().to_string(),
            serde_json::to_value(e.label)?.as_str().unwrap_or_default().to_string(),
            format!("{:.4}", e.t_end_s),
            e.t_rollover_s.map(|t| format!("{t:.4}")).unwrap_or_default(),
            e.t_deadline_s.map(|t| format!("{t:.4}")).unwrap_or_default(),
            format!("{:.2}", e.phi_max_deg),
            e.features.map(|f| format!("{:.4}", f[0])).unwrap_or_default(),
            e.features.map(|f| format!("{:.4}", f[1])).unwrap_or_default(),
            e.features.map(|f| format!("{:.3}", f[2])).unwrap_or_default(),
        ];
        for (_, o, map) in &observers {
            match e.features {
                Some(f) if c.maneuver == "soil_trip" => {
                    let soil = o.soil_estimate(f);
                    rec.push(format!("{:.3}", o.v_crit_mps(map, f, c.yaw_hat_deg)));
                    rec.push(format!("{:.0}", soil.c_s_npm));
                    rec.push(format!("{:.1}", soil.d_s_nspm));
                    rec.push(format!("{:.5}", soil.mu_sn));
                }
                _ => rec.extend(std::iter::repeat_n(String::new(), 4)),
            }
        }
        rec.extend(e.fire_s.iter().map(|f| f.map(|t| format!("{t:.4}")).unwrap_or_default()));
        w.write_record(&rec)?;
    }
    write_atomic(&dir.join("events.csv"), &w.into_inner()?)
}

/// `12.3 % [11.0, 13.7]`: a rate with its 95 % Clopper-Pearson interval.
pub fn rate_ci(k: usize, n: usize) -> String {
    let (lo, hi) = super::binomial::clopper_pearson(k, n, 0.95);
    let r = k as f64 / n.max(1) as f64;
    let digits = if hi < 0.01 { 2 } else { 1 };
    format!("{:.d$} % [{:.d$}, {:.d$}]", 100.0 * r, 100.0 * lo, 100.0 * hi, d = digits)
}

fn edge_note(r: &DetectorReport) -> String {
    match r.at_edge {
        Some(e) => format!(
            " (the tuned value is the sweep's {} end: the best setting may lie beyond it; widen the sweep)",
            if e == "low" { "low" } else { "high" }
        ),
        None => String::new(),
    }
}

fn ms(v: Option<f64>) -> String {
    v.map(|x| format!("{:.0}", x * 1000.0)).unwrap_or("-".into())
}

/// Evaluates the events and writes every output of a whole study.
pub fn write_outputs(dir: &Path, study: &SensingStudy, cp: &SensingCheckpoint) -> Result<SensingSummary> {
    let fitted = study.with_observers(&cp.observers);
    let study = &fitted;
    let events = &cp.events;
    let (reports, merged) = evaluate(events, &study.detectors, &columns(study));
    // events.csv as evaluated: a detector with a fallback carries the merged fire times.
    write_events(dir, study, &merged)?;
    let cols = columns(study);
    let (_, eval_events) = split_parts(&merged);
    // The lead of every pre-crash detector over the phase plane, on the evaluation part.
    let leads: Vec<Lead> = match study.detectors.iter().position(|d| d.spec.kind == DetectorKind::PhasePlane) {
        Some(p) => study
            .detectors
            .iter()
            .enumerate()
            .filter(|(_, d)| d.spec.kind.is_precrash())
            .map(|(m, d)| {
                lead(&eval_events, (d.name(), cols[m][reports[m].tuned].0), (study.detectors[p].name(), cols[p][reports[p].tuned].0))
            })
            .collect(),
        None => vec![],
    };
    let summary = SensingSummary {
        study: study.spec.name.clone(),
        instances: events.len(),
        labels: label_counts(events),
        instance_steps: cp.instance_steps,
        elapsed_s: cp.elapsed_s,
        backend: cp.backend.clone(),
        split: study.spec.split.method,
        tuning_events: events.iter().filter(|e| e.condition.part.tunes()).count(),
        evaluation_events: eval_events.len(),
        detectors: reports.clone(),
        leads: leads.clone(),
        observers: study
            .detectors
            .iter()
            .filter_map(|d| Some(observer_errors(d.name(), d.observer()?, d.soil_map.as_ref()?, &observer_samples(d, &eval_events))))
            .collect(),
    };
    // Tuned detectors, loadable back; a map-based one gets its map beside it.
    for (d, r) in study.detectors.iter().zip(&reports) {
        let s = &r.settings[r.tuned];
        let map_file = d.map.as_ref().map(|m| &m.file).or(d.soil_map.as_ref().map(|m| &m.file));
        let map_ref = match map_file {
            Some(f) => {
                let name = format!("{}-map.csv", d.name());
                write_atomic(&dir.join(&name), &std::fs::read(f)?)?;
                Some(name)
            }
            None => None,
        };
        // A study's fallback detector folded in at its tuned line.
        let fallback_line = d.spec.fallback.as_ref().and_then(|name| {
            let f = study.detectors.iter().position(|x| x.name() == name)?;
            let v = reports[f].settings[reports[f].tuned].value;
            let t = study.detectors[f].tuned(v, None, None, None);
            Some((t.p0_radps?, t.phi0_deg?))
        });
        let tuned = d.tuned(s.value, map_ref, fallback_line, r.soil_line);
        let text = format!(
            "# Tuned by `rollmap sensing {}` ({}) on its tuning part; on the evaluation part: {} of {} rollovers in time ({}), {} of {} misuse runs fired on ({}){}{}; margin median {} ms, 5th percentile {} ms.\n{}",
            study.file.display(),
            s.setting,
            s.in_time,
            s.rollovers,
            rate_ci(s.in_time, s.rollovers),
            s.misuse_fires,
            s.misuse_runs,
            rate_ci(s.misuse_fires, s.misuse_runs),
            if r.clean { "" } else { " (NO setting of the sweep was free of misuse fires on the tuning part: the fewest is shown)" },
            edge_note(r),
            ms(s.margin_quantile_s(0.5)),
            ms(s.margin_quantile_s(0.05)),
            toml::to_string(&tuned)?
        );
        write_atomic(&dir.join(format!("detector-{}.toml", d.name())), text.as_bytes())?;
    }
    plots::roc(&dir.join("roc.png"), &format!("{}: in-time detection vs misuse fires over each sweep", study.spec.name), &reports)?;
    plots::margins(&dir.join("margin.png"), &format!("{}: time margins of the tuned settings", study.spec.name), &reports)?;
    if !leads.is_empty() {
        let colour = |name: &str| study.detectors.iter().position(|d| d.name() == name).unwrap_or(0);
        plots::leads(
            &dir.join("lead.png"),
            &format!("{}: lead of the pre-crash detectors over the phase plane", study.spec.name),
            &leads,
            &colour,
        )?;
    }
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
        "{} instances: {} rollovers, {} misuse runs ({} soil trips that did not roll over, {} road maneuvers), {} undecided and {} diverged (in neither rate). Deadline: |roll| reaches {} deg. Unit: IMU at {:.0} Hz, gyro noise {} rad/s, bias within +-{} rad/s known to +-{} rad/s, range +-{} rad/s; accelerometer noise {} m/s^2, bias left after its estimate within +-{} m/s^2, soil observer window {:.0} ms and tilt at {:.0} ms; state observer errors {} m/s, {} deg (1 sigma). Backend {}: {:.3e} instance-steps in {:.1} s ({:.3e} instance-steps/s).\n",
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
        study.spec.unit.acc_noise_mps2,
        study.spec.unit.acc_bias_error_mps2,
        1000.0 * study.observer_window_s(),
        1000.0 * study.observer_tilt_s(),
        study.spec.unit.v_y_error_mps,
        study.spec.unit.yaw_error_deg,
        s.backend,
        s.instance_steps as f64,
        s.elapsed_s,
        s.instance_steps as f64 / s.elapsed_s.max(1e-9)
    );
    let split = match s.split {
        SplitMethod::SoilCheckerboard => format!(
            "The ensemble is split by soil (a checkerboard of the soil grid: no evaluation soil is tuned on) and, for the road maneuvers, by index: settings are tuned on the {} instances of the tuning part, and every rate below comes from the {} instances of the evaluation part, with its 95 % Clopper-Pearson interval.",
            s.tuning_events, s.evaluation_events
        ),
        SplitMethod::None => "`split.method = \"none\"`: settings are tuned and scored on the same ensemble, so the rates flatter the tuned settings.".to_string(),
    };
    let _ = writeln!(o, "{split}\n");
    let _ = writeln!(
        o,
        "## Tuned settings (chosen on the tuning part: no misuse fire, most in-time detections), scored on the evaluation part\n"
    );
    let _ = writeln!(o, "| detector | setting | in time | detection rate [95 % CI] | late | missed | misuse fires | misuse rate [95 % CI] | margin median [ms] | margin 5 % [ms] |");
    let _ = writeln!(o, "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |");
    for r in &s.detectors {
        let t = &r.settings[r.tuned];
        let _ = writeln!(
            o,
            "| {}{} | {} | {} / {} | {} | {} | {} | {} / {} | {} | {} | {} |",
            r.name,
            if r.clean { "" } else { " (none clean)" },
            t.setting,
            t.in_time,
            t.rollovers,
            rate_ci(t.in_time, t.rollovers),
            t.late,
            t.missed,
            t.misuse_fires,
            t.misuse_runs,
            rate_ci(t.misuse_fires, t.misuse_runs),
            ms(t.margin_quantile_s(0.5)),
            ms(t.margin_quantile_s(0.05))
        );
    }
    for (r, d) in s.detectors.iter().zip(&study.detectors) {
        if let Some(name) = &d.spec.soil_line {
            match r.soil_line {
                Some((p0, phi0)) => {
                    let _ = writeln!(o, "\n`{}`: soft-soil line p0 {p0:.2} rad/s, phi0 {phi0:.1} deg: the most sensitive setting of `{name}` with no misuse fire among the tuning part's runs in the observer's soft-soil domain.", r.name);
                }
                None => {
                    let _ = writeln!(o, "\n`{}`: no setting of `{name}` was free of misuse fires among the tuning part's soft-soil runs: no soft-soil line.", r.name);
                }
            }
        }
    }
    for r in s.detectors.iter().filter(|r| r.at_edge.is_some()) {
        let _ = writeln!(o, "\n`{}`: {}.", r.name, edge_note(r).trim().trim_start_matches('(').trim_end_matches(')'));
    }
    for ld in &s.leads {
        let q = |v: &[f64], x: f64| quantile(v, x);
        let _ = writeln!(
            o,
            "\n## Lead of `{}` over `{}` (tuned settings, evaluation part)\n\nOn the {} rollovers both detect in time, `{}` fires a median {} ms earlier (5th, 25th, 75th, 95th percentile: {}, {}, {}, {} ms); as a share of the phase-plane fire time (from event start), a median {:.0} % earlier (5th-95th percentile {:.0} to {:.0} %). In time by `{}` only: {}; by `{}` only: {}.",
            ld.early,
            ld.late,
            ld.both,
            ld.early,
            ms(q(&ld.leads_s, 0.5)),
            ms(q(&ld.leads_s, 0.05)),
            ms(q(&ld.leads_s, 0.25)),
            ms(q(&ld.leads_s, 0.75)),
            ms(q(&ld.leads_s, 0.95)),
            100.0 * q(&ld.shares, 0.5).unwrap_or(f64::NAN),
            100.0 * q(&ld.shares, 0.05).unwrap_or(f64::NAN),
            100.0 * q(&ld.shares, 0.95).unwrap_or(f64::NAN),
            ld.early,
            ld.early_only,
            ld.late,
            ld.late_only
        );
    }
    for ob in &s.observers {
        let f = &ob.fit;
        let pct = |x: f64| format!("{:.0} %", 100.0 * x);
        let law = |c: &[f64; 4]| format!("{:.3} {:+.3} sink {:+.3} shear {:+.4} tilt", c[0], c[1], c[2], c[3]);
        let _ = writeln!(
            o,
            "\n## Soil observer of `{}`\n\nFitted on {} soil trips of the tuning part (features: the means of g - acc_z and |acc_y| over the first {:.0} ms and the tilt |phi_hat| at {:.0} ms): ln c_S = {} [deg], ln d_S = {}, ln mu_SN = {}; v_crit_hat is the map's at that soil and the observed yaw, residual sd of its ln {:.3} against the map at the true soil (a factor {:.2} on v_crit; both capped at {:.0} m/s); beyond yaw {:.0} deg (the map's range) it never arms. On the {} soil trips of the evaluation part (soils it was not fitted on), |estimate / truth - 1| median (90th percentile): v_crit {} ({}), c_S {} ({}), d_S {} ({}), mu_SN {} ({}).",
            ob.detector,
            f.n_fit,
            1000.0 * f.window_s,
            1000.0 * f.tilt_s,
            law(&f.soil[0]),
            law(&f.soil[1]),
            law(&f.soil[2]),
            f.sigma,
            f.sigma.exp(),
            f.censor_mps,
            f.yaw_max_deg,
            ob.soil_trips,
            pct(ob.v_crit_median),
            pct(ob.v_crit_p90),
            pct(ob.soil_median[0]),
            pct(ob.soil_p90[0]),
            pct(ob.soil_median[1]),
            pct(ob.soil_p90[1]),
            pct(ob.soil_median[2]),
            pct(ob.soil_p90[2]),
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
    let _ = writeln!(o, "\n## Every setting (tuning part, and the evaluation part's figures)\n");
    for r in &s.detectors {
        let _ = writeln!(
            o,
            "### {}\n\n| setting | tuning: in time | tuning: misuse fires | evaluation: in time | late | missed | misuse fires | margin median [ms] |\n| --- | --- | --- | --- | --- | --- | --- | --- |",
            r.name
        );
        for (k, (t, u)) in r.settings.iter().zip(&r.tuning).enumerate() {
            let _ = writeln!(
                o,
                "| {}{} | {} / {} | {} / {} | {} / {} | {} | {} | {} / {} | {} |",
                t.setting,
                if k == r.tuned { " **(tuned)**" } else { "" },
                u.in_time,
                u.rollovers,
                u.misuse_fires,
                u.misuse_runs,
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
    // The hard misuse cases, per maneuver: runs that did not roll over but tipped far and fell back.
    let deadline = study.unit.deadline_roll_deg;
    let _ = writeln!(
        o,
        "## Misuse runs\n\nRuns that did not roll over, per maneuver, and how far they tipped before falling back (a criterion that fires at the tipping angle atan(b/h) = {tip_deg:.1} deg, as the energy and time-to-rollover criteria do, cannot stay silent on those beyond it):\n\n| maneuver | misuse runs | beyond 20 deg | beyond the deadline {deadline} deg | beyond {tip_deg:.1} deg |\n| --- | --- | --- | --- | --- |"
    );
    let mut kinds: Vec<&str> = events.iter().map(|e| e.condition.maneuver.as_str()).collect();
    kinds.dedup();
    kinds.sort();
    kinds.dedup();
    for k in kinds {
        let m: Vec<&Event> =
            events.iter().filter(|e| e.condition.maneuver == k && e.label == crate::simulation::sensing_run::Label::Misuse).collect();
        let beyond = |lo: f64| m.iter().filter(|e| e.phi_max_deg.abs() >= lo).count();
        let _ = writeln!(o, "| {k} | {} | {} | {} | {} |", m.len(), beyond(20.0), beyond(deadline), beyond(tip_deg));
    }
    let _ = writeln!(o, "\nPictures: roc.png (in-time detection vs misuse fires over each sweep), margin.png (margins of the tuned settings), lead.png (the pre-crash detectors' lead over the phase plane). Tuned detectors: detector-NAME.toml.");
    o
}
