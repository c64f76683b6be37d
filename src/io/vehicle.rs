//! The vehicle data file (`studies/vehicles/*.toml`): parse and validate.
//!
//! Every physical number of a vehicle lives in its file; this module only
//! reads, checks and names them. SI units, unit suffixes in the field names.

use super::error::{read_toml, Checker, DataError};
use serde::Deserialize;
use std::path::{Path, PathBuf};

#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct VehicleFile {
    pub name: String,
    #[serde(default)]
    pub description: String,
    pub body: Body,
    pub geometry: Geometry,
    pub wheel: Wheel,
    pub suspension: Suspension,
    pub tire: Tire,
    pub chassis_contact: ChassisContact,
    pub sensor: Sensor,
    pub steering: Steering,
    pub drive: Drive,
}

#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Steering {
    /// Front-wheel steer angle per unit of steering (servo) input [-].
    pub ratio: f64,
}

/// Rear-wheel drive through an open differential, from a PI speed controller.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Drive {
    pub max_torque_nm: f64,
    /// Proportional gain [N m per m/s of speed error].
    pub kp_nmspm: f64,
    /// Integral gain [N m per m of integrated speed error].
    pub ki_nmpm: f64,
}

#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Body {
    /// Total vehicle mass, wheels included.
    pub mass_kg: f64,
    /// Height of the whole vehicle's CoG above the ground at rest.
    pub cog_height_m: f64,
    /// Longitudinal distance from the CoG forward to the front axle.
    pub cog_to_front_axle_m: f64,
    pub inertia_xx_kgm2: f64,
    pub inertia_yy_kgm2: f64,
    pub inertia_zz_kgm2: f64,
    #[serde(default)]
    pub inertia_xz_kgm2: f64,
}

#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Geometry {
    pub wheel_base_m: f64,
    pub track_m: f64,
}

#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Wheel {
    /// Unsprung mass of one corner.
    pub mass_kg: f64,
    /// Spin inertia of one wheel about its axle.
    pub spin_inertia_kgm2: f64,
}

#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Suspension {
    pub spring_npm: f64,
    pub damper_nspm: f64,
    /// Roll stiffness of the front anti-roll bar.
    pub anti_roll_front_nmprad: f64,
    pub anti_roll_rear_nmprad: f64,
    /// Free travel from the static position before the bump stop engages (compression).
    pub bump_travel_m: f64,
    /// Free travel from the static position before the rebound stop engages (extension).
    pub rebound_travel_m: f64,
    pub stop_stiffness_npm: f64,
    /// Kinematic roll centre height of each axle above the ground at the
    /// design position [m]: each wheel travels on a guide tilted so that the
    /// normal to its path through the contact patch meets the vehicle's
    /// centre plane at this height (tan theta = h_rc / (s/2)).
    pub roll_centre_height_front_m: f64,
    pub roll_centre_height_rear_m: f64,
}

#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Tire {
    pub unloaded_radius_m: f64,
    /// Nominal load F_zN of the characteristic data (the second level is 2 F_zN).
    pub fz_nom_n: f64,
    pub vertical_stiffness_at_nom_npm: f64,
    pub vertical_stiffness_at_2nom_npm: f64,
    pub vertical_damping_nspm: f64,
    /// Numerical velocity v_N that keeps the slips of T1 finite.
    pub v_n_mps: f64,
    pub trail_m: f64,
    pub rolling_resistance: f64,
    pub longitudinal: TireCurves,
    pub lateral: TireCurves,
}

/// One direction's TMeasy characteristic at [F_zN, 2 F_zN].
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TireCurves {
    pub df0_n: [f64; 2],
    pub fm_n: [f64; 2],
    pub sm: [f64; 2],
    pub fs_n: [f64; 2],
    pub ss: [f64; 2],
}

#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ChassisContact {
    pub stiffness_npm: f64,
    pub damping_nspm: f64,
    pub friction: f64,
    pub v_eps_mps: f64,
    /// Contact points in the chassis frame relative to the CoG (x fwd, y left, z up).
    pub points_m: Vec<[f64; 3]>,
}

#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Sensor {
    /// Default IMU position relative to the CoG, chassis frame.
    pub position_m: [f64; 3],
}

/// Vehicles known by name: `NAME` means `studies/vehicles/NAME.toml`.
pub fn vehicles_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("studies").join("vehicles")
}

