//! Data files to model parameters: a vehicle file to `VehicleParams<T>`
//! (static equilibrium, effective masses) and a soil file to `SoilParams<T>`.
//! Here, not in physics/, so that the physics knows nothing of files.

use super::vehicle::TireCurves;
use super::{SoilFile, VehicleFile};
use crate::physics::params::*;
use crate::physics::real::Real;
use crate::physics::rigid_body::Inertia;
use crate::physics::soil::SoilParams;
use crate::physics::tmeasy::{static_deflection, vertical_coefficients, Curve, CurvePair, TireParams};
use crate::physics::{MAX_CHASSIS_POINTS, MAX_PLANE_POINTS};
use nalgebra::Vector3;

fn curves<T: Real>(c: &TireCurves) -> CurvePair<T> {
    let at = |i: usize| Curve { df0: T::c(c.df0_n[i]), fm: T::c(c.fm_n[i]), sm: T::c(c.sm[i]), fs: T::c(c.fs_n[i]), ss: T::c(c.ss[i]) };
    CurvePair { at_nom: at(0), at_2nom: at(1) }
}

impl<T: Real> VehicleParams<T> {
    pub fn from_file(v: &VehicleFile) -> Self {
        let g = GRAVITY_MPS2;
        let m = v.body.mass_kg;
        let mw = v.wheel.mass_kg;
        let mc = m - 4.0 * mw;
        let l = v.geometry.wheel_base_m;
        let a = v.body.cog_to_front_axle_m;
        let b = l - a;
        let s = v.geometry.track_m;
        let t = &v.tire;
        let (a1, a2) = vertical_coefficients(t.vertical_stiffness_at_nom_npm, t.vertical_stiffness_at_2nom_npm, t.fz_nom_n);
        // Static wheel loads from the axle load split, per wheel.
        let loads = [m * g * b / l / 2.0, m * g * b / l / 2.0, m * g * a / l / 2.0, m * g * a / l / 2.0];
        let dz0: Vec<f64> = loads.iter().map(|&f| static_deflection(a1, a2, f)).collect();
        let centre_height: Vec<f64> = dz0.iter().map(|d| t.unloaded_radius_m - d).collect();
        // Chassis CoG from the whole-vehicle CoG less the four wheels.
        let hc = (m * v.body.cog_height_m - mw * centre_height.iter().sum::<f64>()) / mc;
        let xc = -(mw * (2.0 * a - 2.0 * b)) / mc;
        let xs = [a - xc, a - xc, -b - xc, -b - xc];
        let ys = [s / 2.0, -s / 2.0, s / 2.0, -s / 2.0];
        // Each axle's guide tilt, tan theta = h_rc / (s/2) (docs/model.md "Suspension kinematics").
        let tilt = [v.suspension.roll_centre_height_front_m, v.suspension.roll_centre_height_rear_m].map(|h_rc| h_rc / (s / 2.0));
        let arbs = [
            v.suspension.anti_roll_front_nmprad,
            v.suspension.anti_roll_front_nmprad,
            v.suspension.anti_roll_rear_nmprad,
            v.suspension.anti_roll_rear_nmprad,
        ];
        let ib = &v.body;
        // Conservative inverse effective mass at a contact point r for direction e:
        // 4 (1/m + (r x e)^T I^-1 (r x e)), the 4 standing for contacts acting in parallel.
        let inv_m = |r: [f64; 3], e: [f64; 3]| {
            let rx = [r[1] * e[2] - r[2] * e[1], r[2] * e[0] - r[0] * e[2], r[0] * e[1] - r[1] * e[0]];
            4.0 * (1.0 / m + rx[0] * rx[0] / ib.inertia_xx_kgm2 + rx[1] * rx[1] / ib.inertia_yy_kgm2 + rx[2] * rx[2] / ib.inertia_zz_kgm2)
        };
        let corners = std::array::from_fn(|i| {
            let r = [xs[i], ys[i], -v.body.cog_height_m];
            Corner {
                x: T::c(xs[i]),
                y: T::c(ys[i]),
                z0: T::c(centre_height[i] - hc),
                preload: T::c(loads[i] - mw * g),
                load0: T::c(loads[i]),
                dz0: T::c(dz0[i]),
                arb: T::c(arbs[i] / (s * s)),
                inv_m_x: T::c(inv_m(r, [1.0, 0.0, 0.0])),
                // The chassis' part; the wheel's own along its guide is added
                // where the guide's turn is known (full::wheel_contact).
                inv_m_y: T::c(inv_m(r, [0.0, 1.0, 0.0])),
                guide_tan: T::c(ys[i].signum() * tilt[i / 2]),
            }
        });
        let cc = &v.chassis_contact;
        let mut points = [Vector3::zeros(); MAX_CHASSIS_POINTS];
        let mut worst = 0.0f64;
        for (i, p) in cc.points_m.iter().enumerate() {
            points[i] = Vector3::new(T::c(p[0]), T::c(p[1]), T::c(p[2]));
            worst = worst.max(inv_m(*p, [1.0, 0.0, 0.0])).max(inv_m(*p, [0.0, 1.0, 0.0]));
        }
        let mut plane_points = [PlanePoint { y: T::zero(), z: T::zero(), weight: T::zero() }; MAX_PLANE_POINTS];
        let mut n_plane = 0;
        for (i, p) in cc.points_m.iter().enumerate() {
            let same = |q: &[f64; 3]| q[1] == p[1] && q[2] == p[2];
            if !cc.points_m[..i].iter().any(same) {
                // The vehicle file's check keeps the distinct (y, z) within MAX_PLANE_POINTS.
                let weight = T::c(cc.points_m.iter().filter(|q| same(q)).count() as f64);
                plane_points[n_plane] = PlanePoint { y: T::c(p[1]), z: T::c(p[2]), weight };
                n_plane += 1;
            }
        }
        VehicleParams {
            mass: T::c(m),
            mass_chassis: T::c(mc),
            inertia: Inertia {
                xx: T::c(ib.inertia_xx_kgm2),
                yy: T::c(ib.inertia_yy_kgm2),
                zz: T::c(ib.inertia_zz_kgm2),
                xz: T::c(ib.inertia_xz_kgm2),
            },
            cog_height: T::c(v.body.cog_height_m),
            chassis_cog_height: T::c(hc),
            track: T::c(s),
            wheel_base: T::c(l),
            wheel_mass: T::c(mw),
            wheel_spin_inertia: T::c(v.wheel.spin_inertia_kgm2),
            spring: T::c(v.suspension.spring_npm),
            damper: T::c(v.suspension.damper_nspm),
            bump_travel: T::c(v.suspension.bump_travel_m),
            rebound_travel: T::c(v.suspension.rebound_travel_m),
            stop_stiffness: T::c(v.suspension.stop_stiffness_npm),
            corners,
            tire: TireParams {
                fz_nom: T::c(t.fz_nom_n),
                x: curves(&t.longitudinal),
                y: curves(&t.lateral),
                r0: T::c(t.unloaded_radius_m),
                a1: T::c(a1),
                a2: T::c(a2),
                dz: T::c(t.vertical_damping_nspm),
                v_n: T::c(t.v_n_mps),
                trail0: T::c(t.trail_m),
                f_r: T::c(t.rolling_resistance),
            },
            contact_stiffness: T::c(cc.stiffness_npm),
            contact_damping: T::c(cc.damping_nspm),
            contact_friction: T::c(cc.friction),
            contact_v_eps: T::c(cc.v_eps_mps),
            contact_inv_m: T::c(worst),
            n_points: cc.points_m.len(),
            points,
            plane_points,
            sensor_position: Vector3::new(T::c(v.sensor.position_m[0]), T::c(v.sensor.position_m[1]), T::c(v.sensor.position_m[2])),
            gravity: T::c(g),
            lateral_field: T::zero(),
            steering_ratio: T::c(v.steering.ratio),
            drive_max_torque: T::c(v.drive.max_torque_nm),
            drive_kp: T::c(v.drive.kp_nmspm),
            drive_ki: T::c(v.drive.ki_nmpm),
        }
    }
}

