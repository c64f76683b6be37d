//! Parameter studies: the quick study's maps against physics, CPU vs GPU,
//! resume after an interruption, shards and merge, bad study files.

mod common;
use rollmap::engine::Backend;
use rollmap::simulation::soil_trip::ModelKind;
use rollmap::study::outputs::{read_map_csv, MapRow};
use rollmap::study::search::{Shard, Status};
use rollmap::study::spec::Study;
use rollmap::study::{merge, run_study};
use std::path::{Path, PathBuf};

fn quick() -> Study {
    Study::load(&PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/studies/quick.toml"))).unwrap()
}

fn run(study: &Study, backend: &Backend, shard: Shard, dir: &Path) -> Vec<MapRow> {
    run_study(study, backend, None, shard, dir, None, &mut |_| true).unwrap().expect("finished");
    read_map_csv(&dir.join("map.csv")).unwrap()
}

fn key(r: &MapRow) -> (ModelKind, u64, u64, u64) {
    (r.model, r.c_s_npm.to_bits(), r.d_s_nspm.to_bits(), r.yaw_deg.to_bits())
}

#[test]
fn quick_study_maps_follow_the_physics_and_agree_between_backends() {
    let study = quick();
    let tmp = tempfile::tempdir().unwrap();
    // The physics on the CPU reference, whatever adapter there is.
    let c = run(&study, &Backend::Cpu { f64: true }, Shard::whole(), &tmp.path().join("cpu"));
    assert_eq!(c.len(), study.cells_per_model() * 2);
    let res = study.spec.search.resolution_mps;
    // The paper's cell: default soil, yaw 0, full model.
    let soil = common::sandbed();
    let paper = c
        .iter()
        .find(|r| {
            r.model == ModelKind::Full
                && r.c_s_npm == soil.c_s_npm
                && r.d_s_nspm == soil.d_s_nspm
                && r.mu_sn == soil.mu_sn
                && r.yaw_deg == 0.0
        })
        .expect("quick study holds the paper's cell");
    let v = paper.v_crit_mps.expect("paper cell has a threshold") * 3.6;
    assert!(v > 20.0 && v <= 24.0, "paper cell v_crit {v} km/h");
    // v_crit does not increase with the shear number (no rollover counts as
    // infinite); pairs where neither rolls say nothing, so some pair must
    // have thresholds on both sides.
    let vc = |r: &MapRow| if r.status == Status::Threshold { r.v_crit_mps.unwrap() } else { f64::INFINITY };
    let mut compared = 0;
    for r in &c {
        for s in c.iter().filter(|s| key(s) == key(r) && s.mu_sn > r.mu_sn) {
            assert!(vc(s) <= vc(r) + res, "v_crit rises with mu_SN: {r:?} -> {s:?}");
            compared += (vc(s).is_finite() && vc(r).is_finite()) as usize;
        }
    }
    assert!(compared > 0, "no pair of cells with a threshold on both sides of mu_SN: the check says nothing");
    // Turning away from pure sideways sliding raises v_crit.
    let mut turned_cells = 0;
    for r in c.iter().filter(|r| r.yaw_deg == 0.0 && r.status == Status::Threshold) {
        let turned = c.iter().find(|s| s.model == r.model && s.c_s_npm == r.c_s_npm && s.mu_sn == r.mu_sn && s.yaw_deg == 45.0).unwrap();
        assert!(vc(turned) > vc(r), "yaw 45 deg does not raise v_crit: {r:?} vs {turned:?}");
        turned_cells += 1;
    }
    assert!(turned_cells > 0, "no cell at yaw 0 with a threshold");
    // Outputs: images and summary.
    let dir = tmp.path().join("cpu");
    let pngs = std::fs::read_dir(&dir).unwrap().filter(|e| e.as_ref().unwrap().path().extension().is_some_and(|x| x == "png")).count();
    assert_eq!(pngs, 2 * 2 + 2, "one map per model and yaw, plus the difference maps");
    let summary = std::fs::read_to_string(dir.join("summary.md")).unwrap();
    assert!(summary.contains("instance-steps/s") && summary.contains("disagree most"));
    // The GPU kernels give the same map (statuses equal, thresholds within the resolution).
    let Some(gpu) = common::gpu() else { return };
    let g = run(&study, &gpu, Shard::whole(), &tmp.path().join("gpu"));
    assert_eq!(g.len(), c.len());
    for (a, b) in g.iter().zip(&c) {
        assert_eq!(a.cell, b.cell);
        assert_eq!(a.status, b.status, "cell {}: GPU {:?} vs CPU {:?}", a.cell, a, b);
        if let (Some(x), Some(y)) = (a.v_crit_mps, b.v_crit_mps) {
            assert!((x - y).abs() <= res, "cell {}: v_crit GPU {x} vs CPU {y}", a.cell);
        }
    }
}

#[test]
fn an_interrupted_study_resumes_to_the_same_map() {
    let study = quick();
    let be = common::gpu().unwrap_or(Backend::Cpu { f64: true });
    let tmp = tempfile::tempdir().unwrap();
    let whole = run(&study, &be, Shard::whole(), &tmp.path().join("whole"));
    let dir = tmp.path().join("interrupted");
    let mut batches = 0;
    // Stop after the second batch, as if killed right after a checkpoint.
    let r = run_study(&study, &be, None, Shard::whole(), &dir, None, &mut |_| {
        batches += 1;
        batches < 2
    })
    .unwrap();
    assert!(r.is_none(), "the study should have been stopped");
    assert!(!dir.join("map.csv").exists(), "no map before the study is complete");
    let report = run_study(&study, &be, None, Shard::whole(), &dir, None, &mut |_| true).unwrap().unwrap();
    assert!(report.resumed_from > 0, "nothing was resumed");
    let resumed = read_map_csv(&dir.join("map.csv")).unwrap();
    assert_eq!(whole, resumed);
    assert_eq!(std::fs::read(tmp.path().join("whole/map.csv")).unwrap(), std::fs::read(dir.join("map.csv")).unwrap());
}

#[test]
fn the_cli_study_is_killed_and_resumed() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("q");
    let file = concat!(env!("CARGO_MANIFEST_DIR"), "/studies/quick.toml");
    let bin = env!("CARGO_BIN_EXE_rollmap");
    let o = std::process::Command::new(bin)
        .args(["study", file, "--out", out.to_str().unwrap(), "--stop-after-batches", "1"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(130), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stderr).contains("resume"));
    let o = std::process::Command::new(bin).args(["study", file, "--out", out.to_str().unwrap(), "--json"]).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(j["resumed_from"].as_u64().unwrap() > 0);
    assert!(out.join("map.csv").is_file() && out.join("summary.md").is_file());
}

