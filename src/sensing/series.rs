//! A tuned detector on a measured series (`rollmap sensing --series DIR
//! --detector FILE`): the unit's algorithm on each run's recorded gyro x,
//! sample by sample, from the run's first sample (event start).

use super::detector::Detector;
use crate::measured::series::Series;
use crate::physics::detectors::{setting_fires, tip_geometry, unit_update, UnitState};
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
}

/// Runs the detector's setting (its file's values; a sweep is not used) on every run of the series.
pub fn detect_on_series(series: &Series, det: &Detector, unit: &SeriesUnit) -> Result<Vec<SeriesRun>> {
    let vf = series.vehicle()?;
    let vp = VehicleParams::<f64>::from_file(&vf);
    let tip = tip_geometry(&vp);
    let setting = det.setting(0, det.base_value());
    let mut out = vec![];
    for run in &series.runs {
        let e = &run.entry;
        // What the observer reports at event start: the run's sled speed and yaw.
        let v_y_hat = e.sled_speed_mps * e.yaw_deg.to_radians().cos();
        let v_crit = det.map.as_ref().map(|m| m.critical_lateral_speed(e.yaw_deg).0).unwrap_or(0.0);
        let mut u = UnitState::<f64>::default();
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
        });
    }
    Ok(out)
}
