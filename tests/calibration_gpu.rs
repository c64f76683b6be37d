//! The residual kernel against the CPU reference objective: the same
//! candidates (baseline and with effects, near and far from the truth) give
//! the same weighted sum of squares as the CPU reference to the precision of
//! f32 trajectories: the GPU differs from the f64 reference no more than the
//! CPU reference run in f32 does (so the difference is precision, not logic),
//! and at the optimum by less than one unit of chi-square.

mod common;
use rollmap::calibrate::objective::{Candidate, Problem, WINDOW_ROLL_DEG};
use rollmap::engine::Backend;
use rollmap::io::soil::EffectsSpec;
use rollmap::measured::series::Series;
use rollmap::measured::synth::{write_series, SynthSpec};

#[test]
fn the_residual_kernel_gives_the_cpu_objective() {
    let Some(g) = common::gpu() else { return };
    let tmp = tempfile::tempdir().unwrap();
    let soil = common::sandbed();
    let runs = vec![("v24".into(), 24.0 / 3.6, 0.0), ("v20y30".into(), 20.0 / 3.6, 30.0)];
    let spec = SynthSpec { sensor_position_m: [0.02, -0.01, 0.05], ..common::synth_spec("gpu-residual", soil.clone(), runs, 4) };
    write_series(&spec, tmp.path()).unwrap();
    let s = Series::load(tmp.path()).unwrap();
    let p = Problem::new(&s, &common::suv(), soil.v_eps_mps, WINDOW_ROLL_DEG).unwrap();
    let truth = Candidate { c_s_npm: soil.c_s_npm, d_s_nspm: soil.d_s_nspm, mu_sn: soil.mu_sn, effects: EffectsSpec::default() };
    let mut cands = vec![truth];
    for f in [0.9, 1.1, 0.5, 2.0] {
        cands.push(Candidate { mu_sn: truth.mu_sn * f, ..truth });
        cands.push(Candidate { c_s_npm: truth.c_s_npm * f, d_s_nspm: truth.d_s_nspm / f, ..truth });
    }
    cands.push(Candidate { effects: EffectsSpec { k_v_spm: 0.3, ..Default::default() }, ..truth });
    cands.push(Candidate { effects: EffectsSpec { soil_n: 1.8, ..Default::default() }, ..truth });
    cands.push(Candidate { effects: EffectsSpec { k_b_npm2: 1e5, ..Default::default() }, ..truth });
    let cpu = p.objectives(&cands, &Backend::Cpu { f64: true }).unwrap();
    let cpu32: Vec<f64> = cands.iter().map(|c| p.objective_f32(c)).collect();
    let gpu = p.objectives(&cands, &g).unwrap();
    let n = p.fit(&truth).samples as f64;
    let (mut gpu_err, mut precision): (f64, f64) = (0.0, 0.0);
    for k in 0..cands.len() {
        let (g32, c32, c64) = (gpu[k], cpu32[k], cpu[k]);
        println!(
            "candidate {k}: chi2/N gpu {:.4} cpu-f32 {:.4} cpu-f64 {:.4}; gpu vs f32 {:.1e}, f32 vs f64 {:.1e}",
            g32 / n,
            c32 / n,
            c64 / n,
            (g32 - c32).abs() / c32,
            (c32 - c64).abs() / c64
        );
        gpu_err = gpu_err.max((g32 - c64).abs() / c64);
        precision = precision.max((c32 - c64).abs() / c64);
    }
    println!("{}: GPU vs CPU f64 {gpu_err:.1e}, CPU f32 vs f64 {precision:.1e}", g.name());
    assert!(precision < 5e-3, "CPU f32 and f64 objectives differ by {precision:.1e}");
    assert!(
        gpu_err <= 2.0 * precision + 1e-4,
        "GPU vs f64 {gpu_err:.1e} is well above what f32 alone explains ({precision:.1e}): a logic difference"
    );
    // Run by run (held_out.rs reweights by a run's share): the GPU's split
    // adds no error of its own, each share within the precision budget of
    // the candidate's whole objective.
    let (g_runs, c_runs) = (p.objectives_by_run(&cands, &g).unwrap(), p.objectives_by_run(&cands, &Backend::Cpu { f64: true }).unwrap());
    for (k, (gr, cr)) in g_runs.iter().zip(&c_runs).enumerate() {
        for (a, b) in gr.iter().zip(cr) {
            let budget = (2.0 * precision + 1e-4) * cpu[k];
            assert!((a - b).abs() <= budget, "candidate {k}: a run's share {a} on the GPU, {b} on the CPU (budget {budget:.1})");
        }
    }
    let at_truth = (gpu[0] - cpu[0]).abs();
    assert!(at_truth < 1.0, "at the truth the GPU objective is off by {at_truth} chi-square units");
    // The ranking of the candidates, which is all the search uses, is the same.
    let order = |v: &[f64]| {
        let mut i: Vec<usize> = (0..v.len()).collect();
        i.sort_by(|&a, &b| v[a].partial_cmp(&v[b]).unwrap());
        i
    };
    assert_eq!(order(&cpu), order(&gpu));
}

