//! Data files: vehicle and soil descriptions, parsed and validated.

pub mod error;
pub mod soil;
pub mod vehicle;

pub use error::DataError;
pub use soil::SoilFile;
pub use vehicle::VehicleFile;
