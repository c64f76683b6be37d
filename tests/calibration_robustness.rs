//! What real recordings do, against the calibration: coloured (low-pass)
//! sensor noise, a trigger offset of 20 ms, an IMU mounted 2 deg off its
//! axes, a bias drifting within a run, and a series generated at half the
//! step. Each is made by `synth-series` (measured::synth::Realism) on the
//! velocity-shear series (k_v 0.3 s/m, the paper's pair) and calibrated
//! against the whole library; each case must name the effect, halve the RMS
//! roll-rate error, keep every true parameter within 4 posterior sd of the
//! posterior mean, find the nuisance that is there (the 20 ms offset to
//! within 2 ms, the 2 deg mount to within 0.5 deg) and invent none that is
//! not (about 20 s per case;
//! `cargo test --release --test calibration_robustness -- --nocapture` prints them).

mod common;
use rollmap::calibrate::objective::{Problem, WINDOW_ROLL_DEG};
use rollmap::calibrate::space::{families, Budget};
use rollmap::calibrate::{close_the_loop, rms_roll_rate};
use rollmap::engine::Backend;
use rollmap::measured::series::Series;
use rollmap::measured::synth::{write_series, Realism, SynthSpec};

const BUDGET: Budget = Budget { global: 300, local: 32, rounds: 8, polish_starts: 4, polish_evals: 120, walkers: 32, mcmc_steps: 60 };

/// What one case gives: the chosen family, RMS roll-rate error before and
/// after, coverage of (c_S, d_S, mu_SN, k_v) by the 90 % intervals, and the
/// nuisances estimated (per-run trigger offsets [s], IMU mount [deg]).
struct Case {
    chosen: Option<String>,
    before: f64,
    after: f64,
    cover: Vec<bool>,
    offsets_s: Vec<f64>,
    mount_deg: [f64; 3],
    /// Standardised errors (truth - posterior mean) / posterior sd.
    z: Vec<f64>,
}

/// Calibrates a velocity-shear series recorded with `realism`.
fn case(name: &str, realism: Realism) -> Case {
    let tmp = tempfile::tempdir().unwrap();
    let mut soil = common::sandbed();
    soil.effects.apply("velocity_shear:k_v_spm=0.3").unwrap();
    let runs = vec![("v24".into(), 24.0 / 3.6, 0.0), ("v20".into(), 20.0 / 3.6, 0.0)];
    let spec = SynthSpec { realism, ..common::synth_spec(name, soil.clone(), runs, 3) };
    write_series(&spec, tmp.path()).unwrap();
    let s = Series::load(tmp.path()).unwrap();
    let p = Problem::new(&s, &common::suv(), soil.v_eps_mps, WINDOW_ROLL_DEG).unwrap();
    let backend = common::gpu().unwrap_or(Backend::Cpu { f64: true });
    let o = close_the_loop(&p, &BUDGET, 3, &[], &backend, &|_| {}).unwrap();
    let chosen = o.chosen.map(|i| o.candidates[i].family.clone());
    let (before, after) = (rms_roll_rate(&o.baseline), rms_roll_rate(o.final_calibrated()));
    let post = o.posterior.as_ref().unwrap();
    let fam = families().into_iter().find(|f| f.name == post.family).unwrap();
    let truth = [soil.c_s_npm, soil.d_s_nspm, soil.mu_sn, 0.3];
    let cover: Vec<bool> = post.summaries(&fam).iter().zip(truth).map(|(q, t)| q.p05 <= t && t <= q.p95).collect();
    let z: Vec<f64> = post.summaries(&fam).iter().zip(truth).map(|(q, t)| (t - q.mean) / q.sd).collect();
    for (q, t) in post.summaries(&fam).iter().zip(truth) {
        println!("  {}: truth {t:.5}, 90 % [{:.5}, {:.5}], mean {:.5}, sd {:.5}", q.name, q.p05, q.p95, q.mean, q.sd);
    }
    println!(
        "{name}: chosen {chosen:?}, RMS roll rate {before:.4} -> {after:.4} rad/s, 90 % intervals cover the truth {cover:?}, tempering {:?}, adequate {} {:?}, trigger offsets {:?} s, IMU mount {:?} deg",
        post.tempering, o.adequacy.adequate, o.adequacy.reasons, o.time_offsets_s, o.mount_rad.map(f64::to_degrees)
    );
    let r_hat = post.mixing.r_hat.iter().cloned().fold(0.0, f64::max);
    println!("{name}: chains mixed {}, largest R-hat {r_hat:.3}, tau {:?} steps", post.mixing.mixed, post.mixing.tau_steps);
    Case { chosen, before, after, cover, offsets_s: o.time_offsets_s.clone(), mount_deg: o.mount_rad.map(f64::to_degrees), z }
}

