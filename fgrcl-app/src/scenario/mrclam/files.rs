//! The dataset's files: `RobotK_Odometry.dat` (t, v, ω), `RobotK_Measurement.dat` (t,
//! barcode, range, bearing), `RobotK_Groundtruth.dat` (t, x, y, θ), `Barcodes.dat` (subject,
//! barcode) and `Landmark_Groundtruth.dat` (subject, x, y, σx, σy). Lines starting with `#`
//! are comments; a malformed or implausible line is an error naming the file, the line and
//! the value.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use fg_core::text::{clip, strip_bom};

use crate::error::ConfigError;

/// One robot's streams, sorted by time.
#[derive(Clone, Debug, Default)]
pub struct RobotData {
    /// `(t, v, ω)`.
    pub odometry: Vec<(f64, f64, f64)>,
    /// `(t, barcode, range, bearing)`.
    pub measurements: Vec<(f64, u32, f64, f64)>,
    /// `(t, x, y, θ)`.
    pub groundtruth: Vec<(f64, f64, f64, f64)>,
}

#[derive(Clone, Debug)]
pub struct Landmark {
    pub subject: u32,
    pub x: f64,
    pub y: f64,
    pub sx: f64,
    pub sy: f64,
}

#[derive(Clone, Debug)]
pub struct MrclamData {
    pub dir: PathBuf,
    /// Robot subjects as read (1-5), in order.
    pub subjects: Vec<u32>,
    pub robots: Vec<RobotData>,
    /// Barcode → subject.
    pub barcodes: BTreeMap<u32, u32>,
    pub landmarks: Vec<Landmark>,
}

fn err(file: &Path, line: usize, message: String) -> ConfigError {
    ConfigError::Io {
        file: format!("{}:{line}", file.display()),
        message,
    }
}

/// An error naming `f` when it holds no rows of `what`.
fn no_rows(f: &Path, empty: bool, what: &str) -> Result<(), ConfigError> {
    match empty {
        true => Err(ConfigError::Io {
            file: f.display().to_string(),
            message: format!("no {what} rows"),
        }),
        false => Ok(()),
    }
}

/// The numeric columns of every data line of `text` (read from `file`), checked for count
/// and finiteness.
fn parse_table(
    text: &str,
    file: &Path,
    columns: usize,
) -> Result<Vec<(usize, Vec<f64>)>, ConfigError> {
    let mut rows = Vec::new();
    for (i, line) in strip_bom(text).lines().enumerate() {
        let t = line.trim();
        if t.is_empty() || t.starts_with('#') {
            continue;
        }
        let mut v = Vec::with_capacity(columns);
        for tok in t.split_whitespace() {
            match tok.parse::<f64>() {
                Ok(x) if x.is_finite() && v.len() < columns => v.push(x),
                Ok(x) if x.is_finite() => {
                    return Err(err(file, i + 1, format!("more than {columns} columns")))
                }
                _ => {
                    return Err(err(
                        file,
                        i + 1,
                        format!("`{}` is not a finite number", clip(tok)),
                    ))
                }
            }
        }
        if v.len() != columns {
            return Err(err(
                file,
                i + 1,
                format!("expected {columns} columns, got {}", v.len()),
            ));
        }
        rows.push((i + 1, v));
    }
    Ok(rows)
}

