//! Simplified model: one rigid body in the roll plane (docs/model.md "Simplified
//! model", docs/scenario.md "The two fidelities").
//!
//! Lateral Y, vertical Z and roll phi of the whole vehicle (mass m, roll
//! inertia I_x); two lumped contacts at chassis y = +-s/2, each standing for
//! the two wheels of its side: one representative wheel's tire and soil,
//! doubled. The sled speed enters as v cos psi; the forward part v sin psi
//! rolls freely (it sets the tire's transport velocity and the direction of
//! the soil shear, and is held constant). Suspension: rigid (a documented
//! choice: the model is the cheap one; its roll stiffness is the tires').
//!
//! `shaders/simplified.wgsl` mirrors this file function by function.

use super::chassis_contact::chassis_point_force;
use super::implicit::implicit_scale;
use super::params::VehicleParams;
use super::soil::{
    advance_deformation, bulldozing_force, shear_depths, shear_force, soil_contact, track_max_sinkage, SoilContact, SoilParams,
};
use super::tmeasy::{combined_force, curve_at_load};
use super::Observation;
use crate::physics::real::Real;
use nalgebra::Vector3;

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SimplifiedState<T> {
    /// CoG lateral and vertical position, ground frame [m].
    pub y: T,
    pub z: T,
    /// Roll angle [rad], positive lifts the left side.
    pub phi: T,
    pub vy: T,
    pub vz: T,
    /// Roll rate [rad/s].
    pub wx: T,
    /// Forward speed v sin psi, held [m/s].
    pub u: T,
    /// Soil deformation under the left [0] and right [1] wheels [m].
    pub z_s: [T; 2],
    /// Largest soil deformation so far (soil_plasticity) [m].
    pub z_max: [T; 2],
}

#[derive(Clone, Copy, Debug, Default)]
pub struct SimplifiedRates<T> {
    pub ay: T,
    pub az: T,
    pub alpha: T,
    pub soil: [SoilContact<T>; 2],
    /// Fastest sideways sliding of a loaded contact patch [m/s] (Observation::slide).
    pub slide: T,
}

/// Where a chassis-frame point (y_c, z_c) of the roll plane is and how fast it
/// moves: (Y, Z, v_Y, v_Z) in the ground frame.
#[inline]
fn point_kinematics<T: Real>(st: &SimplifiedState<T>, yc: T, zc: T) -> (T, T, T, T) {
    let (s, c) = (st.phi.sin(), st.phi.cos());
    let ry = yc * c - zc * s;
    let rz = yc * s + zc * c;
    (ry, rz, st.vy - st.wx * rz, st.vz + st.wx * ry)
}

pub fn simplified_initial_state<T: Real>(p: &VehicleParams<T>, speed: T, yaw: T) -> SimplifiedState<T> {
    SimplifiedState {
        y: T::zero(),
        z: p.cog_height,
        phi: T::zero(),
        vy: -speed * yaw.cos(),
        vz: T::zero(),
        wx: T::zero(),
        u: speed * yaw.sin(),
        z_s: [T::zero(); 2],
        z_max: [T::zero(); 2],
    }
}

/// Contact of side `j` (0 left, 1 right): force (F_Y, F_Z) on the body, its
/// roll moment about the CoG, the soil rates, and how fast the loaded patch
/// slides sideways, |v_Y| (0 unloaded; Observation::slide). T1-T5, S1-S4 as
/// in the full model, for one wheel, times two.
pub fn side_contact<T: Real>(
    p: &VehicleParams<T>,
    soil: &SoilParams<T>,
    st: &SimplifiedState<T>,
    j: usize,
    h: T,
) -> (T, T, T, SoilContact<T>, T) {
    let t = &p.tire;
    let two = T::c(2.0);
    let side = if j == 0 { T::one() } else { -T::one() };
    // Undeformed tire bottom: static deflection below the ground at rest.
    let dz0 = (p.corners[0].dz0 + p.corners[2].dz0) * T::c(0.5);
    let (ry, rz, vy, vz) = point_kinematics(st, side * p.track * T::c(0.5), -(p.cog_height + dz0));
    let dz_geo = -(st.z + rz);
    let sc = soil_contact(soil, t.a1, t.a2, t.dz, st.z_s[j], st.z_max[j], dz_geo, -vz); // S1, S2, T5
    if sc.fz <= T::zero() {
        return (T::zero(), T::zero(), T::zero(), sc, T::zero());
    }
    let q_load = sc.fz / t.fz_nom;
    let cx = curve_at_load(&t.x, q_load); // T2
    let cy = curve_at_load(&t.y, q_load);
    // T1 with the wheel rolling freely forward: s_x = 0, v_T = |u| + v_N.
    let v_t = st.u.abs() + t.v_n;
    let f = combined_force(T::zero(), -vy / v_t, &cx, &cy); // T3, T4
    let (_, fsy, ks) = shear_force(soil, st.z_s[j], sc.fz, t.fz_nom, st.u, vy); // S3
    let (fby, kb) = bulldozing_force(soil, st.z_s[j], vy); // effect: bulldozing
                                                           // Stiffness of the lateral contact of both wheels (see full.rs).
    let inv_m = T::c(4.0) * (T::one() / p.mass + p.cog_height * p.cog_height / p.inertia.xx);
    let scale = implicit_scale(h * two * (f.ky / v_t + ks + kb) * inv_m);
    let fy_tire = two * f.fy * scale;
    let fy_soil = two * fsy * scale;
    let fy_bull = two * fby * scale;
    let fz = two * sc.fz;
    // Tire force at the contact point on the deformed surface, soil force 2 z_S/3 below (S4).
    let z_contact = -st.z_s[j] - st.z;
    let (depth_x, depth_y) = shear_depths(st.z_s[j]);
    let moment = ry * fz - z_contact * fy_tire - (z_contact - depth_y) * fy_soil - (z_contact - depth_x) * fy_bull;
    (fy_tire + fy_soil + fy_bull, fz, moment, sc, vy.abs())
}

