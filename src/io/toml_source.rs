//! What every study-like file shares on loading (a map study, a sensing
//! study): the TOML read and parsed, errors that name the file, the line and
//! the field, and the vehicle resolved relative to the file's folder.

use super::{DataError, VehicleFile};
use serde::de::DeserializeOwned;
use std::path::{Path, PathBuf};

/// A TOML file's path and text, kept for its error messages.
pub struct TomlSource {
    pub file: PathBuf,
    pub text: String,
}

impl TomlSource {
    /// Reads and parses `file`.
    pub fn read<T: DeserializeOwned>(file: &Path) -> Result<(Self, T), DataError> {
        let text = std::fs::read_to_string(file).map_err(|source| DataError::Io { file: file.to_path_buf(), source })?;
        let spec: T = toml::from_str(&text).map_err(|e| DataError::Parse { file: file.to_path_buf(), message: e.to_string() })?;
        Ok((TomlSource { file: file.to_path_buf(), text }, spec))
    }

    /// The error of `field` (a dotted key): file, line where the key is set, field, problem.
    pub fn fail(&self, field: &str, problem: String) -> DataError {
        let at = line_of(&self.text, field).map(|l| format!("line {l}, ")).unwrap_or_default();
        DataError::Field { file: self.file.clone(), field: format!("{at}{field}"), problem }
    }

    /// The folder relative paths in the file are taken from.
    pub fn folder(&self) -> &Path {
        self.file.parent().unwrap_or(Path::new("."))
    }

    /// A reference to a vehicle as the loaders take it: a file relative to
    /// this file's folder where there is one, else the name of a known vehicle.
    pub fn vehicle_ref(&self, name: &str) -> String {
        let p = self.folder().join(name);
        if p.is_file() {
            p.to_string_lossy().into_owned()
        } else {
            name.to_string()
        }
    }

    /// Loads the vehicle the file's `vehicle` field names.
    pub fn vehicle(&self, name: &str) -> Result<VehicleFile, DataError> {
        VehicleFile::load(&self.vehicle_ref(name)).map_err(|e| self.fail("vehicle", e.to_string()))
    }
}

/// Line (1-based) of the first `key =` in a TOML text (the last part of a dotted key).
pub fn line_of(text: &str, key: &str) -> Option<usize> {
    let leaf = key.rsplit('.').next().unwrap_or(key);
    text.lines()
        .position(|l| {
            let t = l.trim_start();
            t.starts_with(leaf) && t[leaf.len()..].trim_start().starts_with('=')
        })
        .map(|i| i + 1)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_field_error_names_file_line_and_field() {
        let s = TomlSource { file: "x.toml".into(), text: "name = \"a\"\n\n[search]\nspeed_min_mps = -1\n".into() };
        let e = s.fail("search.speed_min_mps", "must be > 0".into()).to_string();
        assert_eq!(e, "x.toml: field `line 4, search.speed_min_mps`: must be > 0");
    }
}
