//! Steady-state studies (the paper's Figure 6): a study file of step steers
//! over speeds and steering inputs, its rows and its picture.

use crate::simulation::step_steer::{d_end, d_ramp, d_start, d_window, SteerOutcome, StepSteer};
use serde::{Deserialize, Serialize};

/// A steady-state study (the paper's Figure 6): step steers over speeds and
/// steering inputs; steady-state yaw rate and lateral acceleration against speed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SteadyStateFile {
    pub name: String,
    #[serde(default)]
    pub description: String,
    pub vehicle: String,
    pub speeds_mps: crate::study::spec::Axis,
    pub steer_deg: Vec<f64>,
    #[serde(default)]
    pub maneuver: ManeuverTiming,
}

/// Timing of the step in a steady-state study.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ManeuverTiming {
    #[serde(default = "d_start")]
    pub steer_start_s: f64,
    #[serde(default = "d_ramp")]
    pub steer_ramp_s: f64,
    #[serde(default = "d_end")]
    pub t_end_s: f64,
    #[serde(default = "d_window")]
    pub ss_window_s: f64,
}

impl Default for ManeuverTiming {
    fn default() -> Self {
        ManeuverTiming { steer_start_s: d_start(), steer_ramp_s: d_ramp(), t_end_s: d_end(), ss_window_s: d_window() }
    }
}

/// One row of steady_state.csv.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SteadyRow {
    pub speed_mps: f64,
    pub steer_deg: f64,
    pub yaw_rate_ss_radps: f64,
    pub kinematic_yaw_rate_radps: f64,
    pub ay_ss_mps2: f64,
    pub ay_ground_ss_mps2: f64,
    pub max_sideslip_deg: f64,
    pub spun_out: bool,
    pub rolled_over: bool,
    pub diverged: bool,
}

impl SteadyStateFile {
    /// Loads and validates; errors name the file and field.
    pub fn load(file: &std::path::Path) -> Result<Self, crate::io::DataError> {
        let s: SteadyStateFile = crate::io::error::read_toml(file)?;
        let fail = |field: &str, problem: String| crate::io::DataError::Field { file: file.to_path_buf(), field: field.into(), problem };
        let speeds = s.speeds_mps.values();
        if speeds.is_empty() || speeds.iter().any(|v| !(v.is_finite() && *v > 0.0 && *v <= 30.0)) {
            return Err(fail("speeds_mps", "needs values in (0, 30] m/s".into()));
        }
        if s.steer_deg.is_empty() || s.steer_deg.iter().any(|d| !(d.is_finite() && d.abs() <= 60.0 && *d != 0.0)) {
            return Err(fail("steer_deg", "needs non-zero values in [-60, 60] deg".into()));
        }
        for m in s.maneuvers() {
            m.validate().map_err(|e| fail("maneuver", e))?;
        }
        Ok(s)
    }

    pub fn maneuvers(&self) -> Vec<StepSteer> {
        let t = &self.maneuver;
        let mut out = vec![];
        for &d in &self.steer_deg {
            for v in self.speeds_mps.values() {
                out.push(StepSteer {
                    speed_mps: v,
                    steer_deg: d,
                    steer_start_s: t.steer_start_s,
                    steer_ramp_s: t.steer_ramp_s,
                    t_end_s: t.t_end_s,
                    ss_window_s: t.ss_window_s,
                });
            }
        }
        out
    }
}

/// Steady-state rows from maneuvers and their outcomes.
pub fn steady_rows(maneuvers: &[StepSteer], outcomes: &[SteerOutcome], wheel_base_m: f64) -> Vec<SteadyRow> {
    maneuvers
        .iter()
        .zip(outcomes)
        .map(|(m, o)| SteadyRow {
            speed_mps: m.speed_mps,
            steer_deg: m.steer_deg,
            yaw_rate_ss_radps: o.yaw_rate_ss_radps,
            kinematic_yaw_rate_radps: m.speed_mps * o.wheel_steer_rad / wheel_base_m,
            ay_ss_mps2: o.ay_ss_mps2,
            ay_ground_ss_mps2: o.ay_ground_ss_mps2,
            max_sideslip_deg: o.max_sideslip_deg,
            spun_out: o.spun_out,
            rolled_over: o.rolled_over,
            diverged: o.diverged,
        })
        .collect()
}

/// The paper's Figure 6: steady-state yaw rate and lateral acceleration against speed.
pub fn plot_steady_state(path: &std::path::Path, title: &str, rows: &[SteadyRow]) -> anyhow::Result<()> {
    use crate::io::plot::{stacked_panels, Panel, Series};
    let mut steers: Vec<f64> = rows.iter().map(|r| r.steer_deg).collect();
    steers.sort_by(|a, b| a.partial_cmp(b).unwrap());
    steers.dedup();
    let mut yaw = vec![];
    let mut ay = vec![];
    for &d in &steers {
        let sel: Vec<&SteadyRow> = rows.iter().filter(|r| r.steer_deg == d && !r.diverged).collect();
        yaw.push(Series { name: format!("input {d} deg"), points: sel.iter().map(|r| (r.speed_mps, r.yaw_rate_ss_radps)).collect() });
        yaw.push(Series {
            name: format!("kinematic, {d} deg"),
            points: sel.iter().map(|r| (r.speed_mps, r.kinematic_yaw_rate_radps)).collect(),
        });
        ay.push(Series { name: format!("sensor, input {d} deg"), points: sel.iter().map(|r| (r.speed_mps, r.ay_ss_mps2)).collect() });
        ay.push(Series {
            name: format!("CoG horizontal, {d} deg"),
            points: sel.iter().map(|r| (r.speed_mps, r.ay_ground_ss_mps2)).collect(),
        });
    }
    let panels = [
        Panel { y_label: "steady-state yaw rate [rad/s]".into(), series: yaw, marks: vec![(0.0, String::new())], x_label: None },
        Panel { y_label: "steady-state lateral acc. [m/s^2]".into(), series: ay, marks: vec![(0.0, String::new())], x_label: None },
    ];
    stacked_panels(path, title, "speed [m/s]", &panels)
}
