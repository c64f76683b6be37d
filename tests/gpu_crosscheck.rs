//! The WGSL kernels against the CPU reference, on whatever adapter wgpu finds
//! (in CI: Mesa's software adapter, lavapipe, which .ci/run installs).
//! Skipped with a printed reason only where no adapter exists, and never in CI.

mod common;
use rollmap::analysis::crosscheck::{crosscheck_model, max_gyro_x_diff, sample_instances, with_random_effects, Space};
use rollmap::engine::{Backend, Batch, Instance};
use rollmap::physics::soil::SoilParams;
use rollmap::simulation::soil_trip::{Integration, ModelKind, Outcome};

#[test]
fn gpu_agrees_with_the_cpu_reference_on_random_instances() {
    let Some(gpu) = common::gpu() else { return };
    let v = common::suv();
    let instances = sample_instances(&Space::default(), 300, 11, 0.01);
    for model in [ModelKind::Simplified, ModelKind::Full] {
        let r = crosscheck_model(&gpu, &v, model, &instances, 0.02, 4).unwrap();
        println!("{}", serde_json::to_string(&r).unwrap());
        assert_eq!(r.diverged_gpu, r.diverged_cpu, "{model:?}: diverged counts differ");
        assert!(r.gpu_vs_cpu_f64.outcome_agreement >= 0.99, "{model:?}: {:?}", r.gpu_vs_cpu_f64);
        assert!(r.gpu_vs_cpu_f32.outcome_agreement >= 0.99, "{model:?}: {:?}", r.gpu_vs_cpu_f32);
        assert!(r.trace.passed, "{model:?}: trace check failed: {:?}", r.trace);
        assert!(r.trace.samples > 500, "too few trace samples compared: {}", r.trace.samples);
        assert!(r.rolled_over > 10 && r.rolled_over < r.n - 10, "{model:?}: the sample does not span both outcomes");
    }
}

#[test]
fn gpu_agrees_with_the_cpu_reference_with_the_effects_switched_on() {
    let Some(gpu) = common::gpu() else { return };
    let v = common::suv();
    let instances = with_random_effects(&sample_instances(&Space::default(), 200, 12, 0.01), 5);
    for model in [ModelKind::Simplified, ModelKind::Full] {
        let r = crosscheck_model(&gpu, &v, model, &instances, 0.02, 12).unwrap();
        println!("effects: {}", serde_json::to_string(&r).unwrap());
        assert_eq!(r.diverged_gpu, r.diverged_cpu, "{model:?}: diverged counts differ");
        assert!(r.gpu_vs_cpu_f64.outcome_agreement >= 0.99, "{model:?}: {:?}", r.gpu_vs_cpu_f64);
        assert!(r.trace.passed, "{model:?}: trace check failed: {:?}", r.trace);
        assert!(r.rolled_over > 5 && r.rolled_over < r.n - 5, "{model:?}: the sample does not span both outcomes");
    }
}

/// S3 against the sliding velocity (soil file `shear_velocity = "slip"`):
/// the kernels agree with the CPU reference, and the option changes outcomes
/// (so that the flag reaches the kernels at all).
#[test]
fn gpu_agrees_with_the_cpu_reference_with_the_shear_on_the_sliding_velocity() {
    let Some(gpu) = common::gpu() else { return };
    let v = common::suv();
    let base = sample_instances(&Space::default(), 200, 13, 0.01);
    let slip: Vec<Instance> = base.iter().map(|i| Instance { soil: SoilParams { shear_on_slip: true, ..i.soil }, ..*i }).collect();
    for model in [ModelKind::Simplified, ModelKind::Full] {
        let r = crosscheck_model(&gpu, &v, model, &slip, 0.02, 12).unwrap();
        assert_eq!(r.diverged_gpu, r.diverged_cpu, "{model:?}: diverged counts differ");
        assert!(r.gpu_vs_cpu_f64.outcome_agreement >= 0.99, "{model:?}: {:?}", r.gpu_vs_cpu_f64);
        assert!(r.trace.passed, "{model:?}: trace check failed: {:?}", r.trace);
        let batch = |insts: &[Instance]| Batch {
            model,
            vehicle: v.clone(),
            integ: Integration::default(),
            instances: insts.to_vec(),
            trace: vec![],
        };
        let (a, b) = (gpu.soil_trips(&batch(&base), None).unwrap(), gpu.soil_trips(&batch(&slip), None).unwrap());
        let changed = a.outcomes.iter().zip(&b.outcomes).filter(|(x, y)| (x.phi_max_deg - y.phi_max_deg).abs() > 0.1).count();
        println!("{model:?}: the slip reading changes phi_max by > 0.1 deg in {changed} of {}", a.outcomes.len());
        assert!(changed > 0, "{model:?}: shear_on_slip changes nothing on the GPU");
    }
}

