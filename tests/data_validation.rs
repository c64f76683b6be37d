//! Bad vehicle and soil files are refused with a message naming file and field.

mod common;
use rollmap::io::{DataError, SoilFile, VehicleFile};
use std::path::Path;

fn vehicle_text() -> String {
    std::fs::read_to_string(rollmap::io::vehicle::vehicles_dir().join("scaled-suv.toml")).unwrap()
}

fn load_modified(find: &str, replace: &str) -> Result<VehicleFile, DataError> {
    let text = vehicle_text();
    assert!(text.contains(find), "test fixture: `{find}` not in scaled-suv.toml");
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("bad.toml");
    std::fs::write(&file, text.replacen(find, replace, 1)).unwrap();
    VehicleFile::load(file.to_str().unwrap())
}

#[test]
fn the_shipped_vehicle_loads_by_name() {
    let v = common::suv();
    assert_eq!(v.name, "scaled-suv");
    assert_eq!(v.tire.lateral.fm_n, [35.0, 60.0]);
}

#[test]
fn negative_stiffness_names_the_field_and_file() {
    let e = load_modified("spring_npm = 1200.0", "spring_npm = -1200.0").unwrap_err().to_string();
    assert!(e.contains("bad.toml") && e.contains("suspension.spring_npm") && e.contains("> 0"), "{e}");
}

#[test]
fn zero_track_is_refused() {
    let e = load_modified("track_m = 0.321", "track_m = 0.0").unwrap_err().to_string();
    assert!(e.contains("geometry.track_m"), "{e}");
}

#[test]
fn inconsistent_tire_data_is_refused() {
    let e = load_modified("fs_n = [34.0, 59.0]", "fs_n = [40.0, 59.0]").unwrap_err().to_string();
    assert!(e.contains("tire.lateral.fs_n[0]") && e.contains("maximum force"), "{e}");
}

#[test]
fn unknown_and_missing_fields_are_parse_errors_with_a_line() {
    let e = load_modified("mass_kg = 16.0", "mass_kgg = 16.0").unwrap_err().to_string();
    assert!(e.contains("bad.toml") && e.contains("mass_kgg") && e.contains("line"), "{e}");
    let e = load_modified("cog_height_m = 0.136", "cog_height_m = \"high\"").unwrap_err().to_string();
    assert!(e.contains("cog_height_m") && e.contains("line"), "{e}");
}

#[test]
fn unknown_vehicle_name_lists_the_known_ones() {
    let e = VehicleFile::load("no-such-car").unwrap_err().to_string();
    assert!(e.contains("no-such-car") && e.contains("scaled-suv"), "{e}");
}

#[test]
fn soil_specs_are_validated() {
    let base = common::sandbed();
    let s = SoilFile::parse_spec("c_s=8000,mu_sn=0.02", &base).unwrap();
    assert_eq!((s.c_s_npm, s.d_s_nspm, s.mu_sn), (8000.0, base.d_s_nspm, 0.02));
    for (spec, needle) in [
        ("c_s=-1", "c_s_npm"),
        ("d_s=0", "d_s_nspm"),
        ("mu_sn=-0.1", "mu_sn"),
        ("c_s=abc", "not a number"),
        ("stiff=3", "unknown key"),
        ("sand", "neither"),
    ] {
        let e = SoilFile::parse_spec(spec, &base).unwrap_err().to_string();
        assert!(e.contains(spec) && e.contains(needle), "{spec}: {e}");
    }
    assert!(SoilFile::parse_spec("rigid", &base).unwrap().rigid);
}

#[test]
fn bad_soil_file_names_the_field() {
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("soil.toml");
    std::fs::write(&f, "c_s_npm = 4000.0\nd_s_nspm = -5.0\nmu_sn = 0.01\n").unwrap();
    let e = SoilFile::load_file(&f).unwrap_err().to_string();
    assert!(e.contains("soil.toml") && e.contains("d_s_nspm"), "{e}");
    let e = SoilFile::load_file(Path::new("/nonexistent/soil.toml")).unwrap_err().to_string();
    assert!(e.contains("/nonexistent/soil.toml") && e.contains("cannot read"), "{e}");
}

/// A shipped detector file with one change, loaded from a temporary copy beside the shipped map.
fn detector_modified(name: &str, find: &str, replace: &str) -> String {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("studies/detectors");
    let text = std::fs::read_to_string(dir.join(name)).unwrap();
    assert!(text.contains(find), "test fixture: `{find}` not in {name}");
    let tmp = tempfile::Builder::new().prefix(".bad-").suffix(".toml").tempfile_in(&dir).unwrap();
    std::fs::write(tmp.path(), text.replacen(find, replace, 1)).unwrap();
    rollmap::sensing::detector::Detector::load(tmp.path()).unwrap_err().to_string()
}

