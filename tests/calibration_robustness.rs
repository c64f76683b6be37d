//! What real recordings do, against the calibration: coloured (low-pass)
//! sensor noise, a trigger offset of 20 ms, an IMU mounted 2 deg off its
//! axes, a bias drifting within a run, and a series generated at half the
//! step. Each is made by `synth-series` (measured::synth::Realism) on the
//! velocity-shear series (k_v 0.3 s/m, the paper's pair) and calibrated
//! against the whole library; each case prints the chosen effect, the RMS
//! roll-rate error before and after and whether the 90 % intervals cover
//! the truth (about 20 s per case;
//! `cargo test --release --test calibration_robustness -- --nocapture` prints them).

mod common;
use rollmap::calibrate::objective::{Problem, WINDOW_ROLL_DEG};
use rollmap::calibrate::space::{families, Budget};
use rollmap::calibrate::{close_the_loop, rms_roll_rate};
use rollmap::engine::Backend;
use rollmap::measured::series::Series;
use rollmap::measured::synth::{write_series, Realism, SynthSpec};

const BUDGET: Budget = Budget { global: 300, local: 32, rounds: 8, polish_starts: 4, polish_evals: 120, walkers: 32, mcmc_steps: 60 };

/// Calibrates a velocity-shear series recorded with `realism`; returns the
/// chosen family, RMS before and after, and coverage of (c_S, d_S, mu_SN, k_v).
fn case(name: &str, realism: Realism) -> (Option<String>, f64, f64, Vec<bool>) {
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
    println!(
        "{name}: chosen {chosen:?}, RMS roll rate {before:.4} -> {after:.4} rad/s, 90 % intervals cover the truth {cover:?}, tempering {:?}, adequate {} {:?}, trigger offsets {:?} s, IMU mount {:?} deg",
        post.tempering, o.adequacy.adequate, o.adequacy.reasons, o.time_offsets_s, o.mount_rad.map(f64::to_degrees)
    );
    (chosen, before, after, cover)
}

fn assert_named(r: &(Option<String>, f64, f64, Vec<bool>)) {
    assert_eq!(r.0.as_deref(), Some("velocity_shear"), "the velocity-shear effect is no longer named");
    assert!(r.2 <= 0.5 * r.1, "RMS {:.4} -> {:.4}: not halved", r.1, r.2);
}

#[test]
fn coloured_noise() {
    assert_named(&case("coloured-noise", Realism { noise_lowpass_hz: Some(30.0), ..Default::default() }));
}

#[test]
fn trigger_offset_of_20_ms() {
    assert_named(&case("trigger-offset", Realism { trigger_offset_s: 0.02, ..Default::default() }));
}

#[test]
fn imu_mounted_2_deg_off() {
    assert_named(&case("imu-misaligned", Realism { imu_misalignment_deg: [2.0, 2.0, 0.0], ..Default::default() }));
}

#[test]
fn bias_drifting_within_a_run() {
    assert_named(&case("bias-drift", Realism { bias_drift_gyro_radps2: 0.01, bias_drift_acc_mps3: 0.1, ..Default::default() }));
}

#[test]
fn generated_at_half_the_step() {
    assert_named(&case("half-step", Realism { dt_s: Some(1.25e-4), ..Default::default() }));
}

/// The same series recorded without any of these: the reference the cases compare with.
#[test]
fn control_without_imperfections() {
    assert_named(&case("control", Realism::default()));
}