/// Resolves a vehicle name (`scaled-suv`) or a path to its file.
pub fn resolve_vehicle(name_or_path: &str) -> Result<PathBuf, DataError> {
    let p = Path::new(name_or_path);
    if p.is_file() {
        return Ok(p.to_path_buf());
    }
    let named = vehicles_dir().join(format!("{name_or_path}.toml"));
    if named.is_file() {
        return Ok(named);
    }
    let mut known: Vec<String> = std::fs::read_dir(vehicles_dir())
        .map(|d| d.filter_map(|e| e.ok()).filter_map(|e| e.path().file_stem().map(|s| s.to_string_lossy().into_owned())).collect())
        .unwrap_or_default();
    known.sort();
    Err(DataError::UnknownVehicle { name: name_or_path.to_string(), known: known.join(", ") })
}

impl VehicleFile {
    /// Loads a vehicle by name or path and validates every field.
    pub fn load(name_or_path: &str) -> Result<Self, DataError> {
        let file = resolve_vehicle(name_or_path)?;
        let v: VehicleFile = read_toml(&file)?;
        v.validate(&file)?;
        Ok(v)
    }

    pub fn validate(&self, file: &Path) -> Result<(), DataError> {
        let c = Checker { file };
        let b = &self.body;
        c.positive("body.mass_kg", b.mass_kg)?;
        c.positive("body.cog_height_m", b.cog_height_m)?;
        c.positive("body.inertia_xx_kgm2", b.inertia_xx_kgm2)?;
        c.positive("body.inertia_yy_kgm2", b.inertia_yy_kgm2)?;
        c.positive("body.inertia_zz_kgm2", b.inertia_zz_kgm2)?;
        c.finite("body.inertia_xz_kgm2", b.inertia_xz_kgm2)?;
        c.rule(
            "body.inertia_xz_kgm2",
            b.inertia_xz_kgm2 * b.inertia_xz_kgm2 < b.inertia_xx_kgm2 * b.inertia_zz_kgm2,
            "inertia tensor is not positive definite",
        )?;
        let g = &self.geometry;
        c.positive("geometry.wheel_base_m", g.wheel_base_m)?;
        c.positive("geometry.track_m", g.track_m)?;
        c.range("body.cog_to_front_axle_m", b.cog_to_front_axle_m, 0.0, g.wheel_base_m)?;
        let w = &self.wheel;
        c.positive("wheel.mass_kg", w.mass_kg)?;
        c.rule("wheel.mass_kg", 4.0 * w.mass_kg < b.mass_kg, "four wheels weigh more than the whole vehicle")?;
        c.positive("wheel.spin_inertia_kgm2", w.spin_inertia_kgm2)?;
        let s = &self.suspension;
        c.positive("suspension.spring_npm", s.spring_npm)?;
        c.non_negative("suspension.damper_nspm", s.damper_nspm)?;
        c.non_negative("suspension.anti_roll_front_nmprad", s.anti_roll_front_nmprad)?;
        c.non_negative("suspension.anti_roll_rear_nmprad", s.anti_roll_rear_nmprad)?;
        c.positive("suspension.bump_travel_m", s.bump_travel_m)?;
        c.positive("suspension.rebound_travel_m", s.rebound_travel_m)?;
        c.non_negative("suspension.stop_stiffness_npm", s.stop_stiffness_npm)?;
        for (name, h) in [
            ("suspension.roll_centre_height_front_m", s.roll_centre_height_front_m),
            ("suspension.roll_centre_height_rear_m", s.roll_centre_height_rear_m),
        ] {
            c.finite(name, h)?;
            c.rule(
                name,
                h.abs() < 0.5 * self.geometry.track_m,
                "must lie within half the track of the ground (a guide tilted less than 45 deg)",
            )?;
        }
        let t = &self.tire;
        c.positive("tire.unloaded_radius_m", t.unloaded_radius_m)?;
        c.rule("tire.unloaded_radius_m", t.unloaded_radius_m < b.cog_height_m * 2.0, "wheel larger than the vehicle")?;
        c.positive("tire.fz_nom_n", t.fz_nom_n)?;
        c.positive("tire.vertical_stiffness_at_nom_npm", t.vertical_stiffness_at_nom_npm)?;
        c.positive("tire.vertical_stiffness_at_2nom_npm", t.vertical_stiffness_at_2nom_npm)?;
        c.rule(
            "tire.vertical_stiffness_at_2nom_npm",
            t.vertical_stiffness_at_2nom_npm >= t.vertical_stiffness_at_nom_npm
                && t.vertical_stiffness_at_2nom_npm < std::f64::consts::SQRT_2 * t.vertical_stiffness_at_nom_npm,
            "must lie in [c_N, sqrt(2) c_N) so that T5's a1 and a2 are real and non-negative",
        )?;
        c.non_negative("tire.vertical_damping_nspm", t.vertical_damping_nspm)?;
        c.positive("tire.v_n_mps", t.v_n_mps)?;
        c.non_negative("tire.trail_m", t.trail_m)?;
        c.range("tire.rolling_resistance", t.rolling_resistance, 0.0, 0.5)?;
        for (dir, cu) in [("tire.longitudinal", &t.longitudinal), ("tire.lateral", &t.lateral)] {
            for i in 0..2 {
                let at = if i == 0 { "[0] (at F_zN)" } else { "[1] (at 2 F_zN)" };
                c.positive(&format!("{dir}.df0_n{at}"), cu.df0_n[i])?;
                c.positive(&format!("{dir}.fm_n{at}"), cu.fm_n[i])?;
                c.positive(&format!("{dir}.sm{at}"), cu.sm[i])?;
                c.positive(&format!("{dir}.fs_n{at}"), cu.fs_n[i])?;
                c.positive(&format!("{dir}.ss{at}"), cu.ss[i])?;
                c.rule(&format!("{dir}.fs_n{at}"), cu.fs_n[i] <= cu.fm_n[i], "sliding force must not exceed the maximum force")?;
                c.rule(&format!("{dir}.ss{at}"), cu.ss[i] > cu.sm[i], "sliding slip must exceed the slip at the maximum")?;
            }
        }
        let k = &self.chassis_contact;
        c.positive("chassis_contact.stiffness_npm", k.stiffness_npm)?;
        c.non_negative("chassis_contact.damping_nspm", k.damping_nspm)?;
        c.non_negative("chassis_contact.friction", k.friction)?;
        c.positive("chassis_contact.v_eps_mps", k.v_eps_mps)?;
        c.rule("chassis_contact.points_m", !k.points_m.is_empty(), "needs at least one point")?;
        c.rule(
            "chassis_contact.points_m",
            k.points_m.len() <= crate::physics::MAX_CHASSIS_POINTS,
            format!("at most {} points", crate::physics::MAX_CHASSIS_POINTS),
        )?;
        for (i, p) in k.points_m.iter().enumerate() {
            for (j, x) in p.iter().enumerate() {
                c.finite(&format!("chassis_contact.points_m[{i}][{j}]"), *x)?;
            }
        }
        let mut outline: Vec<[f64; 2]> = k.points_m.iter().map(|p| [p[1], p[2]]).collect();
        outline.sort_by(|a, b| a.partial_cmp(b).expect("finite, checked above"));
        outline.dedup();
        c.rule(
            "chassis_contact.points_m",
            outline.len() <= crate::physics::MAX_PLANE_POINTS,
            format!(
                "the points have {} distinct (y, z); the simplified model's roll-plane outline takes at most {}",
                outline.len(),
                crate::physics::MAX_PLANE_POINTS
            ),
        )?;
        c.range("steering.ratio", self.steering.ratio, 0.0, 2.0)?;
        c.rule("steering.ratio", self.steering.ratio > 0.0, "must be > 0")?;
        c.positive("drive.max_torque_nm", self.drive.max_torque_nm)?;
        c.non_negative("drive.kp_nmspm", self.drive.kp_nmspm)?;
        c.non_negative("drive.ki_nmpm", self.drive.ki_nmpm)?;
        for (j, x) in self.sensor.position_m.iter().enumerate() {
            c.finite(&format!("sensor.position_m[{j}]"), *x)?;
        }
        Ok(())
    }

    /// Static stability factor s / (2 h).
    pub fn static_stability_factor(&self) -> f64 {
        self.geometry.track_m / (2.0 * self.body.cog_height_m)
    }

    /// Tire consistency notes (Rill's rule of T3 applied to the data), for a one-time log line.
    pub fn tire_consistency_notes(&self) -> Vec<String> {
        let mut out = vec![];
        for (dir, cu) in [("longitudinal", &self.tire.longitudinal), ("lateral", &self.tire.lateral)] {
            for i in 0..2 {
                let need = 2.0 * cu.fm_n[i] / cu.df0_n[i];
                if cu.sm[i] < need {
                    out.push(format!(
                        "tire {dir} [{i}]: dF0 < 2 F_M / s_M; s_M raised from {} to {need:.4} and s_S shifted alike (Rill's rule)",
                        cu.sm[i]
                    ));
                }
            }
        }
        out
    }
}
