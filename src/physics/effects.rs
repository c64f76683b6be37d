//! The effects library: every physical effect the paper's baseline soil model
//! lacks (docs/model.md "Effects the baseline lacks"), declared once.
//!
//! This table is the one source of each effect's name, family, parameters
//! (one name each, with its unit suffix), valid range, neutral value, typical
//! range (cross-check sampling) and calibration search. Everything else is
//! derived from it: the [`Effects`] struct the CPU force laws read, the soil
//! file's `[effects]` keys, `--effect NAME:param=value`, report.json keys, the
//! calibration families, the GPU parameter lanes ([`GpuEffects`]) and the WGSL
//! `Effects` struct with its neutral values ([`wgsl_effects`]).
//!
//! Adding an effect: add an entry here, its CPU force law (src/physics/) and
//! its WGSL force law (shaders/), reading `effects.<param>` in both.

use crate::physics::real::Real;
use bytemuck::{Pod, Zeroable};

/// Where a parameter value is valid.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub enum Valid {
    /// v >= 0.
    NonNegative,
    /// v > 0.
    Positive,
    /// lo < v < hi.
    Open(f64, f64),
    /// lo < v <= hi.
    OpenClosed(f64, f64),
}

impl Valid {
    /// Whether `v` is valid; the message says what is required otherwise.
    pub fn check(self, v: f64) -> Result<(), String> {
        let (ok, what) = match self {
            Valid::NonNegative => (v >= 0.0, "must be >= 0".to_string()),
            Valid::Positive => (v > 0.0, "must be > 0".to_string()),
            Valid::Open(lo, hi) => (v > lo && v < hi, format!("must lie in ({lo}, {hi})")),
            Valid::OpenClosed(lo, hi) => (v > lo && v <= hi, format!("must lie in ({lo}, {hi}]")),
        };
        if ok && v.is_finite() {
            Ok(())
        } else {
            Err(what)
        }
    }
}

/// One parameter of an effect.
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct ParamDef {
    /// The one name: soil files, `--effect`, report.json, the WGSL field.
    pub name: &'static str,
    /// Unit in words ("-" when dimensionless).
    pub unit: &'static str,
    /// The value at which the effect is off (or, for a shape parameter, its default).
    pub neutral: f64,
    pub valid: Valid,
    /// Typical range, sampled log-uniformly by the GPU cross-check.
    pub typical: (f64, f64),
    pub words: &'static str,
}

/// How the calibration searches an effect's strength (its first parameter).
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct Search {
    /// Bounds of the searched coordinate.
    pub lo: f64,
    pub hi: f64,
    /// Searched in log space.
    pub log: bool,
    /// The searched coordinate is 1 / value (0 meaning a value of 0, off):
    /// a stiffness searched as a compliance, so that its neutral value is reachable.
    pub reciprocal: bool,
}

impl Search {
    /// The parameter value at a searched coordinate.
    pub fn value(&self, s: f64) -> f64 {
        if self.reciprocal {
            if s > 0.0 {
                1.0 / s
            } else {
                0.0
            }
        } else {
            s
        }
    }
    /// The searched coordinate of a parameter value.
    pub fn coordinate(&self, v: f64) -> f64 {
        self.value(v)
    }
    /// d value / d coordinate at coordinate `s` (to carry a standard deviation over).
    pub fn slope(&self, s: f64) -> f64 {
        if self.reciprocal && s > 0.0 {
            1.0 / (s * s)
        } else {
            1.0
        }
    }
}

/// One effect of the library.
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct EffectDef {
    /// `--effect NAME`, the calibration candidate, report.json's `chosen_effect`.
    pub name: &'static str,
    /// Laws of one mechanism share a family (both velocity-shear laws are `velocity_shear`).
    pub family: &'static str,
    /// In words, for reports.
    pub words: &'static str,
    /// The first parameter is the effect's strength (the one calibrated, off at
    /// its neutral value); the others shape it and keep their defaults in calibration.
    pub params: &'static [ParamDef],
    pub search: Search,
}

