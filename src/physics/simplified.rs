//! Simplified model: one rigid body in the roll plane (docs/model.md "Simplified
//! model", docs/scenario.md "The two fidelities").
//!
//! Lateral Y, vertical Z and roll phi of the sprung body (the chassis: mass
//! m_c = m - 4 m_w along its z axis, m across it, as in the full model whose
//! wheels move with the chassis sideways; roll inertia I_x); per side a wheel
//! pair at chassis y = +-s/2 on its own suspension travel along the chassis z
//! axis (unsprung mass 2 m_w), with the two corners' springs, dampers, stops
//! and anti-roll bars of the vehicle file (the same numbers the full model
//! uses), and one lumped contact standing for the two wheels of the side: one
//! representative wheel's tire and soil, doubled. The sled speed enters as
//! v cos psi; the forward part v sin psi rolls freely (it sets the tire's
//! transport velocity and the direction of the soil shear, and is held constant).
//!
//! `shaders/simplified.wgsl` mirrors this file function by function.

use super::chassis_contact::chassis_point_contact;
use super::implicit::{
    add_stiff, add_wheel_stiff, eliminate_wheel, implicit_share, implicit_system, solve_chassis, stiff_correction, wheel_block,
    wheel_change, ImplicitSystem, StiffDirection, VelocityChange, WheelBlock, STAGE_IMPLICIT_STEPS,
};
use super::params::VehicleParams;
use super::rigid_body::compensated_add;
use super::soil::{
    advance_deformation, bulldozing_force, deformation_from_midpoint, deformation_increment, shear_depths, shear_force, shear_velocity_x,
    soil_contact, track_max_sinkage, SoilContact, SoilParams,
};
use super::tmeasy::{curve_at_load, lateral_force, rolling_resistance};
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
    /// Forward speed, v sin psi at the start, slowed by the soil's
    /// longitudinal shear (the wheels roll freely) [m/s].
    pub u: T,
    /// Soil deformation under the left [0] and right [1] wheels [m].
    pub z_s: [T; 2],
    /// Largest soil deformation so far (soil_plasticity) [m].
    pub z_max: [T; 2],
    /// Wheel-pair centre z in the chassis frame [m] and its rate, per side.
    pub wz: [T; 2],
    pub wz_dot: [T; 2],
    /// The compensations of the integrated states (rigid_body.rs
    /// `compensated_add`; zero unless Real::COMPENSATED): of (y, z, phi), of
    /// (vy, vz, wx, u), of the travel, its rate and z_S.
    pub c_pos: [T; 3],
    pub c_vel: [T; 4],
    pub c_wz: [T; 2],
    pub c_wz_dot: [T; 2],
    pub c_z_s: [T; 2],
}

#[derive(Clone, Copy, Debug, Default)]
pub struct SimplifiedRates<T> {
    /// Forward (chassis x) acceleration.
    pub ax: T,
    pub ay: T,
    pub az: T,
    pub alpha: T,
    /// Suspension travel accelerations of the wheel pairs.
    pub wz_ddot: [T; 2],
    pub soil: [SoilContact<T>; 2],
    /// What settling reads (Observation::slide, full::settle_slide): the
    /// fastest sliding of anything touching the ground [m/s].
    pub slide: T,
    /// A chassis point's friction is stiff (implicit.rs).
    pub stiff_points: bool,
}

/// Where a chassis-frame point (y_c, z_c) of the roll plane is and how fast it
/// moves: (Y, Z, v_Y, v_Z) in the ground frame, relative to the CoG. `s`, `c`:
/// sin and cos of the roll angle, computed once per step (most of this model's cost).
#[inline]
fn point_kinematics<T: Real>(st: &SimplifiedState<T>, s: T, c: T, yc: T, zc: T) -> (T, T, T, T) {
    let ry = yc * c - zc * s;
    let rz = yc * s + zc * c;
    (ry, rz, st.vy - st.wx * rz, st.vz + st.wx * ry)
}

