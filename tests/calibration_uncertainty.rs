//! From a series to a map you can trust: the calibrated soil file, the
//! tempered posterior, `predict`, and studies over a calibrated soil.
//!
//! - The posterior's 90 % intervals cover the truth in at least 8 of 10
//!   seeds of the project's own generator (the baseline, and a series with
//!   an effect and its parameter), and widen on a series made with a
//!   different tire.
//! - `predict` at a series' own runs reproduces their outcomes at the point
//!   estimate; P(rollover) is 0 far below and 1 far above the threshold.
//! - A study with `soil = ` the calibrated soil file gives the v_crit of
//!   `critical` on that soil.

mod common;
use rollmap::calibrate::objective::{Problem, WINDOW_ROLL_DEG};
use rollmap::calibrate::space::Budget;
use rollmap::calibrate::{close_the_loop, report, Calibration};
use rollmap::engine::Backend;
use rollmap::io::VehicleFile;
use rollmap::measured::series::Series;
use rollmap::measured::synth::{write_series, SynthSpec};
use std::path::Path;

const BUDGET: Budget = Budget { global: 600, local: 48, rounds: 12, polish_starts: 6, polish_evals: 160, walkers: 32, mcmc_steps: 60 };

fn series(dir: &Path, generator: VehicleFile, seed: u64) {
    series_on(dir, generator, common::sandbed(), seed)
}

fn series_on(dir: &Path, generator: VehicleFile, soil: rollmap::io::SoilFile, seed: u64) {
    let runs = vec![("v24".into(), 24.0 / 3.6, 0.0), ("v20".into(), 20.0 / 3.6, 0.0)];
    let spec = SynthSpec { vehicle: generator, ..common::synth_spec(&format!("truth-{seed}"), soil, runs, seed) };
    write_series(&spec, dir).unwrap();
}

/// Calibrates the baseline only (no effect candidates) and writes the report into `out`.
fn calibrate(series_dir: &Path, out: &Path, seed: u64) -> Calibration {
    calibrate_with(series_dir, out, seed, &[])
}

/// Calibrates the baseline and the `effects` named (none: the baseline only).
fn calibrate_with(series_dir: &Path, out: &Path, seed: u64, effects: &[&str]) -> Calibration {
    let s = Series::load(series_dir).unwrap();
    let p = Problem::new(&s, &common::suv(), common::sandbed().v_eps_mps, WINDOW_ROLL_DEG).unwrap();
    let backend = common::gpu().unwrap_or(Backend::Cpu { f64: true });
    let library: Vec<String> =
        if effects.is_empty() { vec!["baseline".to_string()] } else { effects.iter().map(|e| e.to_string()).collect() };
    let o = close_the_loop(&p, &BUDGET, seed, &library, &backend, &|_| {}).unwrap();
    report::write(out, &p, &o, 0.0).unwrap();
    o
}

/// The generator's own model on the paper pair (`series` at `seed`),
/// calibrated once per test binary and seed: several tests read the same
/// kind of calibration (its z-scores, its report files, `predict` and
/// studies over it, its model error), so they share the seeds 31-33 instead
/// of each calibrating a seed of its own. The series and report stay in
/// cargo's test directory (target/tmp).
struct OwnModel {
    out: std::path::PathBuf,
    o: Calibration,
}

fn own_model(seed: u64) -> &'static OwnModel {
    use std::sync::OnceLock;
    static CACHE: [OnceLock<OwnModel>; 3] = [OnceLock::new(), OnceLock::new(), OnceLock::new()];
    assert!((31..34).contains(&seed), "the shared own-model seeds are 31-33");
    CACHE[(seed - 31) as usize].get_or_init(|| {
        let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("calibration_uncertainty-own-{seed}"));
        let _ = std::fs::remove_dir_all(&dir);
        series(&dir.join("s"), common::suv(), seed);
        let out = dir.join("out");
        let o = calibrate(&dir.join("s"), &out, seed);
        OwnModel { out, o }
    })
}

