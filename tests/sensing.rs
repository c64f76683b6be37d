//! Rollover sensing (docs/sensing.md): the energy criterion against rigid
//! tipping, fire times of the sensing kernel against the CPU reference, the
//! evaluation's sanity at the two extremes, resume after an interruption, and
//! a tuned detector on synth-series recordings it was not tuned on.

mod common;

use rollmap::engine::{Backend, SensingBatch};
use rollmap::measured::series::Series;
use rollmap::measured::synth::write_series;
use rollmap::physics::detectors::{setting_fires, tip_geometry, unit_derive, Setting, UnitState, KIND_ENERGY};
use rollmap::sensing::detector::Detector;
use rollmap::sensing::ensemble::ensemble;
use rollmap::sensing::outputs::write_outputs;
use rollmap::sensing::run::run_sensing_study;
use rollmap::sensing::series::{detect_on_series, SeriesUnit};
use rollmap::sensing::spec::SensingStudy;
use rollmap::simulation::sensing_run::Label;
use rollmap::study::search::Shard;
use std::path::{Path, PathBuf};

fn studies() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("studies")
}

/// A rigid vehicle tipping about its outer contact line, I_e phi'' = -m g (b cos phi - h sin phi),
/// from phi = 0 at roll rate p0 (RK4): whether it passes the tipping angle.
fn rigid_tips(i_e: f64, weight: f64, b: f64, h: f64, p0: f64) -> bool {
    let acc = |phi: f64| -weight * (b * phi.cos() - h * phi.sin()) / i_e;
    let (mut phi, mut p, dt) = (0.0f64, p0, 1e-5);
    let phi_tip = b.atan2(h);
    for _ in 0..2_000_000 {
        if phi >= phi_tip {
            return true;
        }
        if p <= 0.0 {
            return false;
        }
        let (k1p, k1v) = (p, acc(phi));
        let (k2p, k2v) = (p + 0.5 * dt * k1v, acc(phi + 0.5 * dt * k1p));
        let (k3p, k3v) = (p + 0.5 * dt * k2v, acc(phi + 0.5 * dt * k2p));
        let (k4p, k4v) = (p + dt * k3v, acc(phi + dt * k3p));
        phi += dt / 6.0 * (k1p + 2.0 * k2p + 2.0 * k3p + k4p);
        p += dt / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v);
    }
    panic!("the rigid tipping run did not decide")
}

#[test]
fn energy_criterion_fires_exactly_when_a_rigid_vehicle_tips() {
    let vp = common::params::<f64>(&common::suv());
    let tip = tip_geometry(&vp);
    let dh0 = (tip.b * tip.b + tip.h * tip.h).sqrt() - tip.h;
    let p_crit = (2.0 * tip.weight * dh0 / tip.i_e).sqrt();
    println!(
        "scaled SUV: phi_tip {:.2} deg, dH(0) {:.4} m, I_e {:.3} kg m^2, critical roll rate {:.3} rad/s",
        tip.phi_tip.to_degrees(),
        dh0,
        tip.i_e,
        p_crit
    );
    assert!((p_crit - 4.67).abs() < 0.02, "docs/sensing.md gives 4.67 rad/s for the scaled SUV, got {p_crit}");
    let k1 = Setting::simple(KIND_ENERGY, 0, 1.0, 0.0);
    for (f, rolls) in [(1.01, true), (0.99, false), (1.001, true), (0.999, false)] {
        let p0 = f * p_crit;
        assert_eq!(rigid_tips(tip.i_e, tip.weight, tip.b, tip.h, p0), rolls, "rigid vehicle at {f} x the critical rate");
        let mut u = UnitState { phi_hat: 0.0, rate: p0, rate_f: p0, acc_f: 0.0, ..Default::default() };
        unit_derive(&mut u, &tip);
        assert_eq!(setting_fires(&k1, &tip, 0.0, 0.0, &u), rolls, "energy criterion k = 1 at {f} x the critical rate");
    }
}

/// Every 17th instance of the shipped study: soil trips of both outcomes and road maneuvers.
fn sample_batch(study: &SensingStudy) -> (Vec<usize>, SensingBatch) {
    let members = ensemble(study);
    let picked: Vec<usize> =
        (0..members.len()).filter(|i| i % 17 == 0 || members[*i].condition.maneuver != "soil_trip" && i % 5 == 0).collect();
    let refs: Vec<_> = picked.iter().map(|&i| &members[i]).collect();
    (picked, rollmap::sensing::run::batch_of(study, &refs))
}

