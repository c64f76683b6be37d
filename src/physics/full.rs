//! Full model: spatial multibody vehicle (docs/model.md "Full model", docs/scenario.md).
//!
//! Chassis with 6 degrees of freedom (unit quaternion, angular velocity in the
//! chassis frame), four corners with suspension travel along the chassis z
//! axis, wheel spin, per-wheel TMeasy with combined slip and per-wheel soft
//! soil, chassis-to-ground contact points.
//!
//! Mass model (a documented simplification): the wheels move with the chassis
//! in the chassis x-y plane, so the translational mass is diag(m, m, m_c) in
//! the chassis frame (m total, m_c = m - 4 m_w) and the file's whole-vehicle
//! inertia is the chassis inertia; along the guide each wheel is its own body
//! of mass m_w, driven by tire load, suspension force and the acceleration of
//! its attachment point.
//!
//! `shaders/full.wgsl` mirrors this file function by function, in this order.

use super::chassis_contact::{chassis_point_contact, point_direction};
use super::driver::Driver;
use super::implicit::{
    add_stiff, add_wheel_stiff, eliminate_wheel, implicit_share, implicit_system, solve_chassis, stiff_correction, wheel_block,
    wheel_change, ImplicitSystem, StiffDirection, VelocityChange, WheelBlock, STAGE_IMPLICIT_STEPS,
};
use super::params::{Corner, VehicleParams};
use super::rigid_body::{
    angular_acceleration, compensated_add, compensated_add3, quat_identity, quat_integrate, quat_integrate_compensated, quat_rotate,
    quat_rotate_inv, quat_rotate_z, quat_stage, roll_angle, Quat,
};
use super::soil::{
    advance_deformation, bulldozing_force, deformation_from_midpoint, deformation_increment, shear_depths, shear_force, shear_velocity_x,
    soil_contact, track_max_sinkage, SoilContact, SoilParams,
};
use super::tmeasy::{aligning_torque, combined_force, curve_at_load, dynamic_radius, rolling_resistance, slips};
use super::Observation;
use crate::physics::real::Real;
use nalgebra::Vector3;

/// Below this cosine of the wheel's tilt against the road the wheel lies on
/// its side and has no tire contact (the chassis points take over).
pub const MIN_WHEEL_COS: f64 = 0.2;

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FullState<T> {
    /// CoG position and velocity, ground frame [m, m/s].
    pub pos: Vector3<T>,
    pub vel: Vector3<T>,
    /// Orientation chassis -> ground, (x, y, z, w).
    pub q: Quat<T>,
    /// Angular velocity, chassis frame [rad/s].
    pub omega: Vector3<T>,
    /// Wheel-centre z in the chassis frame [m] and its rate, per corner.
    pub wz: [T; 4],
    pub wz_dot: [T; 4],
    /// Wheel spin Omega [rad/s].
    pub spin: [T; 4],
    /// Soil deformation z_S under each wheel [m].
    pub z_s: [T; 4],
    /// Largest soil deformation so far (soil_plasticity) [m].
    pub z_max: [T; 4],
    /// Contact-patch deflections x_e, y_e (tire_relaxation) [m].
    pub x_e: [T; 4],
    pub y_e: [T; 4],
    /// Integral of the speed controller's error [m] (on-road maneuvers).
    pub drive_int: T,
    /// The compensations of the integrated states (rigid_body.rs
    /// `compensated_add`; zero unless Real::COMPENSATED): what the rounded
    /// sums of pos, vel, q, omega, the wheel travel, its rate, the spin and
    /// z_S added in excess.
    pub c_pos: Vector3<T>,
    pub c_vel: Vector3<T>,
    pub c_q: Quat<T>,
    pub c_omega: Vector3<T>,
    pub c_wz: [T; 4],
    pub c_wz_dot: [T; 4],
    pub c_spin: [T; 4],
    pub c_z_s: [T; 4],
}

/// Accelerations and first-order rates of one evaluation.
#[derive(Clone, Copy, Debug)]
pub struct FullRates<T: Real> {
    /// CoG acceleration, ground frame [m/s^2].
    pub acc: Vector3<T>,
    /// Angular acceleration, chassis frame [rad/s^2].
    pub alpha: Vector3<T>,
    pub wz_ddot: [T; 4],
    pub spin_dot: [T; 4],
    pub soil: [SoilContact<T>; 4],
    pub relax: [TireRelax<T>; 4],
    /// What settling reads (Observation::slide, settle_slide): the fastest
    /// sliding of anything touching the ground [m/s].
    pub slide: T,
    /// A chassis point's friction is stiff (implicit.rs).
    pub stiff_points: bool,
}

/// tire_relaxation of one wheel (Rill 2006, first-order tire dynamics): the
/// patch deflection x_e obeys c x_e + d x_e' = F(v + x_e'), which with the
/// secant slope k of the steady force F = -k v gives
/// x_e' = lambda (x_ss - x_e), x_ss = F_ss / c, lambda = c / (k + d); its
/// steady state is T4's force. Stepped exactly for frozen inputs.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TireRelax<T> {
    pub x_ss: T,
    pub y_ss: T,
    pub lambda_x: T,
    pub lambda_y: T,
}

/// What one wheel's contact (tire + soil) does to the vehicle.
#[derive(Clone, Copy, Debug)]
pub struct WheelContact<T: Real> {
    /// Total contact force on the wheel, ground frame [N].
    pub force: Vector3<T>,
    /// Its moment about the CoG, ground frame [N m].
    pub moment: Vector3<T>,
    /// Contact point relative to the CoG, ground frame [m].
    pub arm: Vector3<T>,
    /// Wheel centre relative to the CoG and the guide per unit of z travel,
    /// ground frame (full_rates uses them again).
    pub centre: Vector3<T>,
    pub guide: Vector3<T>,
    /// Torque about the wheel axle: drive - r_D F_x + M_y [N m].
    pub spin_torque: T,
    /// Wheel axis (steered), ground frame.
    pub axis: Vector3<T>,
    pub soil: SoilContact<T>,
    pub relax: TireRelax<T>,
    /// |v_y| of the loaded patch [m/s] (0 unloaded).
    pub slide: T,
    /// The patch's road-plane directions, ground frame.
    pub e_x: Vector3<T>,
    pub e_y: Vector3<T>,
    /// Its stiff directions (implicit.rs): lateral (tire, soil, bulldozing
    /// together), longitudinal tire (on the slip velocity: the spin feels
    /// it) and longitudinal soil; slope 0 where explicit or unloaded.
    pub stiff_y: StiffDirection<T>,
    pub stiff_xt: StiffDirection<T>,
    pub stiff_xs: StiffDirection<T>,
    /// How far below the contact point the lateral and the longitudinal soil
    /// corrections act (S4; the lateral one the stiffness-weighted depth of
    /// its tire, soil and bulldozing parts) [m].
    pub depth_y: T,
    pub depth_xs: T,
}

