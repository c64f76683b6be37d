//! What a batch's soil-trip kernel may take as fixed for all of its instances,
//! given to the pipeline as WGSL override constants: whether any instance is
//! traced, which effects any instance has on, how many points the vehicle's
//! roll-plane outline has. Every one of them has a default that is right for
//! any batch (the generic kernel); a specialized kernel computes the same
//! numbers with the code for what no instance needs compiled out.
//!
//! Why: a software adapter (llvmpipe) runs eight instances in the lanes of
//! one vector and executes both sides of every branch, so code that no
//! instance takes still costs its full price, and a trace store inside the
//! step loop cost more than its branch suggests (docs/gpu-engine.md has the
//! figures). On a real GPU a batch-wide branch is uniform and cheap; what
//! specializing gains there is not measured yet.

use super::Batch;
use crate::physics::effects::{effect_override, EFFECTS};
use crate::physics::params::VehicleParams;
use crate::physics::MAX_PLANE_POINTS;
use crate::simulation::soil_trip::ModelKind;

/// Override: whether a trace sample may be stored (any instance traced).
pub const TRACED: &str = "TRACED";
/// Override: how many points of the roll-plane outline the simplified
/// model's chassis-contact loop visits (a constant trip count the compiler unrolls).
pub const PLANE_POINTS: &str = "PLANE_POINTS";

/// The overrides that are not the effects' (those come with the effects
/// table, src/physics/effects.rs), for the constants prelude.
pub fn wgsl_overrides() -> String {
    format!("override {TRACED}: bool = true;\noverride {PLANE_POINTS}: u32 = MAX_PLANE_POINTS;\n")
}

/// The override values of one soil-trip pipeline (also its cache key).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Specialization {
    pub traced: bool,
    /// Bit k: effect k of the library (`EFFECTS[k]`) may be on.
    pub effects_on: u32,
    pub plane_points: u32,
}

impl Specialization {
    /// Right for any batch: the kernel as written.
    pub fn generic() -> Self {
        Specialization { traced: true, effects_on: (1u32 << EFFECTS.len()) - 1, plane_points: MAX_PLANE_POINTS as u32 }
    }

    /// The narrowest kernel that is right for `batch` on vehicle `vp`.
    pub fn of_batch(batch: &Batch, vp: &VehicleParams<f32>) -> Self {
        let mut effects_on = 0u32;
        for (k, e) in EFFECTS.iter().enumerate() {
            if batch.instances.iter().any(|inst| inst.soil.effects.is_on(e)) {
                effects_on |= 1 << k;
            }
        }
        // Past the last point with a weight the outline is padding (weight 0).
        // The full model has no outline loop: keep the default, one pipeline whatever the vehicle.
        let plane_points = match batch.model {
            ModelKind::Simplified => vp.plane_points.iter().rposition(|q| q.weight != 0.0).map_or(0, |k| k + 1) as u32,
            ModelKind::Full => MAX_PLANE_POINTS as u32,
        };
        Specialization { traced: !batch.trace.is_empty(), effects_on, plane_points }
    }

    /// The pipeline constants (name, value) of this specialization.
    pub fn constants(&self) -> Vec<(String, f64)> {
        let flag = |b: bool| if b { 1.0 } else { 0.0 };
        let mut c = vec![(TRACED.to_string(), flag(self.traced)), (PLANE_POINTS.to_string(), self.plane_points as f64)];
        for (k, e) in EFFECTS.iter().enumerate() {
            c.push((effect_override(e), flag(self.effects_on & (1 << k) != 0)));
        }
        c
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::Instance;
    use crate::io::{SoilFile, VehicleFile};
    use crate::simulation::soil_trip::Integration;

    fn batch(effect: Option<(&str, f64)>, trace: Vec<usize>) -> (Batch, VehicleParams<f32>) {
        let vehicle = VehicleFile::load("scaled-suv").unwrap();
        let soil = SoilFile::load_file(std::path::Path::new("studies/soils/paper-sandbed.toml")).unwrap();
        let mut instances = vec![Instance::new(&soil, 5.0, 0.0), Instance::new(&soil, 6.0, 0.0)];
        if let Some((name, v)) = effect {
            assert!(instances[1].soil.effects.set(name, v));
        }
        let vp = VehicleParams::<f32>::from_file(&vehicle);
        (Batch { model: ModelKind::Simplified, vehicle, integ: Integration::default(), instances, trace }, vp)
    }

    #[test]
    fn a_batch_gets_only_what_its_instances_use() {
        let (b, vp) = batch(None, vec![]);
        let s = Specialization::of_batch(&b, &vp);
        assert_eq!(s, Specialization { traced: false, effects_on: 0, plane_points: 6 });
        let (b, vp) = batch(Some(("k_b_npm2", 1.0e4)), vec![1]);
        let s = Specialization::of_batch(&b, &vp);
        let k = EFFECTS.iter().position(|e| e.name == "bulldozing").unwrap();
        assert_eq!(s, Specialization { traced: true, effects_on: 1 << k, plane_points: 6 });
        // A shape parameter alone does not turn its effect on.
        let (b, vp) = batch(Some(("v0_mps", 0.5)), vec![]);
        assert_eq!(Specialization::of_batch(&b, &vp).effects_on, 0);
        let names: Vec<String> = Specialization::generic().constants().into_iter().map(|(n, _)| n).collect();
        let prelude = crate::engine::layout::wgsl_constants();
        for n in names {
            assert!(prelude.contains(&format!("override {n}:")), "{n} is not declared in the prelude");
        }
    }
}
