//! Rollover detectors as an airbag control unit runs them (docs/sensing.md):
//! the unit's state (roll angle integrated from its own gyro, filtered roll
//! rate and acceleration), the rigid-tipping geometry the energy and
//! time-to-rollover criteria need, and each criterion's firing condition.
//! WGSL twin: shaders/detectors.wgsl (same functions, same order).

use crate::physics::noise::gaussian;
use crate::physics::params::VehicleParams;
use crate::physics::real::Real;

/// Most detectors one sensing study runs at once.
pub const MAX_DETECTORS: usize = 6;
/// Most threshold settings (the sweep) of one detector.
pub const MAX_SETTINGS: usize = 16;
/// Fire times one instance returns.
pub const MAX_FIRES: usize = MAX_DETECTORS * MAX_SETTINGS;

/// Detector kinds as the kernels read them (`Setting::kind`).
pub const KIND_PHASE_PLANE: u32 = 0;
pub const KIND_ENERGY: u32 = 1;
pub const KIND_MAP_PRECRASH: u32 = 2;
pub const KIND_TIME_TO_ROLLOVER: u32 = 3;
pub const KIND_OBSERVER_PRECRASH: u32 = 4;

/// One threshold setting of one detector. `a`, `b` by kind: phase plane
/// (p0 [rad/s], phi0 [rad]); energy (k [-], -); map-based pre-crash (margin
/// [m/s], confirm rate [rad/s]); time to rollover (horizon T [s], -);
/// observer-armed pre-crash (margin on ln v [-], confirm rate [rad/s]).
/// `slot` is the detector's index (its pre-crash threshold in the instance).
/// The observer-armed kind also reads its fallback phase-plane line and its
/// soft-soil line (0 for the other kinds).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Setting<T> {
    pub kind: u32,
    pub slot: u32,
    pub a: T,
    pub b: T,
    /// Fallback phase plane: p0 [rad/s], phi0 [rad] (both 1e9: none).
    pub fallback_p0: T,
    pub fallback_phi0: T,
    /// Soft-soil line: a phase plane (p0 [rad/s], phi0 [rad]; 1e9: none)
    /// that fires once the observer has recognised a soft-soil trip, its
    /// sinkage feature within [sink_lo, sink_hi] [m/s^2] (the fitted domain).
    pub soil_p0: T,
    pub soil_phi0: T,
    pub sink_lo: T,
    pub sink_hi: T,
}

impl<T: Real> Setting<T> {
    /// A setting of a kind that reads only `a` and `b`.
    pub fn simple(kind: u32, slot: u32, a: T, b: T) -> Self {
        let z = T::zero();
        Setting { kind, slot, a, b, fallback_p0: z, fallback_phi0: z, soil_p0: z, soil_phi0: z, sink_lo: z, sink_hi: z }
    }
    /// The setting in another precision.
    pub fn cast<U: Real>(&self) -> Setting<U> {
        let c = |x: T| U::c(x.f64());
        Setting {
            kind: self.kind,
            slot: self.slot,
            a: c(self.a),
            b: c(self.b),
            fallback_p0: c(self.fallback_p0),
            fallback_phi0: c(self.fallback_phi0),
            soil_p0: c(self.soil_p0),
            soil_phi0: c(self.soil_phi0),
            sink_lo: c(self.sink_lo),
            sink_hi: c(self.sink_hi),
        }
    }
}

/// What the unit knows after each IMU sample (docs/sensing.md "What a detector may use").
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct UnitState<T> {
    /// Roll angle estimate: the integral of (gyro_x - bias estimate) since event start [rad].
    pub phi_hat: T,
    /// Bias-corrected gyro_x of this sample [rad/s].
    pub rate: T,
    /// First-order low-pass of `rate` [rad/s] ...
    pub rate_f: T,
    /// ... and of its derivative: the roll acceleration estimate [rad/s^2].
    pub acc_f: T,
    /// The soil observer's features, means over its window from event start
    /// (docs/sensing.md "Soil observer"): g - acc_z (the sinkage signature) ...
    pub sink: T,
    /// ... and |acc_y| (the lateral deceleration) [m/s^2] ...
    pub shear: T,
    /// ... and |phi_hat| at the tilt sample (the roll the bed holds the
    /// sliding vehicle at) [rad] ...
    pub tilt: T,
    /// ... complete (1) once the window and the tilt sample have passed.
    pub observed: T,
    /// Derived once per sample for every setting (unit_derive): the barrier
    /// dH on the positive and the negative side [m].
    pub barrier_pos: T,
    pub barrier_neg: T,
    /// ln |v_y_hat| [ln m/s], set once at event start (the observer's report does not change).
    pub ln_v_y: T,
}

