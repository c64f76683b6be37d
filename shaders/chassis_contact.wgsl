// Chassis-to-ground contact: mirror of src/physics/chassis_contact.rs.
#define_import_path rollmap::chassis_contact
#import rollmap::bindings
#import rollmap::implicit
#import rollmap::rigid_body

struct PointContact {
    force: vec3<f32>,
    k: f32,
}

fn chassis_point_contact(z: f32, v: vec3<f32>, h: f32) -> PointContact {
    if (z >= 0.0) {
        return PointContact(vec3<f32>(0.0), 0.0);
    }
    let f_n = max(-vehicle.contact_stiffness * z - vehicle.contact_damping * v.z, 0.0);
    let v_eps = vehicle.contact_v_eps;
    let k = vehicle.contact_friction * f_n / sqrt(v.x * v.x + v.y * v.y + v_eps * v_eps);
    return PointContact(vec3<f32>(-k * v.x, -k * v.y, f_n), k * implicit_share(h * k * vehicle.contact_inv_m));
}

// The friction of a chassis point (chassis frame) along ground direction e
// as a stiff direction of slope k (full model).
fn point_direction(q: vec4<f32>, point: vec3<f32>, k: f32, e: vec3<f32>) -> StiffDirection {
    let lin = quat_rotate_inv(q, e);
    return StiffDirection(k, lin, cross(point, lin), 0.0, 0.0);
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
