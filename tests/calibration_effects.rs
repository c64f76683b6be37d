//! Closing the loop on synthetic series (issue 5's tests): data made by the
//! full model with an effect switched on that the calibration is not told
//! about, with sensor noise and biases as in real sensors (gyro 0.02 rad/s,
//! accelerometer 0.15 m/s^2, biases up to 0.01 rad/s and 0.1 m/s^2). The
//! engine must name the effect and at least halve the RMS roll-rate error;
//! on a control series without an effect it must name none; and an effect
//! made with a functional form the library does not have (a logarithmic rate
//! law where the library's is linear) must still be traced to its family.
//! Velocity shear, bulldozing and tire relaxation are each found against
//! the whole library (six families, any of which could be named wrongly),
//! as are the control and the different-tire test, where nothing may be
//! invented. Velocity shear on the paper pair (noise seed 3) is
//! tests/calibration_robustness.rs `control_without_imperfections`: the
//! same series and search, calibrated once in the suite, not twice. To
//! keep the default suite short, nonlinear soil and soil
//! plasticity (4-run series, the slowest) calibrate the baseline and their
//! own family only, and the log law the library without its own law; the
//! heavier versions (every family against the whole library, more runs) are
//! ignored tests, run by the README's
//! `cargo test --release --test calibration_effects -- --ignored`.

mod common;
use rollmap::calibrate::objective::{Problem, WINDOW_ROLL_DEG};
use rollmap::calibrate::space::Budget;
use rollmap::calibrate::{rms_roll_rate, Calibration};
use rollmap::engine::Backend;
use rollmap::io::VehicleFile;
use rollmap::measured::series::Series;
use rollmap::measured::synth::{write_series, SynthSpec};

/// The search budget of the default suite: about half the library default
/// (the CLI uses more still), enough on these series; the ignored heavy
/// tests use the library default.
const QUICK: Budget = Budget { global: 300, local: 32, rounds: 8, polish_starts: 4, polish_evals: 120, walkers: 0, mcmc_steps: 0 };

/// Runs (sled speed km/h, yaw deg) of the paper's pair and of the pair at 30 deg yaw.
const PAPER: &[(f64, f64)] = &[(24.0, 0.0), (20.0, 0.0)];
const WITH_YAW: &[(f64, f64)] = &[(24.0, 0.0), (20.0, 0.0), (24.0, 30.0), (20.0, 30.0)];

fn close_the_loop(effect: Option<&str>, runs: &[(f64, f64)], seed: u64, library: &[&str]) -> Calibration {
    close_the_loop_with(common::suv(), effect, runs, seed, library, &QUICK)
}

/// As [`close_the_loop`] with the library's default budget (the heavy tests).
fn close_the_loop_heavy(effect: Option<&str>, runs: &[(f64, f64)], seed: u64, library: &[&str]) -> Calibration {
    close_the_loop_with(common::suv(), effect, runs, seed, library, &Budget::default())
}

/// As [`close_the_loop`], the data made with `generator` (the calibration always assumes the scaled SUV).
fn close_the_loop_with(
    generator: VehicleFile,
    effect: Option<&str>,
    runs: &[(f64, f64)],
    seed: u64,
    library: &[&str],
    budget: &Budget,
) -> Calibration {
    let tmp = tempfile::tempdir().unwrap();
    let mut soil = common::sandbed();
    if let Some(e) = effect {
        soil.effects.apply(e).unwrap();
    }
    let run_list = runs.iter().map(|&(v, y)| (format!("v{v}-psi{y}"), v / 3.6, y)).collect();
    let spec = SynthSpec { vehicle: generator, ..common::synth_spec("hidden-effect", soil.clone(), run_list, seed) };
    write_series(&spec, tmp.path()).unwrap();
    let s = Series::load(tmp.path()).unwrap();
    let p = Problem::new(&s, &common::suv(), soil.v_eps_mps, WINDOW_ROLL_DEG).unwrap();
    let library: Vec<String> = library.iter().map(|s| s.to_string()).collect();
    // The populations on the GPU residual kernel where there is an adapter
    // (faster than the CPU reference even on the software one).
    let backend = common::gpu().unwrap_or(Backend::Cpu { f64: true });
    let steps = rollmap::calibrate::objective::simulated_steps();
    let o = rollmap::calibrate::close_the_loop(&p, budget, seed, &library, &backend, &|_| {}).unwrap();
    println!("hidden effect {effect:?}, runs {runs:?}:");
    // The CPU reference's work (its own alone with --test-threads=1).
    println!("  CPU integration steps: {}", rollmap::calibrate::objective::simulated_steps() - steps);
    println!("  stages [s]: {:?}", o.stage_times.iter().map(|t| format!("{} {:.1}", t.stage, t.wall_s)).collect::<Vec<_>>());
    println!("  baseline: rms {:.4} rad/s, x {:?}, search phases {:?}", rms_roll_rate(&o.baseline), o.baseline.x, o.baseline.phase_s);
    for c in &o.candidates {
        println!(
            "  {}: rms {:.4}, dBIC {:.1}, {:.0}% less error, accepted {}, x {:?}",
            c.effect,
            c.rms_roll_rate_radps,
            c.delta_bic,
            100.0 * c.roll_rate_improvement,
            c.accepted,
            c.calibrated.x
        );
        println!("    search phases [s]: {:?}", c.calibrated.phase_s);
    }
    o
}

fn assert_traced(o: &Calibration, family: &str) {
    let chosen = o.chosen.map(|i| &o.candidates[i]).unwrap_or_else(|| panic!("no effect chosen; expected {family}"));
    assert_eq!(chosen.family, family, "chose {} ({})", chosen.effect, chosen.family);
    let (before, after) = (rms_roll_rate(&o.baseline), chosen.rms_roll_rate_radps);
    assert!(after <= 0.5 * before, "RMS roll-rate error {before:.4} -> {after:.4} rad/s: not halved");
}