/// Physical bounds of a column: `(column, name, bound on |value|, unit, why)`.
type Bound = (usize, &'static str, f64, &'static str, &'static str);

/// The dataset's robots are iRobot Creates (at most 0.5 m/s) in a 15 m × 8 m Vicon area.
const ODOMETRY_BOUNDS: [Bound; 2] = [
    (
        1,
        "forward speed",
        2.0,
        "m/s",
        "the robots drive at most 0.5 m/s",
    ),
    (
        2,
        "yaw rate",
        10.0,
        "rad/s",
        "the robots turn at most about 2 rad/s",
    ),
];
const POSITION_BOUND: f64 = 1000.0;
const GROUNDTRUTH_BOUNDS: [Bound; 2] = [
    (1, "x", POSITION_BOUND, "m", "the Vicon area is 15 m × 8 m"),
    (2, "y", POSITION_BOUND, "m", "the Vicon area is 15 m × 8 m"),
];
const MEASUREMENT_BOUNDS: [Bound; 2] = [
    (2, "range", 100.0, "m", "the cameras see a few metres"),
    (
        3,
        "bearing",
        std::f64::consts::PI,
        "rad",
        "a bearing is an angle in [-π, π]",
    ),
];

/// Every row's columns within their bounds (ranges also non-negative).
fn plausible(file: &Path, rows: &[(usize, Vec<f64>)], bounds: &[Bound]) -> Result<(), ConfigError> {
    for (line, v) in rows {
        for &(c, name, bound, unit, why) in bounds {
            let x = v[c];
            if x.abs() > bound * (1.0 + 1e-9) || (name == "range" && x < 0.0) {
                return Err(err(
                    file,
                    *line,
                    format!(
                        "{name} {} {unit} is not plausible (|{name}| ≤ {bound} {unit}: {why})",
                        clip(&x.to_string())
                    ),
                ));
            }
        }
    }
    Ok(())
}

/// The rows as records, checking that time (the first column) never goes backwards.
fn in_time_order<T>(
    file: &Path,
    rows: Vec<(usize, Vec<f64>)>,
    f: impl Fn(&[f64]) -> T,
) -> Result<Vec<T>, ConfigError> {
    for w in rows.windows(2) {
        if w[1].1[0] < w[0].1[0] {
            return Err(err(
                file,
                w[1].0,
                format!(
                    "time {} is before the previous line's {}",
                    w[1].1[0], w[0].1[0]
                ),
            ));
        }
    }
    Ok(rows.iter().map(|(_, v)| f(v)).collect())
}

fn as_id(file: &Path, line: usize, x: f64) -> Result<u32, ConfigError> {
    if x >= 0.0 && x.fract() == 0.0 && x < u32::MAX as f64 {
        Ok(x as u32)
    } else {
        Err(err(
            file,
            line,
            format!("`{x}` is not a subject or barcode number"),
        ))
    }
}

impl MrclamData {
    /// Reads the robots `subjects` (1-5) from the dataset folder `dir`.
    pub fn read(dir: &Path, subjects: &[u32]) -> Result<Self, ConfigError> {
        Self::read_with(dir, subjects, |f| {
            std::fs::read_to_string(f).map_err(|e| ConfigError::Io {
                file: f.display().to_string(),
                message: e.to_string(),
            })
        })
    }

    /// As [`MrclamData::read`], each file's text given by `load`.
    pub fn read_with(
        dir: &Path,
        subjects: &[u32],
        load: impl Fn(&Path) -> Result<String, ConfigError>,
    ) -> Result<Self, ConfigError> {
        let table = |f: &Path, columns| parse_table(&load(f)?, f, columns);
        let f = dir.join("Barcodes.dat");
        let mut barcodes = BTreeMap::new();
        let mut subject_line = BTreeMap::new();
        for (line, v) in table(&f, 2)? {
            let (subject, barcode) = (as_id(&f, line, v[0])?, as_id(&f, line, v[1])?);
            if let Some(l) = subject_line.insert(subject, line) {
                return Err(err(
                    &f,
                    line,
                    format!("subject {subject} was given at line {l}"),
                ));
            }
            if barcodes.insert(barcode, subject).is_some() {
                return Err(err(&f, line, format!("barcode {barcode} is given twice")));
            }
        }
        let f = dir.join("Landmark_Groundtruth.dat");
        let mut landmarks: Vec<Landmark> = Vec::new();
        for (line, v) in table(&f, 5)? {
            let subject = as_id(&f, line, v[0])?;
            if landmarks.iter().any(|l| l.subject == subject) {
                return Err(err(&f, line, format!("landmark {subject} is given twice")));
            }
            plausible(&f, &[(line, v.clone())], &GROUNDTRUTH_BOUNDS)?;
            if v[3] < 0.0 || v[4] < 0.0 {
                return Err(err(
                    &f,
                    line,
                    "standard deviations cannot be negative".into(),
                ));
            }
            landmarks.push(Landmark {
                subject,
                x: v[1],
                y: v[2],
                sx: v[3],
                sy: v[4],
            });
        }
        let mut robots = Vec::new();
        for &s in subjects {
            let f = dir.join(format!("Robot{s}_Odometry.dat"));
            let rows = table(&f, 3)?;
            plausible(&f, &rows, &ODOMETRY_BOUNDS)?;
            let odometry = in_time_order(&f, rows, |v| (v[0], v[1], v[2]))?;
            no_rows(&f, odometry.is_empty(), "odometry")?;
            let f = dir.join(format!("Robot{s}_Measurement.dat"));
            let rows = table(&f, 4)?;
            for (line, v) in &rows {
                as_id(&f, *line, v[1])?;
            }
            plausible(&f, &rows, &MEASUREMENT_BOUNDS)?;
            let measurements = in_time_order(&f, rows, |v| (v[0], v[1] as u32, v[2], v[3]))?;
            let f = dir.join(format!("Robot{s}_Groundtruth.dat"));
            let rows = table(&f, 4)?;
            plausible(&f, &rows, &GROUNDTRUTH_BOUNDS)?;
            let groundtruth = in_time_order(&f, rows, |v| (v[0], v[1], v[2], v[3]))?;
            no_rows(&f, groundtruth.is_empty(), "ground truth")?;
            robots.push(RobotData {
                odometry,
                measurements,
                groundtruth,
            });
        }
        Ok(Self {
            dir: dir.to_path_buf(),
            subjects: subjects.to_vec(),
            robots,
            barcodes,
            landmarks,
        })
    }

    /// The interval in which every robot has odometry and ground truth.
    pub fn common_span(&self) -> (f64, f64) {
        let mut span = (f64::NEG_INFINITY, f64::INFINITY);
        for r in &self.robots {
            for (a, b) in [
                (r.odometry[0].0, r.odometry[r.odometry.len() - 1].0),
                (r.groundtruth[0].0, r.groundtruth[r.groundtruth.len() - 1].0),
            ] {
                span = (span.0.max(a), span.1.min(b));
            }
        }
        span
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Reads robots 1 and 2 from in-memory files: the given ones, and plausible others.
    fn read(replace: &[(&str, &str)]) -> Result<MrclamData, String> {
        let mut files: BTreeMap<&str, &str> = [
            ("Barcodes.dat", "1 5\n2 14\n6 23\n"),
            ("Landmark_Groundtruth.dat", "6 1.0 2.0 0.001 0.001\n"),
            ("Robot1_Odometry.dat", "0.0 0.1 0.0\n1.0 0.1 0.2\n"),
            ("Robot1_Measurement.dat", "0.5 14 2.0 0.1\n"),
            ("Robot1_Groundtruth.dat", "0.0 0 0 0\n1.0 0.1 0 0\n"),
            ("Robot2_Odometry.dat", "0.0 0.1 0.0\n"),
            ("Robot2_Measurement.dat", ""),
            ("Robot2_Groundtruth.dat", "0.0 1 0 0\n"),
        ]
        .into();
        files.extend(replace.iter().copied());
        let load = |f: &Path| {
            let name = f.file_name().and_then(|n| n.to_str()).unwrap_or_default();
            Ok(files.get(name).copied().unwrap_or_default().to_string())
        };
        MrclamData::read_with(Path::new("d"), &[1, 2], load).map_err(|e| e.to_string())
    }

    #[test]
    fn implausible_values_name_their_file_and_line() {
        assert!(read(&[]).is_ok());
        for (file, text, want) in [
            (
                "Robot2_Odometry.dat",
                "0 0.1 0\n1 1e308 0\n",
                "Robot2_Odometry.dat:2",
            ),
            (
                "Robot1_Odometry.dat",
                "0 0.1 25.0\n",
                "yaw rate 25 rad/s is not plausible",
            ),
            ("Robot1_Groundtruth.dat", "0 1e6 0 0\n", "x 1000000 m"),
            ("Robot1_Measurement.dat", "0.5 14 -2.0 0.1\n", "range -2 m"),
            (
                "Robot1_Measurement.dat",
                "0.5 14 2.0 7.0\n",
                "bearing 7 rad",
            ),
            (
                "Barcodes.dat",
                "1 5\n2 5\n",
                "Barcodes.dat:2: barcode 5 is given twice",
            ),
            (
                "Barcodes.dat",
                "1 5\n1 14\n",
                "subject 1 was given at line 1",
            ),
            (
                "Landmark_Groundtruth.dat",
                "6 1 2 0 0\n6 1 2 0 0\n",
                "landmark 6 is given twice",
            ),
            ("Robot1_Odometry.dat", "0 0.1 0 4\n", "more than 3 columns"),
        ] {
            let e = read(&[(file, text)]).unwrap_err();
            assert!(e.contains(want), "{file}: {e} lacks {want}");
        }
        // A byte-order mark is not a number's first character.
        assert!(read(&[("Robot2_Odometry.dat", "\u{feff}0.0 0.1 0.0\n")]).is_ok());
    }
}
