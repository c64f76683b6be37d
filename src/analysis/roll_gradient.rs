//! Static lateral load: body roll and jacking lift under a steady lateral
//! acceleration field on every mass (a tilt table without the tilt), by
//! simulation of either model on rigid ground and by the formula that the roll
//! stiffness, the roll centre heights and the CoG heights imply
//! (docs/physics-checks.md "Roll gradient and jacking").

use crate::io::SoilFile;
use crate::physics::driver::Driver;
use crate::physics::full::{full_initial_state, full_step, wheel_contact};
use crate::physics::params::VehicleParams;
use crate::physics::rigid_body::roll_angle;
use crate::physics::simplified::{side_contact, simplified_initial_state, simplified_step};
use crate::physics::soil::SoilParams;
use crate::physics::tmeasy::{curve_at_load, lateral_force};
use crate::simulation::soil_trip::ModelKind;

/// Body roll angle (positive: the side the load pushes towards goes down)
/// and lift of the body on its suspension (minus the mean suspension
/// compression) under a lateral load `a_y` [m/s^2].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StaticLoad {
    pub a_y_mps2: f64,
    pub roll_rad: f64,
    pub lift_m: f64,
    /// Lateral tire forces (ground Y) of the four wheels, FL FR RL RR [N]
    /// (the simplified model: each side's force halved on its two wheels).
    pub tire_fy_n: [f64; 4],
    /// Their wheel loads [N] (the formula: from the linear load transfer).
    pub tire_fz_n: [f64; 4],
    /// The CoG's lateral velocity at the end: the tires' steady creep [m/s]
    /// (the formula: 0, it does not say).
    pub creep_mps: f64,
}

impl StaticLoad {
    /// Roll gradient [deg per g].
    pub fn roll_gradient_deg_per_g(&self, g: f64) -> f64 {
        self.roll_rad.to_degrees() / (self.a_y_mps2 / g)
    }
}

/// Simulates `model` at rest on rigid ground with the lateral field `a_y`
/// switched on at t = 0 for `t_s` seconds (the dampers settle it; the tires
/// creep sideways at the slip their lateral force needs).
pub fn simulate_static_load(model: ModelKind, p: &VehicleParams<f64>, a_y: f64, t_s: f64) -> StaticLoad {
    simulate_static_load_with_step(model, p, a_y, t_s, crate::simulation::soil_trip::Integration::default().dt_s)
}

/// [`simulate_static_load`] with the step `h` [s].
pub fn simulate_static_load_with_step(model: ModelKind, p: &VehicleParams<f64>, a_y: f64, t_s: f64, h: f64) -> StaticLoad {
    let p = VehicleParams { lateral_field: a_y, ..*p };
    let soil = SoilParams::<f64>::from_file(&SoilFile::rigid());
    let n = (t_s / h) as usize;
    match model {
        ModelKind::Full => {
            let mut st = full_initial_state(&p, 0.0, 0.0);
            for _ in 0..n {
                full_step(&p, &soil, &mut st, &Driver::none(), h);
            }
            let travel = (0..4).map(|i| st.wz[i] - p.corners[i].z0).sum::<f64>() / 4.0;
            let wc: [_; 4] = std::array::from_fn(|i| wheel_contact(&p, &soil, &st, &Driver::none(), i, h));
            let (tire_fy_n, tire_fz_n) = (wc.map(|w| w.force.y), wc.map(|w| w.force.z));
            StaticLoad { a_y_mps2: a_y, roll_rad: -roll_angle(&st.q), lift_m: -travel, tire_fy_n, tire_fz_n, creep_mps: st.vel.y }
        }
        ModelKind::Simplified => {
            let mut st = simplified_initial_state(&p, 0.0, 0.0);
            for _ in 0..n {
                simplified_step(&p, &soil, &mut st, h);
            }
            let z0 = |j: usize| 0.5 * (p.corners[j].z0 + p.corners[j + 2].z0);
            let travel = (0..2).map(|j| st.wz[j] - z0(j)).sum::<f64>() / 2.0;
            let side: [_; 2] = std::array::from_fn(|j| side_contact(&p, &soil, &st, st.phi.sin(), st.phi.cos(), j, h));
            let (fy, fz) = (side.map(|c| 0.5 * c.fy), side.map(|c| 0.5 * c.fz));
            let (tire_fy_n, tire_fz_n) = ([fy[0], fy[1], fy[0], fy[1]], [fz[0], fz[1], fz[0], fz[1]]);
            StaticLoad { a_y_mps2: a_y, roll_rad: -st.phi, lift_m: -travel, tire_fy_n, tire_fz_n, creep_mps: st.vy }
        }
    }
}

