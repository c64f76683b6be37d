// The soil-trip kernel of both models: advance every instance by up to
// control.steps_this_dispatch steps, state in registers. Mirror of
// src/simulation/soil_trip.rs `run_soil_trip`. The model comes from the kernel root
// (full_trip.wgsl, simplified_trip.wgsl): its TripState and trip_* functions.
#define_import_path rollmap::soil_trip
#import rollmap::bindings
#import rollmap::scenario
#import rollmap::trace

@compute @workgroup_size(WORKGROUP_SIZE)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i >= control.n_instances) {
        return;
    }
    var o = outcomes[i];
    if (o.status != STATUS_RUNNING && o.status != STATUS_NEW) {
        return;
    }
    let p = params[i];
    let soil = instance_soil(p);
    var st: TripState;
    if (o.status == STATUS_NEW) {
        st = trip_initial_state(p.speed, p.yaw);
        o = new_outcome(p.speed);
    } else {
        st = trip_load(states[i]);
    }
    let h = vehicle.dt;
    for (var k = 0u; k < control.steps_this_dispatch; k++) {
        let obs = trip_step(soil, &st, h);
        let done = record_step(&o, obs);
        record_trace(p.trace_slot, o.step, obs);
        if (done) {
            break;
        }
    }
    states[i] = trip_store(st);
    outcomes[i] = o;
}
