//! Reader of a measured series: `series.toml` and one CSV per run, exactly in
//! the format of docs/measured-data.md. Every defect is reported with the file and
//! the row; none is dropped or repaired silently. Defects that leave a run
//! usable (a NaN in a sample, a repeated time stamp) are kept as findings and
//! the affected samples are masked; defects that do not (missing columns,
//! decreasing time, an empty run, a missing file) refuse the series.

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// series.toml. Keys the format does not name are accepted (another tool's
/// series may carry more) and reported as defects of kind `extra_key`.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
pub struct SeriesFile {
    pub name: String,
    /// A vehicle the project knows, or a path to a vehicle file (relative to the series folder).
    pub vehicle: String,
    pub sample_rate_hz: f64,
    pub sensor: SensorSpec,
    pub runs: Vec<RunEntry>,
}

#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
pub struct SensorSpec {
    pub position_m: [f64; 3],
}

#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
pub struct RunEntry {
    pub id: String,
    pub file: String,
    pub sled_speed_mps: f64,
    pub yaw_deg: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rolled_over: Option<bool>,
}

/// The required signal columns, in the order of [`Run::channels`].
pub const CHANNELS: [&str; 6] = ["gyro_x_radps", "gyro_y_radps", "gyro_z_radps", "acc_x_mps2", "acc_y_mps2", "acc_z_mps2"];

/// A defect of a run file, with its place.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Defect {
    /// A sample that is not a finite number; that channel's sample is masked.
    NotANumber { file: PathBuf, row: usize, column: String },
    /// A time stamp equal to the previous one; the row is masked.
    RepeatedTime { file: PathBuf, row: usize, t_s: f64 },
    /// A column the format does not know; ignored.
    ExtraColumn { file: PathBuf, column: String },
    /// A key of series.toml the format does not know; ignored.
    ExtraKey { file: PathBuf, key: String },
}

impl std::fmt::Display for Defect {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Defect::NotANumber { file, row, column } => {
                write!(f, "{}: row {row}: `{column}` is not a finite number (sample masked)", file.display())
            }
            Defect::RepeatedTime { file, row, t_s } => {
                write!(f, "{}: row {row}: time stamp t_s = {t_s} repeats the previous row (row masked)", file.display())
            }
            Defect::ExtraColumn { file, column } => write!(f, "{}: extra column `{column}` ignored", file.display()),
            Defect::ExtraKey { file, key } => write!(f, "{}: extra key `{key}` ignored", file.display()),
        }
    }
}

/// Why a series cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum SeriesError {
    #[error("{file}: cannot read: {source}")]
    Io { file: PathBuf, source: std::io::Error },
    #[error("{file}: {message}")]
    Toml { file: PathBuf, message: String },
    #[error("{file}: field `{field}`: {problem}")]
    Field { file: PathBuf, field: String, problem: String },
    #[error("{file}: run `{run}`: its file does not exist")]
    MissingRunFile { file: PathBuf, run: String },
    #[error("{file}: missing required column(s): {columns}")]
    MissingColumn { file: PathBuf, columns: String },
    #[error("{file}: row {row}: {problem}")]
    BadRow { file: PathBuf, row: usize, problem: String },
    #[error("{file}: row {row}: time goes backwards (t_s = {t_s} after {prev_s}): the samples are out of order")]
    DecreasingTime { file: PathBuf, row: usize, t_s: f64, prev_s: f64 },
    #[error("{file}: the run has no samples")]
    EmptyRun { file: PathBuf },
    #[error("{file}: run `{run}` listed twice")]
    DuplicateRun { file: PathBuf, run: String },
}

/// One run's samples. Masked samples are `None`.
#[derive(Clone, Debug)]
pub struct Run {
    pub entry: RunEntry,
    pub file: PathBuf,
    pub t_s: Vec<f64>,
    /// Gyro x, y, z [rad/s] and accelerometer x, y, z [m/s^2], per sample.
    pub channels: [Vec<Option<f64>>; 6],
    /// Roll angle from video tracking [deg], if the file has it.
    pub roll_deg: Option<Vec<Option<f64>>>,
    /// Rows masked whole (repeated time stamps).
    pub masked_rows: Vec<usize>,
}

