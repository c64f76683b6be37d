// Chassis-to-ground contact: mirror of src/physics/chassis_contact.rs.
#define_import_path rollmap::chassis_contact
#import rollmap::bindings

fn chassis_point_force(z: f32, v: vec3<f32>, h: f32) -> vec3<f32> {
    if (z >= 0.0) {
        return vec3<f32>(0.0);
    }
    let f_n = max(-vehicle.contact_stiffness * z - vehicle.contact_damping * v.z, 0.0);
    let v_eps = vehicle.contact_v_eps;
    let k = vehicle.contact_friction * f_n / sqrt(v.x * v.x + v.y * v.y + v_eps * v_eps);
    let scale = implicit_scale(h * k * vehicle.contact_inv_m);
    return vec3<f32>(-k * v.x * scale, -k * v.y * scale, f_n);
}

// What "settled" reads (src/physics/chassis_contact.rs settle_slide): the
// fastest of the touching contacts' sliding and of the CoG across its
// heading; with nothing touching, AIRBORNE_SLIDE_MPS.
fn settle_slide(contacts: f32, touching: bool, v_across: f32) -> f32 {
    if (touching) {
        return max(contacts, abs(v_across));
    }
    return AIRBORNE_SLIDE_MPS;
}