impl<T: Real> Default for FullRates<T> {
    fn default() -> Self {
        FullRates {
            acc: Vector3::zeros(),
            alpha: Vector3::zeros(),
            wz_ddot: [T::zero(); 4],
            spin_dot: [T::zero(); 4],
            soil: [SoilContact::default(); 4],
            relax: [TireRelax::default(); 4],
            slide: T::zero(),
            stiff_points: false,
        }
    }
}

impl<T: Real> Default for WheelContact<T> {
    fn default() -> Self {
        WheelContact {
            force: Vector3::zeros(),
            moment: Vector3::zeros(),
            arm: Vector3::zeros(),
            centre: Vector3::zeros(),
            guide: Vector3::zeros(),
            spin_torque: T::zero(),
            axis: Vector3::zeros(),
            soil: SoilContact::default(),
            relax: TireRelax::default(),
            slide: T::zero(),
            e_x: Vector3::zeros(),
            e_y: Vector3::zeros(),
            stiff_y: StiffDirection::default(),
            stiff_xt: StiffDirection::default(),
            stiff_xs: StiffDirection::default(),
            depth_y: T::zero(),
            depth_xs: T::zero(),
        }
    }
}

/// Scenario start (docs/scenario.md): chassis level at its static height, wheels
/// on the soil surface at their static deflections, the whole vehicle moving
/// with the sled speed in the ground direction of the yaw orientation psi
/// (psi = 0: towards its right side), no spin.
pub fn full_initial_state<T: Real>(p: &VehicleParams<T>, speed: T, yaw: T) -> FullState<T> {
    // The chassis heads along ground X; psi turns the sled direction.
    let q = quat_identity();
    let dir_chassis = Vector3::new(yaw.sin(), -yaw.cos(), T::zero());
    FullState {
        pos: Vector3::new(T::zero(), T::zero(), p.chassis_cog_height),
        vel: quat_rotate(&q, &dir_chassis) * speed,
        q,
        omega: Vector3::zeros(),
        wz: std::array::from_fn(|i| p.corners[i].z0),
        wz_dot: [T::zero(); 4],
        spin: [T::zero(); 4],
        z_s: [T::zero(); 4],
        z_max: [T::zero(); 4],
        x_e: [T::zero(); 4],
        y_e: [T::zero(); 4],
        drive_int: T::zero(),
        c_pos: Vector3::zeros(),
        c_vel: Vector3::zeros(),
        c_q: Quat::zeros(),
        c_omega: Vector3::zeros(),
        c_wz: [T::zero(); 4],
        c_wz_dot: [T::zero(); 4],
        c_spin: [T::zero(); 4],
        c_z_s: [T::zero(); 4],
    }
}

/// On-road start (step steer): driving straight ahead along ground X at
/// `speed` on rigid ground, chassis level at its static height, wheels
/// rolling at speed / r_D.
pub fn full_driving_state<T: Real>(p: &VehicleParams<T>, speed: T) -> FullState<T> {
    let mut st = full_initial_state(p, speed, T::c(std::f64::consts::FRAC_PI_2));
    for i in 0..4 {
        let r_d = super::tmeasy::dynamic_radius(&p.tire, p.corners[i].dz0);
        st.spin[i] = speed / r_d;
    }
    st
}

/// The guide of corner `c` in the chassis frame, per unit of chassis z
/// travel: (0, tan theta, 1) (docs/model.md "Suspension kinematics").
#[inline]
pub fn guide<T: Real>(c: &Corner<T>) -> Vector3<T> {
    Vector3::new(T::zero(), c.guide_tan, T::one())
}

/// Wheel centre of corner `c` in the chassis frame at centre height `wz`:
/// on its guide through the design position.
#[inline]
pub fn wheel_centre<T: Real>(c: &Corner<T>, wz: T) -> Vector3<T> {
    Vector3::new(c.x, c.y + c.guide_tan * (wz - c.z0), wz)
}

/// Gravity and the lateral field (ground frame) [m/s^2].
#[inline]
pub fn gravity_vector<T: Real>(p: &VehicleParams<T>) -> Vector3<T> {
    Vector3::new(T::zero(), p.lateral_field, -p.gravity)
}