impl EffectDef {
    /// The strength parameter.
    pub fn strength(&self) -> &'static ParamDef {
        &self.params[0]
    }
}

macro_rules! effects_table {
    ($(
        $effect:literal, family $family:literal, $words:literal,
        search($slo:expr, $shi:expr, log $slog:expr, reciprocal $srec:expr),
        [$( $p:ident [$unit:literal] = $neutral:expr, $valid:expr, typical($tlo:expr, $thi:expr), $pw:literal; )+]
    )+) => {
        /// Every effect's parameters, each at its neutral value by default
        /// (all effects off). Field names are the table's parameter names.
        #[derive(Clone, Copy, Debug, PartialEq)]
        pub struct Effects<T> {
            $($( #[doc = $pw] pub $p: T, )+)+
        }

        impl<T: Real> Default for Effects<T> {
            fn default() -> Self {
                Effects { $($( $p: T::c($neutral), )+)+ }
            }
        }

        impl<T: Copy> Effects<T> {
            /// The values in table order.
            pub fn to_array(&self) -> [T; N_EFFECT_PARAMS] {
                [$($( self.$p, )+)+]
            }
            /// The inverse of [`Effects::to_array`].
            pub fn from_array(a: [T; N_EFFECT_PARAMS]) -> Self {
                let [$($( $p, )+)+] = a;
                Effects { $($( $p, )+)+ }
            }
        }

        /// The effects library.
        pub const EFFECTS: &[EffectDef] = &[$(
            EffectDef {
                name: $effect,
                family: $family,
                words: $words,
                params: &[$( ParamDef { name: stringify!($p), unit: $unit, neutral: $neutral, valid: $valid, typical: ($tlo, $thi), words: $pw }, )+],
                search: Search { lo: $slo, hi: $shi, log: $slog, reciprocal: $srec },
            },
        )+];

        /// Parameters of all effects together.
        pub const N_EFFECT_PARAMS: usize = [$($( stringify!($p), )+)+].len();
    };
}

effects_table! {
    "velocity_shear", family "velocity_shear",
    "soil shear force that grows linearly with the wheel's sliding speed",
    search(0.0, 3.0, log false, reciprocal false),
    [
        k_v_spm ["s/m"] = 0.0, Valid::NonNegative, typical(0.01, 1.0), "mu_S (1 + k_v |v_t|): linear rate law [s/m].";
    ]

    "velocity_shear_log", family "velocity_shear",
    "soil shear force that grows with the logarithm of the sliding speed (a soil-mechanics rate law)",
    search(0.0, 5.0, log false, reciprocal false),
    [
        k_log ["-"] = 0.0, Valid::NonNegative, typical(0.05, 3.0), "mu_S (1 + k_log ln(1 + |v_t| / v_0)): logarithmic rate law [-].";
        v0_mps ["m/s"] = 1.0, Valid::Positive, typical(0.1, 2.0), "Reference speed v_0 of the logarithmic law [m/s].";
    ]

    "nonlinear_soil", family "nonlinear_soil",
    "a nonlinear (Bekker-like) soil spring: sinkage grows as a power of the wheel load",
    search(0.3, 4.5, log false, reciprocal false),
    [
        soil_n ["-"] = 1.0, Valid::Open(0.1, 5.0), typical(0.5, 2.5), "Soil spring c_S z_ref (z_S / z_ref)^n instead of c_S z_S; n = 1 is off [-].";
        z_ref_m ["m"] = 0.01, Valid::Positive, typical(0.002, 0.05), "Reference sinkage z_ref at which the two springs agree [m].";
    ]

    "bulldozing", family "bulldozing",
    "soil piled up ahead of a sideways-sliding wheel pushing back on it (bulldozing)",
    search(0.0, 2.0e5, log false, reciprocal false),
    [
        k_b_npm2 ["N/m^2"] = 0.0, Valid::NonNegative, typical(1.0e3, 3.0e5), "Lateral resistance k_b z_S^2 against lateral sliding, at depth z_S/2 [N/m^2].";
    ]

    "soil_plasticity", family "soil_plasticity",
    "plastic soil: a rut stays where a wheel has sunk in, only part of the sinkage springs back",
    search(0.05, 1.0, log false, reciprocal false),
    [
        elastic_share ["-"] = 1.0, Valid::OpenClosed(0.0, 1.0), typical(0.1, 0.9), "Share e of the largest sinkage that springs back on unloading; 1 is fully elastic (off) [-].";
    ]

    "tire_relaxation", family "tire_relaxation",
    "tire relaxation: the tire force builds up with a lag behind the slip (contact-patch stiffness)",
    // Searched as the compliance 1/c [m/N], so that 0 is exactly off (a rigid patch).
    search(0.0, 2.0e-3, log false, reciprocal true),
    [
        c_patch_npm ["N/m"] = 0.0, Valid::NonNegative, typical(1.0e3, 1.0e5), "Contact-patch stiffness c_x = c_y; 0 is off (rigid patch) [N/m].";
        d_patch_nspm ["N s/m"] = 20.0, Valid::Positive, typical(5.0, 100.0), "Contact-patch damping d_x = d_y [N s/m].";
    ]
}

/// An effect by name.
pub fn effect(name: &str) -> Option<&'static EffectDef> {
    EFFECTS.iter().find(|e| e.name == name)
}

/// Every parameter with the index of its effect, in table order.
pub fn all_params() -> impl Iterator<Item = (usize, &'static EffectDef, &'static ParamDef)> {
    EFFECTS.iter().flat_map(|e| e.params.iter().map(move |p| (e, p))).enumerate().map(|(i, (e, p))| (i, e, p))
}

/// The index of a parameter in [`Effects::to_array`].
pub fn param_index(name: &str) -> Option<usize> {
    all_params().find(|(_, _, p)| p.name == name).map(|(i, _, _)| i)
}

/// The `--effect` forms of every effect, e.g. `velocity_shear:k_v_spm=s/m`, for help texts.
pub fn effect_forms() -> String {
    EFFECTS
        .iter()
        .map(|e| format!("{}:{}", e.name, e.params.iter().map(|p| format!("{}={}", p.name, p.unit)).collect::<Vec<_>>().join(",")))
        .collect::<Vec<_>>()
        .join("; ")
}

/// The names of all effects, for messages.
pub fn effect_names() -> String {
    EFFECTS.iter().map(|e| e.name).collect::<Vec<_>>().join(", ")
}

impl<T: Real> Effects<T> {
    /// Whether every effect is off (every strength at its neutral value).
    pub fn is_off(&self) -> bool {
        EFFECTS.iter().all(|e| !self.is_on(e))
    }

    /// Whether `effect` is on (its strength away from neutral).
    pub fn is_on(&self, effect: &EffectDef) -> bool {
        let i = param_index(effect.strength().name).expect("the table's own parameter");
        self.to_array()[i] != T::c(effect.strength().neutral)
    }

    /// The value of a parameter by its name.
    pub fn get(&self, name: &str) -> Option<T> {
        param_index(name).map(|i| self.to_array()[i])
    }

    /// Sets a parameter by its name (false: no such parameter).
    pub fn set(&mut self, name: &str, v: T) -> bool {
        match param_index(name) {
            Some(i) => {
                let mut a = self.to_array();
                a[i] = v;
                *self = Effects::from_array(a);
                true
            }
            None => false,
        }
    }

    /// The same values in another precision.
    pub fn cast<U: Real>(&self) -> Effects<U> {
        Effects::from_array(self.to_array().map(|v| U::c(v.f64())))
    }
}

impl Effects<f64> {
    /// Checks every value against its valid range; the error names the parameter.
    pub fn validate(&self) -> Result<(), (String, String)> {
        for (i, _, p) in all_params() {
            let v = self.to_array()[i];
            p.valid.check(v).map_err(|m| (p.name.to_string(), format!("{m}, got {v}")))?;
        }
        Ok(())
    }

    /// Applies `--effect NAME:param=value,...` (parameters of that effect only;
    /// an effect named without parameters keeps the values it has).
    pub fn apply(&mut self, spec: &str) -> Result<(), String> {
        let (name, params) = spec.split_once(':').unwrap_or((spec, ""));
        let name = name.trim();
        let def = effect(name).ok_or_else(|| format!("unknown effect `{name}` (known: {})", effect_names()))?;
        for kv in params.split(',').filter(|p| !p.trim().is_empty()) {
            let (k, v) = kv.split_once('=').ok_or_else(|| format!("`{kv}` is not param=value"))?;
            let (k, v) = (k.trim(), v.trim());
            let v: f64 = v.parse().map_err(|_| format!("`{v}` is not a number"))?;
            let p = def.params.iter().find(|p| p.name == k).ok_or_else(|| {
                format!("{name}: unknown parameter `{k}` (known: {})", def.params.iter().map(|p| p.name).collect::<Vec<_>>().join(", "))
            })?;
            p.valid.check(v).map_err(|m| format!("{name}: {k} = {v} {m}"))?;
            self.set(k, v);
        }
        Ok(())
    }

    /// The parameters that differ from their neutral values, as `name = value` pairs.
    pub fn active(&self) -> Vec<(&'static str, f64)> {
        all_params().filter(|(i, _, p)| self.to_array()[*i] != p.neutral).map(|(i, _, p)| (p.name, self.to_array()[i])).collect()
    }

    /// In words: `none` or `k_v_spm = 0.3, ...`.
    pub fn describe(&self) -> String {
        let a = self.active();
        if a.is_empty() {
            "none".into()
        } else {
            a.iter().map(|(k, v)| format!("{k} = {v}")).collect::<Vec<_>>().join(", ")
        }
    }
}

/// Soil files and outputs hold the effects as a table `name = value` of all
/// parameters; a file may leave out any (neutral) and names none unknown.
impl serde::Serialize for Effects<f64> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        let mut m = s.serialize_map(Some(N_EFFECT_PARAMS))?;
        for (i, _, p) in all_params() {
            m.serialize_entry(p.name, &self.to_array()[i])?;
        }
        m.end()
    }
}