/// (truth - posterior mean) / posterior sd of each parameter.
fn z_scores(o: &Calibration, want: &[f64]) -> Vec<f64> {
    let post = o.posterior.as_ref().expect("a posterior");
    println!("sampler {}, k-hat {:?}", post.method, post.pareto_k);
    let fam = rollmap::calibrate::space::families().into_iter().find(|f| f.name == post.family).unwrap();
    post.summaries(&fam).iter().zip(want).map(|(s, &w)| (w - s.mean) / s.sd).collect()
}

/// Whether the posterior's 90 % interval of each soil parameter covers the truth.
fn covers(o: &Calibration) -> [bool; 3] {
    let c = covers_values(o, &{
        let t = common::sandbed();
        [t.c_s_npm, t.d_s_nspm, t.mu_sn]
    });
    [c[0], c[1], c[2]]
}

/// Whether the posterior's 90 % interval of each of the final family's parameters covers `want` (in order).
fn covers_values(o: &Calibration, want: &[f64]) -> Vec<bool> {
    let post = o.posterior.as_ref().expect("a posterior");
    let fam = rollmap::calibrate::space::families().into_iter().find(|f| f.name == post.family).unwrap();
    let s = post.summaries(&fam);
    assert_eq!(s.len(), want.len(), "family {} has {} parameters", post.family, s.len());
    s.iter()
        .zip(want)
        .map(|(s, &w)| {
            println!("  {}: truth {w:.5}, 90 % [{:.5}, {:.5}], median {:.5}", s.name, s.p05, s.p95, s.median);
            s.p05 <= w && w <= s.p95
        })
        .collect()
}

fn relative_sd(o: &Calibration, i: usize) -> f64 {
    let post = o.posterior.as_ref().unwrap();
    let fam = rollmap::calibrate::space::families().into_iter().find(|f| f.name == post.family).unwrap();
    let s = &post.summaries(&fam)[i];
    s.sd / s.mean.abs()
}

/// Ten seeds, reported per parameter (about two minutes; ignored, the
/// default suite runs [`posterior_z_scores_are_calibrated_on_three_seeds`]).
#[test]
#[ignore]
fn intervals_cover_the_truth_in_at_least_8_of_10_seeds() {
    let mut per_param = [0; 3];
    for seed in 31..41 {
        let tmp = tempfile::tempdir().unwrap();
        series(&tmp.path().join("s"), common::suv(), seed);
        let o = calibrate(&tmp.path().join("s"), &tmp.path().join("out"), seed);
        for (k, c) in covers(&o).iter().enumerate() {
            per_param[k] += *c as usize;
        }
    }
    println!("coverage of the 90 % intervals over 10 seeds: c_S {}, d_S {}, mu_SN {}", per_param[0], per_param[1], per_param[2]);
    assert!(per_param.iter().all(|&n| n >= 8), "coverage {per_param:?} of 10");
}

/// Ten seeds of a series with an effect (velocity shear, k_v 0.3 s/m),
/// calibrated with that effect: the four parameters' coverage (about two
/// minutes; ignored, see the fast check below).
#[test]
#[ignore]
fn intervals_cover_the_truth_with_an_effect_in_at_least_8_of_10_seeds() {
    let mut soil = common::sandbed();
    soil.effects.apply("velocity_shear:k_v_spm=0.3").unwrap();
    let want = [soil.c_s_npm, soil.d_s_nspm, soil.mu_sn, 0.3];
    let mut per_param = [0; 4];
    for seed in 51..61 {
        let tmp = tempfile::tempdir().unwrap();
        series_on(&tmp.path().join("s"), common::suv(), soil.clone(), seed);
        let o = calibrate_with(&tmp.path().join("s"), &tmp.path().join("out"), seed, &["velocity_shear"]);
        assert_eq!(o.chosen.map(|k| o.candidates[k].effect.as_str()), Some("velocity_shear"), "seed {seed}");
        for (k, c) in covers_values(&o, &want).iter().enumerate() {
            per_param[k] += *c as usize;
        }
    }
    println!(
        "coverage of the 90 % intervals over 10 seeds: c_S {}, d_S {}, mu_SN {}, k_v {}",
        per_param[0], per_param[1], per_param[2], per_param[3]
    );
    assert!(per_param.iter().all(|&n| n >= 8), "coverage {per_param:?} of 10");
}