/// The residual sums themselves: the GPU kernel against its CPU mirror
/// (engine/kernels/residual.rs) in f32 and f64, job by job. A run that pivots
/// on its wheels meets contact events whose timing a rounding error can
/// shift by a step (a speed 1e-6 higher moves a sample's lateral
/// acceleration by 0.3 m/s^2 there), so the floor of what precision alone
/// does is the larger of CPU f32's own error and that of CPU f32 runs with
/// the sled speed moved by +-1e-6; the GPU must stay within twice it.
#[test]
fn the_residual_kernel_matches_its_cpu_mirror() {
    let Some(g) = common::gpu() else { return };
    let tmp = tempfile::tempdir().unwrap();
    let soil = common::sandbed();
    let runs = vec![("v24".into(), 24.0 / 3.6, 0.0), ("v20y30".into(), 20.0 / 3.6, 30.0)];
    let spec = SynthSpec {
        sensor_position_m: [0.02, -0.01, 0.05],
        t_end_s: 0.6,
        ..common::synth_spec("gpu-residual-sums", soil.clone(), runs, 5)
    };
    write_series(&spec, tmp.path()).unwrap();
    let s = Series::load(tmp.path()).unwrap();
    let p = Problem::new(&s, &common::suv(), soil.v_eps_mps, WINDOW_ROLL_DEG).unwrap();
    let batch_at = |speed_factor: f64| {
        let mut jobs = vec![];
        for (k, mu) in [0.5, 1.0, 2.0].iter().enumerate() {
            let bed = rollmap::io::SoilFile { mu_sn: soil.mu_sn * mu, ..soil.clone() };
            for (i, run) in s.runs.iter().enumerate() {
                let inst = rollmap::engine::Instance::new(&bed, run.entry.sled_speed_mps * speed_factor, run.entry.yaw_deg.to_radians());
                jobs.push(rollmap::engine::ResidualJob { instance: inst, run: i, samples: p.lens[i] - k });
            }
        }
        rollmap::engine::ResidualBatch { vehicle: p.vehicle.clone(), integ: p.integ, measured: p.measured_samples(), jobs }
    };
    let batch = batch_at(1.0);
    let gpu = g.run(&batch).unwrap();
    let f32_cpu = Backend::Cpu { f64: false };
    let c32 = f32_cpu.run(&batch).unwrap();
    let c64 = Backend::Cpu { f64: true }.run(&batch).unwrap();
    let (up, down) = (f32_cpu.run(&batch_at(1.0 + 1e-6)).unwrap(), f32_cpu.run(&batch_at(1.0 - 1e-6)).unwrap());
    for (j, ((a, b), c)) in gpu.iter().zip(&c32).zip(&c64).enumerate() {
        assert_eq!(a.n, b.n, "job {j}: samples per channel");
        assert!(!a.diverged && !b.diverged && !c.diverged);
        for ch in 0..6 {
            let (ga, fb, dc) = (a.sq[ch], b.sq[ch], c.sq[ch]);
            let floor = [fb, up[j].sq[ch], down[j].sq[ch]].iter().map(|x| (x - dc).abs() / dc).fold(0.0, f64::max);
            let err = (ga - dc).abs() / dc;
            assert!(
                err <= 2.0 * floor + 1e-3,
                "job {j} channel {ch}: sum of squares GPU {ga} CPU f32 {fb} f64 {dc} (precision floor {floor:.2e})"
            );
        }
    }
}

