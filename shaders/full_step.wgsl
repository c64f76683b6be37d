// Kernel: advance every instance of the full model by up to
// control.steps_this_dispatch steps, state in registers.

@group(0) @binding(0) var<uniform> vehicle: Vehicle;
@group(0) @binding(1) var<uniform> control: Control;
@group(0) @binding(2) var<storage, read> params: array<InstanceParams>;
@group(0) @binding(3) var<storage, read_write> states: array<InstanceState>;
@group(0) @binding(4) var<storage, read_write> outcomes: array<InstanceOutcome>;
@group(0) @binding(5) var<storage, read_write> trace: array<TraceSample>;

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
    var st: FullState;
    if (o.status == STATUS_NEW) {
        st = full_initial_state(p.speed, p.yaw);
        o = new_outcome(p.speed);
    } else {
        st = load_full(states[i]);
    }
    let h = vehicle.scenario.x;
    for (var k = 0u; k < control.steps_this_dispatch; k++) {
        let r = full_step(soil, &st, driver_none(), h);
        let obs = full_observe(st, r);
        let done = record_step(&o, obs);
        record_trace(p, o, obs);
        if (done) {
            break;
        }
    }
    states[i] = store_full(st);
    outcomes[i] = o;
}