#[test]
fn bulldozing_is_named_and_halves_the_error() {
    assert_traced(&close_the_loop(Some("bulldozing:k_b_npm2=150000"), WITH_YAW, 3, &[]), "bulldozing");
}

#[test]
fn a_control_series_without_an_effect_gets_none() {
    let o = close_the_loop(None, PAPER, 1, &[]);
    assert!(o.chosen.is_none(), "invented {:?}", o.chosen.map(|i| &o.candidates[i].effect));
    // With nothing to find, every family stops once its short-window rounds
    // are done (search.rs `calibrate_or_stop`): no wider-window populations.
    for c in &o.candidates {
        let phases: Vec<&str> = c.calibrated.phase_s.iter().map(|p| p.0.as_str()).collect();
        assert!(c.calibrated.stopped_early && !phases.contains(&"populations"), "{} searched on: {phases:?}", c.effect);
    }
    let chi2 = o.baseline.fit.objective / o.baseline.fit.samples as f64;
    assert!(chi2 < 1.3, "the baseline does not reach the noise level: chi2/N {chi2:.2}");
}

/// A different tire than the calibration assumes (cornering stiffness +20 %,
/// friction -9 %, vertical stiffness +30 %, damping +50 %) and no effect: a
/// model error the library does not have. Some effect bends towards it
/// (tire_relaxation takes 39 % of the error on four runs), but none explains
/// it, and the engine must say so rather than name one.
#[test]
fn a_model_error_outside_the_library_is_not_taken_for_an_effect() {
    let o = close_the_loop_with(common::suv_with_a_stiffer_tire(), None, PAPER, 8, &[], &QUICK);
    let chi2 = o.baseline.fit.objective / o.baseline.fit.samples as f64;
    assert!(chi2 > 2.0, "the tire difference should show (chi2/N {chi2:.2})");
    assert!(o.chosen.is_none(), "invented {:?}", o.chosen.map(|i| &o.candidates[i].effect));
}

#[test]
fn a_logarithmic_rate_law_is_traced_to_the_linear_velocity_shear_family() {
    // The library without its logarithmic law: the linear one must explain it
    // well enough to pass every acceptance rule (the heavy test runs it
    // against the whole library).
    let o = close_the_loop(Some("velocity_shear_log:k_log=2,v0_mps=0.5"), PAPER, 3, &["velocity_shear"]);
    assert_traced(&o, "velocity_shear");
}

#[test]
fn tire_relaxation_is_named_and_halves_the_error() {
    assert_traced(&close_the_loop(Some("tire_relaxation:c_patch_npm=3000,d_patch_nspm=20"), PAPER, 3, &[]), "tire_relaxation");
}

#[test]
fn nonlinear_soil_is_named_and_halves_the_error() {
    assert_traced(&close_the_loop(Some("nonlinear_soil:soil_n=4.5"), WITH_YAW, 3, &["nonlinear_soil"]), "nonlinear_soil");
}

#[test]
fn soil_plasticity_is_named_and_halves_the_error() {
    assert_traced(&close_the_loop(Some("soil_plasticity:elastic_share=0.15"), WITH_YAW, 3, &["soil_plasticity"]), "soil_plasticity");
}

/// Heavy: every family against the whole library on the paper pair (the
/// default suite's cases, each calibrating its own family only) and the
/// log law against the library without its own law.
#[test]
#[ignore]
fn every_family_against_the_whole_library() {
    for (effect, family, runs) in [
        ("velocity_shear:k_v_spm=0.3", "velocity_shear", PAPER),
        ("bulldozing:k_b_npm2=150000", "bulldozing", WITH_YAW),
        ("tire_relaxation:c_patch_npm=3000,d_patch_nspm=20", "tire_relaxation", PAPER),
        ("nonlinear_soil:soil_n=4.5", "nonlinear_soil", WITH_YAW),
        ("soil_plasticity:elastic_share=0.15", "soil_plasticity", WITH_YAW),
    ] {
        assert_traced(&close_the_loop_heavy(Some(effect), runs, 3, &[]), family);
    }
    let without_log = ["velocity_shear", "nonlinear_soil", "bulldozing", "soil_plasticity", "tire_relaxation"];
    assert_traced(&close_the_loop_heavy(Some("velocity_shear_log:k_log=2,v0_mps=0.5"), PAPER, 3, &without_log), "velocity_shear");
}

/// Heavy: every family on four runs (two speeds, two yaw angles) with other
/// noise seeds, and a control on the same four runs.
#[test]
#[ignore]
fn every_family_on_four_runs_with_other_seeds() {
    for (k, (effect, family)) in [
        ("velocity_shear:k_v_spm=0.3", "velocity_shear"),
        ("velocity_shear_log:k_log=2,v0_mps=0.5", "velocity_shear"),
        ("bulldozing:k_b_npm2=150000", "bulldozing"),
        ("nonlinear_soil:soil_n=4.5", "nonlinear_soil"),
        ("soil_plasticity:elastic_share=0.15", "soil_plasticity"),
        ("tire_relaxation:c_patch_npm=3000,d_patch_nspm=20", "tire_relaxation"),
    ]
    .into_iter()
    .enumerate()
    {
        assert_traced(&close_the_loop_heavy(Some(effect), WITH_YAW, 11 + k as u64, &[]), family);
    }
    let o = close_the_loop_heavy(None, WITH_YAW, 17, &[]);
    assert!(o.chosen.is_none(), "invented {:?}", o.chosen.map(|i| &o.candidates[i].effect));
}
