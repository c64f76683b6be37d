//! The parameter space of a calibration: the unknowns (bounds, log or
//! reciprocal coordinates), the model families (the baseline and the
//! baseline with one effect of the library, src/physics/effects.rs), the unit
//! cube the searches work in, and the budget of a search. The search
//! (search.rs), the least-squares polish (least_squares.rs) and the sampler
//! (posterior.rs) all work over it, none over each other.

use super::objective::Candidate;
use crate::io::soil::EffectsSpec;
use crate::physics::effects::{Search, EFFECTS};
use serde::Serialize;

/// One unknown: bounds, and whether it is searched in log space. For an
/// effect's strength the searched coordinate may be the reciprocal of the
/// parameter (src/physics/effects.rs `Search`); `x` vectors hold coordinates.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct Param {
    pub name: &'static str,
    pub lo: f64,
    pub hi: f64,
    pub log: bool,
    /// The parameter value is 1 / coordinate (0: 0).
    pub reciprocal: bool,
}

impl Param {
    fn at_unit(&self, u: f64) -> f64 {
        let u = u.clamp(0.0, 1.0);
        if self.log {
            (self.lo.ln() + u * (self.hi.ln() - self.lo.ln())).exp()
        } else {
            self.lo + u * (self.hi - self.lo)
        }
    }
    fn unit_of_value(self, x: f64) -> f64 {
        if self.log {
            (x.ln() - self.lo.ln()) / (self.hi.ln() - self.lo.ln())
        } else {
            (x - self.lo) / (self.hi - self.lo)
        }
    }
    fn search(&self) -> Search {
        Search { lo: self.lo, hi: self.hi, log: self.log, reciprocal: self.reciprocal }
    }
    /// The parameter value at a searched coordinate.
    pub fn value(&self, x: f64) -> f64 {
        self.search().value(x)
    }
    /// Its standard deviation from that of the coordinate (first order).
    pub fn value_sigma(&self, x: f64, sigma: f64) -> f64 {
        sigma * self.search().slope(x)
    }
}

/// A model family: the baseline or the baseline with one effect of the library.
#[derive(Clone, Debug, Serialize)]
pub struct Family {
    /// `baseline` or an effect's name (src/physics/effects.rs).
    pub name: &'static str,
    /// The effect's family (`baseline` for the baseline).
    pub family: &'static str,
    /// In words, for the report.
    pub words: &'static str,
    pub params: Vec<Param>,
}

pub fn soil_params() -> Vec<Param> {
    let p = |name, lo, hi| Param { name, lo, hi, log: true, reciprocal: false };
    vec![p("c_s_npm", 300.0, 3.0e5), p("d_s_nspm", 10.0, 1.0e4), p("mu_sn", 1.0e-4, 1.0)]
}

/// The baseline and the effects library as calibration candidates, one free
/// parameter each (the effect's strength, searched as the table says).
pub fn families() -> Vec<Family> {
    let mut out =
        vec![Family { name: "baseline", family: "baseline", words: "the paper's soil model (no extra effect)", params: soil_params() }];
    for e in EFFECTS {
        let mut params = soil_params();
        let s = e.search;
        params.push(Param { name: e.strength().name, lo: s.lo, hi: s.hi, log: s.log, reciprocal: s.reciprocal });
        out.push(Family { name: e.name, family: e.family, words: e.words, params });
    }
    out
}

impl Family {
    /// Parameter values at unit coordinates.
    pub fn at_unit(&self, u: &[f64]) -> Vec<f64> {
        self.params.iter().zip(u).map(|(p, &v)| p.at_unit(v)).collect()
    }

    /// Where the effect's strength sits among the parameters, found by its
    /// name in the effects table (None for the baseline).
    pub fn strength_index(&self) -> Option<usize> {
        let name = crate::physics::effects::effect(self.name)?.strength().name;
        self.params.iter().position(|p| p.name == name)
    }

    /// Where a soil parameter sits (`c_s_npm`, `d_s_nspm`, `mu_sn`).
    pub fn index_of(&self, name: &str) -> usize {
        self.params.iter().position(|p| p.name == name).unwrap_or_else(|| panic!("family {} has no parameter {name}", self.name))
    }

    pub fn candidate(&self, x: &[f64]) -> Candidate {
        let mut e = EffectsSpec::default();
        if let Some(k) = self.strength_index() {
            let p = &self.params[k];
            e.set(p.name, p.value(x[k]));
        }
        Candidate {
            c_s_npm: x[self.index_of("c_s_npm")],
            d_s_nspm: x[self.index_of("d_s_nspm")],
            mu_sn: x[self.index_of("mu_sn")],
            effects: e,
        }
    }

    /// The neutral (off) value of the effect parameter, as a searched coordinate.
    pub fn neutral(&self) -> Option<f64> {
        let k = self.strength_index()?;
        let neutral = crate::physics::effects::effect(self.name).expect("a family is an effect of the table").strength().neutral;
        Some(self.params[k].search().coordinate(neutral))
    }

    /// A point of this family from a baseline point `soil` (c_S, d_S, mu_SN
    /// in the baseline's order) with the effect at `strength` (a coordinate).
    pub fn with_soil(&self, soil: &[f64], strength: f64) -> Vec<f64> {
        let base = soil_params();
        self.params
            .iter()
            .map(|p| match base.iter().position(|b| b.name == p.name) {
                Some(i) => soil[i],
                None => strength,
            })
            .collect()
    }
}

/// How much searching: candidates in the global stage, per local round, rounds.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct Budget {
    pub global: usize,
    pub local: usize,
    pub rounds: usize,
    /// The polish on the whole window (search.rs `polish_descents`): its
    /// distinct starts, each a Levenberg-Marquardt descent, and the
    /// evaluations of the Nelder-Mead walk from the best end where that
    /// descent did not converge (0: one descent near the best start only).
    pub polish_starts: usize,
    pub polish_evals: usize,
    /// Posterior sampling of the final family (posterior.rs): walkers and
    /// steps of the ensemble sampler (0 steps: none, Gauss-Newton sigmas only).
    pub walkers: usize,
    pub mcmc_steps: usize,
}

impl Default for Budget {
    fn default() -> Self {
        Budget { global: 600, local: 48, rounds: 12, polish_starts: 6, polish_evals: 160, walkers: 32, mcmc_steps: 60 }
    }
}

/// The unit coordinate of one parameter value (not clamped: outside [0, 1] when out of bounds).
pub fn unit_of_param(p: &Param, x: f64) -> f64 {
    p.unit_of_value(x)
}

/// Unit coordinates of a family's parameters (for seeding).
pub fn unit_of(family: &Family, x: &[f64]) -> Vec<f64> {
    family.params.iter().zip(x).map(|(p, &v)| p.unit_of_value(v).clamp(0.0, 1.0)).collect()
}