/// The effect named, the error halved, and the truth within 4 posterior
/// standard deviations of the posterior mean in every parameter. (Not the
/// 90 % coverage: every case shares the noise of seed 3, whose estimate
/// lies about 2 sd off the truth along the c_S-mu_SN-k_v ridge, so each
/// case's intervals miss together; coverage is a frequency over seeds, which
/// tests/calibration_uncertainty.rs and calibration_coverage.rs count. A 4 sd
/// miss is a posterior too sure by far, which this does catch.)
fn assert_named(r: &Case) {
    assert_eq!(r.chosen.as_deref(), Some("velocity_shear"), "the velocity-shear effect is no longer named");
    assert!(r.after <= 0.5 * r.before, "RMS {:.4} -> {:.4}: not halved", r.before, r.after);
    assert!(r.z.iter().all(|z| z.abs() <= 4.0), "the truth lies {:.1?} posterior sd from its mean (90 % coverage {:?})", r.z, r.cover);
}

/// No nuisance invented where the recording has none.
fn assert_no_nuisance(r: &Case, offsets: bool, mount: bool) {
    if offsets {
        assert!(r.offsets_s.iter().all(|&o| o == 0.0), "trigger offsets invented: {:?} s", r.offsets_s);
    }
    if mount {
        assert!(r.mount_deg.iter().all(|&a| a == 0.0), "an IMU mount invented: {:?} deg", r.mount_deg);
    }
}

#[test]
fn coloured_noise() {
    assert_named(&case("coloured-noise", Realism { noise_lowpass_hz: Some(30.0), ..Default::default() }));
}

#[test]
fn trigger_offset_of_20_ms() {
    let r = case("trigger-offset", Realism { trigger_offset_s: 0.02, ..Default::default() });
    assert_named(&r);
    for &o in &r.offsets_s {
        assert!((o - 0.02).abs() <= 0.002, "trigger offset estimated as {:.1} ms, recorded with 20 ms", o * 1e3);
    }
    assert_no_nuisance(&r, false, true);
}

#[test]
fn imu_mounted_2_deg_off() {
    let r = case("imu-misaligned", Realism { imu_misalignment_deg: [2.0, 2.0, 0.0], ..Default::default() });
    assert_named(&r);
    for (k, want) in [(0, 2.0), (1, 2.0)] {
        assert!((r.mount_deg[k] - want).abs() <= 0.5, "mount angle {k} estimated as {:.2} deg, recorded with {want}", r.mount_deg[k]);
    }
    assert_no_nuisance(&r, true, false);
}

#[test]
fn bias_drifting_within_a_run() {
    assert_named(&case("bias-drift", Realism { bias_drift_gyro_radps2: 0.01, bias_drift_acc_mps3: 0.1, ..Default::default() }));
}

#[test]
fn generated_at_half_the_step() {
    assert_named(&case("half-step", Realism { dt_s: Some(1.25e-4), ..Default::default() }));
}

/// The same series recorded without any of these: the reference the cases
/// compare with, and tests/calibration_effects.rs's velocity-shear case
/// (the effect found against the whole library on the paper pair).
#[test]
fn control_without_imperfections() {
    let r = case("control", Realism::default());
    assert_named(&r);
    assert_no_nuisance(&r, true, true);
}
