// Simplified model, roll plane: mirror of src/physics/simplified.rs, same
// functions in the same order.
#define_import_path rollmap::simplified
#import rollmap::bindings
#import rollmap::tmeasy
#import rollmap::soil
#import rollmap::implicit
#import rollmap::rigid_body
#import rollmap::chassis_contact

struct SimplifiedState {
    y: f32,
    z: f32,
    phi: f32,
    vy: f32,
    vz: f32,
    wx: f32,
    u: f32,
    z_s: vec2<f32>,
    z_max: vec2<f32>,
}

struct SimplifiedRates {
    ay: f32,
    az: f32,
    alpha: f32,
    soil: array<SoilContact, 2>,
    slide: f32,
}

// (Y, Z, v_Y, v_Z) of a chassis-frame roll-plane point relative to the CoG.
fn point_kinematics(st: SimplifiedState, yc: f32, zc: f32) -> vec4<f32> {
    let s = sin(st.phi);
    let c = cos(st.phi);
    let ry = yc * c - zc * s;
    let rz = yc * s + zc * c;
    return vec4<f32>(ry, rz, st.vy - st.wx * rz, st.vz + st.wx * ry);
}

fn simplified_initial_state(speed: f32, yaw: f32) -> SimplifiedState {
    return SimplifiedState(0.0, vehicle.body.x, 0.0, -speed * cos(yaw), 0.0, 0.0, speed * sin(yaw), vec2<f32>(0.0), vec2<f32>(0.0));
}

struct SideContact {
    fy: f32,
    fz: f32,
    moment: f32,
    soil: SoilContact,
    slide: f32, // |v_Y| of the loaded patch, 0 unloaded
}

// Contact of side j (0 left, 1 right), one wheel's tire and soil times two.
fn side_contact(soil: SoilParams, st: SimplifiedState, j: u32, h: f32) -> SideContact {
    let fz_nom = vehicle.tire_a.x;
    var side = 1.0;
    if (j == 1u) {
        side = -1.0;
    }
    let dz0 = (vehicle.corner_b[0].y + vehicle.corner_b[2].y) * 0.5;
    let k = point_kinematics(st, side * vehicle.body.z * 0.5, -(vehicle.body.x + dz0));
    let dz_geo = -(st.z + k.y);
    let sc = soil_contact(soil, vehicle.tire_a.z, vehicle.tire_a.w, vehicle.tire_b.x, st.z_s[j], st.z_max[j], dz_geo, -k.w); // S1, S2, T5
    if (sc.fz <= 0.0) {
        return SideContact(0.0, 0.0, 0.0, sc, 0.0);
    }
    let q_load = sc.fz / fz_nom;
    let cx = curve_at_load(0u, q_load); // T2
    let cy = curve_at_load(1u, q_load);
    let v_t = abs(st.u) + vehicle.tire_b.y;
    let f = combined_force(0.0, -k.z / v_t, cx, cy); // T3, T4
    let sh = shear_force(soil, st.z_s[j], sc.fz, fz_nom, st.u, k.z); // S3
    let bd = bulldozing_force(soil, st.z_s[j], k.z); // effect: bulldozing
    let inv_m = 4.0 * (1.0 / vehicle.mass.x + vehicle.body.x * vehicle.body.x / vehicle.inertia.x);
    let scale = implicit_scale(h * 2.0 * (f.ky / v_t + sh.z + bd.y) * inv_m);
    let fy_tire = 2.0 * f.fy * scale;
    let fy_soil = 2.0 * sh.y * scale;
    let fy_bull = 2.0 * bd.x * scale;
    let fz = 2.0 * sc.fz;
    let z_contact = -st.z_s[j] - st.z;
    let depth = shear_depths(st.z_s[j]);
    let moment = k.x * fz - z_contact * fy_tire - (z_contact - depth.y) * fy_soil - (z_contact - depth.x) * fy_bull;
    return SideContact(fy_tire + fy_soil + fy_bull, fz, moment, sc, abs(k.z));
}

fn simplified_rates(soil: SoilParams, st: SimplifiedState, h: f32) -> SimplifiedRates {
    var fy = 0.0;
    var fz = -vehicle.mass.x * vehicle.mass.z;
    var mx = 0.0;
    var rates: SimplifiedRates;
    for (var j = 0u; j < 2u; j++) {
        let c = side_contact(soil, st, j, h);
        fy += c.fy;
        fz += c.fz;
        mx += c.moment;
        rates.soil[j] = c.soil;
        rates.slide = max(rates.slide, c.slide);
    }
    let n_points = u32(vehicle.mass.w);
    for (var k = 0u; k < n_points; k++) {
        let pt = vehicle.points[k];
        let kin = point_kinematics(st, pt.y, pt.z);
        let f = chassis_point_force(st.z + kin.y, vec3<f32>(0.0, kin.z, kin.w), h);
        fy += f.y;
        fz += f.z;
        mx += kin.x * f.z - kin.y * f.y;
    }
    rates.ay = fy / vehicle.mass.x;
    rates.az = fz / vehicle.mass.x;
    rates.alpha = mx / vehicle.inertia.x;
    return rates;
}

fn simplified_step(soil: SoilParams, st: ptr<function, SimplifiedState>, h: f32) -> SimplifiedRates {
    let r = simplified_rates(soil, *st, h);
    (*st).vy += r.ay * h;
    (*st).vz += r.az * h;
    (*st).wx += r.alpha * h;
    (*st).y += (*st).vy * h;
    (*st).z += (*st).vz * h;
    (*st).phi += (*st).wx * h;
    for (var j = 0u; j < 2u; j++) {
        (*st).z_s[j] = advance_deformation((*st).z_s[j], r.soil[j], h);
        (*st).z_max[j] = track_max_sinkage((*st).z_max[j], (*st).z_s[j]);
    }
    return r;
}

fn simplified_observe(st: SimplifiedState, r: SimplifiedRates) -> Observation {
    let s = sin(st.phi);
    let c = cos(st.phi);
    let ps = vehicle.sensor.xyz;
    let az_g = r.az + vehicle.mass.z;
    let w2 = st.wx * st.wx;
    let acc = vec3<f32>(
        0.0,
        r.ay * c + az_g * s - r.alpha * ps.z - w2 * ps.y,
        -r.ay * s + az_g * c + r.alpha * ps.y - w2 * ps.z,
    );
    let v = vec4<f32>(st.y, st.z, st.phi, st.vy);
    let w = vec4<f32>(st.vz, st.wx, st.z_s.x, st.z_s.y);
    let finite = all(abs(v) < vec4<f32>(3.0e38)) && all(abs(w) < vec4<f32>(3.0e38));
    let physical = abs(st.vy) < 100.0 && abs(st.wx) < 500.0 && abs(st.z) < 10.0;
    let speed = sqrt(st.vy * st.vy + st.vz * st.vz + st.u * st.u);
    return Observation(st.phi, vec3<f32>(st.wx, 0.0, 0.0), acc, speed, st.y, r.slide, !(finite && physical));
}