impl<'de> serde::Deserialize<'de> for Effects<f64> {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let map = std::collections::BTreeMap::<String, f64>::deserialize(d)?;
        let mut e = Effects::default();
        for (k, v) in map {
            if !e.set(&k, v) {
                let known: Vec<&str> = all_params().map(|(_, _, p)| p.name).collect();
                return Err(serde::de::Error::custom(format!("unknown effect parameter `{k}` (known: {})", known.join(", "))));
            }
        }
        Ok(e)
    }
}

/// vec4 lanes of the GPU effects block.
pub const EFFECT_VEC4S: usize = N_EFFECT_PARAMS.div_ceil(4);

/// The effects as the kernels read them: the table's parameters in order,
/// packed into vec4 lanes. Twin of WGSL `GpuEffects` (its `GpuTwin` impl is
/// in engine/layout.rs, a layer above).
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable, PartialEq)]
pub struct GpuEffects {
    pub lanes: [[f32; 4]; EFFECT_VEC4S],
}

impl GpuEffects {
    pub fn of(e: &Effects<f64>) -> Self {
        let mut lanes = [[0.0f32; 4]; EFFECT_VEC4S];
        for (i, v) in e.to_array().iter().enumerate() {
            lanes[i / 4][i % 4] = *v as f32;
        }
        GpuEffects { lanes }
    }
}