#[derive(Clone, Debug)]
pub struct Series {
    pub dir: PathBuf,
    pub spec: SeriesFile,
    pub runs: Vec<Run>,
    /// Defects that leave the series usable, in file and row order.
    pub defects: Vec<Defect>,
}

impl Series {
    /// The series' vehicle as a reference the loaders take: a file relative
    /// to the series folder where there is one (canonical, so that it still
    /// names that file from elsewhere), else the name of a vehicle the
    /// project knows.
    pub fn vehicle_ref(&self) -> String {
        let p = self.dir.join(&self.spec.vehicle);
        if p.is_file() {
            p.canonicalize().unwrap_or(p).display().to_string()
        } else {
            self.spec.vehicle.clone()
        }
    }

    /// Loads the series' vehicle ([`Series::vehicle_ref`]).
    pub fn vehicle(&self) -> anyhow::Result<crate::io::VehicleFile> {
        use anyhow::Context;
        let r = self.vehicle_ref();
        crate::io::VehicleFile::load(&r).with_context(|| format!("{}: the series' vehicle `{}`", self.dir.join("series.toml").display(), r))
    }

    /// Reads and checks a series folder.
    pub fn load(dir: &Path) -> Result<Self, SeriesError> {
        let file = dir.join("series.toml");
        let text = std::fs::read_to_string(&file).map_err(|source| SeriesError::Io { file: file.clone(), source })?;
        let spec: SeriesFile = toml::from_str(&text).map_err(|e| SeriesError::Toml { file: file.clone(), message: e.to_string() })?;
        let field = |f: &str, p: String| SeriesError::Field { file: file.clone(), field: f.into(), problem: p };
        if !(spec.sample_rate_hz.is_finite() && spec.sample_rate_hz > 0.0) {
            return Err(field("sample_rate_hz", format!("must be > 0, got {}", spec.sample_rate_hz)));
        }
        if spec.sensor.position_m.iter().any(|x| !x.is_finite()) {
            return Err(field("sensor.position_m", "must be finite".into()));
        }
        if spec.runs.is_empty() {
            return Err(field("runs", "the series has no runs".into()));
        }
        let mut defects = vec![];
        if let Ok(toml::Value::Table(t)) = text.parse::<toml::Value>() {
            let known = ["name", "vehicle", "sample_rate_hz", "sensor", "runs"];
            for k in t.keys().filter(|k| !known.contains(&k.as_str())) {
                defects.push(Defect::ExtraKey { file: file.clone(), key: k.clone() });
            }
            if let Some(toml::Value::Array(runs)) = t.get("runs") {
                let known = ["id", "file", "sled_speed_mps", "yaw_deg", "rolled_over"];
                for (i, r) in runs.iter().enumerate() {
                    if let toml::Value::Table(r) = r {
                        for k in r.keys().filter(|k| !known.contains(&k.as_str())) {
                            defects.push(Defect::ExtraKey { file: file.clone(), key: format!("runs[{i}].{k}") });
                        }
                    }
                }
            }
        }
        let mut runs = vec![];
        for (k, r) in spec.runs.iter().enumerate() {
            if spec.runs[..k].iter().any(|o| o.id == r.id) {
                return Err(SeriesError::DuplicateRun { file: file.clone(), run: r.id.clone() });
            }
            if !(r.sled_speed_mps.is_finite() && r.sled_speed_mps >= 0.0 && r.sled_speed_mps <= 50.0) {
                return Err(field(&format!("runs[{k}].sled_speed_mps"), format!("must lie in [0, 50] m/s, got {}", r.sled_speed_mps)));
            }
            if !(r.yaw_deg.is_finite() && r.yaw_deg.abs() <= 180.0) {
                return Err(field(&format!("runs[{k}].yaw_deg"), format!("must lie in [-180, 180], got {}", r.yaw_deg)));
            }
            let path = dir.join(&r.file);
            if !path.is_file() {
                return Err(SeriesError::MissingRunFile { file: path, run: r.id.clone() });
            }
            runs.push(read_run(r, &path, &mut defects)?);
        }
        Ok(Series { dir: dir.to_path_buf(), spec, runs, defects })
    }
}

