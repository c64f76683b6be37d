//! The evaluation of a sensing study (docs/sensing.md "Events and labels"):
//! per detector and setting, the in-time detections over the rollovers and
//! the misuse fires over the runs that did not roll over, the time margins,
//! the tuned setting, and the lead of the map-based detector over the phase plane.

use super::binomial::clopper_pearson;
use super::detector::{Detector, DetectorKind};
use super::ensemble::Condition;
use crate::simulation::sensing_run::Label;
use serde::{Deserialize, Serialize};

/// One instance's result, as the checkpoint keeps it and events.csv lists it.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Event {
    pub condition: Condition,
    pub label: Label,
    pub t_end_s: f64,
    pub t_rollover_s: Option<f64>,
    pub t_deadline_s: Option<f64>,
    pub phi_max_deg: f64,
    /// Per setting, in the study's order: the first fire [s from event start].
    pub fire_s: Vec<Option<f64>>,
    /// The soil observer's features (sinkage, shear [m/s^2], tilt [deg]), where the run outlasted its window and tilt sample.
    #[serde(default)]
    pub features: Option<crate::sensing::observer::Features>,
}

/// The figures of one setting of one detector.
#[derive(Clone, Debug, Serialize)]
pub struct SettingStats {
    /// The swept value and the setting in words.
    pub value: f64,
    pub setting: String,
    pub rollovers: usize,
    pub in_time: usize,
    pub late: usize,
    pub missed: usize,
    pub misuse_runs: usize,
    pub misuse_fires: usize,
    /// Deadline - fire time of the in-time detections [s], ascending.
    #[serde(skip)]
    pub margins_s: Vec<f64>,
}

impl SettingStats {
    pub fn detection_rate(&self) -> f64 {
        self.in_time as f64 / self.rollovers.max(1) as f64
    }
    pub fn misuse_rate(&self) -> f64 {
        self.misuse_fires as f64 / self.misuse_runs.max(1) as f64
    }
    /// 95 % Clopper-Pearson intervals of the two rates.
    pub fn detection_ci(&self) -> (f64, f64) {
        clopper_pearson(self.in_time, self.rollovers, 0.95)
    }
    pub fn misuse_ci(&self) -> (f64, f64) {
        clopper_pearson(self.misuse_fires, self.misuse_runs, 0.95)
    }
    pub fn margin_quantile_s(&self, q: f64) -> Option<f64> {
        quantile(&self.margins_s, q)
    }
}

/// Quantile of sorted values (linear between order statistics).
pub fn quantile(sorted: &[f64], q: f64) -> Option<f64> {
    if sorted.is_empty() {
        return None;
    }
    let x = q * (sorted.len() - 1) as f64;
    let (i, f) = (x.floor() as usize, x - x.floor());
    Some(if i + 1 < sorted.len() { sorted[i] * (1.0 - f) + sorted[i + 1] * f } else { sorted[i] })
}

/// One detector's sweep and its tuned setting.
#[derive(Clone, Debug, Serialize)]
pub struct DetectorReport {
    pub name: String,
    pub kind: DetectorKind,
    /// Every setting on the evaluation part (the reported rates) ...
    pub settings: Vec<SettingStats>,
    /// ... and on the tuning part (what the tuned setting was chosen on).
    pub tuning: Vec<SettingStats>,
    /// Index of the tuned setting, chosen on the tuning part: the most
    /// in-time detections with no misuse fire (ties: the larger median
    /// margin); with none clean, the fewest misuse fires.
    pub tuned: usize,
    /// Whether the tuned setting has no misuse fire on the tuning part.
    pub clean: bool,
    /// The tuned value is the sweep's first or last (`low` / `high`): the
    /// best setting may lie beyond the sweep.
    pub at_edge: Option<&'static str>,
    /// A detector with a study's soil line: the phase-plane line chosen for
    /// it (p0 [rad/s], phi0 [deg]), or none when no setting was clean.
    pub soil_line: Option<(f64, f64)>,
}

/// Counts of the ensemble's labels.
#[derive(Clone, Debug, Default, Serialize)]
pub struct LabelCounts {
    pub rollovers: usize,
    pub misuse_soil_trips: usize,
    pub misuse_road: usize,
    pub undecided: usize,
    pub diverged: usize,
}

pub fn label_counts(events: &[Event]) -> LabelCounts {
    let mut c = LabelCounts::default();
    for e in events {
        match e.label {
            Label::Rollover => c.rollovers += 1,
            Label::Misuse if e.condition.maneuver == "soil_trip" => c.misuse_soil_trips += 1,
            Label::Misuse => c.misuse_road += 1,
            Label::Undecided => c.undecided += 1,
            Label::Diverged => c.diverged += 1,
        }
    }
    c
}

