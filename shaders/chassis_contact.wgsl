// Chassis-to-ground contact: mirror of src/physics/chassis_contact.rs.
#define_import_path rollmap::chassis_contact
#import rollmap::bindings

fn chassis_point_force(z: f32, v: vec3<f32>, h: f32) -> vec3<f32> {
    if (z >= 0.0) {
        return vec3<f32>(0.0);
    }
    let c = vehicle.contact;
    let f_n = max(-c.x * z - c.y * v.z, 0.0);
    let k = c.z * f_n / sqrt(v.x * v.x + v.y * v.y + c.w * c.w);
    let scale = implicit_scale(h * k * vehicle.wheel.z);
    return vec3<f32>(-k * v.x * scale, -k * v.y * scale, f_n);
}