fn read_run(entry: &RunEntry, path: &Path, defects: &mut Vec<Defect>) -> Result<Run, SeriesError> {
    let mut rdr = csv::ReaderBuilder::new().trim(csv::Trim::All).from_path(path).map_err(|e| SeriesError::BadRow {
        file: path.to_path_buf(),
        row: 1,
        problem: e.to_string(),
    })?;
    let headers: Vec<String> = rdr
        .headers()
        .map_err(|e| SeriesError::BadRow { file: path.to_path_buf(), row: 1, problem: e.to_string() })?
        .iter()
        .map(String::from)
        .collect();
    let col = |name: &str| headers.iter().position(|h| h == name);
    let mut missing: Vec<&str> = vec![];
    let t_col = col("t_s");
    if t_col.is_none() {
        missing.push("t_s");
    }
    let ch_cols: Vec<Option<usize>> = CHANNELS.iter().map(|c| col(c)).collect();
    for (c, i) in CHANNELS.iter().zip(&ch_cols) {
        if i.is_none() {
            missing.push(c);
        }
    }
    if !missing.is_empty() {
        return Err(SeriesError::MissingColumn { file: path.to_path_buf(), columns: missing.join(", ") });
    }
    let roll_col = col("roll_deg");
    for h in &headers {
        if h != "t_s" && h != "roll_deg" && !CHANNELS.contains(&h.as_str()) {
            defects.push(Defect::ExtraColumn { file: path.to_path_buf(), column: h.clone() });
        }
    }
    let t_col = t_col.unwrap();
    let mut run = Run {
        entry: entry.clone(),
        file: path.to_path_buf(),
        t_s: vec![],
        channels: Default::default(),
        roll_deg: roll_col.map(|_| vec![]),
        masked_rows: vec![],
    };
    let mut prev: Option<f64> = None;
    for (k, rec) in rdr.records().enumerate() {
        let row = k + 2; // 1-based, after the header
        let rec = rec.map_err(|e| SeriesError::BadRow { file: path.to_path_buf(), row, problem: e.to_string() })?;
        let num = |i: usize| -> Option<f64> { rec.get(i).and_then(|s| s.parse::<f64>().ok()).filter(|v| v.is_finite()) };
        let t = num(t_col).ok_or_else(|| SeriesError::BadRow {
            file: path.to_path_buf(),
            row,
            problem: format!("time stamp `{}` is not a finite number", rec.get(t_col).unwrap_or("")),
        })?;
        if let Some(p) = prev {
            if t < p {
                return Err(SeriesError::DecreasingTime { file: path.to_path_buf(), row, t_s: t, prev_s: p });
            }
            if t == p {
                defects.push(Defect::RepeatedTime { file: path.to_path_buf(), row, t_s: t });
                run.masked_rows.push(row);
                continue;
            }
        }
        prev = Some(t);
        run.t_s.push(t);
        for (c, i) in ch_cols.iter().enumerate() {
            let v = num(i.unwrap());
            if v.is_none() {
                defects.push(Defect::NotANumber { file: path.to_path_buf(), row, column: CHANNELS[c].into() });
            }
            run.channels[c].push(v);
        }
        if let (Some(i), Some(r)) = (roll_col, run.roll_deg.as_mut()) {
            let v = num(i);
            if v.is_none() {
                defects.push(Defect::NotANumber { file: path.to_path_buf(), row, column: "roll_deg".into() });
            }
            r.push(v);
        }
    }
    if run.t_s.is_empty() {
        return Err(SeriesError::EmptyRun { file: path.to_path_buf() });
    }
    Ok(run)
}
