//! Sampled traces of one run: the rows of `trace.csv` and their pictures.

use super::output::with_atomic_path;
use super::plot::{stacked_panels, Panel, Series};
use serde::Serialize;
use std::path::Path;

/// One trace sample: time, states and IMU signals.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct TraceRow {
    pub t_s: f64,
    pub roll_deg: f64,
    pub gyro_x_radps: f64,
    pub gyro_y_radps: f64,
    pub gyro_z_radps: f64,
    pub acc_x_mps2: f64,
    pub acc_y_mps2: f64,
    pub acc_z_mps2: f64,
    pub speed_mps: f64,
    pub lateral_m: f64,
}

fn points(rows: &[TraceRow], f: fn(&TraceRow) -> f64) -> Vec<(f64, f64)> {
    rows.iter().map(|r| (r.t_s, f(r))).collect()
}

/// A soil trip's `roll.png`: roll angle (with the rollover angle) and roll rate over time.
pub fn plot_soil_trip(path: &Path, title: &str, rows: &[TraceRow], phi_roll_deg: f64) -> anyhow::Result<()> {
    let panels = [
        Panel {
            y_label: "roll angle [deg]".into(),
            series: vec![Series { name: "roll angle phi".into(), points: points(rows, |r| r.roll_deg) }],
            marks: vec![(phi_roll_deg, format!("rollover ({phi_roll_deg} deg)")), (0.0, String::new())],
            x_label: None,
        },
        Panel {
            y_label: "roll rate [rad/s]".into(),
            series: vec![Series { name: "roll rate (gyro x)".into(), points: points(rows, |r| r.gyro_x_radps) }],
            marks: vec![(0.0, String::new())],
            x_label: None,
        },
    ];
    with_atomic_path(path, |p| stacked_panels(p, title, "time [s]", &panels))
}

/// A step steer's `steer.png`: yaw rate (with its steady state and the
/// kinematic v delta / l) and lateral acceleration (with its steady state).
pub fn plot_step_steer(path: &Path, title: &str, rows: &[TraceRow], yaw_rate_ss: f64, kinematic: f64, ay_ss: f64) -> anyhow::Result<()> {
    let panels = [
        Panel {
            y_label: "yaw rate [rad/s]".into(),
            series: vec![Series { name: "yaw rate (gyro z)".into(), points: points(rows, |r| r.gyro_z_radps) }],
            marks: vec![
                (yaw_rate_ss, format!("steady state {yaw_rate_ss:.3} rad/s")),
                (kinematic, format!("kinematic v delta / l = {kinematic:.3}")),
            ],
            x_label: None,
        },
        Panel {
            y_label: "lateral acceleration [m/s^2]".into(),
            series: vec![Series { name: "accelerometer y".into(), points: points(rows, |r| r.acc_y_mps2) }],
            marks: vec![(ay_ss, format!("steady state {ay_ss:.3} m/s^2"))],
            x_label: None,
        },
    ];
    with_atomic_path(path, |p| stacked_panels(p, title, "time [s]", &panels))
}