/// The lateral tire forces at the common creep slip that carries `total`
/// (the wheels do not spin: s_y = -v_y / v_N); they push towards -Y.
fn creep_forces<const N: usize>(loads: &[f64; N], total: f64, force: &dyn Fn(f64, f64) -> f64) -> [f64; N] {
    let (mut lo, mut hi) = (0.0, 1.0);
    for _ in 0..100 {
        let mid = 0.5 * (lo + hi);
        if loads.iter().map(|&fz| force(mid, fz)).sum::<f64>() < total {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let sy = 0.5 * (lo + hi);
    loads.map(|fz| -force(sy, fz))
}

/// TMeasy's lateral forces at the wheel loads `fz`, each axle's pair at the
/// common creep slip that carries the axle's force in `fy` (the axles' shares
/// are statics: the yaw moment balances): how the tires of an axle share its
/// lateral load [N].
pub fn tmeasy_axle_shares(p: &VehicleParams<f64>, fz: &[f64; 4], fy: &[f64; 4]) -> [f64; 4] {
    let t = &p.tire;
    let force = |sy: f64, fz: f64| lateral_force(sy, &curve_at_load(&t.y, fz / t.fz_nom)).0;
    let front = creep_forces(&[fz[0], fz[1]], -(fy[0] + fy[1]), &force);
    let rear = creep_forces(&[fz[2], fz[3]], -(fy[2] + fy[3]), &force);
    [front[0], front[1], rear[0], rear[1]]
}

/// The same from the vehicle data, linear in the roll angle:
///
/// - suspension roll phi_s = M_d (a_y + g phi) / K_s about the roll axis
///   (height h_ra at the sprung CoG between the axles' roll centres,
///   K_s = sum over axles of k s^2 / 2 + K_arb). M_d = m_s (h_s - h_ra) +
///   4 m_w (r - h_ra): the model's wheels are carried sideways by their
///   guides, so their lateral load acts on the body at the wheel centre
///   height r (a linear guide is a prismatic joint) and they roll with it;
/// - tire roll phi_t = (m h a_y + g M_d phi) / K_t', the tires' roll
///   stiffness K_t = c_t s^2 (both axles, c_t at the static load) less the
///   weight shift of the roll axis, K_t' = K_t - g m h_ra;
/// - phi = phi_s + phi_t, so phi / a_y = (A + m h / K_t') / (1 - g (A + M_d / K_t')),
///   A = M_d / K_s (rigid tires, no wheel mass: m_s d / (K_s - m_s g d));
/// - jacking: the force on a wheel (tire and its own weight and lateral
///   load) along its guide, tilted by theta outward and with the body by
///   phi, is A = (F_y + m_w a_y) sin(theta +- phi) + (F_z - m_w g) cos(theta +- phi)
///   (+ outer side, - inner); the axle's anti-roll bar cancels in the sum of
///   its two springs, so the mean compression is sum (A - A_0) / (4 k cos theta)
///   and the body rises by minus that: to first order
///   [tan theta (P_out - P_in) + phi (P_out + P_in)] / (4 k) per axle, P the
///   lateral force a link passes on; plus the loads' own tilt, F_z phi^2 / 2.
///   F_y from TMeasy's lateral characteristic at the wheel loads at the
///   common creep slip that carries m a_y, or, given `tire_fy`, those forces
///   (the jacking is the suspension's answer to how the tires share the
///   load); the loads from the tire roll: dF_z = K_t phi_t / (2 s) per wheel;
/// - the guides' turn with the body: across an axle the springs answer
///   phi (|P_out| - |P_in|), which rolls the body back by
///   (s / 2) phi (|P_out| - |P_in|) / K_s (solved with phi, the forces from a
///   first round).
pub fn formula_static_load(p: &VehicleParams<f64>, a_y: f64, tire_fy: Option<&[f64; 4]>) -> StaticLoad {
    let g = p.gravity;
    let s = p.track;
    let (m, m_s, m_w) = (p.mass, p.mass_chassis, p.wheel_mass);
    let (h, h_s) = (p.cog_height, p.chassis_cog_height);
    let c = &p.corners;
    let t = &p.tire;
    let h_rc = |i: usize| c[i].guide_tan.abs() * s / 2.0;
    let h_ra = h_rc(0) + (h_rc(2) - h_rc(0)) * c[0].x / (c[0].x - c[2].x);
    let d = h_s - h_ra;
    // Per axle: coil springs k s^2 / 2, anti-roll bar arb s^2 (arb is per travel difference).
    let k_s = p.spring * s * s + (c[0].arb + c[2].arb) * s * s;
    let c_t = t.a1 + 2.0 * t.a2 * c[0].dz0;
    let r_w = t.r0 - c[0].dz0;
    let m_d = m_s * d + 4.0 * m_w * (r_w - h_ra);
    let k_t = c_t * s * s - g * m * h_ra;
    let a = m_d / k_s;
    let force = |sy: f64, fz: f64| lateral_force(sy, &curve_at_load(&t.y, fz / t.fz_nom)).0;
    // Two rounds: the tires' lateral forces depend on the loads, and their
    // difference across an axle turns the body (the guides' tilt, below).
    let (mut phi, mut kappa) = (0.0, 0.0);
    let mut loads = [0.0; 4];
    let mut tire_fy_n = [0.0; 4];
    for _ in 0..2 {
        phi = a_y * (a + m * h / k_t) / (1.0 - g * (a + m_d / k_t) - kappa / k_s);
        let phi_t = (m * h * a_y + g * m_d * phi) / k_t;
        // Load transfer per wheel, the same on both axles (half the tires' moment each).
        let df = k_t * phi_t / (2.0 * s);
        // Wheel loads: the left wheels (index 0, 2) are the outer, loaded ones.
        loads = std::array::from_fn(|i| c[i].load0 + if i % 2 == 0 { df } else { -df });
        tire_fy_n = tire_fy.copied().unwrap_or_else(|| creep_forces(&loads, m * a_y, &force));
        // The guides turn with the body: a lateral link force P has the share
        // phi P along its guide, which the spring answers, so across an axle
        // the springs' forces differ by phi (|P_out| - |P_in|) more than the
        // loads: the body rolls back by (s / 2) phi (|P_out| - |P_in|) / K_s
        // per axle (second order; it counts once the tires share the load
        // by their load sensitivity, 1.5 : 1 at 0.3 g).
        kappa = 0.5 * s * (tire_fy_n[0] + tire_fy_n[2] - tire_fy_n[1] - tire_fy_n[3]);
    }
    let mut lift = 0.0;
    for (i, ci) in c.iter().enumerate() {
        // The outer side's guides tilt towards +Y, the inner side's towards -Y.
        let out = if i % 2 == 0 { 1.0 } else { -1.0 };
        let theta = ci.guide_tan.abs().atan();
        let angle = theta + out * phi; // guide from the vertical, outward
        let f_y_out = out * (tire_fy_n[i] + m_w * a_y);
        let along = f_y_out * angle.sin() + (loads[i] - m_w * g) * angle.cos();
        let along0 = (ci.load0 - m_w * g) * theta.cos();
        lift -= (along - along0) / (4.0 * p.spring * theta.cos());
    }
    StaticLoad { a_y_mps2: a_y, roll_rad: phi, lift_m: lift, tire_fy_n, tire_fz_n: loads, creep_mps: 0.0 }
}