/// T1-T7 and S1-S4 at corner `i`: contact geometry on the (soil-lowered)
/// road, wheel load, slips, combined tire force, soil shear at its depth.
pub fn wheel_contact<T: Real>(
    p: &VehicleParams<T>,
    soil: &SoilParams<T>,
    st: &FullState<T>,
    drv: &Driver<T>,
    i: usize,
    h: T,
) -> WheelContact<T> {
    let c = &p.corners[i];
    let t = &p.tire;
    let rg = quat_rotate(&st.q, &wheel_centre(c, st.wz[i]));
    let centre = st.pos + rg;
    let omega_g = quat_rotate(&st.q, &st.omega);
    let guide_g = quat_rotate(&st.q, &guide(c));
    let v_centre = st.vel + omega_g.cross(&rg) + guide_g * st.wz_dot[i];
    // Contact frame: e_n the road normal, e_x the wheel heading in the road plane.
    let e_n = Vector3::z();
    // Wheel axis: the front wheels turn by the steer angle about chassis z.
    let delta = if i < 2 { drv.steer } else { T::zero() };
    // sin 0 and cos 0 exactly, without libm's calls (they showed in the
    // CPU profile; the WGSL twin's are native).
    let (sin_d, cos_d) = if delta == T::zero() { (T::zero(), T::one()) } else { (delta.sin(), delta.cos()) };
    let e_yr = quat_rotate(&st.q, &Vector3::new(-sin_d, cos_d, T::zero()));
    let ex_raw = e_yr.cross(&e_n);
    let ex_len = ex_raw.norm();
    let e_x = ex_raw / ex_len.max(T::c(1e-9));
    let e_zr = e_x.cross(&e_yr);
    let cos_g = e_zr.z;
    let mut out = WheelContact { axis: e_yr, centre: rg, guide: guide_g, ..WheelContact::default() };
    // Without load the patch deflections relax to zero (tire_relaxation).
    let (rc, rd) = (soil.effects.c_patch_npm, soil.effects.d_patch_nspm);
    out.relax = TireRelax { x_ss: T::zero(), y_ss: T::zero(), lambda_x: rc / rd, lambda_y: rc / rd };
    // Open differential: each rear wheel gets half the drive torque.
    let drive = if i >= 2 { drv.drive_torque * T::c(0.5) } else { T::zero() };
    out.spin_torque = drive;
    if cos_g < T::c(MIN_WHEEL_COS) {
        out.soil = soil_contact(soil, t.a1, t.a2, t.dz, st.z_s[i], st.z_max[i], -T::one(), T::zero());
        return out;
    }
    // Deflection against the undeformed surface Z = 0 along the wheel plane.
    let dz_geo = t.r0 - centre.z / cos_g;
    let dz_geo_rate = -v_centre.z / cos_g;
    let sc = soil_contact(soil, t.a1, t.a2, t.dz, st.z_s[i], st.z_max[i], dz_geo, dz_geo_rate); // S1, S2, T5
    out.soil = sc;
    if sc.fz <= T::zero() {
        return out;
    }
    let z_s = st.z_s[i];
    let r_s = (centre.z + z_s) / cos_g;
    let contact = centre - e_zr * r_s;
    let arm = contact - st.pos;
    let e_y = e_n.cross(&e_x);
    let v_c = st.vel + omega_g.cross(&arm) + guide_g * st.wz_dot[i];
    let (vx, vy) = (v_c.dot(&e_x), v_c.dot(&e_y));
    let r_d = dynamic_radius(t, sc.dz); // T6
    let q_load = sc.fz / t.fz_nom;
    let cx = curve_at_load(&t.x, q_load); // T2
    let cy = curve_at_load(&t.y, q_load);
    let (sx, sy, v_t) = slips(vx, vy, st.spin[i], r_d, t.v_n); // T1
    let f = combined_force(sx, sy, &cx, &cy); // T3, T4
    let (fsx, fsy, ks) = shear_force(soil, z_s, sc.fz, t.fz_nom, shear_velocity_x(soil, vx, r_d * st.spin[i]), vy); // S3
    let (fby, kb) = bulldozing_force(soil, z_s, vy); // effect: bulldozing
                                                     // Tangential contact stiffness h k / m_eff (tire: secant slope F/s / v_T on
                                                     // the slip velocity, which the wheel spin also feels; soil: |F_S| / |v|).
    if soil.effects.c_patch_npm != T::zero() {
        out.relax = tire_relax_lag(soil, f.fx, f.fy, f.kx / v_t, f.ky / v_t); // effect: tire_relaxation
    }
    let (tfx, tfy, kx, ky) = tire_relaxation(soil, &out.relax, st.x_e[i], st.y_e[i], f.fx, f.fy, f.kx / v_t, f.ky / v_t);
    // Stiffness ratios h k / m_eff (tire: secant slope F/s / v_T on the
    // slip velocity, which the wheel spin also feels; soil: |F_S| / |v|):
    // their excess over X_EXPLICIT is implicit (implicit.rs).
    // The wheel gives way along its guide too: (g . e)^2 / (m_w |g|^2),
    // which grows as the body rolls (the guide turns towards the road).
    let inv_spin = r_d * r_d / p.wheel_spin_inertia;
    let m_travel = p.wheel_mass * guide(c).norm_squared();
    let (gx, gy) = (guide_g.dot(&e_x), guide_g.dot(&e_y));
    let (inv_x, inv_y) = (c.inv_m_x + gx * gx / m_travel, c.inv_m_y + gy * gy / m_travel);
    let share_x = implicit_share(h * (kx * (inv_x + inv_spin) + ks * inv_x));
    let share_y = implicit_share(h * (ky + ks + kb) * inv_y);
    let (fx, fy) = (tfx, tfy);
    let mz = aligning_torque(t, sy, fy, cy.ss); // T7
    let my = rolling_resistance(t, sc.fz, st.spin[i]);
    let (depth_x, depth_y) = shear_depths(z_s); // S4
    let f_tire = e_x * fx + e_y * fy + e_n * sc.fz;
    let f_soil_x = e_x * fsx;
    let f_soil_y = e_y * fsy;
    let f_bull = e_y * fby; // at depth z_S / 2
    out.force = f_tire + f_soil_x + f_soil_y + f_bull;
    out.moment = arm.cross(&f_tire)
        + (arm - e_n * depth_x).cross(&f_soil_x)
        + (arm - e_n * depth_y).cross(&f_soil_y)
        + (arm - e_n * depth_x).cross(&f_bull)
        + e_n * mz;
    out.arm = arm;
    out.spin_torque = drive - r_d * fx + my;
    out.e_x = e_x;
    out.e_y = e_y;
    // The sliding velocities' Jacobians in the coordinates whose mass is
    // block-diagonal here: the chassis feels a contact force's part across
    // the guide (at the contact) and its moment about the wheel centre; the
    // part along the guide moves the wheel alone, whose velocity along the
    // guide is a rate of its own (mass m_w); the spin feels the tire's x.
    let zero = T::zero();
    // (Only where the contact is stiff: sliding, it is explicit and they go unused.)
    if share_x > zero || share_y > zero {
        let e_g = guide_g / guide_g.norm();
        let rho = arm - rg;
        out.stiff_y = stiff_direction(&st.q, (ky + ks + kb) * share_y, &e_y, &e_g, &rg, &rho, zero);
        out.stiff_xt = stiff_direction(&st.q, kx * share_x, &e_x, &e_g, &rg, &rho, -r_d);
        out.stiff_xs = stiff_direction(&st.q, ks * share_x, &e_x, &e_g, &rg, &rho, zero);
    }
    let k_y = ky + ks + kb;
    out.depth_y = if k_y > zero { (ks * depth_y + kb * depth_x) / k_y } else { zero };
    out.depth_xs = depth_x;
    out.slide = vy.abs();
    out
}

