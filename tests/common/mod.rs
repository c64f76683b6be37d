//! Shared helpers of the integration tests.
#![allow(dead_code)]

use rollmap::data::{soil::default_soil, SoilFile, VehicleFile};
use rollmap::physics::params::VehicleParams;
use rollmap::physics::soil::SoilParams;

pub fn suv() -> VehicleFile {
    VehicleFile::load("scaled-suv").expect("scaled-suv loads")
}

pub fn params<T: rollmap::real::Real>(v: &VehicleFile) -> VehicleParams<T> {
    VehicleParams::from_file(v)
}

pub fn sandbed() -> SoilFile {
    default_soil().expect("default soil loads")
}

pub fn soil<T: rollmap::real::Real>(s: &SoilFile) -> SoilParams<T> {
    SoilParams::from_file(s)
}