/// The fast check of the two tests above: three seeds of the baseline
/// series and two of the velocity-shear series, 17 (seed, parameter) pairs.
/// Binary coverage says little on so few; the standardised errors
/// z = (truth - posterior mean) / posterior sd say more. For a calibrated
/// posterior z^2 is chi2_1: its median over 17 pairs lies near 0.45 (99 %
/// between about 0.1 and 1.5); a posterior three times too sure gives about
/// 4, one three times too wide about 0.05. The median, not the mean, because
/// a seed can land in another mode of the likelihood: seed 33 of the
/// baseline finds c_S near 1300 N/m (truth 4000) with an interval that holds
/// only that mode, a known weakness counted here (at most one seed of five
/// with some |z| > 4) rather than hidden.
#[test]
fn posterior_z_scores_are_calibrated_on_three_seeds() {
    let z = z_scores;
    let mut per_seed: Vec<Vec<f64>> = vec![];
    let t = common::sandbed();
    for seed in 31..34 {
        per_seed.push(z(&own_model(seed).o, &[t.c_s_npm, t.d_s_nspm, t.mu_sn]));
    }
    let mut soil = common::sandbed();
    soil.effects.apply("velocity_shear:k_v_spm=0.3").unwrap();
    for seed in 51..53 {
        let tmp = tempfile::tempdir().unwrap();
        series_on(&tmp.path().join("s"), common::suv(), soil.clone(), seed);
        let o = calibrate_with(&tmp.path().join("s"), &tmp.path().join("out"), seed, &["velocity_shear"]);
        assert_eq!(o.chosen.map(|k| o.candidates[k].effect.as_str()), Some("velocity_shear"), "seed {seed}");
        per_seed.push(z(&o, &[soil.c_s_npm, soil.d_s_nspm, soil.mu_sn, 0.3]));
    }
    let mut z2: Vec<f64> = per_seed.iter().flatten().map(|z| z * z).collect();
    assert_eq!(z2.len(), 17);
    z2.sort_by(f64::total_cmp);
    let median = z2[z2.len() / 2];
    let off_mode = per_seed.iter().filter(|zs| zs.iter().any(|z| z.abs() > 4.0)).count();
    println!("z per seed = {per_seed:.2?}; median z^2 = {median:.3}; seeds off the truth's mode: {off_mode}");
    assert!(median < 2.0, "the posterior is too sure: median z^2 {median:.2}");
    assert!(median > 0.08, "the posterior is too wide: median z^2 {median:.2}");
    assert!(off_mode <= 1, "{off_mode} of 5 seeds far from the truth");
}

/// A different tire than the calibration assumes: the intervals must widen
/// (the tempered posterior) rather than claim 0.1 %: the same seed (31)
/// of the nominal and of the different tire.
#[test]
fn a_misspecified_model_gets_wider_intervals() {
    let tmp = tempfile::tempdir().unwrap();
    let good = &own_model(31).o;
    let mut v = common::suv();
    v.tire.vertical_stiffness_at_nom_npm = 13000.0;
    v.tire.vertical_stiffness_at_2nom_npm = 14000.0;
    v.tire.lateral.df0_n = [900.0, 1200.0];
    v.tire.lateral.fm_n = [32.0, 58.0];
    v.tire.lateral.fs_n = [31.0, 57.0];
    series(&tmp.path().join("bad"), v, 31);
    let bad = calibrate(&tmp.path().join("bad"), &tmp.path().join("bad-out"), 31);
    let tb = bad.posterior.as_ref().unwrap().tempering;
    let tg = good.posterior.as_ref().unwrap().tempering;
    println!("tempering good {tg:?}, different tire {tb:?}");
    assert!(tb.scale > 3.0 * tg.scale, "the misfit must temper the likelihood more");
    for i in 0..3 {
        let (g, b) = (relative_sd(good, i), relative_sd(&bad, i));
        println!("parameter {i}: relative sd good {g:.4}, different tire {b:.4}");
        assert!(b > 0.005, "parameter {i}: {b:.4} relative sd under model error looks falsely sure");
    }
}

