// Kernel: advance every instance of the simplified model by up to
// control.steps_this_dispatch steps, state in registers.

@group(0) @binding(0) var<uniform> vehicle: Vehicle;
@group(0) @binding(1) var<uniform> control: Control;
@group(0) @binding(2) var<storage, read> params: array<InstanceParams>;
@group(0) @binding(3) var<storage, read_write> states: array<InstanceState>;
@group(0) @binding(4) var<storage, read_write> outcomes: array<InstanceOutcome>;
@group(0) @binding(5) var<storage, read_write> trace: array<TraceSample>;

fn load_simplified(s: InstanceState) -> SimplifiedState {
    return SimplifiedState(s.pos.x, s.pos.y, s.pos.z, s.vel.x, s.vel.y, s.vel.z, s.vel.w, s.z_s.xy, s.z_s.zw);
}

fn store_simplified(st: SimplifiedState) -> InstanceState {
    let zero = vec4<f32>(0.0);
    return InstanceState(vec4<f32>(st.y, st.z, st.phi, 0.0), vec4<f32>(st.vy, st.vz, st.wx, st.u), zero, zero, zero, zero, zero, vec4<f32>(st.z_s, st.z_max), zero, zero, zero);
}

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
    var st: SimplifiedState;
    if (o.status == STATUS_NEW) {
        st = simplified_initial_state(p.speed, p.yaw);
        o = new_outcome(p.speed);
    } else {
        st = load_simplified(states[i]);
    }
    let h = vehicle.scenario.x;
    for (var k = 0u; k < control.steps_this_dispatch; k++) {
        let r = simplified_step(soil, &st, h);
        let obs = simplified_observe(st, r);
        let done = record_step(&o, obs);
        record_trace(p, o, obs);
        if (done) {
            break;
        }
    }
    states[i] = store_simplified(st);
    outcomes[i] = o;
}