/// A contact direction `d`'s Jacobian in the block-diagonal coordinates:
/// its part across the unit guide `e_g` on the chassis (at the contact
/// `rg + rho`, rg the wheel centre), its part along it on the wheel alone.
#[inline]
pub fn stiff_direction<T: Real>(
    q: &Quat<T>,
    k: T,
    d: &Vector3<T>,
    e_g: &Vector3<T>,
    rg: &Vector3<T>,
    rho: &Vector3<T>,
    spin: T,
) -> StiffDirection<T> {
    let along = e_g.dot(d);
    let perp = d - e_g * along;
    StiffDirection { k, lin: quat_rotate_inv(q, &perp), ang: quat_rotate_inv(q, &(rg.cross(&perp) + rho.cross(d))), travel: along, spin }
}

/// tire_relaxation's lag of a loaded wheel: steady deflections of the
/// steady force (fx, fy) and rate constants from its secant slopes (kx, ky) [N s/m].
#[inline]
pub fn tire_relax_lag<T: Real>(soil: &SoilParams<T>, fx: T, fy: T, kx: T, ky: T) -> TireRelax<T> {
    let (c, d) = (soil.effects.c_patch_npm, soil.effects.d_patch_nspm);
    TireRelax { x_ss: fx / c, y_ss: fy / c, lambda_x: c / (kx + d), lambda_y: c / (ky + d) }
}

/// tire_relaxation: the patch force c x_e + d x_e' in place of the steady
/// force (fx, fy) with secant slopes (kx, ky) [N s/m]; returns the force and
/// the slopes the implicit scale sees (k d / (k + d): the part of the force
/// that still follows the velocity at once). Off: the steady force.
#[allow(clippy::too_many_arguments)]
#[inline]
pub fn tire_relaxation<T: Real>(soil: &SoilParams<T>, relax: &TireRelax<T>, x_e: T, y_e: T, fx: T, fy: T, kx: T, ky: T) -> (T, T, T, T) {
    let (c, d) = (soil.effects.c_patch_npm, soil.effects.d_patch_nspm);
    if c == T::zero() {
        return (fx, fy, kx, ky);
    }
    let fxr = c * x_e + d * relax.lambda_x * (relax.x_ss - x_e);
    let fyr = c * y_e + d * relax.lambda_y * (relax.y_ss - y_e);
    (fxr, fyr, kx * d / (kx + d), ky * d / (ky + d))
}

/// Exact step of a first-order lag x' = lambda (x_ss - x) for frozen inputs.
#[inline]
pub fn advance_lag<T: Real>(x: T, x_ss: T, lambda: T, h: T) -> T {
    x_ss + (x - x_ss) * (-(h * lambda)).exp()
}

/// Suspension force at corner `i` along chassis z (on the chassis +, on the
/// wheel -): preload + coil spring + damper + bump/rebound stops + anti-roll bar.
pub fn suspension_force<T: Real>(p: &VehicleParams<T>, st: &FullState<T>, i: usize) -> T {
    let c = &p.corners[i];
    let travel = st.wz[i] - c.z0; // compression positive
    let mut f = c.preload + p.spring * travel + p.damper * st.wz_dot[i];
    if travel > p.bump_travel {
        f += p.stop_stiffness * (travel - p.bump_travel);
    } else if travel < -p.rebound_travel {
        f += p.stop_stiffness * (travel + p.rebound_travel);
    }
    // Anti-roll bar couples the left/right travel of the axle (corners 0-1, 2-3).
    let other = i ^ 1;
    f + c.arb * (travel - (st.wz[other] - p.corners[other].z0))
}

/// Accelerations of every degree of freedom and the soil rates.
/// One wheel's force and moment on the chassis and what its own travel
/// equation needs (full_rates calls it for each corner in turn).
#[derive(Clone, Copy, Debug)]
pub struct WheelTerms<'w, T: Real> {
    /// Force on the chassis, ground frame [N].
    pub force: Vector3<T>,
    /// Moment on the chassis about the CoG, ground frame [N m].
    pub moment: Vector3<T>,
    /// Unit guide, ground frame, and the guide's length per unit of z travel.
    pub e: Vector3<T>,
    pub len: T,
    /// Suspension force per unit of z travel [N].
    pub susp: T,
    /// The contact (by reference here: copying it per wheel and evaluation
    /// was part of the memmove that perf found at a tenth of the CPU time).
    pub wc: &'w WheelContact<T>,
}

pub fn wheel_terms<'w, T: Real>(p: &VehicleParams<T>, st: &FullState<T>, wc: &'w WheelContact<T>, i: usize) -> WheelTerms<'w, T> {
    let ez_g = quat_rotate(&st.q, &Vector3::z());
    let g_vec = gravity_vector(p);
    let rg = wc.centre;
    // The suspension force is per unit of z travel; along the unit guide
    // e it is fs / |g| (the same work over the guide's length |g| dz).
    let len = guide(&p.corners[i]).norm();
    let e = wc.guide / len;
    let fs = suspension_force(p, st, i);
    let fs_e = fs / len;
    // Along the guide the contact force goes into the wheel's own equation;
    // across it, straight into the chassis (a roll centre above the ground:
    // the lateral force's share along a tilted guide is the jacking force).
    // The guide is a prismatic joint: it passes on the contact force's
    // moment about the wheel centre whole, so the along part leaves the
    // chassis as a force at the centre.
    let f_along = wc.force.dot(&e);
    let g_perp = (g_vec - e * g_vec.dot(&e)) * p.wheel_mass;
    // The wheel's weight across a tilted guide has a chassis-z part that the
    // chassis' z mass m_c does not carry by itself (0 for a vertical guide).
    let force = wc.force - e * f_along + e * fs_e + ez_g * g_perp.dot(&ez_g);
    // The wheel's spin takes its share of the angular momentum.
    let moment = wc.moment + rg.cross(&(e * (fs_e - f_along))) + rg.cross(&g_perp) - wc.axis * wc.spin_torque;
    WheelTerms { force, moment, e, len, susp: fs, wc }
}

