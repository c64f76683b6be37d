//! Rollover sensing (docs/sensing.md): detectors as data, evaluated online
//! in the sensing kernel over an ensemble of soil trips and misuse maneuvers;
//! labels, deadlines, rates, ROC, tuned settings; detectors on measured series.

pub mod bench;
pub mod binomial;
pub mod detector;
pub mod ensemble;
pub mod evaluate;
pub mod map_lookup;
pub mod observer;
pub mod outputs;
pub mod plots;
pub mod run;
pub mod series;
pub mod spec;
