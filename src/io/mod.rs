//! Files: vehicle and soil descriptions (parsed, validated, turned into model
//! parameters), atomic outputs, PNG plots.

pub mod error;
pub mod output;
pub mod params;
pub mod plot;
pub mod soil;
pub mod toml_source;
pub mod trace;
pub mod vehicle;

pub use error::DataError;
pub use soil::SoilFile;
pub use vehicle::VehicleFile;