/// The wheel's travel acceleration z'' from its guide equation, once the
/// chassis' accelerations are known: m_w |g| z'' along the unit guide e (the
/// wheel moves |g| per unit z).
pub fn wheel_travel_acc<T: Real>(
    p: &VehicleParams<T>,
    t: &WheelTerms<T>,
    acc: &Vector3<T>,
    alpha_g: &Vector3<T>,
    omega_g: &Vector3<T>,
    g_vec: &Vector3<T>,
) -> T {
    let rg = t.wc.centre;
    let a_att = acc + alpha_g.cross(&rg) + omega_g.cross(&omega_g.cross(&rg));
    let f_e = t.wc.force.dot(&t.e) - t.susp / t.len + p.wheel_mass * (g_vec - a_att).dot(&t.e);
    f_e / (p.wheel_mass * t.len)
}

/// The rates of every coordinate: the contacts at this step's velocities,
/// and where one is stiff, at the predicted next velocities (implicit.rs).
pub fn full_rates<T: Real>(p: &VehicleParams<T>, soil: &SoilParams<T>, st: &FullState<T>, drv: &Driver<T>, h: T) -> FullRates<T> {
    // Array literals, not std::array::from_fn: from_fn moved each contact
    // (a few hundred bytes) through a temporary, most of the memmove that
    // perf found at a tenth of the CPU time.
    let wc = [
        wheel_contact(p, soil, st, drv, 0, h),
        wheel_contact(p, soil, st, drv, 1, h),
        wheel_contact(p, soil, st, drv, 2, h),
        wheel_contact(p, soil, st, drv, 3, h),
    ];
    let r = contact_rates(p, st, &wc, h);
    if !(r.stiff_points || wheel_is_stiff(&wc[0]) || wheel_is_stiff(&wc[1]) || wheel_is_stiff(&wc[2]) || wheel_is_stiff(&wc[3])) {
        return r;
    }
    let (du, dzw) = predict_velocity_change(p, st, &wc, &r, h);
    let dc = [
        contact_correction(&wc[0], &du, dzw[0].0, dzw[0].1),
        contact_correction(&wc[1], &du, dzw[1].0, dzw[1].1),
        contact_correction(&wc[2], &du, dzw[2].0, dzw[2].1),
        contact_correction(&wc[3], &du, dzw[3].0, dzw[3].1),
    ];
    corrected_rates(p, st, &r, &dc, &du, h)
}

#[inline]
pub fn wheel_is_stiff<T: Real>(w: &WheelContact<T>) -> bool {
    let zero = T::zero();
    w.stiff_y.k > zero || w.stiff_xt.k > zero || w.stiff_xs.k > zero
}

/// The rates from the wheels' contacts. The four corners are four calls of
/// wheel_terms, not a loop, in the WGSL twin: llvmpipe keeps a loop-indexed
/// local array in per-lane scratch memory, which made the kernel 2.9x slower.
pub fn contact_rates<T: Real>(p: &VehicleParams<T>, st: &FullState<T>, wc: &[WheelContact<T>; 4], h: T) -> FullRates<T> {
    let omega_g = quat_rotate(&st.q, &st.omega);
    let g_vec = gravity_vector(p);
    let w = [wheel_terms(p, st, &wc[0], 0), wheel_terms(p, st, &wc[1], 1), wheel_terms(p, st, &wc[2], 2), wheel_terms(p, st, &wc[3], 3)];
    let mut force = w[0].force + w[1].force + w[2].force + w[3].force;
    let mut moment = w[0].moment + w[1].moment + w[2].moment + w[3].moment;
    let zero = T::zero();
    let mut slide = w[0].wc.slide.max(w[1].wc.slide).max(w[2].wc.slide.max(w[3].wc.slide));
    let mut touching = w[0].wc.soil.fz > zero || w[1].wc.soil.fz > zero || w[2].wc.soil.fz > zero || w[3].wc.soil.fz > zero;
    let mut stiff_points = false;
    for j in 0..p.n_points {
        // A point above the ground does nothing: its height first, the rest
        // of its rotation only where it touches (most points, most steps, do not).
        let z = st.pos.z + quat_rotate_z(&st.q, &p.points[j]);
        if z >= zero {
            continue;
        }
        let rp = quat_rotate(&st.q, &p.points[j]);
        let v = st.vel + omega_g.cross(&rp);
        let pc = chassis_point_contact(p, z, &v, h);
        let f = pc.force;
        stiff_points = stiff_points || pc.k > zero;
        force += f;
        moment += rp.cross(&f);
        // A chassis point on the ground slides with its horizontal speed.
        touching = true;
        slide = slide.max((v.x * v.x + v.y * v.y).sqrt());
    }
    // The CoG's speed across its heading (the chassis x axis in the ground plane).
    let ex = quat_rotate(&st.q, &Vector3::x());
    let across = (ex.x * st.vel.y - ex.y * st.vel.x) / (ex.x * ex.x + ex.y * ex.y).sqrt().max(T::c(1e-6));
    // Translational mass diag(m, m, m_c) in the chassis frame.
    let f_c = quat_rotate_inv(&st.q, &force);
    let g_c = quat_rotate_inv(&st.q, &g_vec);
    let acc_c = Vector3::new(f_c.x / p.mass + g_c.x, f_c.y / p.mass + g_c.y, f_c.z / p.mass_chassis + g_c.z);
    let acc = quat_rotate(&st.q, &acc_c);
    let tau = quat_rotate_inv(&st.q, &moment);
    let alpha = angular_acceleration(&p.inertia, &st.omega, &tau);
    let alpha_g = quat_rotate(&st.q, &alpha);
    FullRates {
        acc,
        alpha,
        wz_ddot: std::array::from_fn(|i| wheel_travel_acc(p, &w[i], &acc, &alpha_g, &omega_g, &g_vec)),
        spin_dot: std::array::from_fn(|i| w[i].wc.spin_torque / p.wheel_spin_inertia),
        soil: std::array::from_fn(|i| w[i].wc.soil),
        relax: std::array::from_fn(|i| w[i].wc.relax),
        slide: super::chassis_contact::settle_slide(slide, touching, across),
        stiff_points,
    }
}

