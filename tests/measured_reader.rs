//! The measured-series reader: a synthetic series reads back exactly, and
//! every defect of docs/measured-data.md gives its message with file and row.

mod common;
use rollmap::measured::series::{Defect, Series, SeriesError};
use rollmap::measured::synth::{write_series, SynthSpec};
use std::path::Path;

fn make(dir: &Path, noise: bool) -> [f64; 6] {
    let spec = SynthSpec {
        name: "test".into(),
        vehicle: common::suv(),
        vehicle_ref: "scaled-suv".into(),
        soil: common::sandbed(),
        runs: vec![("a".into(), 6.0, 0.0), ("b".into(), 5.0, 10.0)],
        sample_rate_hz: 1000.0,
        t_end_s: 0.2,
        sensor_position_m: [0.0, 0.0, 0.05],
        noise_gyro_radps: if noise { 0.02 } else { 0.0 },
        noise_acc_mps2: if noise { 0.15 } else { 0.0 },
        noise_roll_deg: 0.0,
        bias_gyro_radps: if noise { 0.01 } else { 0.0 },
        bias_acc_mps2: if noise { 0.1 } else { 0.0 },
        seed: 3,
        comment: "test".into(),
        realism: Default::default(),
    };
    write_series(&spec, dir).unwrap()
}

#[test]
fn a_synthetic_series_reads_back_sample_for_sample() {
    let tmp = tempfile::tempdir().unwrap();
    make(tmp.path(), false);
    let s = Series::load(tmp.path()).unwrap();
    assert!(s.defects.is_empty(), "{:?}", s.defects);
    assert_eq!(s.runs.len(), 2);
    let r = &s.runs[0];
    assert_eq!(r.t_s.len(), 200);
    assert!((r.t_s[0] - 0.001).abs() < 1e-9 && (r.t_s[199] - 0.2).abs() < 1e-9);
    // With no noise or bias the file holds the simulation's sensor signals (6 decimals).
    let p = common::params::<f64>(&common::suv());
    let soil = common::soil::<f64>(&common::sandbed());
    let integ = rollmap::simulation::soil_trip::Integration { t_end_s: 0.2, ..Default::default() };
    let (_, rows) =
        rollmap::simulation::soil_trip::run_soil_trip(rollmap::simulation::soil_trip::ModelKind::Full, &p, &soil, 6.0, 0.0, &integ, true);
    for (k, row) in rows.iter().enumerate() {
        assert!((r.channels[0][k].unwrap() - row.gyro_x_radps).abs() < 1e-6);
        assert!((r.channels[5][k].unwrap() - row.acc_z_mps2).abs() < 1e-6);
    }
    // At rest before the trip the accelerometer reads about +9.81 on z (docs/scenario.md).
    assert!((r.channels[5][0].unwrap() - 9.81).abs() < 2.0);
}

fn corrupt(dir: &Path, f: impl Fn(&str) -> String) {
    let p = dir.join("a.csv");
    let text = std::fs::read_to_string(&p).unwrap();
    std::fs::write(&p, f(&text)).unwrap();
}

fn lines_map(text: &str, f: impl Fn(usize, &str) -> Option<String>) -> String {
    text.lines().enumerate().filter_map(|(i, l)| f(i + 1, l)).collect::<Vec<_>>().join("\n") + "\n"
}