/// Static wheel-centre z of side j's corners (front j, rear j + 2), averaged.
#[inline]
fn side_z0<T: Real>(p: &VehicleParams<T>, j: usize) -> T {
    (p.corners[j].z0 + p.corners[j + 2].z0) * T::c(0.5)
}

/// Tilt of side j's wheel-pair guide (chassis y per unit z, outward on
/// compression): the mean of its two corners' (docs/model.md "Suspension kinematics").
#[inline]
fn side_guide_tan<T: Real>(p: &VehicleParams<T>, j: usize) -> T {
    (p.corners[j].guide_tan + p.corners[j + 2].guide_tan) * T::c(0.5)
}

/// Wheel-pair centre of side j in the chassis frame (y, z): on its guide
/// through the design position at track / 2.
#[inline]
fn side_centre<T: Real>(p: &VehicleParams<T>, st: &SimplifiedState<T>, j: usize) -> (T, T) {
    let side = if j == 0 { T::one() } else { -T::one() };
    (side * p.track * T::c(0.5) + side_guide_tan(p, j) * (st.wz[j] - side_z0(p, j)), st.wz[j])
}

/// The chassis at its static height, wheels at their static travel, tires at
/// their static deflection (docs/scenario.md), moving with the sled.
pub fn simplified_initial_state<T: Real>(p: &VehicleParams<T>, speed: T, yaw: T) -> SimplifiedState<T> {
    SimplifiedState {
        y: T::zero(),
        z: p.chassis_cog_height,
        phi: T::zero(),
        vy: -speed * yaw.cos(),
        vz: T::zero(),
        wx: T::zero(),
        u: speed * yaw.sin(),
        z_s: [T::zero(); 2],
        z_max: [T::zero(); 2],
        wz: [side_z0(p, 0), side_z0(p, 1)],
        wz_dot: [T::zero(); 2],
        c_pos: [T::zero(); 3],
        c_vel: [T::zero(); 4],
        c_wz: [T::zero(); 2],
        c_wz_dot: [T::zero(); 2],
        c_z_s: [T::zero(); 2],
    }
}

/// Suspension force of side j along chassis z (on the chassis +, on the
/// wheel pair -): the two corners' preload, springs, dampers, stops and
/// anti-roll bars (the full model's suspension_force, per side).
pub fn side_suspension_force<T: Real>(p: &VehicleParams<T>, st: &SimplifiedState<T>, j: usize) -> T {
    let other = 1 - j;
    let mut f = T::zero();
    for i in [j, j + 2] {
        let c = &p.corners[i];
        let travel = st.wz[j] - c.z0; // compression positive
        f += c.preload + p.spring * travel + p.damper * st.wz_dot[j];
        if travel > p.bump_travel {
            f += p.stop_stiffness * (travel - p.bump_travel);
        } else if travel < -p.rebound_travel {
            f += p.stop_stiffness * (travel + p.rebound_travel);
        }
        let oc = &p.corners[i ^ 1];
        f += c.arb * (travel - (st.wz[other] - oc.z0));
    }
    f
}

/// What the contact of one side gives: force (F_Y, F_Z) and roll moment about
/// the CoG in the ground frame, the forward force F_X, the soil rates, and how
/// fast the loaded patch slides sideways, |v_Y| (0 unloaded; Observation::slide).
#[derive(Clone, Copy, Debug, Default)]
pub struct SideContact<T: Real> {
    pub fy: T,
    pub fz: T,
    pub moment: T,
    pub soil: SoilContact<T>,
    pub slide: T,
    pub fx: T,
    /// Wheel-pair centre relative to the CoG, ground frame (Y, Z) [m].
    pub centre: (T, T),
    /// Contact point's height relative to the CoG, ground frame [m].
    pub arm_z: T,
    /// The lateral stiff direction (implicit.rs) over the roll plane's
    /// chassis-frame rates (v_y, v_z, omega_x) and the pair's travel; the
    /// implicit slope of the forward shear on u [N s/m].
    pub stiff_y: StiffDirection<T>,
    pub k_x: T,
}