#[test]
fn predict_reproduces_the_runs_and_is_sure_only_far_from_the_threshold() {
    let out = &own_model(32).out;
    for f in ["report.json", "report.md", "soil.toml", "posterior.csv"] {
        assert!(out.join(f).is_file(), "calibrate wrote no {f}");
    }
    let c = rollmap::calibrate::predict::load(out, 40).unwrap();
    assert!(c.samples.len() >= 20);
    let backend = common::gpu().unwrap_or(Backend::Cpu { f64: true });
    let speeds = [8.0, 20.0, 24.0, 60.0];
    let p = rollmap::calibrate::predict::predict(&c, &speeds, &[0.0], &backend, None).unwrap();
    let cell = |v: f64| p.cells.iter().find(|c| c.speed_kmh == v).unwrap();
    assert_eq!(cell(24.0).rolled_over_at_estimate, Some(true), "the 24 km/h run rolled over");
    assert_eq!(cell(20.0).rolled_over_at_estimate, Some(false), "the 20 km/h run did not");
    assert_eq!(cell(8.0).p_rollover, Some(0.0), "far below the threshold");
    assert_eq!(cell(60.0).p_rollover, Some(1.0), "far above the threshold");
    // Near the threshold the posterior is unsure: between the runs (20 km/h
    // does not roll, 24 does) find where P leaves 0 on a 0.1 km/h grid, then
    // look at that interval on a 0.005 km/h grid: some cell has 0 < P < 1.
    let grid = |lo: f64, step: f64, n: i32| (0..=n).map(|k| ((lo + step * k as f64) * 1e6).round() / 1e6).collect::<Vec<f64>>();
    let coarse = grid(20.0, 0.1, 40);
    let qc = rollmap::calibrate::predict::predict(&c, &coarse, &[0.0], &backend, None).unwrap();
    // (P of 1e-3 or more: the model error's Student t has long tails, so P
    // leaves 0 by a hair right above the 20 km/h run.)
    let k = qc.cells.iter().position(|c| c.p_rollover.unwrap_or(0.0) > 1e-3).expect("rolls somewhere between the runs");
    assert!(k > 0, "P > 0 already at 20 km/h");
    let fine = grid(coarse[k - 1], 0.005, 20);
    let q = rollmap::calibrate::predict::predict(&c, &fine, &[0.0], &backend, None).unwrap();
    let between = q.cells.iter().filter(|c| c.p_rollover.is_some_and(|p| p > 0.0 && p < 1.0)).count();
    println!("at the threshold: {:?}", q.cells.iter().map(|c| (c.speed_kmh, c.p_rollover)).collect::<Vec<_>>());
    assert!(between > 0, "P(rollover) jumps from 0 to 1 with no uncertainty at the threshold");
    let v = &qc.v_crit[0];
    assert!(v.p05_kmh.unwrap() <= v.median_kmh.unwrap() && v.median_kmh.unwrap() <= v.p95_kmh.unwrap());
}