#[test]
fn shards_merge_into_the_map_of_a_single_run_and_bad_sets_are_refused() {
    let study = quick();
    let be = common::gpu().unwrap_or(Backend::Cpu { f64: true });
    let tmp = tempfile::tempdir().unwrap();
    let whole = run(&study, &be, Shard::whole(), &tmp.path().join("whole"));
    let dirs: Vec<PathBuf> = (0..3).map(|i| tmp.path().join(format!("shard{i}"))).collect();
    for (i, d) in dirs.iter().enumerate() {
        let rows = run(&study, &be, Shard { i, n: 3 }, d);
        assert!(rows.iter().all(|r| r.cell % 3 == i));
    }
    let out = tmp.path().join("merged");
    merge(&dirs, &out).unwrap();
    assert_eq!(std::fs::read(tmp.path().join("whole/map.csv")).unwrap(), std::fs::read(out.join("map.csv")).unwrap());
    assert_eq!(read_map_csv(&out.join("map.csv")).unwrap(), whole);
    // A missing shard is named.
    let e = merge(&dirs[..2], &tmp.path().join("m2")).unwrap_err().to_string();
    assert!(e.contains("missing shard(s) 2/3"), "{e}");
    // A shard twice.
    let e = merge(&[dirs[0].clone(), dirs[0].clone(), dirs[1].clone()], &tmp.path().join("m3")).unwrap_err().to_string();
    assert!(e.contains("more than once"), "{e}");
    // A shard of another study.
    let mut other = study.clone();
    other.spec.search.resolution_mps = 0.2;
    let od = tmp.path().join("other");
    run_study(&other, &be, None, Shard { i: 2, n: 3 }, &od, None, &mut |_| true).unwrap();
    let e = merge(&[dirs[0].clone(), dirs[1].clone(), od.clone()], &tmp.path().join("m4")).unwrap_err().to_string();
    assert!(e.contains("different study"), "{e}");
    // A checkpoint folder of one study is not reused for another.
    let e = run_study(&other, &be, None, Shard { i: 0, n: 3 }, &dirs[0], None, &mut |_| true).unwrap_err().to_string();
    assert!(e.contains("different study"), "{e}");
}