impl<T: Real> SoilParams<T> {
    pub fn from_file(s: &SoilFile) -> Self {
        SoilParams {
            rigid: s.rigid,
            c_s: T::c(s.c_s_npm),
            d_s: T::c(s.d_s_nspm),
            mu_sn: T::c(s.mu_sn),
            v_eps: T::c(s.v_eps_mps),
            shear_on_slip: s.shear_velocity == super::soil::ShearVelocity::Slip,
            effects: s.effects.cast(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_roll_plane_outline_merges_points_that_differ_only_in_x() {
        let v = VehicleFile::load("scaled-suv").unwrap();
        let p = VehicleParams::<f64>::from_file(&v);
        let used: Vec<_> = p.plane_points.iter().filter(|q| q.weight > 0.0).collect();
        // 12 points: sills, belt line and roof edges, front and rear, left and right.
        assert_eq!(used.len(), 6);
        assert!(used.iter().all(|q| q.weight == 2.0));
        assert_eq!(p.plane_points.iter().map(|q| q.weight).sum::<f64>(), p.n_points as f64);
        assert_eq!((used[0].y, used[0].z), (0.20, -0.07));
        // Padding after the used ones only.
        assert!(p.plane_points[6..].iter().all(|q| q.weight == 0.0));
    }
}