/// Contact of side `j` (0 left, 1 right). T1-T5, S1-S4 as in the full model's
/// wheel_contact, for one wheel, times two.
/// `s`, `c`: sin and cos of the roll angle.
pub fn side_contact<T: Real>(
    p: &VehicleParams<T>,
    soil: &SoilParams<T>,
    st: &SimplifiedState<T>,
    s: T,
    c: T,
    j: usize,
    h: T,
) -> SideContact<T> {
    let t = &p.tire;
    let two = T::c(2.0);
    // Wheel centre: on its guide (chassis (tan theta, 1) per unit z travel).
    let (yc, zc) = side_centre(p, st, j);
    let (ry, rz, vy_w, vz_w) = point_kinematics(st, s, c, yc, zc);
    let gt = side_guide_tan(p, j);
    let (vy_w, vz_w) = (vy_w + (c * gt - s) * st.wz_dot[j], vz_w + (s * gt + c) * st.wz_dot[j]);
    let centre_z = st.z + rz;
    let centre = (ry, rz);
    if c < T::c(super::full::MIN_WHEEL_COS) {
        let sc = soil_contact(soil, t.a1, t.a2, t.dz, st.z_s[j], st.z_max[j], -T::one(), T::zero());
        return SideContact { soil: sc, centre, ..Default::default() };
    }
    // Deflection against the undeformed surface Z = 0 along the wheel plane.
    let dz_geo = t.r0 - centre_z / c;
    let sc = soil_contact(soil, t.a1, t.a2, t.dz, st.z_s[j], st.z_max[j], dz_geo, -vz_w / c); // S1, S2, T5
    if sc.fz <= T::zero() {
        return SideContact { soil: sc, centre, ..Default::default() };
    }
    // Contact point on the deformed surface, straight below the centre in the wheel plane.
    let r_s = (centre_z + st.z_s[j]) / c;
    let (ay_arm, az_arm) = (ry + s * r_s, rz - c * r_s);
    let vy = vy_w - st.wx * (az_arm - rz);
    let q_load = sc.fz / t.fz_nom;
    let cy = curve_at_load(&t.y, q_load); // T2
                                          // T1 with the wheel rolling freely forward: s_x = 0, v_T = |u| + v_N.
    let v_t = st.u.abs() + t.v_n;
    // Stiffness of the lateral contact of both wheels (see full.rs), plus the
    // wheel pair's own mobility along a tilted guide (the full model's inv_m_y).
    let j_travel = c * gt - s;
    let inv_m = T::c(4.0) * (T::one() / p.mass + p.cog_height * p.cog_height / p.inertia.xx)
        + j_travel * j_travel / ((T::one() + gt * gt) * two * p.wheel_mass);
    let (f_y, k_y) = lateral_force(-vy / v_t, &cy); // T3, T4 at s_x = 0
                                                    // The wheels roll freely (s_x = 0): their sliding velocity has no x part.
    let (fsx, fsy, ks) = shear_force(soil, st.z_s[j], sc.fz, t.fz_nom, shear_velocity_x(soil, st.u, st.u), vy); // S3
    let (fby, kb) = bulldozing_force(soil, st.z_s[j], vy); // effect: bulldozing
    let share = implicit_share(h * two * (k_y / v_t + ks + kb) * inv_m);
    let fy_tire = two * f_y;
    let fy_soil = two * fsy;
    let fy_bull = two * fby;
    let fz = two * sc.fz;
    // Tire force at the contact point, soil force 2 z_S/3 (bulldozing z_S/2) below it (S4).
    let (depth_x, depth_y) = shear_depths(st.z_s[j]);
    let moment = ay_arm * fz - az_arm * fy_tire - (az_arm - depth_y) * fy_soil - (az_arm - depth_x) * fy_bull;
    // Rolling resistance of the two free-rolling wheels (T7 as a force at the
    // patch, wheel speed u / r_0), so that the vehicle comes to rest as the full one.
    let f_roll = two * rolling_resistance(t, sc.fz, st.u / t.r0) / t.r0;
    // The forward shear of both wheels slows the whole vehicle (4 wheels' stiffness on m).
    let fx = two * fsx + f_roll;
    // The lateral sliding velocity's Jacobian in the coordinates whose mass
    // is block-diagonal (the full model's wheel_contact): the chassis feels
    // the part across the pair's guide and the moment about its centre,
    // the part along the guide moves the pair alone (its velocity along
    // the guide a rate of its own).
    let len = (T::one() + gt * gt).sqrt();
    let (ey, ez) = (j_travel / len, (s * gt + c) / len);
    let (py, pz) = (T::one() - ey * ey, -ez * ey); // ground Y less its part along the guide
    let stiff_y = StiffDirection {
        k: two * (k_y / v_t + ks + kb) * share,
        lin: Vector3::new(c * py + s * pz, -s * py + c * pz, ry * pz - rz * py - (az_arm - rz)),
        travel: ey,
        ..StiffDirection::default()
    };
    let k_x = two * ks * implicit_share(h * T::c(4.0) * ks / p.mass);
    SideContact { fy: fy_tire + fy_soil + fy_bull, fz, moment, soil: sc, slide: vy.abs(), fx, centre, arm_z: az_arm, stiff_y, k_x }
}

