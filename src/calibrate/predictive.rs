//! The predictive distribution of a critical speed: the posterior samples'
//! critical speeds, each widened by the model's demonstrated error (a
//! Student t of the model error's scale and degrees of freedom,
//! model_error.rs), then restricted by the measured outcomes at that yaw (a
//! run that rolled over at v bounds the critical speed from above by v, one
//! that did not from below), whatever the soil parameters say.
//!
//! P(rollover at v) is this distribution's CDF at v: the vehicle rolls over
//! at v exactly when its critical speed is at or below v.

use super::model_error::student_t_cdf;

/// One posterior sample's critical speed as its search left it: in the
/// bisection's last bracket (lo, hi] (the vehicle did not roll over at lo,
/// did at hi), taken as uniform there; lo = hi = -inf: rolls over below the
/// searched range, +inf: none within it (neither is widened).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Atom {
    pub lo: f64,
    pub hi: f64,
    pub weight: f64,
}

impl Atom {
    /// A critical speed known exactly (or off the range).
    pub fn point(v: f64, weight: f64) -> Self {
        Atom { lo: v, hi: v, weight }
    }

    /// P(this sample's critical speed, widened by the discrepancy, <= v):
    /// the uniform over the bracket, convolved with the Student t by the
    /// midpoint rule over BRACKET_POINTS points.
    fn cdf(&self, v: f64, scale: f64, dof: f64) -> f64 {
        let point = |x: f64| {
            if !x.is_finite() || scale <= 0.0 {
                if x <= v {
                    1.0
                } else {
                    0.0
                }
            } else {
                student_t_cdf((v - x) / scale, dof)
            }
        };
        if self.hi.is_nan() || self.hi <= self.lo || !self.lo.is_finite() {
            return point(self.hi);
        }
        if scale <= 0.0 {
            return ((v - self.lo) / (self.hi - self.lo)).clamp(0.0, 1.0);
        }
        let w = self.hi - self.lo;
        (0..BRACKET_POINTS).map(|i| point(self.lo + w * (i as f64 + 0.5) / BRACKET_POINTS as f64)).sum::<f64>() / BRACKET_POINTS as f64
    }
}

/// Points of the midpoint rule over a bracket ([`Atom::cdf`]); the brackets
/// are a grid step / 2^6 wide, far below any discrepancy scale that matters.
const BRACKET_POINTS: usize = 8;

/// One yaw's predictive distribution of the critical speed (any speed unit,
/// the same for every field).
#[derive(Clone, Debug)]
pub struct Predictive {
    /// The posterior samples' critical speeds with their weights.
    pub atoms: Vec<Atom>,
    /// Scale of the discrepancy (0: the posterior alone).
    pub scale: f64,
    /// Its degrees of freedom.
    pub dof: f64,
    /// Measured outcomes: the critical speed lies in (lower, upper].
    pub lower: f64,
    pub upper: f64,
}

impl Predictive {
    /// Mass at or below `v` before the outcomes restrict it.
    fn raw_cdf(&self, v: f64) -> f64 {
        let total: f64 = self.atoms.iter().map(|a| a.weight).sum();
        if total <= 0.0 {
            return f64::NAN;
        }
        let mass: f64 = self.atoms.iter().map(|a| a.cdf(v, self.scale, self.dof) * a.weight).sum();
        mass / total
    }

    /// Mass the measured outcomes leave (0: they contradict the model entirely).
    pub fn mass_within_outcomes(&self) -> f64 {
        self.raw_cdf(self.upper) - if self.lower.is_finite() { self.raw_cdf(self.lower) } else { 0.0 }
    }

    /// Whether the outcomes restrict anything.
    fn restricted(&self) -> bool {
        (self.lower.is_finite() || self.upper.is_finite()) && self.mass_within_outcomes() > 1e-9
    }

    /// P(critical speed <= v): P(rollover) at sled speed v.
    pub fn cdf(&self, v: f64) -> f64 {
        if !self.restricted() {
            return self.raw_cdf(v);
        }
        if v <= self.lower {
            return 0.0;
        }
        if v >= self.upper {
            return 1.0;
        }
        let lo = if self.lower.is_finite() { self.raw_cdf(self.lower) } else { 0.0 };
        (self.raw_cdf(v) - lo) / self.mass_within_outcomes()
    }

