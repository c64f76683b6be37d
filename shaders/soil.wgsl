// Soft soil (model.md S1-S4): mirror of src/physics/soil.rs.

struct SoilParams {
    rigid: bool,
    c_s: f32,
    d_s: f32,
    mu_sn: f32,
    v_eps: f32,
}

struct SoilContact {
    fz: f32,
    dz: f32,
    zs_rate: f32,
    lambda: f32,
}

// S1 + S2 (+ T5).
fn soil_contact(soil: SoilParams, a1: f32, a2: f32, d_z: f32, z_s: f32, dz_geo: f32, dz_geo_rate: f32) -> SoilContact {
    if (soil.rigid) {
        var fz = 0.0;
        if (dz_geo > 0.0) {
            fz = max(a1 * dz_geo + a2 * dz_geo * dz_geo + d_z * dz_geo_rate, 0.0);
        }
        return SoilContact(fz, dz_geo, 0.0, 0.0);
    }
    let dz = dz_geo - z_s;
    let relax = SoilContact(0.0, dz, -soil.c_s * z_s / soil.d_s, soil.c_s / soil.d_s);
    if (dz <= 0.0) {
        return relax;
    }
    let tire_spring = a1 * dz + a2 * dz * dz;
    let zs_rate = (tire_spring + d_z * dz_geo_rate - soil.c_s * z_s) / (soil.d_s + d_z);
    let fz = soil.c_s * z_s + soil.d_s * zs_rate;
    if (fz <= 0.0) {
        return relax;
    }
    let c_z = a1 + 2.0 * a2 * dz;
    return SoilContact(fz, dz, zs_rate, (soil.c_s + c_z) / (soil.d_s + d_z));
}

// Exact step of the linear z_S mode for frozen inputs.
fn advance_deformation(z_s: f32, c: SoilContact, h: f32) -> f32 {
    let x = h * c.lambda;
    var gain = h;
    if (x > 1e-6) {
        gain = (1.0 - exp(-x)) / c.lambda;
    }
    return max(z_s + c.zs_rate * gain, 0.0);
}

// S3: (F_Sx, F_Sy, k).
fn shear_force(soil: SoilParams, z_s: f32, fz: f32, fz_nom: f32, vx: f32, vy: f32) -> vec3<f32> {
    if (soil.rigid) {
        return vec3<f32>(0.0);
    }
    let mu_s = soil.mu_sn * soil.c_s * z_s / fz_nom;
    let f_s = mu_s * fz;
    let k = f_s / sqrt(vx * vx + vy * vy + soil.v_eps * soil.v_eps);
    return vec3<f32>(-k * vx, -k * vy, k);
}

// S4: depths (longitudinal z_S/2, lateral 2 z_S/3).
fn shear_depths(z_s: f32) -> vec2<f32> {
    return vec2<f32>(z_s * 0.5, z_s * (2.0 / 3.0));
}