/// One side's share of the chassis' force and moment and what its wheel
/// pair's own travel equation needs (simplified_rates calls it per side).
#[derive(Clone, Copy, Debug)]
pub struct SideTerms<T: Real> {
    /// Force (ground Y, Z) and moment on the chassis.
    pub fy: T,
    pub fz: T,
    pub mx: T,
    /// Forward force of the side's soil shear and rolling resistance.
    pub fx: T,
    /// Contact force along the unit guide and the suspension force along it.
    pub along: T,
    pub susp: T,
    /// Unit guide (ground Y, Z) and the guide's length per unit of z travel.
    pub e: (T, T),
    pub len: T,
    pub centre: (T, T),
    pub soil: SoilContact<T>,
    pub slide: T,
}

pub fn side_terms<T: Real>(p: &VehicleParams<T>, st: &SimplifiedState<T>, sc: &SideContact<T>, s: T, c: T, j: usize) -> SideTerms<T> {
    let (g_y, g_z) = (p.lateral_field, -p.gravity); // gravity and the lateral field, ground frame
    let m_pair = T::c(2.0) * p.wheel_mass;
    let (ry, rz) = sc.centre;
    // Unit guide e in the ground frame; the suspension force is per unit
    // of z travel, fs / |g| along e (the full model's wheel_terms).
    let gt = side_guide_tan(p, j);
    let len = (T::one() + gt * gt).sqrt();
    let (ey, ez) = ((c * gt - s) / len, (s * gt + c) / len);
    let fs_e = side_suspension_force(p, st, j) / len;
    // Along the guide the contact force goes into the wheel pair's own
    // equation; across it, into the chassis; the guide passes on the
    // force's moment about the centre whole (the full model's wheel_terms).
    let f_along = ey * sc.fy + ez * sc.fz;
    // The wheel pair's weight across its guide, at its centre; its
    // chassis-z part goes into the chassis' force (0 for a vertical guide).
    let g_along = g_y * ey + g_z * ez;
    let (gy, gz) = ((g_y - ey * g_along) * m_pair, (g_z - ez * g_along) * m_pair);
    let g_cz = -s * gy + c * gz;
    SideTerms {
        fy: sc.fy + ey * (fs_e - f_along) - s * g_cz,
        fz: sc.fz + ez * (fs_e - f_along) + c * g_cz,
        mx: sc.moment + (ry * ez - rz * ey) * (fs_e - f_along) + ry * gz - rz * gy,
        fx: sc.fx,
        along: f_along,
        susp: fs_e,
        e: (ey, ez),
        len,
        centre: sc.centre,
        soil: sc.soil,
        slide: sc.slide,
    }
}