/// The figures of the setting at `column` of the events' fire times.
pub fn setting_stats(events: &[&Event], column: usize, value: f64, setting: String) -> SettingStats {
    let mut s =
        SettingStats { value, setting, rollovers: 0, in_time: 0, late: 0, missed: 0, misuse_runs: 0, misuse_fires: 0, margins_s: vec![] };
    for e in events {
        let fire = e.fire_s[column];
        match e.label {
            Label::Rollover => {
                s.rollovers += 1;
                // A rollover always passes the deadline angle before the rollover angle.
                let deadline = e.t_deadline_s.or(e.t_rollover_s).unwrap_or(e.t_end_s);
                match fire {
                    Some(t) if t <= deadline => {
                        s.in_time += 1;
                        s.margins_s.push(deadline - t);
                    }
                    Some(_) => s.late += 1,
                    None => s.missed += 1,
                }
            }
            Label::Misuse => {
                s.misuse_runs += 1;
                s.misuse_fires += fire.is_some() as usize;
            }
            Label::Undecided | Label::Diverged => {}
        }
    }
    s.margins_s.sort_by(f64::total_cmp);
    s
}

/// The events of the tuning part and of the evaluation part.
pub fn split_parts(events: &[Event]) -> (Vec<&Event>, Vec<&Event>) {
    let tune = events.iter().filter(|e| e.condition.part.tunes()).collect();
    let eval = events.iter().filter(|e| e.condition.part.evaluates()).collect();
    (tune, eval)
}

fn report(d: &Detector, cols: &[(usize, f64)], events: &[Event]) -> DetectorReport {
    let (tune_ev, eval_ev) = split_parts(events);
    let stats = |ev: &[&Event]| -> Vec<SettingStats> { cols.iter().map(|&(c, v)| setting_stats(ev, c, v, d.describe(v))).collect() };
    let (settings, tuning) = (stats(&eval_ev), stats(&tune_ev));
    let (tuned, clean) = tune(&tuning);
    let at_edge = match cols.len() {
        0 | 1 => None,
        _ if tuned == 0 => Some("low"),
        n if tuned == n - 1 => Some("high"),
        _ => None,
    };
    DetectorReport { name: d.name().to_string(), kind: d.spec.kind, settings, tuning, tuned, clean, at_edge, soil_line: None }
}

/// The soft-soil line of an observer-armed detector `d` from the phase-plane
/// detector `f`: of `f`'s sweep (ascending scale), the most sensitive setting
/// with no misuse fire among the tuning part's runs inside the observer's
/// soft-soil domain. Returns its column and its value.
fn soil_line_column(d: &Detector, cols: &[(usize, f64)], events: &[Event]) -> Option<(usize, f64)> {
    let (lo, hi) = d.observer()?.soil_domain();
    let soft: Vec<&Event> =
        events.iter().filter(|e| e.condition.part.tunes() && e.label == Label::Misuse && in_domain(e, lo, hi)).collect();
    cols.iter().copied().find(|&(c, _)| soft.iter().all(|e| e.fire_s[c].is_none()))
}

fn in_domain(e: &Event, lo: f64, hi: f64) -> bool {
    e.features.is_some_and(|f| f[0] >= lo && f[0] <= hi)
}

fn earlier(a: Option<f64>, b: Option<f64>) -> Option<f64> {
    match (a, b) {
        (Some(x), Some(y)) => Some(x.min(y)),
        (x, y) => x.or(y),
    }
}

/// Every detector's sweep tuned on the tuning part and scored on the
/// evaluation part; `columns[d]` are detector d's setting columns with their
/// swept values. A detector with a `fallback` detector is evaluated after
/// it: each of its fire times becomes the earlier of its own and the
/// fallback's at the fallback's tuned setting (an OR of two online criteria
/// is exactly that), and, with a `soil_line`, of that phase plane's chosen
/// setting where the observer saw a soft-soil trip (soil_line_column).
/// Returns the reports and the events so merged.
pub fn evaluate(events: &[Event], detectors: &[Detector], columns: &[Vec<(usize, f64)>]) -> (Vec<DetectorReport>, Vec<Event>) {
    let armed = arm_observers(events, detectors, columns);
    let events = &armed[..];
    let mut reports: Vec<DetectorReport> = detectors.iter().zip(columns).map(|(d, cols)| report(d, cols, events)).collect();
    let mut merged = events.to_vec();
    let slot_of = |name: &Option<String>| name.as_ref().and_then(|n| detectors.iter().position(|x| x.name() == n));
    for (k, d) in detectors.iter().enumerate() {
        let fallback = slot_of(&d.spec.fallback);
        let soil = slot_of(&d.spec.soil_line);
        if fallback.is_none() && soil.is_none() {
            continue;
        }
        let fallback_col = fallback.map(|f| columns[f][reports[f].tuned].0);
        let chosen = soil.and_then(|f| soil_line_column(d, &columns[f], events).map(|(c, v)| (f, c, v)));
        let domain = d.observer().map(|o| o.soil_domain()).unwrap_or((1.0, -1.0));
        for e in merged.iter_mut() {
            let fb = fallback_col.and_then(|c| e.fire_s[c]);
            let sl = chosen.and_then(|(_, c, _)| if in_domain(e, domain.0, domain.1) { e.fire_s[c] } else { None });
            for &(c, _) in &columns[k] {
                e.fire_s[c] = earlier(earlier(e.fire_s[c], fb), sl);
            }
        }
        reports[k] = report(d, &columns[k], &merged);
        reports[k].soil_line = chosen.and_then(|(f, _, v)| {
            let t = detectors[f].tuned(v, None, None, None);
            Some((t.p0_radps?, t.phi0_deg?))
        });
    }
    (reports, merged)
}