impl<T: Real> UnitState<T> {
    /// The soil observer's features as its fit reads them ([`observer_features`]).
    pub fn observer_features(&self) -> [f64; 3] {
        observer_features(self.sink.f64(), self.shear.f64(), self.tilt.f64())
    }
}

/// The soil observer's features as its fit reads them (sensing/observer.rs
/// `Features`) from the unit's sinkage and shear [m/s^2] and tilt [rad]:
/// sinkage, shear, tilt [deg].
pub fn observer_features(sink: f64, shear: f64, tilt_rad: f64) -> [f64; 3] {
    [sink, shear, tilt_rad.to_degrees()]
}

/// The simulated gyro x of sample `n` (docs/model.md "Sensors"): the true
/// roll rate plus the unit's constant bias and white noise from the
/// instance's stream, clipped at the sensor's range.
#[inline]
pub fn imu_gyro_x<T: Real>(true_rate: T, bias: T, sigma: T, range: T, seed: u32, n: u32) -> T {
    let g = true_rate + bias + sigma * gaussian::<T>(seed, n);
    g.max(-range).min(range)
}

/// The simulated accelerometer channel `channel` (1: y, 2: z) of sample `n`:
/// the true specific force plus the unit's bias and white noise from the
/// instance's stream for that channel.
#[inline]
pub fn imu_acc<T: Real>(true_acc: T, bias: T, sigma: T, seed: u32, n: u32, channel: u32) -> T {
    true_acc + bias + sigma * gaussian::<T>(seed ^ acc_stream(channel), n)
}

/// The noise stream of accelerometer channel `channel` within an instance's seed.
#[inline]
pub fn acc_stream(channel: u32) -> u32 {
    0x85eb_ca6b_u32.wrapping_mul(channel + 1)
}

/// Sample `n` (1-based, after unit_update) into the soil observer: the
/// accelerometer into its window means (`window` samples; read only while
/// the window lasts), |phi_hat| at sample `tilt` as the tilt feature; complete
/// once both have passed.
#[inline]
pub fn observer_update<T: Real>(u: &mut UnitState<T>, acc_y: T, acc_z: T, gravity: T, n: u32, window: u32, tilt: u32) {
    if n <= window {
        let w = T::c(window as f64);
        u.sink += (gravity - acc_z) / w;
        u.shear += acc_y.abs() / w;
    }
    if n == tilt {
        u.tilt = u.phi_hat.abs();
    }
    if n == window.max(tilt) {
        u.observed = T::one();
    }
}

/// Advances the unit by one sample of gyro x `measured`, `dt` after the last;
/// `alpha` = dt / (tau + dt) of the rate filter.
#[inline]
pub fn unit_update<T: Real>(u: &mut UnitState<T>, measured: T, bias_hat: T, dt: T, alpha: T) {
    let rate = measured - bias_hat;
    u.phi_hat += rate * dt;
    u.rate = rate;
    let prev = u.rate_f;
    u.rate_f += alpha * (rate - u.rate_f);
    u.acc_f += alpha * ((u.rate_f - prev) / dt - u.acc_f);
}

/// A rigid vehicle tipping about its outer contact line (docs/sensing.md "Energy").
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tip<T> {
    /// Half track b = s / 2 and CoG height h [m].
    pub b: T,
    pub h: T,
    /// Tipping angle atan(b / h) [rad].
    pub phi_tip: T,
    /// Roll inertia about the edge, I_xx + m (b^2 + h^2) [kg m^2].
    pub i_e: T,
    /// m g [N].
    pub weight: T,
}

/// The tipping geometry of the vehicle file's whole vehicle at rest.
pub fn tip_geometry<T: Real>(p: &VehicleParams<T>) -> Tip<T> {
    let b = T::c(0.5) * p.track;
    let h = p.cog_height;
    Tip { b, h, phi_tip: b.atan2(h), i_e: p.inertia.xx + p.mass * (b * b + h * h), weight: p.mass * p.gravity }
}

/// dH(phi): how far the CoG still has to rise to the tipping point [m]
/// (0 beyond it): sqrt(b^2 + h^2) - (h cos phi + b sin phi).
#[inline]
pub fn barrier_height<T: Real>(tip: &Tip<T>, phi: T) -> T {
    if phi >= tip.phi_tip {
        return T::zero();
    }
    (tip.b * tip.b + tip.h * tip.h).sqrt() - (tip.h * phi.cos() + tip.b * phi.sin())
}