/// The wheel pair's travel acceleration z'' from its guide equation, once the
/// chassis' accelerations are known: m_pair |g| z'' along the unit guide e.
pub fn side_travel_acc<T: Real>(p: &VehicleParams<T>, st: &SimplifiedState<T>, r: &SimplifiedRates<T>, t: &SideTerms<T>) -> T {
    let (g_y, g_z) = (p.lateral_field, -p.gravity);
    let m_pair = T::c(2.0) * p.wheel_mass;
    let (ry, rz) = t.centre;
    let w2 = st.wx * st.wx;
    let (a_ty, a_tz) = (r.ay - r.alpha * rz - w2 * ry, r.az + r.alpha * ry - w2 * rz);
    let (ey, ez) = t.e;
    let rel = ey * (g_y - a_ty) + ez * (g_z - a_tz);
    ((t.along - t.susp) / m_pair + rel) / t.len
}

/// The rates of every coordinate: the contacts at this step's velocities,
/// and where one is stiff, at the predicted next velocities (implicit.rs).
pub fn simplified_rates<T: Real>(p: &VehicleParams<T>, soil: &SoilParams<T>, st: &SimplifiedState<T>, h: T) -> SimplifiedRates<T> {
    let (s, c) = (st.phi.sin(), st.phi.cos());
    let left = side_contact(p, soil, st, s, c, 0, h);
    let right = side_contact(p, soil, st, s, c, 1, h);
    let r = plane_rates(p, st, &left, &right, s, c, None, h);
    let zero = T::zero();
    if !(r.stiff_points || left.stiff_y.k > zero || right.stiff_y.k > zero || left.k_x > zero || right.k_x > zero) {
        return r;
    }
    let (du, dz, d_u) = predict_plane_change(p, st, &left, &right, &r, s, c, h);
    plane_rates(p, st, &fix_side(&left, &du, dz[0], d_u), &fix_side(&right, &du, dz[1], d_u), s, c, Some((&du, d_u)), h)
}

/// A side's contact with its stiff directions' forces at the predicted
/// velocities (lateral at the contact point, forward on u).
#[inline]
pub fn fix_side<T: Real>(sc: &SideContact<T>, du: &VelocityChange<T>, dz: T, d_u: T) -> SideContact<T> {
    let dy = stiff_correction(&sc.stiff_y, du, dz, T::zero());
    SideContact { fy: sc.fy + dy, moment: sc.moment - sc.arm_z * dy, fx: sc.fx - sc.k_x * d_u, ..*sc }
}