#[test]
fn usable_defects_are_reported_with_file_and_row_and_masked() {
    let tmp = tempfile::tempdir().unwrap();
    make(tmp.path(), true);
    // Row 5 (file line 5): gyro_x NaN; row 9 repeats row 8's time; an extra column.
    corrupt(tmp.path(), |t| {
        lines_map(t, |n, l| {
            let mut cells: Vec<String> = l.split(',').map(String::from).collect();
            if n == 1 {
                cells.push("temperature_c".into());
            } else {
                cells.push("21.0".into());
            }
            if n == 5 {
                cells[1] = "NaN".into();
            }
            if n == 9 {
                let prev: Vec<String> = t.lines().nth(7).unwrap().split(',').map(String::from).collect();
                cells[0] = prev[0].clone();
            }
            Some(cells.join(","))
        })
    });
    let s = Series::load(tmp.path()).unwrap();
    let text: Vec<String> = s.defects.iter().map(|d| d.to_string()).collect();
    println!("{text:#?}");
    assert!(s.defects.iter().any(|d| matches!(d, Defect::NotANumber { row: 5, column, .. } if column == "gyro_x_radps")));
    assert!(s.defects.iter().any(|d| matches!(d, Defect::RepeatedTime { row: 9, .. })));
    assert!(s.defects.iter().any(|d| matches!(d, Defect::ExtraColumn { column, .. } if column == "temperature_c")));
    assert!(text.iter().any(|t| t.contains("a.csv: row 5: `gyro_x_radps` is not a finite number")));
    assert!(text.iter().any(|t| t.contains("a.csv: row 9: time stamp") && t.contains("repeats")));
    let r = &s.runs[0];
    assert_eq!(r.t_s.len(), 199, "the repeated row is masked, no other dropped");
    assert_eq!(r.masked_rows, vec![9]);
    assert!(r.channels[0][3].is_none() && r.channels[1][3].is_some(), "only the NaN sample is masked");
}

#[test]
fn unusable_defects_refuse_the_series_with_a_clear_message() {
    type Corruption = Box<dyn Fn(&Path)>;
    let cases: Vec<(&str, Corruption, &str)> = vec![
        (
            "decreasing time",
            Box::new(|d: &Path| {
                corrupt(d, |t| {
                    lines_map(
                        t,
                        |n, l| if n == 7 { Some(l.replacen("0.00", "0.000", 1).replacen("0.0006", "0.0001", 1)) } else { Some(l.into()) },
                    )
                })
            }),
            "row 7: time goes backwards",
        ),
        (
            "missing column",
            Box::new(|d: &Path| corrupt(d, |t| t.replace("acc_y_mps2", "acc_q_mps2"))),
            "missing required column(s): acc_y_mps2",
        ),
        ("empty run", Box::new(|d: &Path| corrupt(d, |t| t.lines().next().unwrap().to_string() + "\n")), "a.csv: the run has no samples"),
        ("missing run file", Box::new(|d: &Path| std::fs::remove_file(d.join("b.csv")).unwrap()), "run `b`: its file does not exist"),
        (
            "bad time stamp",
            Box::new(|d: &Path| corrupt(d, |t| lines_map(t, |n, l| if n == 4 { Some(format!("x{l}")) } else { Some(l.into()) }))),
            "row 4: time stamp",
        ),
        (
            "bad toml",
            Box::new(|d: &Path| std::fs::write(d.join("series.toml"), "name = \"x\"\nsample_rate_hz = \"fast\"\n").unwrap()),
            "series.toml",
        ),
    ];
    for (what, make_bad, needle) in cases {
        let tmp = tempfile::tempdir().unwrap();
        make(tmp.path(), false);
        make_bad(tmp.path());
        let e: SeriesError = Series::load(tmp.path()).expect_err(what);
        let msg = e.to_string();
        assert!(msg.contains(needle), "{what}: {msg}");
    }
}

#[test]
fn the_shipped_example_series_read_clean_and_are_labelled_synthetic() {
    let dir = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/studies/measured"));
    let mut n = 0;
    for e in std::fs::read_dir(dir).unwrap() {
        let d = e.unwrap().path();
        if !d.join("series.toml").is_file() {
            continue;
        }
        let s = Series::load(&d).unwrap();
        assert!(s.defects.is_empty(), "{}: {:?}", d.display(), s.defects);
        let head = std::fs::read_to_string(d.join("series.toml")).unwrap();
        assert!(head.starts_with("# SYNTHETIC") && head.contains("rollmap synth-series"), "{} is not labelled", d.display());
        n += 1;
    }
    assert!(n >= 1);
}