#[test]
fn bad_study_files_name_file_line_and_field() {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/studies/quick.toml")).unwrap();
    let tmp = tempfile::tempdir().unwrap();
    for (from, to, needle) in [
        ("resolution_mps = 0.1", "resolution_mps = -0.1", "search.resolution_mps"),
        ("mu_sn = [0.0150, 0.05, 0.3]", "mu_sn = [0.0150, -0.05]", "axes.mu_sn"),
        ("speed_max_mps = 12.0", "speed_max_mps = 0.5", "search.speed_max_mps"),
        ("models = [\"simplified\", \"full\"]", "models = [\"simple\"]", "models"),
        ("vehicle = \"scaled-suv\"", "vehicle = \"no-such-car\"", "vehicle"),
        ("y = \"c_s_npm\"", "y = \"mu_sn\"", "plot.y"),
        ("maneuver = \"soil_trip\"", "maneuver = \"step_steer\"", "maneuver"),
    ] {
        assert!(text.contains(from), "fixture: {from}");
        let f = tmp.path().join("bad.toml");
        std::fs::write(&f, text.replace(from, to)).unwrap();
        let e = Study::load(&f).unwrap_err().to_string();
        assert!(e.contains("bad.toml") && e.contains(needle) && e.contains("line"), "{from} -> {to}: {e}");
    }
}

/// A real kill (SIGKILL) in the middle of a study: the rerun resumes from the
/// last checkpoint and gives the map of an uninterrupted run.
#[test]
fn a_killed_study_process_resumes_to_the_same_map() {
    let tmp = tempfile::tempdir().unwrap();
    let file = concat!(env!("CARGO_MANIFEST_DIR"), "/studies/quick.toml");
    let bin = env!("CARGO_BIN_EXE_rollmap");
    let args = |out: &Path| {
        vec![
            "study".to_string(),
            file.into(),
            "--backend".into(),
            "cpu".into(),
            "--no-check".into(),
            "--out".into(),
            out.display().to_string(),
        ]
    };
    let whole = tmp.path().join("whole");
    assert!(std::process::Command::new(bin).args(args(&whole)).output().unwrap().status.success());
    let killed = tmp.path().join("killed");
    let mut child = std::process::Command::new(bin)
        .args(args(&killed))
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let t0 = std::time::Instant::now();
    while !killed.join("checkpoint.json").exists() && t0.elapsed().as_secs() < 60 {
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(!killed.join("map.csv").exists(), "the kill came after the study had finished: nothing was interrupted");
    let o = std::process::Command::new(bin).args(args(&killed)).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("resumed from a checkpoint"), "{}", String::from_utf8_lossy(&o.stdout));
    assert_eq!(std::fs::read(whole.join("map.csv")).unwrap(), std::fs::read(killed.join("map.csv")).unwrap());
}

