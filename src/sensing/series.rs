//! A tuned detector on a measured series (`rollmap sensing --series DIR
//! --detector FILE`): the unit's algorithm on each run's recorded gyro x,
//! sample by sample, from the run's first sample (event start).

use super::detector::Detector;
use super::detector::DetectorKind;
use super::map_lookup::SoilClass;
use crate::measured::series::Series;
use crate::physics::detectors::{
    observer_update, setting_fires, tip_geometry, unit_derive, unit_update, Setting, UnitState, KIND_PHASE_PLANE,
};
use crate::physics::params::VehicleParams;
use anyhow::Result;
use serde::Serialize;

/// How the unit reads a series.
#[derive(Clone, Copy, Debug)]
pub struct SeriesUnit {
    /// The unit's bias estimate of gyro x [rad/s].
    pub bias_hat_radps: f64,
    pub rate_filter_tau_s: f64,
    pub deadline_roll_deg: f64,
}

/// One run's result.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct SeriesRun {
    pub id: String,
    /// The measured outcome (null where the series does not say).
    pub rolled_over: Option<bool>,
    pub fired: bool,
    pub t_fire_s: Option<f64>,
    /// The deadline: |roll| reaching the deadline angle (the video roll
    /// where the run has it, else the integrated gyro).
    pub t_deadline_s: Option<f64>,
    /// Fired at or before the deadline on a run that rolled over (null where the outcome is unknown).
    pub in_time: Option<bool>,
    /// Observer-armed detector: the soil observer's estimate of the soil and
    /// of the critical sled speed, from the run's accelerometer over its window ...
    #[serde(skip_serializing_if = "Option::is_none")]
    pub soil_estimate: Option<SoilClass>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub v_crit_hat_mps: Option<f64>,
    /// ... and the fire time of its fallback phase plane alone [s] (the lead is the difference).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub t_phase_plane_s: Option<f64>,
}

/// Runs the detector's setting (its file's values; a sweep is not used) on every run of the series.
pub fn detect_on_series(series: &Series, det: &Detector, unit: &SeriesUnit) -> Result<Vec<SeriesRun>> {
    let vf = series.vehicle()?;
    let vp = VehicleParams::<f64>::from_file(&vf);
    let tip = tip_geometry(&vp);
    let setting = det.setting(0, det.base_value());
    let observer = det.observer();
    if det.spec.kind == DetectorKind::ObserverPrecrash && observer.is_none() {
        anyhow::bail!(
            "{}: an observer-armed detector needs its fitted `observer` (a sensing study's detector-NAME.toml)",
            det.file.display()
        );
    }
    // The combined detector's fallback line alone, for its lead.
    let fallback = observer.map(|_| Setting::simple(KIND_PHASE_PLANE, 0, setting.fallback_p0, setting.fallback_phi0));
    let samples_of = |t_s: f64| (t_s * series.spec.sample_rate_hz).round().max(1.0) as u32;
    let window = observer.map(|o| samples_of(o.window_s)).unwrap_or(0);
    let tilt = observer.map(|o| samples_of(o.tilt_s)).unwrap_or(0);
    let mut out = vec![];
    for run in &series.runs {
        let e = &run.entry;
        // What the observer reports at event start: the run's sled speed and yaw.
        let v_y_hat = e.sled_speed_mps * e.yaw_deg.to_radians().cos();
        // The observer-armed detector's reference is set once its observer
        // is complete: ln of the critical lateral speed at its soil estimate.
        let mut v_crit = match &det.map {
            Some(m) => m.critical_lateral_speed(e.yaw_deg).0,
            None => crate::sensing::map_lookup::ARM_SENTINEL_MPS,
        };
        let mut armed_ref = false;
        let mut n_acc = 0u32;
        let mut t_pp = None;
        let mut u = UnitState::<f64> { ln_v_y: v_y_hat.abs().ln(), ..Default::default() };
        let mut last_t: Option<f64> = None;
        let mut fire = None;
        let mut deadline = None;
        let deadline_rad = unit.deadline_roll_deg.to_radians();
        for (k, &t) in run.t_s.iter().enumerate() {
            let video = run.roll_deg.as_ref().and_then(|r| r[k]);
            let Some(g) = run.channels[0][k] else { continue };
            let dt = match last_t {
                Some(t0) if t > t0 => t - t0,
                Some(_) => continue,
                None => 1.0 / series.spec.sample_rate_hz,
            };
            last_t = Some(t);
            let alpha = dt / (unit.rate_filter_tau_s + dt);
            unit_update(&mut u, g, unit.bias_hat_radps, dt, alpha);
            if let (Some(ay), Some(az)) = (run.channels[4][k], run.channels[5][k]) {
                n_acc += 1;
                observer_update(&mut u, ay, az, vp.gravity, n_acc, window, tilt);
            }
            if let (Some(o), Some(map), false) = (observer, &det.soil_map, armed_ref) {
                if u.observed > 0.5 {
                    let m = o.arming_margin(map, u.observer_features(), v_y_hat, e.yaw_deg);
                    v_crit = if m.is_finite() { u.ln_v_y - m } else { crate::sensing::map_lookup::ARM_SENTINEL_MPS };
                    armed_ref = true;
                }
            }
            unit_derive(&mut u, &tip);
            if let Some(f) = &fallback {
                if t_pp.is_none() && setting_fires(f, &tip, v_y_hat, 0.0, &u) {
                    t_pp = Some(t);
                }
            }
            let roll = match (&run.roll_deg, video) {
                (Some(_), Some(r)) => Some(r.to_radians()),
                (Some(_), None) => None,
                (None, _) => Some(u.phi_hat),
            };
            if deadline.is_none() && roll.is_some_and(|r| r.abs() >= deadline_rad) {
                deadline = Some(t);
            }
            if fire.is_none() && setting_fires(&setting, &tip, v_y_hat, v_crit, &u) {
                fire = Some(t);
            }
        }
        // A rollover whose record ends before the deadline angle counts any fire in time.
        let in_time = e.rolled_over.map(|r| r && fire.is_some_and(|f| deadline.is_none_or(|d| f <= d)));
        out.push(SeriesRun {
            id: e.id.clone(),
            rolled_over: e.rolled_over,
            fired: fire.is_some(),
            t_fire_s: fire,
            t_deadline_s: deadline,
            in_time,
            soil_estimate: observer.filter(|_| u.observed > 0.5).map(|o| o.soil_estimate(u.observer_features())),
            v_crit_hat_mps: match (observer, &det.soil_map) {
                (Some(o), Some(map)) if u.observed > 0.5 => Some(o.v_crit_mps(map, u.observer_features(), e.yaw_deg)),
                _ => None,
            },
            t_phase_plane_s: t_pp,
        });
    }
    Ok(out)
}