#[test]
fn gpu_reproduces_the_paper_outcome() {
    let Some(gpu) = common::gpu() else { return };
    let soil = common::sandbed();
    let batch = Batch {
        model: ModelKind::Full,
        vehicle: common::suv(),
        integ: Integration::default(),
        instances: vec![Instance::new(&soil, 24.0 / 3.6, 0.0), Instance::new(&soil, 20.0 / 3.6, 0.0)],
        trace: vec![],
    };
    let r = gpu.soil_trips(&batch, None).unwrap();
    assert!(r.outcomes[0].rolled_over && !r.outcomes[1].rolled_over, "{:?}", r.outcomes);
}

fn bits(o: &Outcome) -> [u64; 7] {
    [
        o.rolled_over as u64,
        o.phi_max_deg.to_bits(),
        o.t_phi_max_s.to_bits(),
        o.t_rollover_s.unwrap_or(-1.0).to_bits(),
        o.peak_roll_rate_radps.to_bits(),
        o.lateral_slide_m.to_bits(),
        o.t_end_s.to_bits(),
    ]
}

/// Results must not depend on an instance's index, the batch size or the order.
#[test]
fn gpu_outcomes_are_bit_identical_whatever_the_batch_size_and_order() {
    let Some(gpu) = common::gpu() else { return };
    let instances = sample_instances(&Space::default(), 70, 5, 0.01);
    for model in [ModelKind::Simplified, ModelKind::Full] {
        let batch =
            |insts: Vec<Instance>| Batch { model, vehicle: common::suv(), integ: Integration::default(), instances: insts, trace: vec![] };
        let base = gpu.soil_trips(&batch(instances.clone()), None).unwrap();
        let mut reversed = instances.clone();
        reversed.reverse();
        let rev = gpu.soil_trips(&batch(reversed), None).unwrap();
        let mut bigger = sample_instances(&Space::default(), 130, 99, 0.01);
        bigger.splice(37..37, instances.iter().cloned());
        let big = gpu.soil_trips(&batch(bigger), None).unwrap();
        let single = gpu.soil_trips(&batch(vec![instances[13]]), None).unwrap();
        for i in 0..instances.len() {
            assert_eq!(bits(&base.outcomes[i]), bits(&rev.outcomes[instances.len() - 1 - i]), "{model:?} instance {i}: reversed order");
            assert_eq!(bits(&base.outcomes[i]), bits(&big.outcomes[37 + i]), "{model:?} instance {i}: inside a bigger batch");
        }
        assert_eq!(bits(&base.outcomes[13]), bits(&single.outcomes[0]), "{model:?}: alone in a batch");
    }
}

/// A batch above the binding limit runs in parts with the same outcomes;
/// with traces it is refused, the error naming the buffer and the largest batch.
#[test]
fn a_batch_above_the_binding_limit_is_split_or_refused_by_name() {
    if common::gpu().is_none() {
        return;
    }
    let mut g = rollmap::engine::gpu::GpuEngine::new().unwrap();
    let instances = sample_instances(&Space::default(), 90, 8, 0.01);
    let batch = Batch { model: ModelKind::Full, vehicle: common::suv(), integ: Integration::default(), instances, trace: vec![] };
    let whole = g.soil_trips(&batch, None).unwrap();
    let state = std::mem::size_of::<rollmap::engine::layout::GpuInstanceState>() as u64;
    g.limit_binding_size(32 * state);
    let parts = g.soil_trips(&batch, None).unwrap();
    assert_eq!(parts.outcomes.len(), 90);
    for (i, (a, b)) in whole.outcomes.iter().zip(&parts.outcomes).enumerate() {
        assert_eq!(bits(a), bits(b), "instance {i}: split into parts of 32");
    }
    assert_eq!(parts.instance_steps, whole.instance_steps);
    // Traces are not split: under a limit below one trace's samples the batch is refused by name.
    let e = g.soil_trips(&Batch { trace: vec![0], ..batch.clone() }, None).unwrap_err().to_string();
    assert!(e.contains("samples (binding 5: trace samples (written)) buffer") && e.contains("whatever the batch size"), "{e}");
    // The error of a batch too large for its buffers (here: outcomes of 320 bytes).
    let e = rollmap::engine::gpu::check_buffer_sizes(32 * state, 90, &[("states", 90 * state, state), ("outcomes", 90 * 320, 320)])
        .unwrap_err();
    let fits = format!("the largest batch that fits is {} instances", 32 * state / 320);
    assert!(e.contains("outcomes buffer: a batch of 90 instances") && e.contains(&fits), "{e}");
}

#[test]
fn cpu_backend_gives_the_same_answers_as_the_scenario_runner() {
    let soil = common::sandbed();
    let v = common::suv();
    let batch = Batch {
        model: ModelKind::Full,
        vehicle: v.clone(),
        integ: Integration::default(),
        instances: vec![Instance::new(&soil, 24.0 / 3.6, 0.0), Instance::new(&soil, 20.0 / 3.6, 0.0)],
        trace: vec![1],
    };
    let r = Backend::Cpu { f64: true }.soil_trips(&batch, None).unwrap();
    let p = common::params::<f64>(&v);
    let s = common::soil::<f64>(&soil);
    let (o, rows) = rollmap::simulation::soil_trip::run_soil_trip(ModelKind::Full, &p, &s, 20.0 / 3.6, 0.0, &Integration::default(), true);
    assert_eq!(r.outcomes[1], o);
    assert_eq!(r.traces[0], rows);
}

