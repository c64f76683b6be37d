//! The ensemble of a sensing study: every soil trip of the axes, then every
//! misuse maneuver on pavement, each with its own unit errors drawn from the
//! study seed (so an instance is the same whichever shard or backend runs it).

use super::map_lookup::Lookup;
use super::spec::{SensingStudy, SplitMethod};
use crate::io::SoilFile;
use crate::physics::detectors::MAX_DETECTORS;
use crate::physics::noise::{gaussian, instance_seed, pcg_hash, uniform01};
use crate::physics::soil::SoilParams;
use crate::simulation::sensing_run::{Maneuver, SensingInstance};
use serde::{Deserialize, Serialize};

/// The conditions of one instance as events.csv lists them.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Condition {
    pub index: usize,
    pub maneuver: String,
    pub c_s_npm: Option<f64>,
    pub d_s_nspm: Option<f64>,
    pub mu_sn: Option<f64>,
    pub speed_mps: f64,
    pub yaw_deg: Option<f64>,
    pub steer_deg: Option<f64>,
    /// What the unit and its observer had: bias, bias estimate, lateral speed
    /// and yaw at event start.
    pub gyro_bias_radps: f64,
    pub bias_hat_radps: f64,
    pub v_y_hat_mps: f64,
    pub yaw_hat_deg: f64,
    /// The part of the ensemble the instance belongs to.
    #[serde(default)]
    pub part: Part,
}

/// Tuning or evaluation part (spec::SplitMethod).
#[derive(Clone, Copy, Debug, Default, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum Part {
    #[default]
    Tuning,
    Evaluation,
    /// No split: in both.
    Both,
}

impl Part {
    pub fn tunes(self) -> bool {
        self != Part::Evaluation
    }
    pub fn evaluates(self) -> bool {
        self != Part::Tuning
    }
    pub fn name(self) -> &'static str {
        match self {
            Part::Tuning => "tuning",
            Part::Evaluation => "evaluation",
            Part::Both => "both",
        }
    }
}

/// One instance of the ensemble: what events.csv says and what the engine runs.
#[derive(Clone, Debug)]
pub struct Member {
    pub condition: Condition,
    pub instance: SensingInstance,
    /// Per map-based detector slot: what the map said at the observed yaw.
    pub lookups: Vec<Option<Lookup>>,
}

/// A maneuver with what events.csv says of it: the soil (c_S, d_S, mu_SN), yaw and steering input, and its part.
type Entry = (Maneuver, Option<[f64; 3]>, Option<f64>, Option<f64>, Part);