#[test]
fn a_study_over_the_calibrated_soil_gives_the_critical_speed_of_that_soil() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    std::fs::create_dir_all(&out).unwrap();
    for f in std::fs::read_dir(&own_model(33).out).unwrap() {
        let f = f.unwrap().path();
        if f.is_file() {
            std::fs::copy(&f, out.join(f.file_name().unwrap())).unwrap();
        }
    }
    let study_file = tmp.path().join("study.toml");
    std::fs::write(
        &study_file,
        "name = \"over-calibrated\"\nvehicle = \"scaled-suv\"\nmodels = [\"full\"]\nsoil = \"out/soil.toml\"\n\n[axes]\nyaw_deg = [0.0, 15.0]\n\n[search]\nspeed_min_mps = 3.0\nspeed_max_mps = 9.0\nresolution_mps = 0.05\nladder_steps = 8\n",
    )
    .unwrap();
    let study = rollmap::study::spec::Study::load(&study_file).unwrap();
    assert_eq!(study.cells_per_model(), 2, "soil axes from the file: one value each");
    let backend = Backend::Cpu { f64: true };
    let dir = tmp.path().join("map");
    rollmap::study::run_study(&study, &backend, None, rollmap::study::search::Shard::whole(), &dir, None, &mut |_| true).unwrap().unwrap();
    let rows = rollmap::study::outputs::read_map_csv(&dir.join("map.csv")).unwrap();
    let soil = rollmap::io::SoilFile::load_file(&out.join("soil.toml")).unwrap();
    for r in &rows {
        let c = backend.critical_speed(r.model, &common::suv(), &soil, r.yaw_deg.to_radians(), 3.0, 9.0, 0.05, &study.integ).unwrap();
        let rollmap::simulation::soil_trip::Critical::Threshold { v_crit_mps } = c else { panic!("yaw {}: {c:?}", r.yaw_deg) };
        let v = r.v_crit_mps.expect("a threshold in the study too");
        assert!((v - v_crit_mps).abs() <= 0.05 + 1e-9, "yaw {}: study {v} vs critical {v_crit_mps}", r.yaw_deg);
    }
    // The same grid over the posterior (`posterior = `): the estimate's
    // critical speed is the soil study's, and the quantiles bracket the median.
    let post_file = tmp.path().join("posterior-study.toml");
    std::fs::write(
        &post_file,
        "name = \"over-posterior\"\nvehicle = \"scaled-suv\"\nmodels = [\"full\"]\nposterior = \"out\"\n\n[axes]\nyaw_deg = [0.0, 15.0]\n\n[search]\nspeed_min_mps = 3.0\nspeed_max_mps = 9.0\nresolution_mps = 0.05\nladder_steps = 8\n",
    )
    .unwrap();
    let ps = rollmap::study::spec::Study::load(&post_file).unwrap();
    let backend = common::gpu().unwrap_or(Backend::Cpu { f64: true });
    let pdir = tmp.path().join("posterior-map");
    let rep = rollmap::calibrate::posterior_study::run(&ps, &backend, &pdir, 30, None).unwrap();
    assert_eq!(rep.cells, 2);
    for f in ["posterior_map.csv", "vcrit.csv", "summary.md", "p_rollover_full.png", "vcrit_full.png"] {
        assert!(pdir.join(f).is_file(), "posterior study wrote no {f}");
    }
    let vc = std::fs::read_to_string(pdir.join("vcrit.csv")).unwrap();
    for (line, r) in vc.lines().skip(1).zip(&rows) {
        let f: Vec<f64> = line.split(',').skip(2).take(4).map(|x| x.parse().unwrap()).collect();
        let (median, p05, p95, est) = (f[0], f[1], f[2], f[3]);
        assert!(p05 <= median && median <= p95, "{line}");
        let v = r.v_crit_mps.unwrap();
        assert!((est - v).abs() <= 0.05 + 1e-9, "yaw {}: posterior study's estimate {est} vs soil study {v}", r.yaw_deg);
    }
}