/// What every setting reads of this sample, computed once (the settings loop
/// is the kernel's hot path): the barrier on each side.
#[inline]
pub fn unit_derive<T: Real>(u: &mut UnitState<T>, tip: &Tip<T>) {
    u.barrier_pos = barrier_height(tip, u.phi_hat);
    u.barrier_neg = barrier_height(tip, -u.phi_hat);
}

/// Phase plane, on the side it watches: rolling towards it (rate > 0), at a
/// roll angle on that side (phi >= 0), with rate >= p0 (1 - phi / phi0).
/// (Without the first two the line's negative part beyond phi0 fired while
/// the vehicle rolled back.)
#[inline]
pub fn phase_plane_fires<T: Real>(p0: T, phi0: T, rate: T, phi: T) -> bool {
    rate > T::zero() && phi >= T::zero() && rate >= p0 * (T::one() - phi / phi0)
}

/// Energy: rolling towards the edge with 0.5 I_e rate^2 >= k m g dH(phi)
/// (`barrier` = dH(phi) on the side watched).
#[inline]
pub fn energy_fires<T: Real>(tip: &Tip<T>, k: T, rate: T, barrier: T) -> bool {
    rate > T::zero() && T::c(0.5) * tip.i_e * rate * rate >= k * tip.weight * barrier
}

/// Map-based pre-crash: armed at event start when the observed lateral speed
/// reaches the map's critical lateral speed less the margin; then fires on a
/// confirming roll rate.
#[inline]
pub fn map_precrash_fires<T: Real>(v_y_hat: T, v_crit_lat: T, margin: T, confirm: T, rate: T) -> bool {
    v_y_hat.abs() >= v_crit_lat - margin && rate >= confirm
}

/// Observer-armed pre-crash (docs/sensing.md "Soil observer"): the
/// fallback line at any time; once the observer is complete, the soft-soil
/// line where the observer recognised a soft-soil trip, and, armed when
/// ln |v_y_hat| exceeds `arm_ref` (ln of the critical lateral speed at the
/// observer's soil estimate, from the map once the observer is complete) by
/// the margin, a confirming roll rate. A sensing study cannot read the map
/// in the kernel: it runs with arm_ref minus infinity (every setting armed)
/// and applies the margin after the run (evaluate.rs `arm_observers`).
#[inline]
pub fn observer_precrash_fires<T: Real>(s: &Setting<T>, arm_ref: T, u: &UnitState<T>, rate: T, phi: T) -> bool {
    if phase_plane_fires(s.fallback_p0, s.fallback_phi0, rate, phi) {
        return true;
    }
    if u.observed < T::c(0.5) {
        return false;
    }
    if u.sink >= s.sink_lo && u.sink <= s.sink_hi && phase_plane_fires(s.soil_p0, s.soil_phi0, rate, phi) {
        return true;
    }
    u.ln_v_y - arm_ref >= s.a && rate >= s.b
}

/// Time to rollover: the roll angle extrapolated with the filtered rate and
/// acceleration reaches phi_tip within the horizon (its largest value on
/// [0, T] is at T or at the turning point).
#[inline]
pub fn time_to_rollover_fires<T: Real>(tip: &Tip<T>, horizon: T, phi: T, rate: T, acc: T) -> bool {
    if rate <= T::zero() {
        return false;
    }
    let half = T::c(0.5);
    let mut reach = phi + rate * horizon + half * acc * horizon * horizon;
    if acc < T::zero() {
        let tau = -rate / acc;
        if tau < horizon {
            reach = reach.max(phi + rate * tau + half * acc * tau * tau);
        }
    }
    reach >= tip.phi_tip
}

/// Whether setting `s` fires on the unit's state (after unit_derive),
/// watching both roll directions (a unit does not know to which side a
/// vehicle will trip).
#[inline]
///
/// Every criterion fires only rolling towards the side it watches (a rate,
/// the filtered one for time to rollover, above zero; the confirm rates are
/// positive), so only the side the rate points to is evaluated: the other
/// cannot fire (`detectors_watch_both_sides` checks both).
pub fn setting_fires<T: Real>(s: &Setting<T>, tip: &Tip<T>, v_y_hat: T, v_crit_lat: T, u: &UnitState<T>) -> bool {
    let towards = if s.kind == KIND_TIME_TO_ROLLOVER { u.rate_f } else { u.rate };
    let positive = towards >= T::zero();
    let d = if positive { T::one() } else { -T::one() };
    let (phi, rate) = (d * u.phi_hat, d * u.rate);
    let barrier = if positive { u.barrier_pos } else { u.barrier_neg };
    match s.kind {
        KIND_PHASE_PLANE => phase_plane_fires(s.a, s.b, rate, phi),
        KIND_ENERGY => energy_fires(tip, s.a, rate, barrier),
        KIND_MAP_PRECRASH => map_precrash_fires(v_y_hat, v_crit_lat, s.a, s.b, rate),
        KIND_OBSERVER_PRECRASH => observer_precrash_fires(s, v_crit_lat, u, rate, phi),
        _ => time_to_rollover_fires(tip, s.a, phi, d * u.rate_f, d * u.acc_f),
    }
}

