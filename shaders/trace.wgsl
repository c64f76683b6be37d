// Trace recording of the soil-trip kernels (binding 5 is their trace buffer;
// the residual kernel binds measured samples there instead).

fn record_trace(p: InstanceParams, o: InstanceOutcome, obs: Observation) {
    if (p.trace_slot < 0 || o.step % control.trace_every != 0u) {
        return;
    }
    let sample = o.step / control.trace_every - 1u;
    let per_slot = control.total_steps / control.trace_every;
    if (sample >= per_slot) {
        return;
    }
    let t = f32(o.step) * vehicle.scenario.x;
    trace[u32(p.trace_slot) * per_slot + sample] = TraceSample(t, obs.phi, obs.gyro.x, obs.gyro.y, obs.gyro.z, obs.acc.x, obs.acc.y, obs.acc.z, obs.speed, obs.lateral);
}