/// Every instance of the study, in index order.
pub fn ensemble(study: &SensingStudy) -> Vec<Member> {
    let s = &study.spec;
    let t = &s.soil_trips;
    let mut maneuvers: Vec<Entry> = vec![];
    let split = s.split.method;
    let soil_part = |ijk: usize| match split {
        SplitMethod::None => Part::Both,
        SplitMethod::SoilCheckerboard if ijk % 2 == 1 => Part::Evaluation,
        SplitMethod::SoilCheckerboard => Part::Tuning,
    };
    for (i, c_s) in t.c_s_npm.values().into_iter().enumerate() {
        for (j, d_s) in t.d_s_nspm.values().into_iter().enumerate() {
            for (k, mu) in t.mu_sn.values().into_iter().enumerate() {
                let part = soil_part(i + j + k);
                let soil = SoilParams::from_file(&SoilFile::bed(c_s, d_s, mu, study.v_eps_mps, Default::default()));
                for v in t.speed_mps.values() {
                    for y in t.yaw_deg.values() {
                        maneuvers.push((
                            Maneuver::SoilTrip { soil, speed_mps: v, yaw_rad: y.to_radians() },
                            Some([c_s, d_s, mu]),
                            Some(y),
                            None,
                            part,
                        ));
                    }
                }
            }
        }
    }
    if let Some(g) = &s.misuse.step_steer {
        for v in g.speed_mps.values() {
            for d in g.steer_deg.values() {
                let m = Maneuver::StepSteer {
                    speed_mps: v,
                    steer_rad: d.to_radians(),
                    start_s: g.start_s,
                    ramp_s: g.ramp_s,
                    t_end_s: g.t_end_s,
                };
                {
                    let part = soil_part(maneuvers.len());
                    maneuvers.push((m, None, None, Some(d), part));
                }
            }
        }
    }
    if let Some(g) = &s.misuse.sine_with_dwell {
        for v in g.speed_mps.values() {
            for d in g.steer_deg.values() {
                let m = Maneuver::SineWithDwell {
                    speed_mps: v,
                    steer_rad: d.to_radians(),
                    start_s: g.start_s,
                    freq_hz: g.freq_hz,
                    dwell_s: g.dwell_s,
                    t_end_s: g.t_end_s,
                };
                {
                    let part = soil_part(maneuvers.len());
                    maneuvers.push((m, None, None, Some(d), part));
                }
            }
        }
    }
    if let Some(g) = &s.misuse.fishhook {
        for v in g.speed_mps.values() {
            for d in g.steer_deg.values() {
                let m = Maneuver::Fishhook {
                    speed_mps: v,
                    steer_rad: d.to_radians(),
                    start_s: g.start_s,
                    ramp_s: g.ramp_s,
                    dwell_s: g.dwell_s,
                    t_end_s: g.t_end_s,
                };
                let part = soil_part(maneuvers.len());
                maneuvers.push((m, None, None, Some(d), part));
            }
        }
    }
    // Kerb strikes: soil trips on the kerb-like bed, listed apart from the soil grid's.
    let first_kerb = maneuvers.len();
    if let Some(g) = &s.misuse.kerb_strike {
        let soil = SoilParams::from_file(&SoilFile::bed(g.c_s_npm, g.d_s_nspm, g.mu_sn, study.v_eps_mps, Default::default()));
        for v in g.speed_mps.values() {
            for y in g.yaw_deg.values() {
                let part = soil_part(maneuvers.len());
                maneuvers.push((Maneuver::SoilTrip { soil, speed_mps: v, yaw_rad: y.to_radians() }, None, Some(y), None, part));
            }
        }
    }
    let u = &s.unit;
    maneuvers
        .into_iter()
        .enumerate()
        .map(|(index, (m, soil, yaw, steer, part))| {
            let seed = instance_seed(s.seed, index);
            // The unit's own errors come from a second stream of the instance.
            let e = pcg_hash(seed ^ 0x6a09_e667);
            let bias = (2.0 * uniform01::<f64>(e, 0) - 1.0) * u.gyro_bias_radps;
            let bias_hat = bias + (2.0 * uniform01::<f64>(e, 1) - 1.0) * u.bias_estimate_error_radps;
            let acc_bias = [2, 3].map(|k| (2.0 * uniform01::<f64>(e, k) - 1.0) * u.acc_bias_error_mps2);
            // True lateral speed (chassis y) and yaw at event start: the sled's
            // for a soil trip; driving straight ahead (psi 90 deg) on the road.
            let (v_y, psi) = match m {
                Maneuver::SoilTrip { speed_mps, yaw_rad, .. } => (-speed_mps * yaw_rad.cos(), yaw_rad.to_degrees()),
                _ => (0.0, 90.0),
            };
            let v_y_hat = v_y + u.v_y_error_mps * gaussian::<f64>(e, 1);
            let yaw_hat = psi + u.yaw_error_deg * gaussian::<f64>(e, 2);
            let mut v_crit = [0.0; MAX_DETECTORS];
            let mut lookups = vec![None; study.detectors.len()];
            for (slot, d) in study.detectors.iter().enumerate() {
                if let Some(map) = &d.map {
                    let (v, l) = map.critical_lateral_speed(yaw_hat);
                    v_crit[slot] = v;
                    lookups[slot] = Some(l);
                }
                if d.soil_map.is_some() {
                    // Armed after the run, once the observer's features are
                    // known (evaluate::arm_observers): a fitted detector's
                    // settings all armed online, an unfitted one's never.
                    v_crit[slot] = if d.observer().is_some() { -1.0 } else { 1.0 } * super::map_lookup::ARM_SENTINEL_MPS;
                }
            }
            let (c_s, d_s, mu) = match soil {
                Some([a, b, c]) => (Some(a), Some(b), Some(c)),
                None => (None, None, None),
            };
            Member {
                condition: Condition {
                    index,
                    maneuver: if index >= first_kerb { "kerb_strike".into() } else { m.name().into() },
                    c_s_npm: c_s,
                    d_s_nspm: d_s,
                    mu_sn: mu,
                    speed_mps: m.speed_mps(),
                    yaw_deg: yaw,
                    steer_deg: steer,
                    gyro_bias_radps: bias,
                    bias_hat_radps: bias_hat,
                    v_y_hat_mps: v_y_hat,
                    yaw_hat_deg: yaw_hat,
                    part,
                },
                instance: SensingInstance {
                    maneuver: m,
                    seed,
                    gyro_bias_radps: bias,
                    bias_hat_radps: bias_hat,
                    acc_bias_mps2: acc_bias,
                    v_y_hat_mps: v_y_hat,
                    v_crit_lat_mps: v_crit,
                },
                lookups,
            }
        })
        .collect()
}