#[test]
fn gpu_fire_times_match_the_cpu_reference() {
    let Some(gpu) = common::gpu() else { return };
    let study = SensingStudy::load(&studies().join("sensing-paper.toml")).unwrap();
    let (picked, batch) = sample_batch(&study);
    let g = gpu.sensing_runs(&batch, None).unwrap();
    let c = Backend::Cpu { f64: true }.sensing_runs(&batch, None).unwrap();
    let sample_s = study.integ.dt_s * study.unit.sample_every as f64;
    let (mut pairs, mut agree) = (0, 0);
    let mut rest = vec![];
    let mut labels_differ = 0;
    for (k, (a, b)) in g.outcomes.iter().zip(&c.outcomes).enumerate() {
        labels_differ += (a.label != b.label) as usize;
        for (j, (fa, fb)) in a.fire_s.iter().zip(&b.fire_s).enumerate() {
            pairs += 1;
            let ok = match (fa, fb) {
                (None, None) => true,
                (Some(x), Some(y)) => (x - y).abs() <= sample_s + 1e-6,
                _ => false,
            };
            if ok {
                agree += 1;
            } else {
                rest.push(format!(
                    "instance {} ({}), setting {j}: gpu {fa:?} cpu {fb:?}, labels {:?}/{:?}, phi_max {:.1}/{:.1} deg",
                    picked[k],
                    batch.instances[k].maneuver.name(),
                    a.label,
                    b.label,
                    a.phi_max_deg,
                    b.phi_max_deg
                ));
            }
        }
    }
    let share = agree as f64 / pairs as f64;
    println!(
        "{} instances x {} settings: {agree} of {pairs} fire times agree within one IMU sample ({:.1} ms): {:.2} %; labels differ on {labels_differ}",
        batch.instances.len(),
        batch.settings.len(),
        sample_s * 1e3,
        100.0 * share
    );
    for r in &rest {
        println!("  {r}");
    }
    // The rest, explained: the same pairs between the CPU reference in f32 and in f64.
    let c32 = Backend::Cpu { f64: false }.sensing_runs(&batch, None).unwrap();
    let precision = c32
        .outcomes
        .iter()
        .zip(&c.outcomes)
        .flat_map(|(a, b)| a.fire_s.iter().zip(&b.fire_s))
        .filter(|(fa, fb)| match (fa, fb) {
            (None, None) => false,
            (Some(x), Some(y)) => (*x - *y).abs() > sample_s + 1e-6,
            _ => true,
        })
        .count();
    println!("  for comparison, the CPU reference in f32 against f64: {precision} of {pairs} fire times differ by more than one sample (f32 precision alone)");
    assert!(batch.instances.iter().any(|i| i.maneuver.name() != "soil_trip"), "the sample has road maneuvers");
    assert!(g.outcomes.iter().any(|o| o.label == Label::Rollover) && g.outcomes.iter().any(|o| o.label == Label::Misuse));
    assert!(share >= 0.99, "only {:.2} % of the fire times agree", 100.0 * share);
}