/// The WGSL side, generated from the table into the constants prelude: the
/// `GpuEffects` block, the `Effects` struct the force laws read, its neutral
/// values and the unpacking of one into the other.
pub fn wgsl_effects() -> String {
    let lane = |i: usize| format!("g.lanes[{}].{}", i / 4, ["x", "y", "z", "w"][i % 4]);
    let mut s = format!("const EFFECT_VEC4S: u32 = {EFFECT_VEC4S}u;\n");
    s += "struct GpuEffects {\n    lanes: array<vec4<f32>, EFFECT_VEC4S>,\n}\n";
    s += "// The effects library (src/physics/effects.rs), each off at its neutral value.\nstruct Effects {\n";
    for (_, e, p) in all_params() {
        s += &format!("    {}: f32, // {} [{}]\n", p.name, e.name, p.unit.trim());
    }
    s += "}\n";
    let neutral: Vec<String> = all_params().map(|(_, _, p)| format!("{:?}", p.neutral as f32)).collect();
    s += &format!("fn effects_off() -> Effects {{\n    return Effects({});\n}}\n", neutral.join(", "));
    s += "// Whether an instance of the batch may have the effect on (src/engine/specialization.rs):\n\
          // off for the whole batch, its strength is the neutral constant and the compiler drops its code.\n";
    for e in EFFECTS {
        s += &format!("override {}: bool = true;\n", effect_override(e));
    }
    let unpack: Vec<String> = all_params()
        .map(|(i, e, p)| match p.name == e.strength().name {
            true => format!("select({:?}, {}, {})", p.neutral as f32, lane(i), effect_override(e)),
            false => lane(i),
        })
        .collect();
    s += &format!("fn unpack_effects(g: GpuEffects) -> Effects {{\n    return Effects({});\n}}\n", unpack.join(", "));
    s
}

