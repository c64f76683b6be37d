// The sensors' deterministic random stream: mirror of src/physics/noise.rs
// (same hash, same uniforms, same Box-Muller), so a sample's noise is a pure
// function of (seed, counter) on both sides.
#define_import_path rollmap::noise

fn pcg_hash(x: u32) -> u32 {
    let state = x * 747796405u + 2891336453u;
    let word = ((state >> ((state >> 28u) + 4u)) ^ state) * 277803737u;
    return (word >> 22u) ^ word;
}

fn uniform01(seed: u32, counter: u32) -> f32 {
    let h = pcg_hash(seed ^ pcg_hash(counter));
    return (f32(h >> 9u) + 0.5) / 8388608.0;
}

fn gaussian(seed: u32, counter: u32) -> f32 {
    let u1 = uniform01(seed, counter * 2u);
    let u2 = uniform01(seed, counter * 2u + 1u);
    return sqrt(-2.0 * log(u1)) * cos(6.283185307179586 * u2);
}
