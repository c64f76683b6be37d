//! The layers of docs/architecture.md: each top-level module of the library
//! uses only modules of lower layers, so there is no import cycle between
//! them. Read from the sources (every `crate::NAME` path of every file).

use std::collections::BTreeMap;
use std::path::Path;

/// Layer of each top-level module: a module may use only lower layers.
const LAYERS: [(&str, u32); 9] = [
    ("physics", 0),
    ("io", 1),
    ("simulation", 2),
    ("engine", 3),
    ("study", 4),
    ("measured", 4),
    ("analysis", 4),
    ("calibrate", 5),
    ("sensing", 5),
];

fn rust_files(dir: &Path, out: &mut Vec<std::path::PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

#[test]
fn top_level_modules_form_layers_without_cycles() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let layer: BTreeMap<&str, u32> = LAYERS.into_iter().collect();
    let mut seen = 0;
    for (module, &rank) in &layer {
        let dir = src.join(module);
        assert!(dir.is_dir(), "src/{module}/ is missing");
        let mut files = vec![];
        rust_files(&dir, &mut files);
        for f in files {
            let text = std::fs::read_to_string(&f).unwrap();
            for (i, _) in text.match_indices("crate::") {
                let dep: String = text[i + 7..].chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect();
                if dep == *module {
                    continue;
                }
                let &dep_rank = layer.get(dep.as_str()).unwrap_or_else(|| panic!("{}: `crate::{dep}` is no known module", f.display()));
                assert!(
                    dep_rank < rank,
                    "{} (layer {rank}) uses crate::{dep} (layer {dep_rank}): only lower layers may be used",
                    f.display()
                );
                seen += 1;
            }
        }
    }
    assert!(seen > 50, "the scan found only {seen} crate paths: it reads nothing");
    // Nothing loose beside the layers but lib.rs and main.rs (and the CLI's folder).
    for e in std::fs::read_dir(&src).unwrap() {
        let name = e.unwrap().file_name().into_string().unwrap();
        let stem = name.trim_end_matches(".rs");
        assert!(layer.contains_key(stem) || ["lib", "main", "cli"].contains(&stem), "src/{name} sits outside the layers");
    }
}

/// The functions of a WGSL twin, in its order, as they appear in the Rust file's order.
fn wgsl_functions_follow_the_rust_order(rust: &str, wgsl: &str) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let names = |text: &str, prefix: &str| -> Vec<String> {
        text.lines()
            .filter_map(|l| l.trim_start().strip_prefix(prefix))
            .map(|rest| rest.chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect())
            .collect()
    };
    let r = names(&std::fs::read_to_string(root.join(rust)).unwrap(), "pub fn ");
    let w = names(&std::fs::read_to_string(root.join(wgsl)).unwrap(), "fn ");
    let mut at = 0;
    for f in &w {
        // A method (`Driver::none`) is a prefixed free function in WGSL (`driver_none`).
        match r[at..].iter().position(|x| x == f || f.ends_with(&format!("_{x}"))) {
            Some(p) => at += p + 1,
            None => panic!("{wgsl}: fn {f} is not in {rust} after the functions before it (Rust order: {r:?})"),
        }
    }
}

#[test]
fn sensing_twins_have_the_same_functions_in_the_same_order() {
    wgsl_functions_follow_the_rust_order("src/physics/detectors.rs", "shaders/detectors.wgsl");
    wgsl_functions_follow_the_rust_order("src/physics/noise.rs", "shaders/noise.wgsl");
    wgsl_functions_follow_the_rust_order("src/physics/driver.rs", "shaders/driver.wgsl");
}