/// The shipped paper study (about a minute on 2 cores with the software
/// adapter): run by `cargo test --release -- --ignored` (README).
#[test]
#[ignore]
fn paper_sandbed_study_shows_the_documented_trends() {
    let study = Study::load(&PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/studies/paper-sandbed.toml"))).unwrap();
    let tmp = tempfile::tempdir().unwrap();
    let rows = run(&study, &common::gpu().unwrap_or(Backend::Cpu { f64: true }), Shard::whole(), tmp.path());
    let res = study.spec.search.resolution_mps;
    let vc = |r: &MapRow| if r.status == Status::Threshold { r.v_crit_mps.unwrap() } else { f64::INFINITY };
    let full: Vec<&MapRow> = rows.iter().filter(|r| r.model == ModelKind::Full).collect();
    let mut pairs = 0;
    for r in &full {
        for s in full.iter().filter(|s| key(s) == key(r) && s.mu_sn > r.mu_sn) {
            if matches!(r.status, Status::Threshold | Status::NoneInRange) && matches!(s.status, Status::Threshold | Status::NoneInRange) {
                pairs += 1;
                assert!(vc(s) <= vc(r) + res, "full: v_crit rises with mu_SN: {r:?} -> {s:?}");
            }
        }
        if r.status == Status::Threshold {
            for s in full
                .iter()
                .filter(|s| s.c_s_npm == r.c_s_npm && s.mu_sn == r.mu_sn && s.yaw_deg > r.yaw_deg && s.status != Status::NonMonotone)
            {
                assert!(vc(s) >= vc(r) - res, "full: v_crit falls with yaw: {r:?} -> {s:?}");
            }
        }
    }
    assert!(pairs > 1000);
    println!("{} full-model cells checked for monotone trends in mu_SN and yaw", full.len());
}

/// The trend test's low-shear corner traced (docs/studies.md "The paper's
/// sand bed, mapped"): the roll-plane model at c_S 1640.67 N/m, d_S 500 N
/// s/m, 9.1 m/s, yaw 0, with mu_SN 0.002 and 0.00384475. Prints the outer
/// (right) side's contact every 50 ms (`physics::simplified::side_contact`):
/// the same slide to 1.0 s, the contact pinned as the slide ends (its
/// lateral force reversed), then the lower shear's outer wheels unloading
/// and the vehicle going over, the higher shear's staying loaded and the
/// vehicle coming to rest leaning on its body. Run by `cargo test --release
/// --test study -- --ignored --nocapture low_shear`.
#[test]
#[ignore]
fn the_low_shear_corner_pins_the_outer_contact() {
    use rollmap::physics::simplified::{side_contact, simplified_initial_state, simplified_step};
    let p = common::params::<f64>(&common::suv());
    let h = 5e-4;
    let mut outer_fz_at_1_3 = vec![];
    let mut peaks = vec![];
    for mu in [0.002, 0.00384475] {
        let mut sf = common::sandbed();
        (sf.c_s_npm, sf.d_s_nspm, sf.mu_sn) = (1640.67, 500.0, mu);
        let soil = common::soil::<f64>(&sf);
        let mut st = simplified_initial_state(&p, 9.1, 0.0);
        let mut peak: f64 = 0.0;
        println!("mu_SN {mu}");
        for k in 0..8000 {
            if k % 100 == 0 {
                let sc = side_contact(&p, &soil, &st, st.phi.sin(), st.phi.cos(), 1, h);
                println!(
                    "t {:.2} s  roll {:6.2} deg  rate {:6.3} rad/s  v_y {:6.3} m/s | outer F_z {:6.1} N  F_y {:6.1} N  moment {:6.2} N m  sliding {:.3} m/s  z_S {:.4} m",
                    k as f64 * h,
                    st.phi.to_degrees(),
                    st.wx,
                    st.vy,
                    sc.fz,
                    sc.fy,
                    sc.moment,
                    sc.slide,
                    st.z_s[1]
                );
                if k == 2600 {
                    outer_fz_at_1_3.push(sc.fz);
                }
            }
            simplified_step(&p, &soil, &mut st, h);
            peak = peak.max(st.phi.abs().to_degrees());
            if peak >= 90.0 {
                println!("rolled over at {:.3} s", (k + 1) as f64 * h);
                break;
            }
        }
        println!("largest roll {peak:.1} deg");
        peaks.push(peak);
    }
    assert!(peaks[0] >= 90.0 && peaks[1] < 90.0, "the lower shear rolls over and the higher does not: {peaks:?}");
    assert!(outer_fz_at_1_3[1] > 3.0 * outer_fz_at_1_3[0], "outer F_z at 1.3 s: {outer_fz_at_1_3:?}");
}