/// `rollmap sensing --series DIR --detector FILE --json`, parsed.
fn series_json(series_dir: &Path, detector: &Path) -> serde_json::Value {
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_rollmap"))
        .args(["sensing", "--series", series_dir.to_str().unwrap(), "--detector", detector.to_str().unwrap(), "--json"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).unwrap()
}

/// A small study in `dir` with the given detector files (written there).
fn small_study(dir: &Path, detectors: &[(&str, &str)]) -> SensingStudy {
    let mut names = vec![];
    for (name, text) in detectors {
        std::fs::write(dir.join(format!("{name}.toml")), text).unwrap();
        names.push(format!("\"{name}.toml\""));
    }
    let text = format!(
        "name = \"small\"\nvehicle = \"scaled-suv\"\ndetectors = [{}]\n\n[soil_trips]\nc_s_npm = [4000.0]\nd_s_nspm = [500.0]\nmu_sn = [0.0150, 0.0195]\nspeed_mps = [4.0, 5.0, 6.5, 7.5]\nyaw_deg = [0.0]\n\n[misuse.step_steer]\nspeed_mps = [3.0]\nsteer_deg = [-25.0, 25.0]\nt_end_s = 1.5\n\n[misuse.sine_with_dwell]\nspeed_mps = [4.0]\nsteer_deg = [30.0]\nt_end_s = 1.8\n",
        names.join(", ")
    );
    std::fs::write(dir.join("small.toml"), text).unwrap();
    SensingStudy::load(&dir.join("small.toml")).unwrap()
}

const ALWAYS: &str = "name = \"always\"\nkind = \"energy\"\nk = 0.0\n";
const NEVER: &str = "name = \"never\"\nkind = \"phase_plane\"\np0_radps = 1.0e9\nphi0_deg = 180.0\n";

#[test]
fn a_detector_that_always_fires_detects_everything_and_misfires_on_everything_and_one_that_never_fires_neither() {
    let tmp = tempfile::tempdir().unwrap();
    let study = small_study(tmp.path(), &[("always", ALWAYS), ("never", NEVER)]);
    let backend = common::gpu().unwrap_or(Backend::Cpu { f64: true });
    let out = tmp.path().join("out");
    let info = run_sensing_study(&study, &backend, Shard::whole(), &out, 4096, None, &mut |_| true).unwrap();
    let s = write_outputs(&out, &study, &info.checkpoint).unwrap();
    println!("labels {:?}", s.labels);
    assert!(s.labels.rollovers >= 2 && s.labels.misuse_soil_trips + s.labels.misuse_road >= 4, "both outcomes present: {:?}", s.labels);
    // Rates come from the evaluation part, tuning from the tuning part: together the whole ensemble.
    let always = &s.detectors[0].settings[0];
    let tuned_on = &s.detectors[0].tuning[0];
    assert!(always.rollovers > 0 && tuned_on.rollovers > 0, "both parts have rollovers");
    assert_eq!(always.rollovers + tuned_on.rollovers, s.labels.rollovers);
    assert_eq!(always.misuse_runs + tuned_on.misuse_runs, s.labels.misuse_soil_trips + s.labels.misuse_road);
    assert_eq!(s.tuning_events + s.evaluation_events, s.instances);
    assert_eq!(always.in_time, always.rollovers);
    assert_eq!(always.misuse_fires, always.misuse_runs);
    assert_eq!((always.detection_rate(), always.misuse_rate()), (1.0, 1.0));
    let never = &s.detectors[1].settings[0];
    assert_eq!((never.in_time, never.late, never.misuse_fires), (0, 0, 0));
    assert_eq!((never.detection_rate(), never.misuse_rate()), (0.0, 0.0));
    for f in ["events.csv", "summary.md", "report.json", "roc.png", "margin.png", "detector-always.toml", "detector-never.toml"] {
        assert!(out.join(f).is_file(), "{f} written");
    }
}

#[test]
fn an_interrupted_study_resumes_to_the_same_events() {
    let tmp = tempfile::tempdir().unwrap();
    let pp = std::fs::read_to_string(studies().join("detectors/phase-plane.toml")).unwrap();
    let study = small_study(tmp.path(), &[("phase-plane", &pp)]);
    let backend = Backend::Cpu { f64: false };
    let (a, b) = (tmp.path().join("whole"), tmp.path().join("resumed"));
    let whole = run_sensing_study(&study, &backend, Shard::whole(), &a, 4, None, &mut |_| true).unwrap();
    let first = run_sensing_study(&study, &backend, Shard::whole(), &b, 4, None, &mut |_| false).unwrap();
    assert!(first.stopped && first.checkpoint.events.len() == 4);
    let second = run_sensing_study(&study, &backend, Shard::whole(), &b, 4, None, &mut |_| true).unwrap();
    assert_eq!(second.resumed, 4);
    assert_eq!(second.checkpoint.events, whole.checkpoint.events);
    // Shards merge to the whole.
    let dirs: Vec<PathBuf> = (0..2).map(|i| tmp.path().join(format!("shard-{i}"))).collect();
    for (i, d) in dirs.iter().enumerate() {
        run_sensing_study(&study, &backend, Shard { i, n: 2 }, d, 4, None, &mut |_| true).unwrap();
    }
    let merged = rollmap::sensing::run::merge_shards(&study, &dirs).unwrap();
    assert_eq!(merged.events, whole.checkpoint.events);
}

#[test]
fn a_tuned_detector_on_synth_series_at_other_soils_and_speeds() {
    let tmp = tempfile::tempdir().unwrap();
    let pp = std::fs::read_to_string(studies().join("detectors/phase-plane.toml")).unwrap();
    let en = std::fs::read_to_string(studies().join("detectors/energy.toml")).unwrap();
    let study = small_study(tmp.path(), &[("phase-plane", &pp), ("energy", &en)]);
    let backend = common::gpu().unwrap_or(Backend::Cpu { f64: true });
    let out = tmp.path().join("out");
    let info = run_sensing_study(&study, &backend, Shard::whole(), &out, 4096, None, &mut |_| true).unwrap();
    write_outputs(&out, &study, &info.checkpoint).unwrap();
    // Recordings at a stiffer, rougher bed and at yaw 10 deg, speeds the ensemble did not have.
    let soil = rollmap::io::SoilFile { c_s_npm: 5600.0, mu_sn: 0.017, ..common::sandbed() };
    let runs =
        vec![("r1".to_string(), 4.5, 0.0), ("r2".to_string(), 7.0, 0.0), ("r3".to_string(), 8.0, 10.0), ("r4".to_string(), 3.5, 10.0)];
    let series_dir = tmp.path().join("series");
    write_series(&rollmap::measured::synth::SynthSpec { t_end_s: 2.0, ..common::synth_spec("held-out", soil, runs, 9) }, &series_dir)
        .unwrap();
    let series = Series::load(&series_dir).unwrap();
    let unit = SeriesUnit { bias_hat_radps: 0.0, rate_filter_tau_s: 0.01, deadline_roll_deg: 40.0 };
    for name in ["phase-plane", "energy"] {
        let det = Detector::load(&out.join(format!("detector-{name}.toml"))).unwrap();
        assert!(det.spec.sweep.is_none(), "a tuned detector has no sweep");
        let res = detect_on_series(&series, &det, &unit).unwrap();
        println!("{name} ({}) on the held-out series:", det.describe(det.base_value()));
        for r in &res {
            println!(
                "  {}: rolled over {:?}, fired {} at {:?}, deadline {:?}, in time {:?}",
                r.id, r.rolled_over, r.fired, r.t_fire_s, r.t_deadline_s, r.in_time
            );
            let rolled = r.rolled_over.expect("synth-series records the outcome");
            // Detection, not bookkeeping: the tuned setting fires before the
            // deadline on every rollover and not at all where the vehicle
            // stayed on its wheels, at soils and speeds it was not tuned on.
            if rolled {
                assert!(r.t_deadline_s.is_some(), "{}: a recorded rollover passes the deadline angle on video", r.id);
                assert_eq!(r.in_time, Some(true), "{name} on {}: the rollover is not detected by its deadline", r.id);
                assert!(r.t_fire_s.unwrap() <= r.t_deadline_s.unwrap(), "{name} on {}", r.id);
            } else {
                assert!(!r.fired, "{name} fired at {:?} on {}, which did not roll over", r.t_fire_s, r.id);
            }
        }
        assert!(
            res.iter().any(|r| r.rolled_over == Some(true)) && res.iter().any(|r| r.rolled_over == Some(false)),
            "both outcomes recorded"
        );
    }
    // The CLI's JSON form.
    let v = series_json(&series_dir, &out.join("detector-phase-plane.toml"));
    let runs = v["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 4);
    for r in runs {
        for k in ["id", "rolled_over", "fired", "t_fire_s", "in_time"] {
            assert!(r.get(k).is_some(), "run {r} lacks {k}");
        }
    }
}

#[test]
fn the_shipped_precrash_map_is_what_its_study_gives() {
    let Some(gpu) = common::gpu() else { return };
    let study = rollmap::study::spec::Study::load(&studies().join("sensing-map.toml")).unwrap();
    let tmp = tempfile::tempdir().unwrap();
    rollmap::study::run_study(&study, &gpu, None, Shard::whole(), tmp.path(), None, &mut |_| true).unwrap().unwrap();
    let fresh = rollmap::study::outputs::read_map_csv(&tmp.path().join("map.csv")).unwrap();
    let shipped = rollmap::study::outputs::read_map_csv(&studies().join("maps/paper-sandbed-yaw.csv")).unwrap();
    assert_eq!(fresh.len(), shipped.len());
    for (a, b) in fresh.iter().zip(&shipped) {
        assert_eq!(
            (a.yaw_deg, a.status, a.v_crit_mps),
            (b.yaw_deg, b.status, b.v_crit_mps),
            "studies/maps/paper-sandbed-yaw.csv is stale: regenerate it (studies/sensing-map.toml says how)"
        );
    }
}

#[test]
fn the_shipped_soil_class_map_is_what_its_study_gives() {
    let Some(gpu) = common::gpu() else { return };
    let study = rollmap::study::spec::Study::load(&studies().join("sensing-soil-map.toml")).unwrap();
    let tmp = tempfile::tempdir().unwrap();
    rollmap::study::run_study(&study, &gpu, None, Shard::whole(), tmp.path(), None, &mut |_| true).unwrap().unwrap();
    let fresh = rollmap::study::outputs::read_map_csv(&tmp.path().join("map.csv")).unwrap();
    let shipped = rollmap::study::outputs::read_map_csv(&studies().join("maps/soil-classes-yaw.csv")).unwrap();
    assert_eq!(fresh.len(), shipped.len());
    for (a, b) in fresh.iter().zip(&shipped) {
        assert_eq!(
            (a.c_s_npm, a.d_s_nspm, a.mu_sn, a.yaw_deg, a.status, a.v_crit_mps),
            (b.c_s_npm, b.d_s_nspm, b.mu_sn, b.yaw_deg, b.status, b.v_crit_mps),
            "studies/maps/soil-classes-yaw.csv is stale: regenerate it (studies/sensing-soil-map.toml says how)"
        );
    }
}

/// A study of soils on the soil-class map's grid (split by the soil
/// checkerboard), kerb strikes and road maneuvers, with the shipped phase
/// plane and observer-armed detectors.
fn observer_study(dir: &Path) -> SensingStudy {
    let pp = std::fs::read_to_string(studies().join("detectors/phase-plane.toml")).unwrap();
    let map = studies().join("maps/soil-classes-yaw.csv");
    let ob = std::fs::read_to_string(studies().join("detectors/combined.toml"))
        .unwrap()
        .replace("\"../maps/soil-classes-yaw.csv\"", &format!("{:?}", map.to_str().unwrap()));
    std::fs::write(dir.join("phase-plane.toml"), pp).unwrap();
    std::fs::write(dir.join("combined.toml"), ob).unwrap();
    let text = "name = \"observer\"\nvehicle = \"scaled-suv\"\ndetectors = [\"phase-plane.toml\", \"combined.toml\"]\n\n\
        [soil_trips]\nc_s_npm = [2800.0, 5600.0]\nd_s_nspm = [350.0, 500.0, 700.0]\nmu_sn = [0.0115, 0.0195]\n\
        speed_mps = [3.5, 4.5, 5.5, 7.0, 8.5]\nyaw_deg = [0.0, 15.0]\n\n\
        [misuse.step_steer]\nspeed_mps = [3.0, 5.0]\nsteer_deg = [-25.0, 25.0]\nt_end_s = 1.5\n\n\
        [misuse.kerb_strike]\nspeed_mps = [1.4, 1.8, 2.2]\nyaw_deg = [0.0, 15.0]\n";
    std::fs::write(dir.join("observer.toml"), text).unwrap();
    SensingStudy::load(&dir.join("observer.toml")).unwrap()
}

#[test]
fn the_soil_observer_tells_damping_apart_on_soils_it_was_not_fitted_on_and_the_combined_detector_stays_silent_on_kerb_strikes() {
    let tmp = tempfile::tempdir().unwrap();
    let study = observer_study(tmp.path());
    let backend = common::gpu().unwrap_or(Backend::Cpu { f64: false });
    let out = tmp.path().join("out");
    let info = run_sensing_study(&study, &backend, Shard::whole(), &out, 4096, None, &mut |_| true).unwrap();
    let s = write_outputs(&out, &study, &info.checkpoint).unwrap();
    let ob = &s.observers[0];
    println!(
        "observer fitted on {} trips: sd {:.3}; on {} evaluation trips |d_S/d_S,true - 1| median {:.3} (90 %: {:.3}), v_crit median {:.3}",
        ob.fit.n_fit, ob.fit.sigma, ob.soil_trips, ob.soil_median[1], ob.soil_p90[1], ob.v_crit_median
    );
    // The evaluation soils are not the fitted ones (the checkerboard), and
    // guessing the middle damping (500 N s/m) for them would be off by 29 % or
    // 43 %: the sinkage signature tells damping apart to well within that.
    assert!(ob.fit.n_fit > 0 && ob.soil_trips > 0);
    assert!(ob.soil_median[1] < 0.15, "the observer's damping estimate is off by a median {:.0} %", 100.0 * ob.soil_median[1]);
    // Detection: the combined detector's tuned setting, on the evaluation part.
    let (pp, comb) = (&s.detectors[0], &s.detectors[1]);
    let (p, c) = (&pp.settings[pp.tuned], &comb.settings[comb.tuned]);
    println!(
        "phase plane {}: {} / {} in time, {} misuse; combined {}: {} / {} in time, {} misuse",
        p.setting, p.in_time, p.rollovers, p.misuse_fires, c.setting, c.in_time, c.rollovers, c.misuse_fires
    );
    assert!(c.rollovers >= 10, "the evaluation part has rollovers");
    assert!(c.in_time >= p.in_time, "the combined detector (phase plane as fallback) detects no fewer in time");
    // Armed from the map at the observer's soil estimate once it is complete
    // (300 ms), it fires in the sliding phase, long before the roll builds up
    // to the phase plane's line: most of its lead comes from there.
    let l = s.leads.iter().find(|l| l.early == comb.name).expect("the combined detector's lead");
    let median = rollmap::sensing::evaluate::quantile(&l.shares, 0.5).unwrap();
    println!("lead over the phase plane: median {:.0} % of its fire time on {} rollovers", 100.0 * median, l.both);
    assert!(l.both >= 10 && median >= 0.3, "the combined detector leads the phase plane by a median {:.0} %", 100.0 * median);
    // Kerb strikes jolt the vehicle at roll rates a soil trip reaches only
    // when it rolls; the observer tells them from soft-soil trips by their
    // sinkage, so the combined detector's soft-soil line never fires on one.
    // (The detectors as fitted: the study arms the observer after the run.)
    let fitted = study.with_observers(&info.checkpoint.observers);
    let (_, merged) =
        rollmap::sensing::evaluate::evaluate(&info.checkpoint.events, &fitted.detectors, &rollmap::sensing::outputs::columns(&fitted));
    let comb_col = rollmap::sensing::outputs::columns(&study)[1][comb.tuned].0;
    let kerbs: Vec<_> = merged.iter().filter(|e| e.condition.maneuver == "kerb_strike").collect();
    assert_eq!(kerbs.len(), 6);
    for e in &kerbs {
        assert!(
            e.features.is_some_and(|f| f[0] < ob.fit.soil_domain().0),
            "kerb strike {} outside the observer's soft-soil domain",
            e.condition.index
        );
        if e.label == Label::Misuse {
            assert!(
                e.fire_s[comb_col].is_none(),
                "the combined detector fired on kerb strike {} ({} m/s)",
                e.condition.index,
                e.condition.speed_mps
            );
        }
    }
}

#[test]
fn the_tuned_combined_detector_on_a_series_reports_its_soil_estimate_and_lead() {
    let tmp = tempfile::tempdir().unwrap();
    let study = observer_study(tmp.path());
    let backend = common::gpu().unwrap_or(Backend::Cpu { f64: false });
    let out = tmp.path().join("out");
    let info = run_sensing_study(&study, &backend, Shard::whole(), &out, 4096, None, &mut |_| true).unwrap();
    write_outputs(&out, &study, &info.checkpoint).unwrap();
    // A series at a soil off the map's grid (c_S 4800 N/m, mu_SN 0.017), made with synth-series' own noise and biases.
    let soil = rollmap::io::SoilFile { c_s_npm: 4800.0, mu_sn: 0.017, ..common::sandbed() };
    let runs = vec![("fast".to_string(), 8.0, 0.0), ("slow".to_string(), 3.5, 0.0)];
    let series_dir = tmp.path().join("series");
    write_series(&rollmap::measured::synth::SynthSpec { t_end_s: 2.0, ..common::synth_spec("off-grid", soil, runs, 4) }, &series_dir)
        .unwrap();
    let v = series_json(&series_dir, &out.join("detector-combined.toml"));
    println!("{}", serde_json::to_string_pretty(&v).unwrap());
    for r in v["runs"].as_array().unwrap() {
        // The bed's damping is 500 N s/m; the unit reads it through
        // synth-series' accelerometer bias (up to 0.1 m/s^2) and noise.
        let d = r["soil_estimate"]["d_s_nspm"].as_f64().expect("a soil estimate per run");
        assert!((d / 500.0 - 1.0).abs() < 0.3, "{}: d_S estimate {d} N s/m for a 500 N s/m bed", r["id"]);
        assert!(r["v_crit_hat_mps"].as_f64().is_some_and(|x| x > 0.0));
        if r["rolled_over"] == serde_json::Value::Bool(true) {
            assert_eq!(r["in_time"], serde_json::Value::Bool(true), "{}: the rollover is detected in time", r["id"]);
        } else {
            assert_eq!(r["fired"], serde_json::Value::Bool(false), "{}: silent on a run that did not roll over", r["id"]);
        }
    }
    assert!(v["lead_over_phase_plane"]["rollovers"].as_u64().is_some());
}
