//! Errors of the data layer: each names the file and the field (or row) at fault.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum DataError {
    #[error("{file}: cannot read: {source}")]
    Io { file: PathBuf, source: std::io::Error },
    #[error("{file}: {message}")]
    Parse { file: PathBuf, message: String },
    #[error("{file}: field `{field}`: {problem}")]
    Field { file: PathBuf, field: String, problem: String },
    #[error("unknown vehicle `{name}`: not a known vehicle name ({known}) and no such file")]
    UnknownVehicle { name: String, known: String },
    #[error("soil option `{spec}`: {problem}")]
    SoilSpec { spec: String, problem: String },
}

/// Collects field checks of one file and turns the first failure into a [`DataError`].
pub struct Checker<'a> {
    pub file: &'a std::path::Path,
}

impl Checker<'_> {
    fn fail(&self, field: &str, problem: String) -> DataError {
        DataError::Field { file: self.file.to_path_buf(), field: field.to_string(), problem }
    }
    pub fn finite(&self, field: &str, v: f64) -> Result<(), DataError> {
        if v.is_finite() {
            Ok(())
        } else {
            Err(self.fail(field, format!("must be a finite number, got {v}")))
        }
    }
    pub fn positive(&self, field: &str, v: f64) -> Result<(), DataError> {
        self.finite(field, v)?;
        if v > 0.0 {
            Ok(())
        } else {
            Err(self.fail(field, format!("must be > 0, got {v}")))
        }
    }
    pub fn non_negative(&self, field: &str, v: f64) -> Result<(), DataError> {
        self.finite(field, v)?;
        if v >= 0.0 {
            Ok(())
        } else {
            Err(self.fail(field, format!("must be >= 0, got {v}")))
        }
    }
    pub fn range(&self, field: &str, v: f64, lo: f64, hi: f64) -> Result<(), DataError> {
        self.finite(field, v)?;
        if (lo..=hi).contains(&v) {
            Ok(())
        } else {
            Err(self.fail(field, format!("must lie in [{lo}, {hi}], got {v}")))
        }
    }
    pub fn rule(&self, field: &str, ok: bool, problem: impl Into<String>) -> Result<(), DataError> {
        if ok {
            Ok(())
        } else {
            Err(self.fail(field, problem.into()))
        }
    }
}

/// Reads and parses a TOML file into `T`, with the parser's line/column in the error.
pub fn read_toml<T: serde::de::DeserializeOwned>(file: &std::path::Path) -> Result<T, DataError> {
    let text = std::fs::read_to_string(file).map_err(|source| DataError::Io { file: file.to_path_buf(), source })?;
    toml::from_str(&text).map_err(|e| DataError::Parse { file: file.to_path_buf(), message: e.to_string() })
}