/// The WGSL pipeline-overridable constant that says whether `effect` may be
/// on in a batch, e.g. `EFFECT_ON_VELOCITY_SHEAR`.
pub fn effect_override(effect: &EffectDef) -> String {
    format!("EFFECT_ON_{}", effect.name.to_uppercase())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_unique_and_neutral_values_are_valid_and_off() {
        let mut names: Vec<&str> = all_params().map(|(_, _, p)| p.name).collect();
        names.sort();
        let n = names.len();
        names.dedup();
        assert_eq!(names.len(), n, "a parameter name is used twice");
        assert_eq!(n, N_EFFECT_PARAMS);
        let off = Effects::<f64>::default();
        assert!(off.is_off());
        off.validate().unwrap();
        for e in EFFECTS {
            let s = &e.search;
            assert!(s.lo < s.hi, "{}: search bounds", e.name);
            let mut on = off;
            on.set(e.strength().name, e.strength().typical.1);
            assert!(on.is_on(e) && !on.is_off(), "{}", e.name);
        }
    }

    #[test]
    fn the_cli_form_and_files_use_the_table_names() {
        let mut e = Effects::<f64>::default();
        e.apply("velocity_shear_log:k_log=2,v0_mps=0.5").unwrap();
        assert_eq!((e.k_log, e.v0_mps), (2.0, 0.5));
        assert!(e.apply("velocity_shear:k_log=1").unwrap_err().contains("unknown parameter `k_log`"));
        assert!(e.apply("soil_plasticity:elastic_share=1.5").unwrap_err().contains("(0, 1]"));
        assert!(e.apply("wet_soil").unwrap_err().contains("unknown effect"));
        let t: Effects<f64> = toml::from_str("k_b_npm2 = 5.0").unwrap();
        assert_eq!(t.k_b_npm2, 5.0);
        assert!(toml::from_str::<Effects<f64>>("k_b = 5.0").unwrap_err().to_string().contains("unknown effect parameter `k_b`"));
        let back: Effects<f64> = serde_json::from_value(serde_json::to_value(e).unwrap()).unwrap();
        assert_eq!(back, e);
    }

    #[test]
    fn gpu_lanes_hold_the_table_in_order() {
        let e = Effects::<f64> { c_patch_npm: 3000.0, ..Default::default() };
        let g = GpuEffects::of(&e);
        let i = param_index("c_patch_npm").unwrap();
        assert_eq!(g.lanes[i / 4][i % 4], 3000.0);
        let w = wgsl_effects();
        assert!(w.contains("c_patch_npm: f32") && w.contains("fn unpack_effects"));
    }
}
