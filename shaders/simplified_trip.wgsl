// Kernel root: the soil trip of the simplified model (shaders/soil_trip.wgsl).
// Its state packs (y, z, phi) in pos, (vy, vz, wx, u) in vel, (z_S, z_max) in z_s,
// the wheel pairs' travel and rate in wz.xy and wz_dot.xy.
#import rollmap::simplified
#import rollmap::soil_trip

alias KernelParams = InstanceParams;
alias KernelOutcome = InstanceOutcome;
alias KernelSample = TraceSample;
alias TripState = SimplifiedState;

fn trip_initial_state(speed: f32, yaw: f32) -> TripState {
    return simplified_initial_state(speed, yaw);
}

fn trip_load(s: InstanceState) -> TripState {
    return SimplifiedState(s.pos.x, s.pos.y, s.pos.z, s.vel.x, s.vel.y, s.vel.z, s.vel.w, s.z_s.xy, s.z_s.zw, s.wz.xy, s.wz_dot.xy,
        s.c_pos.xyz, s.c_vel, vec4<f32>(s.c_wz.xy, s.c_wz_dot.xy), s.c_z_s.xy);
}

fn trip_store(st: TripState) -> InstanceState {
    let zero = vec4<f32>(0.0);
    return InstanceState(vec4<f32>(st.y, st.z, st.phi, 0.0), vec4<f32>(st.vy, st.vz, st.wx, st.u), zero, zero, vec4<f32>(st.wz, 0.0, 0.0), vec4<f32>(st.wz_dot, 0.0, 0.0), zero, vec4<f32>(st.z_s, st.z_max), zero, zero, zero,
        vec4<f32>(st.c_pos, 0.0), st.c_vel, zero, zero, vec4<f32>(st.c_w.xy, 0.0, 0.0), vec4<f32>(st.c_w.zw, 0.0, 0.0), zero, vec4<f32>(st.c_z_s, 0.0, 0.0));
}

fn trip_step(soil: SoilParams, st: ptr<function, TripState>, h: f32) -> Observation {
    let r = simplified_step(soil, st, h);
    return simplified_observe(*st, r);
}