/// Whether the settings of a sweep (ascending swept value) that fire at a
/// sample are a prefix of it (a low value fires first: phase plane, energy,
/// observer-armed) or a suffix (a high value fires first: map-based margin,
/// time-to-rollover horizon). Every kind's criterion is monotone in its swept
/// value, so one sweep needs a binary search, not a test per setting.
#[inline]
pub fn sweep_fires_prefix(kind: u32) -> bool {
    kind != KIND_MAP_PRECRASH && kind != KIND_TIME_TO_ROLLOVER
}

/// Index in the settings of the `k`-th setting of the sweep `first..first + n`
/// counted from its firing end.
#[inline]
pub fn sweep_index(first: usize, n: usize, k: usize, prefix: bool) -> usize {
    if prefix {
        first + k
    } else {
        first + n - 1 - k
    }
}

/// How many settings of one detector's sweep (`(first, n)`: `settings[first..first + n]`,
/// ascending swept value) have fired after this sample, `fired` having fired
/// before: the firing end's settings, found by a binary search (one test
/// when nothing new fires).
pub fn sweep_fired_count<T: Real>(
    settings: &[Setting<T>],
    (first, n): (usize, usize),
    fired: usize,
    tip: &Tip<T>,
    v_y_hat: T,
    arm: T,
    u: &UnitState<T>,
) -> usize {
    if fired >= n {
        return n;
    }
    let prefix = sweep_fires_prefix(settings[first].kind);
    let fires = |k: usize| setting_fires(&settings[sweep_index(first, n, k, prefix)], tip, v_y_hat, arm, u);
    if !fires(fired) {
        return fired;
    }
    let (mut lo, mut hi) = (fired + 1, n);
    while lo < hi {
        let mid = (lo + hi).div_ceil(2);
        if fires(mid - 1) {
            lo = mid;
        } else {
            hi = mid - 1;
        }
    }
    lo
}

#[cfg(test)]
mod tests {
    use super::*;

    fn suv() -> Tip<f64> {
        // docs/sensing.md's figures for the scaled SUV: m 16 kg, I_xx 0.364 kg m^2, s 0.321 m, h 0.136 m.
        let (m, ixx, b, h) = (16.0, 0.364, 0.1605, 0.136);
        Tip { b, h, phi_tip: f64::atan2(b, h), i_e: ixx + m * (b * b + h * h), weight: m * 9.81 }
    }

    #[test]
    fn the_scaled_suvs_tipping_figures() {
        let t = suv();
        assert!((t.phi_tip.to_degrees() - 49.7).abs() < 0.05, "{}", t.phi_tip.to_degrees());
        assert!((barrier_height(&t, 0.0) - 0.0744).abs() < 1e-4);
        assert!((t.i_e - 1.072).abs() < 1e-3);
        let p_crit = (2.0 * t.weight * barrier_height(&t, 0.0) / t.i_e).sqrt();
        assert!((p_crit - 4.67).abs() < 0.01, "{p_crit}");
        assert_eq!(barrier_height(&t, t.phi_tip + 0.1), 0.0);
    }

    #[test]
    fn detectors_watch_both_sides() {
        let t = suv();
        let s = Setting::simple(KIND_PHASE_PLANE, 0, 2.0, 0.7);
        let left = UnitState { phi_hat: 0.3, rate: 1.5, rate_f: 1.5, acc_f: 0.0, ..Default::default() };
        let right = UnitState { phi_hat: -0.3, rate: -1.5, rate_f: -1.5, acc_f: 0.0, ..Default::default() };
        assert!(setting_fires(&s, &t, 0.0, 0.0, &left));
        assert!(setting_fires(&s, &t, 0.0, 0.0, &right));
        // Rolling back towards level at the same rate does not fire.
        let back = UnitState { phi_hat: 0.3, rate: -0.9, rate_f: -0.9, acc_f: 0.0, ..Default::default() };
        assert!(!setting_fires(&s, &t, 0.0, 0.0, &back));
    }

