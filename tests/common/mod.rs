//! Shared helpers of the integration tests.
#![allow(dead_code)]

use rollmap::io::{soil::default_soil, SoilFile, VehicleFile};
use rollmap::physics::params::VehicleParams;
use rollmap::physics::soil::SoilParams;

pub fn suv() -> VehicleFile {
    VehicleFile::load("scaled-suv").expect("scaled-suv loads")
}

/// The scaled SUV with another tire than the calibration assumes (vertical
/// stiffness +10 %, damping +25 %, friction +3 %): a generator whose model
/// error the calibration must carry.
pub fn suv_with_another_tire() -> VehicleFile {
    let mut v = suv();
    v.tire.vertical_stiffness_at_nom_npm = 11000.0;
    v.tire.vertical_stiffness_at_2nom_npm = 11500.0;
    v.tire.vertical_damping_nspm = 25.0;
    v.tire.lateral.fm_n = [36.0, 62.0];
    v.tire.lateral.fs_n = [35.0, 61.0];
    v
}

/// The scaled SUV on a stiffer tire with less grip (vertical stiffness
/// 13000 / 14000 N/m, damping 30 N s/m, lateral df0 [900, 1200] N, fm
/// [32, 58] N, fs [31, 57] N): a model error outside the effects library.
pub fn suv_with_a_stiffer_tire() -> VehicleFile {
    let mut v = suv();
    v.tire.vertical_stiffness_at_nom_npm = 13000.0;
    v.tire.vertical_stiffness_at_2nom_npm = 14000.0;
    v.tire.vertical_damping_nspm = 30.0;
    v.tire.lateral.df0_n = [900.0, 1200.0];
    v.tire.lateral.fm_n = [32.0, 58.0];
    v.tire.lateral.fs_n = [31.0, 57.0];
    v
}

pub fn params<T: rollmap::physics::real::Real>(v: &VehicleFile) -> VehicleParams<T> {
    VehicleParams::from_file(v)
}

/// How far an f32 soil trip's roll rate may stray from f64 (src/analysis/crosscheck.rs).
pub const F32_GYRO_BOUND_RADPS: f64 = rollmap::analysis::crosscheck::F32_GYRO_BOUND_RADPS;

pub fn sandbed() -> SoilFile {
    default_soil().expect("default soil loads")
}

pub fn soil<T: rollmap::physics::real::Real>(s: &SoilFile) -> SoilParams<T> {
    SoilParams::from_file(s)
}

/// The GPU backend for the tests that compare it with the CPU reference.
/// Without an adapter the test fails, unless `ROLLMAP_NO_GPU=1` is set: then
/// it is skipped and says so (a GPU check must never pass by running the CPU
/// against itself, nor pass silently where the adapter is merely missing).
pub fn gpu() -> Option<rollmap::engine::Backend> {
    use rollmap::engine::gpu::GpuEngine;
    let skip = std::env::var("ROLLMAP_NO_GPU").is_ok_and(|v| v == "1");
    if skip {
        println!("SKIPPED: ROLLMAP_NO_GPU=1 set, the GPU part of this test does not run");
        return None;
    }
    match GpuEngine::new() {
        Ok(g) => {
            println!("adapter: {}", g.adapter_label());
            Some(rollmap::engine::Backend::Gpu(Box::new(g)))
        }
        Err(e) => panic!(
            "no GPU adapter ({e}): bash scripts/setup-system.sh installs the software one (lavapipe), \
             or set ROLLMAP_NO_GPU=1 to skip the GPU parts of the tests"
        ),
    }
}

/// A synthetic series spec of the scaled SUV on `soil` with the noise and
/// biases of real sensors (gyro 0.02 rad/s, accelerometer 0.15 m/s^2, video
/// roll 0.5 deg; biases up to 0.01 rad/s and 0.1 m/s^2), 1 kHz, 1.5 s;
/// runs as (id, sled speed [m/s], yaw [deg]).
pub fn synth_spec(name: &str, soil: SoilFile, runs: Vec<(String, f64, f64)>, seed: u64) -> rollmap::measured::synth::SynthSpec {
    rollmap::measured::synth::SynthSpec {
        name: name.into(),
        vehicle: suv(),
        vehicle_ref: "scaled-suv".into(),
        soil,
        runs,
        sample_rate_hz: 1000.0,
        t_end_s: 1.5,
        sensor_position_m: [0.0, 0.0, 0.05],
        noise_gyro_radps: 0.02,
        noise_acc_mps2: 0.15,
        noise_roll_deg: 0.5,
        bias_gyro_radps: 0.01,
        bias_acc_mps2: 0.1,
        seed,
        comment: "test".into(),
        realism: Default::default(),
    }
}