/// A kernel specialized for its batch (src/engine/specialization.rs: no
/// trace store, the effects no instance uses compiled out, the vehicle's
/// outline length) computes bit for bit what the generic kernel computes.
#[test]
fn specialized_kernels_give_the_generic_kernels_results_bit_for_bit() {
    use rollmap::engine::specialization::Specialization;
    let Some(rollmap::engine::Backend::Gpu(gpu)) = common::gpu() else { return };
    let vp = common::params::<f32>(&common::suv());
    let plain = sample_instances(&Space::default(), 60, 21, 0.01);
    // Bulldozing on in every third instance; in others only a shape parameter
    // of an effect set, its strength neutral (that effect stays off).
    let mut mixed = plain.clone();
    for (i, inst) in mixed.iter_mut().enumerate() {
        match i % 3 {
            0 => assert!(inst.soil.effects.set("k_b_npm2", 3.0e4)),
            1 => assert!(inst.soil.effects.set("v0_mps", 0.3) && inst.soil.effects.set("d_patch_nspm", 50.0)),
            _ => {}
        }
    }
    for model in [ModelKind::Simplified, ModelKind::Full] {
        for (what, instances, trace) in [("effects off", &plain, vec![]), ("bulldozing", &mixed, vec![]), ("traced", &plain, vec![4, 17])] {
            let batch = Batch { model, vehicle: common::suv(), integ: Integration::default(), instances: instances.clone(), trace };
            let spec = Specialization::of_batch(&batch, &vp);
            assert_ne!(spec, Specialization::generic(), "{what}: nothing to specialize");
            let s = gpu.soil_trips(&batch, None).unwrap();
            let g = gpu.soil_trips_as(&batch, Specialization::generic(), None).unwrap();
            for i in 0..instances.len() {
                assert_eq!(bits(&s.outcomes[i]), bits(&g.outcomes[i]), "{model:?} {what} ({spec:?}) instance {i}");
            }
            assert_eq!(s.traces, g.traces, "{model:?} {what}: traces");
            assert!(s.outcomes.iter().any(|o| o.rolled_over) && s.outcomes.iter().any(|o| !o.rolled_over), "{model:?} {what}");
        }
    }
}

/// The WGSL kernels' f32 state updates are compensated sums like the CPU's
/// f32 mirror (tests/rigid_body.rs `soil_trips_in_f32_stay_on_the_f64_trace`):
/// the GPU's roll-rate trace stays within common::F32_GYRO_BOUND_RADPS of
/// f64 up to 45 deg of roll (beyond, the timing of a contact event decides:
/// the simplified model's chassis touches down near 58 deg at 24 km/h, and
/// up to 60 deg that run's GPU rate differs by 4.0e-3 rad/s).
/// Measured on lavapipe: full model 2.0e-4 rad/s at 20 km/h, 2.2e-5 at
/// 24 km/h, simplified 1.5e-4 and 2.3e-5. It failed with the compensation
/// folded away by the shader compiler (control.exact_zero not ORed in, as
/// before shaders/rigid_body.wgsl `opaque3/4`: the full model's 20 km/h trip
/// off by 6.7e-3 rad/s), and with z_S's gain written 1 - exp(-x) (1.9e-3:
/// in the simplified model 2.3e-3: soil.rs `exp_gain_series`).
#[test]
fn gpu_soil_trips_stay_on_the_f64_trace() {
    let Some(gpu) = common::gpu() else { return };
    use rollmap::simulation::soil_trip::run_soil_trip;
    let v = common::suv();
    let s = common::sandbed();
    let integ = Integration { t_end_s: 1.5, ..Integration::default() };
    for model in [ModelKind::Full, ModelKind::Simplified] {
        let kmhs = [20.0, 24.0];
        let batch = Batch {
            model,
            vehicle: v.clone(),
            integ,
            instances: kmhs.iter().map(|k| Instance::new(&s, k / 3.6, 0.0)).collect(),
            trace: vec![0, 1],
        };
        let r = gpu.soil_trips(&batch, None).unwrap();
        for (slot, kmh) in kmhs.iter().enumerate() {
            let (_, a) = run_soil_trip(model, &common::params::<f64>(&v), &common::soil::<f64>(&s), kmh / 3.6, 0.0, &integ, true);
            let (n, d) = max_gyro_x_diff(&r.traces[slot], &a, 45.0);
            assert!(n > 700, "{model:?} {kmh} km/h: only {n} samples compared");
            println!("GPU {model:?} {kmh} km/h, {n} samples: vs f64 max |d gyro x| {d:.2e} rad/s");
            assert!(d < common::F32_GYRO_BOUND_RADPS, "{model:?} {kmh} km/h: the GPU's roll rate off f64 by {d} rad/s");
        }
    }
}