    #[test]
    fn the_phase_plane_does_not_fire_rolling_back_beyond_phi0() {
        // Beyond phi0 the line p0 (1 - phi / phi0) is negative: a vehicle
        // rolling back from 0.9 rad (phi0 0.7) at -0.5 rad/s is below it on
        // neither side's reading, and must not fire (it did before).
        let t = suv();
        let s = Setting::simple(KIND_PHASE_PLANE, 0, 2.0, 0.7);
        let back = UnitState { phi_hat: 0.9, rate: -0.5, rate_f: -0.5, acc_f: 0.0, ..Default::default() };
        assert!(!setting_fires(&s, &t, 0.0, 0.0, &back));
        // Rolling on towards the same side beyond phi0 fires.
        let on = UnitState { phi_hat: 0.9, rate: 0.1, rate_f: 0.1, acc_f: 0.0, ..Default::default() };
        assert!(setting_fires(&s, &t, 0.0, 0.0, &on));
        // The mirror: a roll angle on the other side with a rate towards this one does not fire on this side's line.
        assert!(!phase_plane_fires(2.0, 0.7, 2.5, -0.05));
    }

    #[test]
    fn a_sweeps_fired_settings_are_its_firing_end_for_every_kind() {
        // The binary search of sweep_fired_count against testing every
        // setting, over a grid of unit states, for a 16-value sweep of each kind.
        let t = suv();
        type Make = fn(f64) -> Setting<f64>;
        let kinds: [(u32, Make); 5] = [
            (KIND_PHASE_PLANE, |v| Setting::simple(KIND_PHASE_PLANE, 0, v * 2.5, v * 0.785)),
            (KIND_ENERGY, |v| Setting::simple(KIND_ENERGY, 0, v, 0.0)),
            (KIND_MAP_PRECRASH, |v| Setting::simple(KIND_MAP_PRECRASH, 0, v - 1.0, 1.5)),
            (KIND_TIME_TO_ROLLOVER, |v| Setting::simple(KIND_TIME_TO_ROLLOVER, 0, 0.02 * v, 0.0)),
            (KIND_OBSERVER_PRECRASH, |v| Setting {
                fallback_p0: 5.0,
                fallback_phi0: 1.5,
                ..Setting::simple(KIND_OBSERVER_PRECRASH, 0, 0.3 * v - 1.0, 1.5)
            }),
        ];
        let mut checked = 0;
        for (kind, make) in kinds {
            let sweep: Vec<Setting<f64>> = (0..16).map(|k| make(0.2 + 0.25 * k as f64)).collect();
            let prefix = sweep_fires_prefix(kind);
            let mut both_ends = (false, false);
            for phi in [-0.9, -0.3, 0.0, 0.2, 0.5, 0.8, 1.1] {
                for rate in [-4.0, -1.0, 0.5, 1.7, 3.0, 5.0] {
                    for acc in [-20.0, 0.0, 15.0] {
                        for (sink, observed) in [(0.5, 1.0), (1.1, 1.0), (0.9, 0.0)] {
                            let mut u = UnitState {
                                phi_hat: phi,
                                rate,
                                rate_f: rate,
                                acc_f: acc,
                                sink,
                                shear: 6.0,
                                tilt: 0.2,
                                observed,
                                ln_v_y: (4.0f64 + sink).ln(),
                                ..Default::default()
                            };
                            unit_derive(&mut u, &t);
                            let arm = match kind {
                                KIND_MAP_PRECRASH => 4.5,
                                KIND_OBSERVER_PRECRASH => 1.5,
                                _ => 1.2,
                            };
                            let n = sweep_fired_count(&sweep, (0, 16), 0, &t, 5.0, arm, &u);
                            for k in 0..16 {
                                let j = sweep_index(0, 16, k, prefix);
                                assert_eq!(
                                    setting_fires(&sweep[j], &t, 5.0, arm, &u),
                                    k < n,
                                    "kind {kind}, phi {phi}, rate {rate}, setting {j}: not the firing end"
                                );
                            }
                            both_ends.0 |= n == 0;
                            both_ends.1 |= n > 0 && n < 16;
                            checked += 1;
                        }
                    }
                }
            }
            assert!(both_ends.0 && both_ends.1, "kind {kind}: the grid reaches no and some partial fires");
        }
        assert!(checked > 1000);
    }
}
