// Kernel root: the soil trip of the full model (shaders/soil_trip.wgsl).
#import rollmap::full
#import rollmap::soil_trip

alias KernelParams = InstanceParams;
alias KernelOutcome = InstanceOutcome;
alias KernelSample = TraceSample;
alias TripState = FullState;

fn trip_initial_state(speed: f32, yaw: f32) -> TripState {
    return full_initial_state(speed, yaw);
}

fn trip_load(s: InstanceState) -> TripState {
    return load_full(s);
}

fn trip_store(st: TripState) -> InstanceState {
    return store_full(st);
}

fn trip_step(soil: SoilParams, st: ptr<function, TripState>, h: f32) -> Observation {
    let r = full_step(soil, st, driver_none(), h);
    return full_observe(*st, r);
}