#[test]
fn bad_detector_files_name_the_file_and_field() {
    for f in ["phase-plane.toml", "energy.toml", "map-precrash.toml", "time-to-rollover.toml", "combined.toml"] {
        let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("studies/detectors").join(f);
        rollmap::sensing::detector::Detector::load(&p).unwrap_or_else(|e| panic!("{f}: {e}"));
    }
    let e = detector_modified("phase-plane.toml", "parameter = \"scale\"", "parameter = \"p0_radps\"");
    assert!(e.contains(".bad-") && e.contains("sweep.parameter") && e.contains("`scale`"), "{e}");
    let e = detector_modified("energy.toml", "k = 1.0", "k = -1.0");
    assert!(e.contains("field `k`") && e.contains(">= 0"), "{e}");
    let e = detector_modified("map-precrash.toml", "mu_sn = 0.0150", "mu_sn = 0.05");
    assert!(e.contains("field `map`") && e.contains("no rows of model full at soil class") && e.contains("0.05"), "{e}");
    let e = detector_modified("time-to-rollover.toml", "horizon_s = 0.2\n", "");
    assert!(e.contains("horizon_s") && e.contains("required"), "{e}");
    let e = detector_modified("combined.toml", "map_speed_max_mps = 14.0\n", "");
    assert!(e.contains("map_speed_max_mps") && e.contains("required"), "{e}");
    let e = detector_modified("combined.toml", "soil_line = \"phase-plane\"\n", "soil_p0_radps = 4.7\n");
    assert!(e.contains("field `soil_p0_radps`") && e.contains("both soil_p0_radps and soil_phi0_deg"), "{e}");
    let e = detector_modified(
        "combined.toml",
        "soil_line = \"phase-plane\"\n",
        "soil_line = \"phase-plane\"\nsoil_p0_radps = 4.7\nsoil_phi0_deg = 85.0\n",
    );
    assert!(e.contains("field `soil_line`") && e.contains("not both"), "{e}");
    let e = detector_modified("combined.toml", "fallback = \"phase-plane\"\n", "");
    assert!(e.contains("field `p0_radps`") && e.contains("without `fallback`"), "{e}");
    let e = detector_modified("combined.toml", "confirm_radps = 0.2", "confirm_radps = 0.0");
    assert!(e.contains("field `confirm_radps`"), "{e}");
    let e = detector_modified("combined.toml", "map = \"../maps/soil-classes-yaw.csv\"", "map = \"../maps/none.csv\"");
    assert!(e.contains("field `map`") && e.contains("none.csv"), "{e}");
}

#[test]
fn a_sensing_study_whose_fallback_is_not_its_phase_plane_is_refused() {
    let studies = Path::new(env!("CARGO_MANIFEST_DIR")).join("studies");
    let text = std::fs::read_to_string(studies.join("sensing-paper.toml")).unwrap();
    let find = "\"detectors/phase-plane.toml\", ";
    assert!(text.contains(find));
    let tmp = tempfile::Builder::new().prefix(".bad-").suffix(".toml").tempfile_in(&studies).unwrap();
    std::fs::write(tmp.path(), text.replacen(find, "", 1)).unwrap();
    let e = rollmap::sensing::spec::SensingStudy::load(tmp.path()).unwrap_err().to_string();
    assert!(e.contains(".bad-") && e.contains("detectors") && e.contains("falls back on `phase-plane`"), "{e}");
}

#[test]
fn a_chassis_outline_over_the_roll_plane_limit_is_refused() {
    // The shipped body has 6 distinct (y, z); narrowing the rear roof edges
    // makes 8 (the limit), a narrower rear belt line 9.
    let roof = "[-0.35,  0.16,  0.224], [-0.35, -0.16,  0.224]";
    let at_limit = load_modified(roof, "[-0.35,  0.15,  0.224], [-0.35, -0.15,  0.224]");
    assert!(at_limit.is_ok(), "{:?}", at_limit.err());
    let text = vehicle_text().replacen(roof, "[-0.35,  0.15,  0.224], [-0.35, -0.15,  0.224]", 1);
    let belt = "[-0.40,  0.20,  0.09]";
    assert!(text.contains(belt));
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("wide.toml");
    std::fs::write(&file, text.replacen(belt, "[-0.40,  0.19,  0.09]", 1)).unwrap();
    let e = VehicleFile::load(file.to_str().unwrap()).unwrap_err().to_string();
    assert!(
        e.contains("wide.toml") && e.contains("chassis_contact.points_m") && e.contains("9 distinct (y, z)") && e.contains("at most 8"),
        "{e}"
    );
}