/// A generator with another tire (vertical stiffness +10 %, damping +25 %,
/// friction +3 %), calibrated with the nominal one at yaw 0: the posterior
/// alone is sure of a critical speed at 30 deg that the generator does not
/// have; the predictive interval, widened by the model error, covers the
/// generator's critical speed at 0 and 30 deg. On the generator's own model
/// the model error stays small where its calibration found the truth's
/// mode (seeds 31-33, shared).
#[test]
fn predictions_carry_the_model_error_and_cover_the_generator() {
    let v = common::suv_with_another_tire();
    let backend = common::gpu().unwrap_or(Backend::Cpu { f64: true });
    let integ = rollmap::simulation::soil_trip::Integration::default();
    let truth = |yaw: f64| match backend.critical_speed(
        rollmap::simulation::soil_trip::ModelKind::Full,
        &v,
        &common::sandbed(),
        yaw.to_radians(),
        2.0,
        10.0,
        0.01,
        &integ,
    ) {
        Ok(rollmap::simulation::soil_trip::Critical::Threshold { v_crit_mps }) => v_crit_mps * 3.6,
        other => panic!("the generator has no threshold at yaw {yaw}: {other:?}"),
    };
    let (t0, t30) = (truth(0.0), truth(30.0));
    let tmp = tempfile::tempdir().unwrap();
    let runs = vec![("v-hi".into(), (t0 + 2.0).round() / 3.6, 0.0), ("v-lo".into(), (t0 - 1.5).round() / 3.6, 0.0)];
    let spec = SynthSpec { vehicle: v.clone(), ..common::synth_spec("other-tire", common::sandbed(), runs, 7) };
    write_series(&spec, &tmp.path().join("s")).unwrap();
    let out = tmp.path().join("out");
    let o = calibrate(&tmp.path().join("s"), &out, 7);
    let me = o.model_error.as_ref().expect("a model error");
    println!("generator v_crit {t0:.2} / {t30:.2} km/h; model error {me:?}");
    let c = rollmap::calibrate::predict::load(&out, 60).unwrap();
    assert!(c.model_error.is_some(), "predict reads the model error from report.json");
    let speeds: Vec<f64> = (8..=32).map(|v| v as f64).collect();
    let p = rollmap::calibrate::predict::predict(&c, &speeds, &[0.0, 30.0], &backend, None).unwrap();
    for (v, t) in p.v_crit.iter().zip([t0, t30]) {
        println!(
            "yaw {}: truth {t:.2}, predictive {:?}..{:?}, posterior alone {:?}..{:?}",
            v.yaw_deg, v.p05_kmh, v.p95_kmh, v.posterior_p05_kmh, v.posterior_p95_kmh
        );
        let (lo, hi) = (v.p05_kmh.unwrap(), v.p95_kmh.unwrap());
        assert!(
            lo <= t && t <= hi,
            "yaw {}: the predictive 90 % interval [{lo:.2}, {hi:.2}] misses the generator's {t:.2} km/h",
            v.yaw_deg
        );
    }
    let at30 = &p.v_crit[1];
    assert!(
        !(at30.posterior_p05_kmh.unwrap() <= t30 && t30 <= at30.posterior_p95_kmh.unwrap()),
        "the posterior alone covers the truth at 30 deg: this case no longer shows model error"
    );
    // The generator's own model (the paper pair) carries a small model error
    // where its calibration found the truth's mode (every |z| <= 4; a seed
    // whose posterior sits on another mode mispredicts, and is charged for it).
    let t = common::sandbed();
    let mut on_mode = 0;
    for seed in 31..34 {
        let o = &own_model(seed).o;
        let own = o.model_error.as_ref().unwrap().vcrit_sd_mps * 3.6;
        let z = z_scores(o, &[t.c_s_npm, t.d_s_nspm, t.mu_sn]);
        println!("own model, seed {seed}: model error {own:.3} km/h, z {z:.2?}");
        if z.iter().all(|z| z.abs() <= 4.0) {
            on_mode += 1;
            assert!(own < 0.25, "seed {seed}: the generator's own model is off by {own:.2} km/h");
        }
    }
    assert!(on_mode >= 2, "only {on_mode} of 3 seeds on the truth's mode");
}

/// The shipped bulldozing example (the generator's own model with the
/// effect, 4 runs, chi2/N 1): a held-out run's shift that the soil of the
/// other three runs cannot pin down is not model error. Before the fold's
/// own uncertainty entered the shifts' noise, v24-psi0's -1.27 m/s (against
/// 0.13 m/s of recording noise) made a model error of +-2.81 km/h; on the
/// series remade with the midpoint integrator, before the shift's noise
/// took the secant slope (model_error.rs `speed_shift`), v24-psi0's time to
/// 45 deg, flat in speed near 24 km/h, gave -4.85 +- 0.49 km/h and 3.25.
#[test]
fn a_correct_model_is_not_charged_the_folds_own_uncertainty() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("studies/measured/synthetic-bulldozing");
    let o = calibrate_with(&dir, &tmp.path().join("out"), 1, &["bulldozing"]);
    assert_eq!(o.chosen.map(|k| o.candidates[k].effect.as_str()), Some("bulldozing"));
    let me = o.model_error.as_ref().expect("a model error");
    assert_eq!(me.kind, "held_out");
    for r in &me.runs {
        println!("{}: shift {:.3} +- {:.3} m/s", r.id, r.shift_mps, r.noise_mps);
    }
    let km_h = me.vcrit_sd_mps * 3.6;
    println!("model error {km_h:.3} km/h");
    assert!(km_h < 0.5, "a correct model carries a model error of {km_h:.2} km/h");
}