/// How many chassis points the implicit update visits: all where one of
/// them was stiff in the explicit pass, none otherwise (the common case).
#[inline]
pub fn stiff_point_count<T: Real>(p: &VehicleParams<T>, r: &FullRates<T>) -> usize {
    if r.stiff_points {
        p.n_points
    } else {
        0
    }
}

/// The explicit acceleration of a wheel along its guide (absolute: its
/// attachment's plus its travel's), the rate the implicit system has for it.
/// `omega_g`, `alpha_g`: the chassis' angular velocity and acceleration, ground frame.
pub fn wheel_along_acc<T: Real>(
    p: &VehicleParams<T>,
    wc: &WheelContact<T>,
    r: &FullRates<T>,
    omega_g: &Vector3<T>,
    alpha_g: &Vector3<T>,
    i: usize,
) -> T {
    let len = guide(&p.corners[i]).norm();
    let rg = wc.centre;
    let a_att = r.acc + alpha_g.cross(&rg) + omega_g.cross(&omega_g.cross(&rg));
    a_att.dot(&(wc.guide / len)) + len * r.wz_ddot[i]
}

/// One wheel's block (its mass along the guide, its spin inertia) with its
/// three stiff directions, eliminated from the system.
pub fn wheel_stiff_block<T: Real>(
    p: &VehicleParams<T>,
    sys: &mut ImplicitSystem<T>,
    w: &WheelContact<T>,
    a_along: T,
    spin_dot: T,
    h: T,
) -> WheelBlock<T> {
    let mut b = wheel_block(p.wheel_mass, p.wheel_spin_inertia, a_along, spin_dot, h);
    if !wheel_is_stiff(w) {
        return b; // no coupling to eliminate
    }
    add_wheel_stiff(sys, &mut b, &w.stiff_y, h);
    add_wheel_stiff(sys, &mut b, &w.stiff_xt, h);
    add_wheel_stiff(sys, &mut b, &w.stiff_xs, h);
    eliminate_wheel(sys, &b);
    b
}

/// The velocity change over the step with the stiff contacts implicit
/// (implicit.rs): chassis (chassis frame) and each wheel's (velocity along
/// its guide, spin).
pub fn predict_velocity_change<T: Real>(
    p: &VehicleParams<T>,
    st: &FullState<T>,
    wc: &[WheelContact<T>; 4],
    r: &FullRates<T>,
    h: T,
) -> (VelocityChange<T>, [(T, T); 4]) {
    let mass = Vector3::new(p.mass, p.mass, p.mass_chassis);
    let mut sys = implicit_system(&mass, &p.inertia.matrix(), &quat_rotate_inv(&st.q, &r.acc), &r.alpha, h);
    let omega_g = quat_rotate(&st.q, &st.omega);
    for j in 0..stiff_point_count(p, r) {
        let z = st.pos.z + quat_rotate_z(&st.q, &p.points[j]);
        if z >= T::zero() {
            continue;
        }
        let rp = quat_rotate(&st.q, &p.points[j]);
        let pc = chassis_point_contact(p, z, &(st.vel + omega_g.cross(&rp)), h);
        if pc.k > T::zero() {
            add_stiff(&mut sys, &point_direction(&st.q, &p.points[j], pc.k, &Vector3::x()), h);
            add_stiff(&mut sys, &point_direction(&st.q, &p.points[j], pc.k, &Vector3::y()), h);
        }
    }
    let alpha_g = quat_rotate(&st.q, &r.alpha);
    let wb: [WheelBlock<T>; 4] = std::array::from_fn(|i| {
        wheel_stiff_block(p, &mut sys, &wc[i], wheel_along_acc(p, &wc[i], r, &omega_g, &alpha_g, i), r.spin_dot[i], h)
    });
    let du = solve_chassis(&sys);
    (du, std::array::from_fn(|i| wheel_change(&wb[i], &du)))
}

/// What a wheel's stiff directions add to its contact at the predicted
/// velocities (`dz`: the wheel's velocity change along its guide): the force,
/// its moment about the CoG, each part where its force acts (the tire's at
/// the contact point, the soil's below it, S4), and the spin torque (the tire's).
pub fn contact_correction<T: Real>(wc: &WheelContact<T>, du: &VelocityChange<T>, dz: T, dw: T) -> WheelContact<T> {
    let fy = wc.e_y * stiff_correction(&wc.stiff_y, du, dz, dw);
    let dxt = stiff_correction(&wc.stiff_xt, du, dz, dw);
    let fxt = wc.e_x * dxt;
    let fxs = wc.e_x * stiff_correction(&wc.stiff_xs, du, dz, dw);
    let e_n = Vector3::z();
    let moment = (wc.arm - e_n * wc.depth_y).cross(&fy) + wc.arm.cross(&fxt) + (wc.arm - e_n * wc.depth_xs).cross(&fxs);
    WheelContact { force: fy + fxt + fxs, moment, spin_torque: wc.stiff_xt.spin * dxt, ..*wc }
}

