//! The command line, as a user calls it: the issue's acceptance commands,
//! outputs, help texts, bad input, and the README's example commands.

use std::process::{Command, Output};

fn rollmap(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_rollmap")).args(args).output().expect("rollmap runs")
}

fn json(args: &[&str]) -> serde_json::Value {
    let o = rollmap(args);
    assert!(o.status.success(), "{args:?}: {}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).unwrap_or_else(|e| panic!("{args:?}: not JSON ({e}): {}", String::from_utf8_lossy(&o.stdout)))
}

#[test]
fn run_json_reports_the_paper_outcomes() {
    let j = json(&["run", "--model", "full", "--speed-kmh", "24", "--yaw-deg", "0", "--json"]);
    assert_eq!(j["rolled_over"], true);
    assert_eq!(j["model"], "full");
    for key in ["phi_max_deg", "t_phi_max_s", "t_rollover_s", "peak_roll_rate_radps"] {
        assert!(j[key].is_number(), "{key}: {}", j[key]);
    }
    assert_eq!(j["diverged"], false);
    let j = json(&["run", "--model", "full", "--speed-kmh", "20", "--yaw-deg", "0", "--json"]);
    assert_eq!(j["rolled_over"], false);
    assert!(j["t_rollover_s"].is_null());
    // --speed-mps is the same speed.
    let a = json(&["run", "--speed-mps", "5", "--json"]);
    let b = json(&["run", "--speed-kmh", "18", "--json"]);
    assert_eq!(a["phi_max_deg"], b["phi_max_deg"]);
}

#[test]
fn run_out_writes_trace_csv_and_png() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path().to_str().unwrap();
    let o = rollmap(&["run", "--model", "simplified", "--speed-kmh", "24", "--out", d]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let csv = std::fs::read_to_string(dir.path().join("trace.csv")).unwrap();
    let header = csv.lines().next().unwrap();
    for col in ["t_s", "roll_deg", "gyro_x_radps", "acc_y_mps2", "acc_z_mps2"] {
        assert!(header.split(',').any(|c| c == col), "missing {col} in {header}");
    }
    assert!(csv.lines().count() > 100);
    let png = std::fs::read(dir.path().join("roll.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    // Nothing half-written left behind.
    let leftovers: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().contains(".tmp"))
        .collect();
    assert!(leftovers.is_empty());
}

#[test]
fn tire_writes_the_characteristic_csv_and_png() {
    let o = rollmap(&["tire", "--csv", "--load-n", "40,80"]);
    assert!(o.status.success());
    let text = String::from_utf8(o.stdout).unwrap();
    let header = text.lines().next().unwrap();
    for col in ["fz_n", "sx", "sy", "fx_n", "fy_n"] {
        assert!(header.split(',').any(|c| c == col), "missing {col} in {header}");
    }
    // The pure lateral curve at 40 N reaches the Table 2 maximum of 35 N.
    let fy_max = text
        .lines()
        .skip(1)
        .filter(|l| l.starts_with("pure_y,40.0,"))
        .map(|l| l.rsplit(',').next().unwrap().parse::<f64>().unwrap())
        .fold(0.0, f64::max);
    assert!((fy_max - 35.0).abs() < 0.05, "max F_y at 40 N: {fy_max}");
    let dir = tempfile::tempdir().unwrap();
    let o = rollmap(&["tire", "--out", dir.path().to_str().unwrap()]);
    assert!(o.status.success());
    assert!(dir.path().join("tire.png").is_file() && dir.path().join("tire.csv").is_file());
}

#[test]
fn help_explains_every_subcommand_with_units() {
    let o = rollmap(&["--help"]);
    let top = String::from_utf8(o.stdout).unwrap();
    for sub in ["run", "critical", "tire"] {
        assert!(top.contains(sub), "{sub} missing from --help");
        let o = rollmap(&[sub, "--help"]);
        assert!(o.status.success());
        let text = String::from_utf8(o.stdout).unwrap();
        assert!(text.contains("[N]") || text.contains("[m/s]") || text.contains("[deg]"), "{sub} --help names no units");
    }
}

fn fails_with(args: &[&str], needle: &str) {
    let o = rollmap(args);
    assert!(!o.status.success(), "{args:?} succeeded");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains(needle), "{args:?}: stderr lacks `{needle}`: {err}");
}

#[test]
fn bad_cli_values_give_a_clear_error_and_non_zero_exit() {
    fails_with(&["run", "--speed-kmh", "-5"], "sled speed");
    fails_with(&["run", "--speed-kmh", "24", "--dt-s", "0"], "--dt-s");
    fails_with(&["run", "--speed-kmh", "24", "--yaw-deg", "400"], "--yaw-deg");
    fails_with(&["run", "--speed-kmh", "24", "--soil", "c_s=-3"], "c_s_npm");
    fails_with(&["run", "--speed-kmh", "24", "--vehicle", "no-such-car"], "no-such-car");
    fails_with(&["run", "--speed-kmh", "24", "--speed-mps", "3"], "cannot be used with");
    fails_with(&["run"], "--speed-kmh");
    fails_with(&["tire", "--load-n", "0"], "--load-n");
    fails_with(&["critical", "--from-mps", "5", "--to-mps", "2"], "--from-mps");
    fails_with(&["bench", "--sensing", "studies/sensing-paper.toml", "--trips", "0"], "--trips");
}

#[test]
fn bad_vehicle_file_on_the_command_line_names_file_and_field() {
    let text = std::fs::read_to_string(rollmap::io::vehicle::vehicles_dir().join("scaled-suv.toml")).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("broken-car.toml");
    std::fs::write(&f, text.replace("unloaded_radius_m = 0.07", "unloaded_radius_m = -0.07")).unwrap();
    fails_with(&["run", "--speed-kmh", "24", "--vehicle", f.to_str().unwrap()], "broken-car.toml: field `tire.unloaded_radius_m`");
}

/// Every `rollmap ...` line in README.md's shell blocks runs, exits 0 and
/// does what its comment says: `# expect: TEXT` (in stdout or stderr) and
/// `# writes: a,b` (files in its `--out` folder), `;` between the two. A
/// command without either is refused: an example must be checked for its
/// output, not only its exit code.
#[test]
fn readme_example_commands_run_and_print_what_they_say() {
    let readme = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/README.md")).unwrap();
    let mut in_block = false;
    let tmp = tempfile::tempdir().unwrap();
    // (the command as written, its arguments, what its comment checks)
    let mut cmds: Vec<(String, Vec<String>, String)> = vec![];
    for line in readme.lines() {
        if line.starts_with("```") {
            in_block = line.starts_with("```sh");
            continue;
        }
        let Some(rest) = line.trim().strip_prefix("rollmap ") else { continue };
        if !in_block {
            continue;
        }
        let (cmd, checks) = rest.split_once('#').unwrap_or_else(|| panic!("README: `rollmap {rest}` says nothing it prints or writes"));
        let cmd = cmd.trim().replace("out/", &format!("{}/", tmp.path().display()));
        let args = cmd.split_whitespace().map(str::to_string).collect();
        cmds.push((cmd, args, checks.to_string()));
    }
    assert!(cmds.len() >= 10, "found only {} README example commands", cmds.len());
    // Chains of commands: one that reads what an earlier one wrote (names a
    // path under its --out, other than its own --out) runs after it in the
    // same chain, in the README's order; the chains run two at a time (the
    // sequence took 43 s, most of it single-threaded start-up and I/O).
    let out_of = |args: &[String]| args.iter().position(|a| a == "--out").map(|i| args[i + 1].clone());
    let mut chain: Vec<usize> = (0..cmds.len()).collect();
    for i in 0..cmds.len() {
        let own = out_of(&cmds[i].1);
        for j in 0..i {
            let Some(dir) = out_of(&cmds[j].1) else { continue };
            let reads = cmds[i].1.iter().any(|a| Some(a) != own.as_ref() && (a == &dir || a.starts_with(&format!("{dir}/"))));
            if reads {
                // The two chains merge under the earlier one's first command.
                let (a, b) = (chain[i].min(chain[j]), chain[i].max(chain[j]));
                chain.iter_mut().filter(|c| **c == b).for_each(|c| *c = a);
            }
        }
    }
    let mut chains: Vec<Vec<usize>> = vec![];
    for i in 0..cmds.len() {
        if chain[i] == i {
            chains.push((i..cmds.len()).filter(|&k| chain[k] == i).collect());
        }
    }
    let next = std::sync::atomic::AtomicUsize::new(0);
    std::thread::scope(|s| {
        for _ in 0..2 {
            s.spawn(|| loop {
                let c = next.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
                let Some(chain) = chains.get(c) else { break };
                for &i in chain {
                    run_readme_command(&cmds[i].0, &cmds[i].1, &cmds[i].2);
                }
            });
        }
    });
}

/// Runs one README command and checks what its comment says it prints (`expect:`) or writes (`writes:`).
fn run_readme_command(cmd: &str, args: &[String], checks: &str) {
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let o = rollmap(&args);
    let text = format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    assert!(o.status.success(), "README: rollmap {cmd}: {text}");
    let mut checked = 0;
    for check in checks.split(';').map(str::trim) {
        if let Some(want) = check.strip_prefix("expect:") {
            assert!(text.contains(want.trim()), "README: rollmap {cmd}: output lacks `{}`:\n{text}", want.trim());
            checked += 1;
        } else if let Some(files) = check.strip_prefix("writes:") {
            let out = args.iter().position(|a| *a == "--out").map(|i| args[i + 1]).expect("writes: needs --out");
            for f in files.split(',').map(str::trim) {
                assert!(std::path::Path::new(out).join(f).is_file(), "README: rollmap {cmd}: did not write {f}");
            }
            checked += 1;
        }
    }
    assert!(checked > 0, "README: `rollmap {cmd}`: no expect: or writes: in its comment");
}

#[test]
fn crosscheck_and_bench_json_have_the_documented_keys() {
    let j = json(&["crosscheck", "--n", "40", "--json"]);
    for key in ["adapter", "n", "outcome_agreement", "near_threshold", "max_phi_max_err_deg"] {
        assert!(!j[key].is_null(), "crosscheck --json lacks {key}");
    }
    assert_eq!(j["n"], 40);
    let j = json(&["bench", "--sizes", "128", "--t-end-s", "0.02", "--json"]);
    assert!(j["adapter"].is_string());
    let results = j["results"].as_array().unwrap();
    assert_eq!(results.len(), 4, "two models x two backends");
    for r in results {
        for key in ["model", "backend", "n", "instance_steps_per_s"] {
            assert!(!r[key].is_null(), "bench result lacks {key}: {r}");
        }
        assert!(r["instance_steps_per_s"].as_f64().unwrap() > 0.0);
    }
    let o = rollmap(&["adapters"]);
    assert!(o.status.success() && String::from_utf8_lossy(&o.stdout).contains("chosen:"));
}