/// The rates from the two sides' contacts; the chassis outline's friction
/// at the predicted change (roll plane `du`, forward `d_u`) where given. The
/// two sides are two calls of side_terms, not a loop, in the WGSL twin:
/// llvmpipe keeps a loop-indexed local array in per-lane scratch memory,
/// which made the kernel 1.8x slower.
#[allow(clippy::too_many_arguments)]
pub fn plane_rates<T: Real>(
    p: &VehicleParams<T>,
    st: &SimplifiedState<T>,
    left: &SideContact<T>,
    right: &SideContact<T>,
    s: T,
    c: T,
    du: Option<(&VelocityChange<T>, T)>,
    h: T,
) -> SimplifiedRates<T> {
    let (g_y, g_z) = (p.lateral_field, -p.gravity); // gravity and the lateral field, ground frame
    let left = side_terms(p, st, left, s, c, 0);
    let right = side_terms(p, st, right, s, c, 1);
    let mut fy = left.fy + right.fy;
    let mut fz = left.fz + right.fz;
    let mut mx = left.mx + right.mx;
    let mut fx = left.fx + right.fx;
    let mut slide = left.slide.max(right.slide);
    let mut touching = left.soil.fz > T::zero() || right.soil.fz > T::zero();
    let mut stiff_points = false;
    // The chassis outline in the roll plane: each point stands for the
    // chassis points of its (y, z) (each keeps its own stiffness).
    for pt in &p.plane_points {
        if pt.weight == T::zero() {
            continue;
        }
        let (ry, rz, vy, vz) = point_kinematics(st, s, c, pt.y, pt.z);
        // The point also moves forward with u; its friction slows the vehicle.
        let pc = chassis_point_contact(p, st.z + rz, &Vector3::new(st.u, vy, vz), h);
        let mut f = pc.force;
        stiff_points = stiff_points || pc.k > T::zero();
        if let Some((du, d_u)) = du {
            // Friction at the predicted velocity (implicit.rs).
            f.x -= pc.k * d_u;
            f.y -= pc.k * (c * du.lin.x - s * du.lin.y - rz * du.lin.z);
        }
        let f = f * pt.weight;
        fx += f.x;
        fy += f.y;
        fz += f.z;
        mx += ry * f.z - rz * f.y;
        if st.z + rz < T::zero() {
            touching = true;
            slide = slide.max((st.u * st.u + vy * vy).sqrt());
        }
    }
    // Translational mass m across the chassis z axis, m_c along it (the wheel
    // pairs carry their own weight along their travel), as the full model.
    let f_cy = c * fy + s * fz;
    let f_cz = -s * fy + c * fz;
    let (g_cy, g_cz) = (c * g_y + s * g_z, -s * g_y + c * g_z);
    let a_cy = f_cy / p.mass + g_cy;
    let a_cz = f_cz / p.mass_chassis + g_cz;
    let mut rates = SimplifiedRates {
        ay: c * a_cy - s * a_cz,
        az: s * a_cy + c * a_cz,
        alpha: mx / p.inertia.xx,
        ax: fx / p.mass,
        soil: [left.soil, right.soil],
        // The roll plane's heading is x: the CoG's speed across it is v_y.
        slide: super::chassis_contact::settle_slide(slide, touching, st.vy),
        stiff_points,
        ..Default::default()
    };
    rates.wz_ddot = [side_travel_acc(p, st, &rates, &left), side_travel_acc(p, st, &rates, &right)];
    rates
}

/// The explicit acceleration of side j's wheel pair along its guide
/// (absolute: its attachment's plus its travel's; the full model's wheel_along_acc).
pub fn side_along_acc<T: Real>(
    p: &VehicleParams<T>,
    st: &SimplifiedState<T>,
    sc: &SideContact<T>,
    r: &SimplifiedRates<T>,
    s: T,
    c: T,
    j: usize,
) -> T {
    let gt = side_guide_tan(p, j);
    let len = (T::one() + gt * gt).sqrt();
    let (ry, rz) = sc.centre;
    let w2 = st.wx * st.wx;
    let (a_ty, a_tz) = (r.ay - r.alpha * rz - w2 * ry, r.az + r.alpha * ry - w2 * rz);
    (a_ty * (c * gt - s) + a_tz * (s * gt + c)) / len + len * r.wz_ddot[j]
}

/// One side's block (the pair's mass 2 m_w along its guide; no spin: a
/// unit placeholder) with its lateral stiff direction, eliminated.
pub fn side_stiff_block<T: Real>(
    p: &VehicleParams<T>,
    sys: &mut ImplicitSystem<T>,
    sc: &SideContact<T>,
    a_along: T,
    h: T,
) -> WheelBlock<T> {
    let mut b = wheel_block(T::c(2.0) * p.wheel_mass, T::one(), a_along, T::zero(), h);
    add_wheel_stiff(sys, &mut b, &sc.stiff_y, h);
    eliminate_wheel(sys, &b);
    b
}