/// One wheel's correction as the chassis and the wheel feel it (the same
/// split as wheel_terms, which is linear in the contact's force, moment and
/// spin torque): (force and moment on the chassis, force along the unit guide).
#[inline]
pub fn correction_terms<T: Real>(p: &VehicleParams<T>, dc: &WheelContact<T>, i: usize) -> (Vector3<T>, Vector3<T>, T) {
    let e = dc.guide / guide(&p.corners[i]).norm();
    let along = dc.force.dot(&e);
    (dc.force - e * along, dc.moment - dc.centre.cross(&(e * along)) - dc.axis * dc.spin_torque, along)
}

/// The rates with the stiff contacts at the predicted velocities: the
/// explicit rates `r` plus what the corrections `dc` and the chassis
/// points' friction at `du` add (the rates are linear in the contact forces).
pub fn corrected_rates<T: Real>(
    p: &VehicleParams<T>,
    st: &FullState<T>,
    r: &FullRates<T>,
    dc: &[WheelContact<T>; 4],
    du: &VelocityChange<T>,
    h: T,
) -> FullRates<T> {
    let t: [(Vector3<T>, Vector3<T>, T); 4] = std::array::from_fn(|i| correction_terms(p, &dc[i], i));
    let mut force = t[0].0 + t[1].0 + t[2].0 + t[3].0;
    let mut moment = t[0].1 + t[1].1 + t[2].1 + t[3].1;
    let omega_g = quat_rotate(&st.q, &st.omega);
    for j in 0..stiff_point_count(p, r) {
        let z = st.pos.z + quat_rotate_z(&st.q, &p.points[j]);
        if z >= T::zero() {
            continue;
        }
        let rp = quat_rotate(&st.q, &p.points[j]);
        let pc = chassis_point_contact(p, z, &(st.vel + omega_g.cross(&rp)), h);
        // Friction at the predicted velocity (implicit.rs), ground X and Y.
        let dv = quat_rotate(&st.q, &(du.lin + du.ang.cross(&p.points[j])));
        let f = Vector3::new(-pc.k * dv.x, -pc.k * dv.y, T::zero());
        force += f;
        moment += rp.cross(&f);
    }
    let f_c = quat_rotate_inv(&st.q, &force);
    let d_acc = quat_rotate(&st.q, &Vector3::new(f_c.x / p.mass, f_c.y / p.mass, f_c.z / p.mass_chassis));
    let d_alpha = p.inertia.solve(&quat_rotate_inv(&st.q, &moment));
    let d_alpha_g = quat_rotate(&st.q, &d_alpha);
    let mut out = *r;
    out.acc += d_acc;
    out.alpha += d_alpha;
    for i in 0..4 {
        out.wz_ddot[i] += travel_correction(p, &dc[i], t[i].2, &d_acc, &d_alpha_g, i);
        out.spin_dot[i] += dc[i].spin_torque / p.wheel_spin_inertia;
    }
    out
}

/// The wheel's travel acceleration change: its own share `along` the
/// guide less its attachment's change.
#[inline]
pub fn travel_correction<T: Real>(
    p: &VehicleParams<T>,
    dc: &WheelContact<T>,
    along: T,
    d_acc: &Vector3<T>,
    d_alpha_g: &Vector3<T>,
    i: usize,
) -> T {
    let len = guide(&p.corners[i]).norm();
    let e = dc.guide / len;
    (along / p.wheel_mass - (d_acc + d_alpha_g.cross(&dc.centre)).dot(&e)) / len
}

/// One step of the integrator (docs/model.md "Integration"): the explicit
/// midpoint rule. The rates at the step's start carry the state half a step
/// (full_half_step); the rates there carry it the whole step (full_advance):
/// second order, where semi-implicit Euler was first order (the paper cell's
/// v_crit 1.4 % off at h = 2.5e-4 s; at twice the step and two rate
/// evaluations per step, the same cost, 0.05 %). Stiff contacts stay
/// linearly implicit within each evaluation; the first one's over 2 h (see
/// STAGE_IMPLICIT_STEPS). In f32 (the GPU and its CPU mirror) the
/// integrated states are compensated sums.
pub fn full_step<T: Real>(p: &VehicleParams<T>, soil: &SoilParams<T>, st: &mut FullState<T>, drv: &Driver<T>, h: T) -> FullRates<T> {
    let r0 = full_rates(p, soil, st, drv, h * T::c(STAGE_IMPLICIT_STEPS));
    let mid = full_half_step(soil, st, &r0, h * T::c(0.5));
    let r = full_rates(p, soil, &mid, drv, h);
    full_advance(soil, st, &mid, &r, h);
    r
}

/// The state half a step on (`half` = h / 2) at the step start's rates `r`:
/// explicit Euler, plain sums (a stage, not an integrated state).
pub fn full_half_step<T: Real>(soil: &SoilParams<T>, st: &FullState<T>, r: &FullRates<T>, half: T) -> FullState<T> {
    let mut m = *st;
    m.vel = st.vel + r.acc * half;
    m.omega = st.omega + r.alpha * half;
    m.pos = st.pos + st.vel * half;
    m.q = quat_stage(&st.q, &st.omega, half);
    for i in 0..4 {
        m.wz_dot[i] = st.wz_dot[i] + r.wz_ddot[i] * half;
        m.spin[i] = st.spin[i] + r.spin_dot[i] * half;
        m.wz[i] = st.wz[i] + st.wz_dot[i] * half;
        m.z_s[i] = advance_deformation(st.z_s[i], &r.soil[i], half);
        m.z_max[i] = track_max_sinkage(st.z_max[i], m.z_s[i]);
        if soil.effects.c_patch_npm != T::zero() {
            let rx = &r.relax[i];
            m.x_e[i] = advance_lag(st.x_e[i], rx.x_ss, rx.lambda_x, half);
            m.y_e[i] = advance_lag(st.y_e[i], rx.y_ss, rx.lambda_y, half);
        }
    }
    m
}

