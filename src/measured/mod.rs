//! Measured test series (docs/measured-data.md): the reader, and a
//! writer for simulated series (`rollmap synth-series`).

pub mod series;
pub mod synth;