/// The velocity change over the step with the stiff contacts implicit
/// (implicit.rs): the roll plane's chassis-frame rates (v_y, v_z, omega_x)
/// in the system's linear block (no angular part), each pair's velocity along its guide,
/// and the forward speed u on its own.
#[allow(clippy::too_many_arguments)]
pub fn predict_plane_change<T: Real>(
    p: &VehicleParams<T>,
    st: &SimplifiedState<T>,
    left: &SideContact<T>,
    right: &SideContact<T>,
    r: &SimplifiedRates<T>,
    s: T,
    c: T,
    h: T,
) -> (VelocityChange<T>, [T; 2], T) {
    let zero = T::zero();
    let mass = Vector3::new(p.mass, p.mass_chassis, p.inertia.xx);
    let acc = Vector3::new(c * r.ay + s * r.az, -s * r.ay + c * r.az, r.alpha);
    let mut sys = implicit_system(&mass, &nalgebra::Matrix3::identity(), &acc, &Vector3::zeros(), h);
    let mut k_u = left.k_x + right.k_x;
    for pt in &p.plane_points {
        if pt.weight == zero || !r.stiff_points {
            continue;
        }
        let (_, rz, vy, vz) = point_kinematics(st, s, c, pt.y, pt.z);
        let pc = chassis_point_contact(p, st.z + rz, &Vector3::new(st.u, vy, vz), h);
        if pc.k > zero {
            k_u += pc.k * pt.weight;
            let d = StiffDirection { k: pc.k * pt.weight, lin: Vector3::new(c, -s, -rz), ..StiffDirection::default() };
            add_stiff(&mut sys, &d, h);
        }
    }
    let bl = side_stiff_block(p, &mut sys, left, side_along_acc(p, st, left, r, s, c, 0), h);
    let br = side_stiff_block(p, &mut sys, right, side_along_acc(p, st, right, r, s, c, 1), h);
    let du = solve_chassis(&sys);
    let d_u = h * p.mass * r.ax / (p.mass + h * k_u);
    (du, [wheel_change(&bl, &du).0, wheel_change(&br, &du).0], d_u)
}

/// The same integrator as the full model (full.rs `full_step`): the explicit
/// midpoint rule, stiff contacts linearly implicit within each evaluation
/// (the first over STAGE_IMPLICIT_STEPS h).
pub fn simplified_step<T: Real>(p: &VehicleParams<T>, soil: &SoilParams<T>, st: &mut SimplifiedState<T>, h: T) -> SimplifiedRates<T> {
    let r0 = simplified_rates(p, soil, st, h * T::c(STAGE_IMPLICIT_STEPS));
    let mid = simplified_half_step(st, &r0, h * T::c(0.5));
    let r = simplified_rates(p, soil, &mid, h);
    simplified_advance(st, &mid, &r, h);
    r
}

/// The state half a step on at the step start's rates (full.rs `full_half_step`).
pub fn simplified_half_step<T: Real>(st: &SimplifiedState<T>, r: &SimplifiedRates<T>, half: T) -> SimplifiedState<T> {
    let mut m = *st;
    m.u = st.u + r.ax * half;
    m.vy = st.vy + r.ay * half;
    m.vz = st.vz + r.az * half;
    m.wx = st.wx + r.alpha * half;
    m.y = st.y + st.vy * half;
    m.z = st.z + st.vz * half;
    m.phi = st.phi + st.wx * half;
    for j in 0..2 {
        m.wz_dot[j] = st.wz_dot[j] + r.wz_ddot[j] * half;
        m.wz[j] = st.wz[j] + st.wz_dot[j] * half;
        m.z_s[j] = advance_deformation(st.z_s[j], &r.soil[j], half);
        m.z_max[j] = track_max_sinkage(st.z_max[j], m.z_s[j]);
    }
    m
}

