// Linearly-implicit factor of stiff friction-like forces: mirror of src/physics/implicit.rs.
#define_import_path rollmap::implicit

fn implicit_scale(x: f32) -> f32 {
    let excess = x - X_EXPLICIT;
    if (excess > 0.0) {
        return 1.0 / (1.0 + excess);
    }
    return 1.0;
}