/// One GPU backend used from several threads at once (the held-out folds
/// run in parallel, each fold's chain on the GPU): every call gets its own
/// result. (Before the read-back waited on a channel, one of two concurrent
/// chains failed with "mapping a result buffer failed" and its fold lost
/// its P(rollover).)
#[test]
fn the_residual_kernel_serves_threads_at_once() {
    let Some(g) = common::gpu() else { return };
    let tmp = tempfile::tempdir().unwrap();
    let soil = common::sandbed();
    let runs = vec![("v24".into(), 24.0 / 3.6, 0.0)];
    write_series(&common::synth_spec("gpu-threads", soil.clone(), runs, 6), tmp.path()).unwrap();
    let s = Series::load(tmp.path()).unwrap();
    let p = Problem::new(&s, &common::suv(), soil.v_eps_mps, WINDOW_ROLL_DEG).unwrap().windowed(0.2);
    let truth = Candidate { c_s_npm: soil.c_s_npm, d_s_nspm: soil.d_s_nspm, mu_sn: soil.mu_sn, effects: EffectsSpec::default() };
    let cands: Vec<Candidate> = (0..8).map(|k| Candidate { mu_sn: truth.mu_sn * (0.9 + 0.025 * k as f64), ..truth }).collect();
    let serial = p.objectives(&cands, &g).unwrap();
    for round in 0..4 {
        let results: Vec<anyhow::Result<Vec<f64>>> = std::thread::scope(|sc| {
            let hs: Vec<_> = (0..4).map(|_| sc.spawn(|| p.objectives(&cands, &g))).collect();
            hs.into_iter().map(|h| h.join().unwrap()).collect()
        });
        for r in results {
            let r = r.unwrap_or_else(|e| panic!("round {round}: a concurrent call failed: {e:#}"));
            assert_eq!(r, serial, "round {round}: a concurrent call got other sums");
        }
    }
}

/// How far the residual kernel's f32 chi2 scatters between soils close
/// together, against how much the f64 chi2 changes over them (why the
/// posterior measures the kernel's precision run by run before it uses
/// it: posterior.rs `Precision`). Prints only:
/// `cargo test --release --test calibration_gpu -- --ignored --nocapture`.
#[test]
#[ignore]
fn gpu_chi2_scatter_between_nearby_soils() {
    let Some(g) = common::gpu() else { return };
    let tmp = tempfile::tempdir().unwrap();
    let soil = common::sandbed();
    let mut runs = vec![];
    for yaw in [0.0, 10.0, 30.0] {
        for v in [24.0, 20.0] {
            runs.push((format!("v{v}-psi{yaw}"), v / 3.6, yaw));
        }
    }
    write_series(&common::synth_spec("gpu-scatter", soil.clone(), runs, 1), tmp.path()).unwrap();
    let s = Series::load(tmp.path()).unwrap();
    let p = Problem::new(&s, &common::suv(), soil.v_eps_mps, WINDOW_ROLL_DEG).unwrap();
    let truth = Candidate { c_s_npm: soil.c_s_npm, d_s_nspm: soil.d_s_nspm, mu_sn: soil.mu_sn, effects: EffectsSpec::default() };
    for rel in [0.0005, 0.002] {
        // 16 soils within +-rel/2 of the truth in each parameter.
        let cands: Vec<Candidate> = (0..16)
            .map(|k| {
                let f = |m: usize, o: usize| ((k * m + o) % 16) as f64 / 15.0 - 0.5;
                Candidate {
                    c_s_npm: truth.c_s_npm * (1.0 + rel * f(7, 3)),
                    d_s_nspm: truth.d_s_nspm * (1.0 + rel * f(5, 1)),
                    mu_sn: truth.mu_sn * (1.0 + rel * f(11, 2)),
                    ..truth
                }
            })
            .collect();
        let cpu = p.objectives(&cands, &Backend::Cpu { f64: true }).unwrap();
        let gpu = p.objectives(&cands, &g).unwrap();
        let sd = |v: &[f64]| {
            let m = v.iter().sum::<f64>() / v.len() as f64;
            (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len() - 1) as f64).sqrt()
        };
        let diff: Vec<f64> = gpu.iter().zip(&cpu).map(|(a, b)| a - b).collect();
        println!(
            "soils within {:.2} %: f64 chi2 mean {:.0}, sd over the soils {:.1}; GPU minus CPU sd {:.1}",
            100.0 * rel,
            cpu.iter().sum::<f64>() / 16.0,
            sd(&cpu),
            sd(&diff)
        );
    }
}