/// The whole step from the midpoint's rates and velocities (full.rs `full_advance`).
pub fn simplified_advance<T: Real>(st: &mut SimplifiedState<T>, mid: &SimplifiedState<T>, r: &SimplifiedRates<T>, h: T) {
    if T::COMPENSATED {
        simplified_integrate_compensated(st, mid, r, h);
    } else {
        st.u += r.ax * h;
        st.vy += r.ay * h;
        st.vz += r.az * h;
        st.wx += r.alpha * h;
        st.y += mid.vy * h;
        st.z += mid.vz * h;
        st.phi += mid.wx * h;
        for j in 0..2 {
            st.wz_dot[j] += r.wz_ddot[j] * h;
            st.wz[j] += mid.wz_dot[j] * h;
            st.z_s[j] = advance_deformation(st.z_s[j], &deformation_from_midpoint(&r.soil[j], mid.z_s[j] - st.z_s[j]), h);
        }
    }
    for j in 0..2 {
        st.z_max[j] = track_max_sinkage(st.z_max[j], st.z_s[j]);
    }
}

/// simplified_advance's updates as compensated sums (full.rs
/// `integrate_compensated`; the same updates in the same order).
pub fn simplified_integrate_compensated<T: Real>(st: &mut SimplifiedState<T>, mid: &SimplifiedState<T>, r: &SimplifiedRates<T>, h: T) {
    (st.vy, st.c_vel[0]) = compensated_add(st.vy, st.c_vel[0], r.ay * h);
    (st.vz, st.c_vel[1]) = compensated_add(st.vz, st.c_vel[1], r.az * h);
    (st.wx, st.c_vel[2]) = compensated_add(st.wx, st.c_vel[2], r.alpha * h);
    (st.u, st.c_vel[3]) = compensated_add(st.u, st.c_vel[3], r.ax * h);
    (st.y, st.c_pos[0]) = compensated_add(st.y, st.c_pos[0], mid.vy * h);
    (st.z, st.c_pos[1]) = compensated_add(st.z, st.c_pos[1], mid.vz * h);
    (st.phi, st.c_pos[2]) = compensated_add(st.phi, st.c_pos[2], mid.wx * h);
    for j in 0..2 {
        (st.wz_dot[j], st.c_wz_dot[j]) = compensated_add(st.wz_dot[j], st.c_wz_dot[j], r.wz_ddot[j] * h);
        (st.wz[j], st.c_wz[j]) = compensated_add(st.wz[j], st.c_wz[j], mid.wz_dot[j] * h);
        let c = deformation_from_midpoint(&r.soil[j], mid.z_s[j] - st.z_s[j]);
        let (z, cz) = compensated_add(st.z_s[j], st.c_z_s[j], deformation_increment(&c, h));
        (st.z_s[j], st.c_z_s[j]) = if z > T::zero() { (z, cz) } else { (T::zero(), T::zero()) };
    }
}

pub fn simplified_observe<T: Real>(p: &VehicleParams<T>, st: &SimplifiedState<T>, r: &SimplifiedRates<T>) -> Observation<T> {
    let (s, c) = (st.phi.sin(), st.phi.cos());
    let ps = &p.sensor_position;
    // Specific force a - g in the chassis frame, plus the sensor's lever arm.
    let (ay_g, az_g) = (r.ay - p.lateral_field, r.az + p.gravity);
    let w2 = st.wx * st.wx;
    let acc = Vector3::new(T::zero(), ay_g * c + az_g * s - r.alpha * ps.z - w2 * ps.y, -ay_g * s + az_g * c + r.alpha * ps.y - w2 * ps.z);
    let finite = [st.y, st.z, st.phi, st.vy, st.vz, st.wx, st.z_s[0], st.z_s[1], st.wz[0], st.wz[1], st.wz_dot[0], st.wz_dot[1]]
        .iter()
        .all(|x| x.finite());
    let travel_ok = (0..2).all(|j| (st.wz[j] - side_z0(p, j)).abs() < T::c(0.5));
    let physical = st.vy.abs() < T::c(100.0) && st.wx.abs() < T::c(500.0) && st.z.abs() < T::c(10.0) && travel_ok;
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