    /// The q-quantile; -inf or +inf when it lies in the mass below or above
    /// the searched range.
    pub fn quantile(&self, q: f64) -> f64 {
        let finite: Vec<f64> = self.atoms.iter().flat_map(|a| [a.lo, a.hi]).filter(|x| x.is_finite()).collect();
        let spread = 60.0 * self.scale.max(1e-6) * (1.0 + 10.0 / self.dof.max(1.0));
        let mut lo = finite.iter().cloned().fold(f64::INFINITY, f64::min) - spread;
        let mut hi = finite.iter().cloned().fold(f64::NEG_INFINITY, f64::max) + spread;
        if self.lower.is_finite() && self.restricted() {
            lo = lo.max(self.lower).min(hi);
        }
        if self.upper.is_finite() && self.restricted() {
            hi = hi.min(self.upper).max(lo);
        }
        if !lo.is_finite() {
            // Only atoms off the range.
            return if self.cdf(0.0) >= q { f64::NEG_INFINITY } else { f64::INFINITY };
        }
        if self.cdf(lo) >= q {
            return if self.restricted() && self.lower.is_finite() { lo } else { f64::NEG_INFINITY };
        }
        if self.cdf(hi) < q {
            return if self.restricted() && self.upper.is_finite() { hi } else { f64::INFINITY };
        }
        for _ in 0..100 {
            let mid = 0.5 * (lo + hi);
            if self.cdf(mid) >= q {
                hi = mid;
            } else {
                lo = mid;
            }
        }
        hi
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(atoms: &[f64], scale: f64, dof: f64, lower: f64, upper: f64) -> Predictive {
        Predictive { atoms: atoms.iter().map(|&x| Atom::point(x, 1.0)).collect(), scale, dof, lower, upper }
    }

    /// A search's bracket is all it knows of a sample's critical speed: a
    /// posterior whose samples all end in the same bracket (narrower than
    /// the search's resolution) spans that bracket, not a point.
    #[test]
    fn a_sample_spans_its_search_bracket() {
        let b = |lo: f64, hi: f64| Atom { lo, hi, weight: 1.0 };
        let d = Predictive { atoms: vec![b(10.0, 10.016); 4], scale: 0.0, dof: 1.0, lower: f64::NEG_INFINITY, upper: f64::INFINITY };
        assert!((d.quantile(0.05) - 10.0008).abs() < 1e-6 && (d.quantile(0.95) - 10.0152).abs() < 1e-6);
        assert!((d.cdf(10.008) - 0.5).abs() < 1e-9);
        // Widened by a discrepancy far wider than the bracket: as the bracket's middle.
        let w = Predictive { scale: 0.5, dof: 4.0, ..d.clone() };
        let m = Predictive { atoms: vec![Atom::point(10.008, 1.0)], ..w.clone() };
        assert!((w.quantile(0.95) - m.quantile(0.95)).abs() < 1e-4, "{} {}", w.quantile(0.95), m.quantile(0.95));
    }

    #[test]
    fn without_a_discrepancy_it_is_the_samples_own_distribution() {
        let d = p(&[20.0, 21.0, 22.0, 23.0], 0.0, 2.0, f64::NEG_INFINITY, f64::INFINITY);
        assert_eq!(d.cdf(21.5), 0.5);
        assert!((d.quantile(0.5) - 21.0).abs() < 1e-6);
    }

    #[test]
    fn the_discrepancy_widens_a_point_to_a_student_t() {
        let d = p(&[22.0], 0.5, 2.0, f64::NEG_INFINITY, f64::INFINITY);
        assert!((d.quantile(0.95) - (22.0 + 0.5 * 2.920)).abs() < 5e-3);
        assert!((d.quantile(0.05) - (22.0 - 0.5 * 2.920)).abs() < 5e-3);
        assert!((d.cdf(22.0) - 0.5).abs() < 1e-9);
    }

    #[test]
    fn measured_outcomes_bound_the_critical_speed() {
        // Rolled over at 23, did not at 21.5: the critical speed is in (21.5, 23].
        let d = p(&[22.0], 2.0, 2.0, 21.5, 23.0);
        assert_eq!(d.cdf(21.4), 0.0);
        assert_eq!(d.cdf(23.0), 1.0);
        let (q05, q95) = (d.quantile(0.05), d.quantile(0.95));
        assert!(q05 > 21.5 && q95 <= 23.0 && q05 < q95, "{q05} {q95}");
        // A model that contradicts the outcomes outright is left as it is.
        let d = p(&[30.0], 0.0, 2.0, 21.5, 23.0);
        assert_eq!(d.cdf(25.0), 0.0);
        assert_eq!(d.quantile(0.5), 30.0);
    }

    #[test]
    fn samples_outside_the_range_stay_outside() {
        let d = p(&[f64::INFINITY, f64::INFINITY, 22.0], 0.3, 4.0, f64::NEG_INFINITY, f64::INFINITY);
        assert_eq!(d.quantile(0.95), f64::INFINITY);
        assert!((d.quantile(0.1) - 22.0).abs() < 1.0);
    }
}
