// Trace recording of the soil-trip and step-steer kernels (binding 5 is
// their trace buffer; the residual kernel binds measured samples there instead).
#define_import_path rollmap::trace
#import rollmap::bindings

// TRACED false (no instance of the batch traced) compiles the store out.
fn record_trace(trace_slot: i32, step: u32, obs: Observation) {
    if (!TRACED || trace_slot < 0 || step % control.trace_every != 0u) {
        return;
    }
    let sample = step / control.trace_every - 1u;
    let per_slot = control.total_steps / control.trace_every;
    if (sample >= per_slot) {
        return;
    }
    let t = f32(step) * vehicle.dt;
    samples[u32(trace_slot) * per_slot + sample] = TraceSample(t, obs.phi, obs.gyro.x, obs.gyro.y, obs.gyro.z, obs.acc.x, obs.acc.y, obs.acc.z, obs.speed, obs.lateral);
}