/// The posterior from the GPU's f32 chi2 reweighted to the f64 one
/// (posterior.rs `reweight_in_f64`): every kept sample carries the CPU
/// reference's chi2, run by run, not the GPU's, and the weights are trusted
/// (k-hat below the threshold) on runs far from the rollover threshold.
#[test]
fn the_gpu_posterior_reweighted_in_f64_carries_the_f64_chi2() {
    let Some(g) = common::gpu() else { return };
    let tmp = tempfile::tempdir().unwrap();
    let soil = common::sandbed();
    let runs = vec![("v20".into(), 20.0 / 3.6, 0.0), ("v20y30".into(), 20.0 / 3.6, 30.0)];
    write_series(&SynthSpec { t_end_s: 0.8, ..common::synth_spec("gpu-reweight", soil.clone(), runs, 9) }, tmp.path()).unwrap();
    let s = Series::load(tmp.path()).unwrap();
    let p = Problem::new(&s, &common::suv(), soil.v_eps_mps, WINDOW_ROLL_DEG).unwrap();
    let fam = rollmap::calibrate::space::families().into_iter().next().unwrap();
    // The baseline's coordinates are the soil's values (c_S, d_S, mu_SN).
    let x = vec![soil.c_s_npm, soil.d_s_nspm, soil.mu_sn];
    // Started close (the posterior is some 1e-3 wide here): a chain far in the tails meets f32 errors of tens of chi2 units.
    let sigma: Vec<f64> = x.iter().map(|v| 1e-4 * v.abs()).collect();
    let budget = rollmap::calibrate::space::Budget { walkers: 16, mcmc_steps: 16, ..Default::default() };
    let post = rollmap::calibrate::posterior::sample_deciding(&p, &fam, &x, &sigma, &budget, 3, &g, |_| "f32, reweighted in f64").unwrap();
    let pr = post.precision.as_ref().expect("a precision check");
    println!("{pr:?}, {} samples", post.x.len());
    assert_eq!(pr.decision, "f32, reweighted in f64", "the f64 reweighting was refused: {pr:?}");
    assert!(post.x.len() >= 64);
    let cands: Vec<Candidate> = post.x.iter().step_by(post.x.len() / 8).map(|x| fam.candidate(x)).collect();
    let (cpu, gpu) = (p.objectives(&cands, &Backend::Cpu { f64: true }).unwrap(), p.objectives(&cands, &g).unwrap());
    let mut off_gpu = 0;
    for (k, i) in (0..post.x.len()).step_by(post.x.len() / 8).enumerate() {
        assert!((post.chi2[i] - cpu[k]).abs() <= 1e-9 * cpu[k], "sample {i}: chi2 {} is not the f64 {}", post.chi2[i], cpu[k]);
        let by_run: f64 = post.run_chi2[i].iter().sum();
        assert!((by_run - cpu[k]).abs() <= 1e-9 * cpu[k], "sample {i}: the runs' chi2 add up to {by_run}, not {}", cpu[k]);
        off_gpu += ((gpu[k] - cpu[k]).abs() > 1e-7 * cpu[k]) as usize;
    }
    assert!(off_gpu > 0, "the GPU's chi2 equal the f64 ones: this check shows nothing");
    // A run split off to the CPU (objectives_by_run_split) gets the f64
    // reference's share there (up to the biases, solved over both runs with
    // the other run's sums from the GPU), the other run the GPU's; with
    // every run split off, the residual kernel's CPU mirror in f64 gives the
    // CPU reference's objective (to 1e-6: the batch carries the measured
    // samples as f32, 2e-8 of the chi2 here).
    let (split, f64_runs, gpu_runs, mirror) = (
        p.objectives_by_run_split(&cands, &g, &[true, false]).unwrap(),
        p.objectives_by_run(&cands, &Backend::Cpu { f64: true }).unwrap(),
        p.objectives_by_run(&cands, &g).unwrap(),
        p.objectives_by_run_split(&cands, &g, &[true, true]).unwrap(),
    );
    for (((s, c), gg), m) in split.iter().zip(&f64_runs).zip(&gpu_runs).zip(&mirror) {
        for r in 0..2 {
            assert!((m[r] - c[r]).abs() <= 1e-6 * c[r], "run {r}: the CPU mirror's share {} is not the reference's {}", m[r], c[r]);
        }
        assert!((s[0] - c[0]).abs() <= 1e-5 * c[0], "the CPU run's share {} is not the f64 {}", s[0], c[0]);
        assert!((s[1] - gg[1]).abs() <= 2e-3 * gg[1].abs() + 1.0, "the GPU run's share {} is not the GPU's {}", s[1], gg[1]);
    }
}