/// The whole step from the midpoint `mid`'s rates `r` (velocities) and its
/// velocities (positions, orientation, travel); z_S by its exact step with
/// the midpoint's inputs (soil.rs `deformation_from_midpoint`).
pub fn full_advance<T: Real>(soil: &SoilParams<T>, st: &mut FullState<T>, mid: &FullState<T>, r: &FullRates<T>, h: T) {
    if T::COMPENSATED {
        integrate_compensated(st, mid, r, h);
    } else {
        st.vel += r.acc * h;
        st.omega += r.alpha * h;
        st.pos += mid.vel * h;
        st.q = quat_integrate(&st.q, &mid.omega, h);
        for i in 0..4 {
            st.wz_dot[i] += r.wz_ddot[i] * h;
            st.spin[i] += r.spin_dot[i] * h;
            st.wz[i] += mid.wz_dot[i] * h;
            st.z_s[i] = advance_deformation(st.z_s[i], &deformation_from_midpoint(&r.soil[i], mid.z_s[i] - st.z_s[i]), h);
        }
    }
    for i in 0..4 {
        st.z_max[i] = track_max_sinkage(st.z_max[i], st.z_s[i]);
        if soil.effects.c_patch_npm != T::zero() {
            let rx = &r.relax[i];
            st.x_e[i] = advance_lag(st.x_e[i], rx.x_ss, rx.lambda_x, h);
            st.y_e[i] = advance_lag(st.y_e[i], rx.y_ss, rx.lambda_y, h);
        }
    }
}

/// full_advance's updates of the bodies and of z_S as compensated sums (the
/// same updates in the same order; z_S kept non-negative, its compensation
/// cleared where it is clamped).
pub fn integrate_compensated<T: Real>(st: &mut FullState<T>, mid: &FullState<T>, r: &FullRates<T>, h: T) {
    compensated_add3(&mut st.vel, &mut st.c_vel, &(r.acc * h));
    compensated_add3(&mut st.omega, &mut st.c_omega, &(r.alpha * h));
    compensated_add3(&mut st.pos, &mut st.c_pos, &(mid.vel * h));
    quat_integrate_compensated(&mut st.q, &mut st.c_q, &mid.omega, h);
    for i in 0..4 {
        (st.wz_dot[i], st.c_wz_dot[i]) = compensated_add(st.wz_dot[i], st.c_wz_dot[i], r.wz_ddot[i] * h);
        (st.spin[i], st.c_spin[i]) = compensated_add(st.spin[i], st.c_spin[i], r.spin_dot[i] * h);
        (st.wz[i], st.c_wz[i]) = compensated_add(st.wz[i], st.c_wz[i], mid.wz_dot[i] * h);
        let c = deformation_from_midpoint(&r.soil[i], mid.z_s[i] - st.z_s[i]);
        let (z, cz) = compensated_add(st.z_s[i], st.c_z_s[i], deformation_increment(&c, h));
        (st.z_s[i], st.c_z_s[i]) = if z > T::zero() { (z, cz) } else { (T::zero(), T::zero()) };
    }
}

/// Outputs of the state: roll angle, sensors (docs/model.md "Sensors"), bounds check.
pub fn full_observe<T: Real>(p: &VehicleParams<T>, st: &FullState<T>, r: &FullRates<T>) -> Observation<T> {
    let g_vec = gravity_vector(p);
    let ps = &p.sensor_position;
    let acc = quat_rotate_inv(&st.q, &(r.acc - g_vec)) + r.alpha.cross(ps) + st.omega.cross(&st.omega.cross(ps));
    let mut finite = st.pos.iter().chain(st.vel.iter()).chain(st.q.iter()).chain(st.omega.iter()).all(|x| x.finite());
    for i in 0..4 {
        finite &= st.wz[i].finite() && st.wz_dot[i].finite() && st.spin[i].finite() && st.z_s[i].finite();
        finite &= st.x_e[i].finite() && st.y_e[i].finite();
    }
    let travel_ok = (0..4).all(|i| (st.wz[i] - p.corners[i].z0).abs() < T::c(0.5));
    let physical = st.vel.norm() < T::c(100.0) && st.omega.norm() < T::c(500.0) && st.pos.z.abs() < T::c(10.0) && travel_ok;
    Observation {
        phi: roll_angle(&st.q),
        gyro: st.omega,
        acc,
        speed: st.vel.norm(),
        lateral: st.pos.y,
        slide: r.slide,
        diverged: !(finite && physical),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::physics::soil::Effects;

    #[test]
    fn tire_relaxation_lags_the_steady_force_and_settles_on_it() {
        let soil = SoilParams {
            rigid: false,
            c_s: 4000.0,
            d_s: 500.0,
            mu_sn: 0.01,
            v_eps: 0.01,
            shear_on_slip: false,
            effects: Effects { c_patch_npm: 3000.0, d_patch_nspm: 20.0, ..Effects::default() },
        };
        // A steady lateral force of -30 N with secant slope 30 N s/m (sliding at 1 m/s).
        let (fx, fy, kx, ky): (f64, f64, f64, f64) = (0.0, -30.0, 10.0, 30.0);
        let (h, mut x, mut y): (f64, f64, f64) = (2.5e-4, 0.0, 0.0);
        let lag = tire_relax_lag(&soil, fx, fy, kx, ky);
        // At once only the share d / (k + d) of the force acts (the patch must deflect first).
        let (_, f0, _, k0) = tire_relaxation(&soil, &lag, x, y, fx, fy, kx, ky);
        assert!((f0 - fy * 20.0 / 50.0).abs() < 1e-9 && (k0 - 30.0 * 20.0 / 50.0).abs() < 1e-9);
        // Time constant (k + d) / c = 16.7 ms: after 5 of them within 1 % of the steady force.
        let tau = (ky + 20.0) / 3000.0;
        for _ in 0..(5.0 * tau / h) as usize {
            x = advance_lag(x, lag.x_ss, lag.lambda_x, h);
            y = advance_lag(y, lag.y_ss, lag.lambda_y, h);
        }
        let (_, f, _, _) = tire_relaxation(&soil, &lag, x, y, fx, fy, kx, ky);
        assert!((f / fy - 1.0).abs() < 0.01, "{f} vs {fy}");
        // Off: the steady force unchanged.
        let off = SoilParams { effects: Effects::default(), ..soil };
        assert_eq!(tire_relaxation(&off, &lag, 0.1, 0.1, fx, fy, kx, ky), (fx, fy, kx, ky));
    }
}
