// Soft soil (docs/model.md S1-S4): mirror of src/physics/soil.rs.
#define_import_path rollmap::soil

// Effects and effects_off() are generated from src/physics/effects.rs into
// the constants prelude.

struct SoilParams {
    rigid: bool,
    c_s: f32,
    d_s: f32,
    mu_sn: f32,
    v_eps: f32,
    shear_on_slip: bool,
    effects: Effects,
}

// Rigid pavement (road maneuvers): no soil deformation and no soil shear.
fn rigid_road() -> SoilParams {
    return SoilParams(true, 0.0, 0.0, 0.0, DEFAULT_V_EPS_MPS, false, effects_off());
}

// The virgin loading curve of S1's soil spring and its stiffness: c_S z_S,
// or with nonlinear_soil c_S z_ref (z_S / z_ref)^n, stiffness n c_S (z_S / z_ref)^(n-1).
fn virgin_spring(soil: SoilParams, z_s: f32) -> vec2<f32> {
    let e = soil.effects;
    if (e.soil_n == 1.0) {
        return vec2<f32>(soil.c_s * z_s, soil.c_s);
    }
    let x = max(z_s / e.z_ref_m, 1e-6);
    let p = pow(x, e.soil_n - 1.0);
    return vec2<f32>(soil.c_s * e.z_ref_m * p * x, soil.c_s * e.soil_n * p);
}

// S1's soil spring after the largest sinkage z_max: the virgin curve, or with
// soil_plasticity below z_max the unloading line from z_p = (1 - e) z_max.
fn soil_spring(soil: SoilParams, z_s: f32, z_max: f32) -> vec2<f32> {
    let e = soil.effects.elastic_share;
    if (e == 1.0 || z_s >= z_max || z_max <= 0.0) {
        return virgin_spring(soil, z_s);
    }
    let f_max = virgin_spring(soil, z_max).x;
    let z_p = (1.0 - e) * z_max;
    let k = f_max / (e * z_max);
    return vec2<f32>(k * max(z_s - z_p, 0.0), k);
}

struct SoilContact {
    fz: f32,
    dz: f32,
    zs_rate: f32,
    lambda: f32,
}

// S1 + S2 (+ T5).
fn soil_contact(soil: SoilParams, a1: f32, a2: f32, d_z: f32, z_s: f32, z_max: f32, dz_geo: f32, dz_geo_rate: f32) -> SoilContact {
    if (soil.rigid) {
        var fz = 0.0;
        if (dz_geo > 0.0) {
            fz = max(a1 * dz_geo + a2 * dz_geo * dz_geo + d_z * dz_geo_rate, 0.0);
        }
        return SoilContact(fz, dz_geo, 0.0, 0.0);
    }
    let dz = dz_geo - z_s;
    let sp = soil_spring(soil, z_s, z_max);
    let relax = SoilContact(0.0, dz, -sp.x / soil.d_s, sp.y / soil.d_s);
    if (dz <= 0.0) {
        return relax;
    }
    let tire_spring = a1 * dz + a2 * dz * dz;
    let zs_rate = (tire_spring + d_z * dz_geo_rate - sp.x) / (soil.d_s + d_z);
    let fz = sp.x + soil.d_s * zs_rate;
    if (fz <= 0.0) {
        return relax;
    }
    let c_z = a1 + 2.0 * a2 * dz;
    return SoilContact(fz, dz, zs_rate, (sp.y + c_z) / (soil.d_s + d_z));
}

// Step of the stiff z_S mode, kept non-negative (a plain sum: the
// midpoint stage of full_half_step; the step itself is compensated).
fn advance_deformation(z_s: f32, c: SoilContact, h: f32) -> f32 {
    return max(z_s + deformation_increment(c, h), 0.0);
}

// (1 - exp(-x)) / x by its series (soil.rs `exp_gain_series`: 1 - exp(-x)
// by a GPU's exp cancels to a bias of 4e-6 at x = 0.014).
fn exp_gain_series(x: f32) -> f32 {
    return 1.0 - x * 0.5 * (1.0 - x * (1.0 / 3.0) * (1.0 - x * 0.25 * (1.0 - x * 0.2 * (1.0 - x * (1.0 / 6.0) * (1.0 - x * (1.0 / 7.0))))));
}

// The z_S increment of one step: the exact step of the linear z_S mode for
// frozen inputs (soil.rs).
fn deformation_increment(c: SoilContact, h: f32) -> f32 {
    let x = h * c.lambda;
    var gain = h * exp_gain_series(x);
    if (x > 0.1) {
        gain = (1.0 - exp(-x)) / c.lambda;
    }
    return c.zs_rate * gain;
}

// The z_S mode at the step's start with the inputs of its midpoint, which
// lies `ahead` further (soil.rs: counting the mode's own relaxation once).
fn deformation_from_midpoint(c: SoilContact, ahead: f32) -> SoilContact {
    var out = c;
    out.zs_rate = c.zs_rate + c.lambda * ahead;
    return out;
}

// soil_plasticity's memory: the largest sinkage so far.
fn track_max_sinkage(z_max: f32, z_s: f32) -> f32 {
    return max(z_max, z_s);
}

// S3: (F_Sx, F_Sy, k).
fn shear_force(soil: SoilParams, z_s: f32, fz: f32, fz_nom: f32, vx: f32, vy: f32) -> vec3<f32> {
    if (soil.rigid) {
        return vec3<f32>(0.0);
    }
    let speed2 = vx * vx + vy * vy;
    let e = soil.effects;
    // velocity_shear (off: factor 1): linear and logarithmic rate laws.
    let v = sqrt(speed2);
    var rate = 1.0 + e.k_v_spm * v;
    if (e.k_log != 0.0) {
        rate += e.k_log * log(1.0 + v / e.v0_mps);
    }
    let mu_s = soil.mu_sn * soil.c_s * z_s / fz_nom * rate;
    let f_s = mu_s * fz;
    let k = f_s / sqrt(speed2 + soil.v_eps * soil.v_eps);
    return vec3<f32>(-k * vx, -k * vy, k);
}

// The longitudinal velocity S3 opposes: the contact point's v_x, or with
// shear_on_slip the sliding velocity v_x - r_D omega (rolling = r_D omega).
fn shear_velocity_x(soil: SoilParams, vx: f32, rolling: f32) -> f32 {
    if (soil.shear_on_slip) {
        return vx - rolling;
    }
    return vx;
}

// bulldozing: k_b z_S^2 against the lateral contact velocity, regularised
// like S3: (F_By, k). Acts at depth z_S / 2.
fn bulldozing_force(soil: SoilParams, z_s: f32, vy: f32) -> vec2<f32> {
    if (soil.rigid || soil.effects.k_b_npm2 == 0.0) {
        return vec2<f32>(0.0);
    }
    let k = soil.effects.k_b_npm2 * z_s * z_s / sqrt(vy * vy + soil.v_eps * soil.v_eps);
    return vec2<f32>(-k * vy, k);
}

// S4: depths (longitudinal z_S/2, lateral 2 z_S/3).
fn shear_depths(z_s: f32) -> vec2<f32> {
    return vec2<f32>(z_s * 0.5, z_s * (2.0 / 3.0));
}