/// The arming of every fitted observer-armed detector, applied after the
/// run: the kernel ran its settings armed (it cannot read the map), so each
/// setting's fire time stays only where the instance's arming margin
/// (ObserverFit::arming_margin: ln |v_y_hat| over the map's critical lateral
/// speed at the observer's soil estimate) reaches the setting's margin
/// (value x sigma); an instance without the observer's features (it ended
/// before the observer was complete) is never armed. This is the online
/// criterion exactly: the margin is a function of what the unit holds once
/// its observer is complete, and the arming criterion is the only line of
/// the kernel's setting (a study merges the fallback and the soft-soil line
/// after this; spec.rs refuses an observer-armed detector with lines of its own).
pub fn arm_observers(events: &[Event], detectors: &[Detector], columns: &[Vec<(usize, f64)>]) -> Vec<Event> {
    let mut out = events.to_vec();
    for (d, cols) in detectors.iter().zip(columns) {
        let Some(map) = &d.soil_map else { continue };
        let sigma = d.observer().map_or(0.0, |o| o.sigma);
        for e in out.iter_mut() {
            let c = &e.condition;
            // An unfitted detector (not the study's: it fits before it runs) never arms.
            let margin = match (d.observer(), e.features) {
                (Some(fit), Some(f)) => fit.arming_margin(map, f, c.v_y_hat_mps, c.yaw_hat_deg),
                _ => f64::NEG_INFINITY,
            };
            for &(col, v) in cols {
                if margin.is_nan() || margin < v * sigma {
                    e.fire_s[col] = None;
                }
            }
        }
    }
    out
}

/// The tuned setting (see [`DetectorReport::tuned`]).
pub fn tune(settings: &[SettingStats]) -> (usize, bool) {
    let key = |s: &SettingStats| (s.misuse_fires == 0, s.in_time, s.margin_quantile_s(0.5).unwrap_or(f64::NEG_INFINITY));
    let clean = settings.iter().any(|s| s.misuse_fires == 0);
    let best = (0..settings.len())
        .max_by(|&a, &b| {
            let (sa, sb) = (&settings[a], &settings[b]);
            if clean {
                let (ka, kb) = (key(sa), key(sb));
                ka.0.cmp(&kb.0).then(ka.1.cmp(&kb.1)).then(ka.2.total_cmp(&kb.2))
            } else {
                sb.misuse_fires.cmp(&sa.misuse_fires).then(sa.in_time.cmp(&sb.in_time))
            }
        })
        .unwrap_or(0);
    (best, clean)
}

/// The lead of one detector's tuned setting over another's on the rollovers both detect in time.
#[derive(Clone, Debug, Serialize)]
pub struct Lead {
    pub early: String,
    pub late: String,
    /// Rollovers both detected in time.
    pub both: usize,
    /// Detected in time by `early` only / by `late` only.
    pub early_only: usize,
    pub late_only: usize,
    /// t_late - t_early [s], per rollover both detected, ascending.
    #[serde(skip)]
    pub leads_s: Vec<f64>,
    /// (t_late - t_early) / t_late, ascending.
    #[serde(skip)]
    pub shares: Vec<f64>,
}

pub fn lead(events: &[&Event], early: (&str, usize), late: (&str, usize)) -> Lead {
    let mut l = Lead { early: early.0.into(), late: late.0.into(), both: 0, early_only: 0, late_only: 0, leads_s: vec![], shares: vec![] };
    for e in events.iter().filter(|e| e.label == Label::Rollover) {
        let deadline = e.t_deadline_s.or(e.t_rollover_s).unwrap_or(e.t_end_s);
        let in_time = |c: usize| e.fire_s[c].filter(|&t| t <= deadline);
        match (in_time(early.1), in_time(late.1)) {
            (Some(a), Some(b)) => {
                l.both += 1;
                l.leads_s.push(b - a);
                l.shares.push(if b > 0.0 { (b - a) / b } else { 0.0 });
            }
            (Some(_), None) => l.early_only += 1,
            (None, Some(_)) => l.late_only += 1,
            (None, None) => {}
        }
    }
    l.leads_s.sort_by(f64::total_cmp);
    l.shares.sort_by(f64::total_cmp);
    l
}