pub fn simplified_rates<T: Real>(p: &VehicleParams<T>, soil: &SoilParams<T>, st: &SimplifiedState<T>, h: T) -> SimplifiedRates<T> {
    let mut fy = T::zero();
    let mut fz = -p.mass * p.gravity;
    let mut mx = T::zero();
    let mut rates = SimplifiedRates::default();
    for j in 0..2 {
        let (a, b, m, sc, slide) = side_contact(p, soil, st, j, h);
        fy += a;
        fz += b;
        mx += m;
        rates.soil[j] = sc;
        rates.slide = rates.slide.max(slide);
    }
    // Chassis points projected onto the roll plane (each keeps its own stiffness).
    for k in 0..p.n_points {
        let pt = &p.points[k];
        let (ry, rz, vy, vz) = point_kinematics(st, pt.y, pt.z);
        let f = chassis_point_force(p, st.z + rz, &Vector3::new(T::zero(), vy, vz), h);
        fy += f.y;
        fz += f.z;
        mx += ry * f.z - rz * f.y;
    }
    rates.ay = fy / p.mass;
    rates.az = fz / p.mass;
    rates.alpha = mx / p.inertia.xx;
    rates
}

/// The same integrator as the full model: semi-implicit Euler, linearly-implicit soil.
pub fn simplified_step<T: Real>(p: &VehicleParams<T>, soil: &SoilParams<T>, st: &mut SimplifiedState<T>, h: T) -> SimplifiedRates<T> {
    let r = simplified_rates(p, soil, st, h);
    st.vy += r.ay * h;
    st.vz += r.az * h;
    st.wx += r.alpha * h;
    st.y += st.vy * h;
    st.z += st.vz * h;
    st.phi += st.wx * h;
    for j in 0..2 {
        st.z_s[j] = advance_deformation(st.z_s[j], &r.soil[j], h);
        st.z_max[j] = track_max_sinkage(st.z_max[j], st.z_s[j]);
    }
    r
}

pub fn simplified_observe<T: Real>(p: &VehicleParams<T>, st: &SimplifiedState<T>, r: &SimplifiedRates<T>) -> Observation<T> {
    let (s, c) = (st.phi.sin(), st.phi.cos());
    let ps = &p.sensor_position;
    let az_g = r.az + p.gravity;
    let w2 = st.wx * st.wx;
    let acc = Vector3::new(T::zero(), r.ay * c + az_g * s - r.alpha * ps.z - w2 * ps.y, -r.ay * s + az_g * c + r.alpha * ps.y - w2 * ps.z);
    let finite = [st.y, st.z, st.phi, st.vy, st.vz, st.wx, st.z_s[0], st.z_s[1]].iter().all(|x| x.finite());
    let physical = st.vy.abs() < T::c(100.0) && st.wx.abs() < T::c(500.0) && st.z.abs() < T::c(10.0);
    Observation {
        phi: st.phi,
        gyro: Vector3::new(st.wx, T::zero(), T::zero()),
        acc,
        speed: (st.vy * st.vy + st.vz * st.vz + st.u * st.u).sqrt(),
        lateral: st.y,
        slide: r.slide,
        diverged: !(finite && physical),
    }
}
