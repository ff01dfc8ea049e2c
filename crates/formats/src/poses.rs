//! Pose lists: recorded tracker or robot poses, calibration data.
//!
//! JSON, an array whose entries are all of one kind:
//! - a 4x4 homogeneous matrix as 4 rows of 4 numbers (row-major, mm), or
//! - an object `{"t_s": 12.5, "matrix": [[...], ...]}` (`t_s` optional, seconds).
//!
//! CSV, one pose per line, comma-separated:
//! - 16 numbers: the 4x4 matrix row by row, or
//! - 7 numbers: `x, y, z, q0, qx, qy, qz` (the paper's eq. 1, mm, scalar-first quaternion);
//! - an optional header line (a first line without any number); when its first column is
//!   `t_s`, every row starts with a timestamp in seconds (17 or 8 numbers);
//! - blank lines and lines starting with `#` are skipped.
//!
//! Every pose is checked by `otodrill_geometry::pose::{from_matrix, from_pose7}`: a rotation
//! block must be orthonormal, a quaternion of unit norm within 1e-3.

use std::path::Path;

use otodrill_geometry::Isometry3;
use otodrill_geometry::pose::{
    from_matrix, from_pose7, matrix_from_rows, matrix_rows, to_matrix, to_pose7,
};
use serde_json::Value;

use crate::error::{FormatError, invalid, json_error, read_text, unwritable, write_text};

/// A pose with the time it was true, when the file says.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TimedPose {
    /// Seconds, on the clock of whoever wrote the file.
    pub t_s: Option<f64>,
    pub pose: Isometry3<f64>,
}

impl TimedPose {
    pub fn new(t_s: Option<f64>, pose: Isometry3<f64>) -> Self {
        Self { t_s, pose }
    }
}

/// The two CSV row layouts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CsvLayout {
    /// 16 numbers, the 4x4 matrix row-major.
    Matrix16,
    /// 7 numbers, `x, y, z, q0, qx, qy, qz`.
    Pose7,
}

/// Reads a pose list: `.csv` as CSV, anything else as JSON.
pub fn read_poses(path: &Path) -> Result<Vec<TimedPose>, FormatError> {
    let text = read_text(path)?;
    // Told by content, as point sets are: JSON starts with `[`, anything else is CSV.
    if text.trim_start().starts_with('[') {
        parse_poses_json(&text, path)
    } else {
        parse_poses_csv(&text, path)
    }
}

fn is_csv(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("csv"))
}

// ---- JSON ---------------------------------------------------------------------------------

/// Parses a JSON pose list; `origin` names the text in errors.
pub fn parse_poses_json(text: &str, origin: &Path) -> Result<Vec<TimedPose>, FormatError> {
    let entries: Vec<Value> = serde_json::from_str(text).map_err(|e| json_error(origin, &e))?;
    entries
        .iter()
        .enumerate()
        .map(|(i, v)| json_entry(v).map_err(|e| e.at(origin, format!("entry {i}"))))
        .collect()
}

/// An entry error before it knows where it is.
enum EntryError {
    Shape(String),
    Pose(otodrill_geometry::GeometryError),
}

impl EntryError {
    fn at(self, origin: &Path, location: String) -> FormatError {
        match self {
            Self::Shape(m) => invalid(origin, location, m),
            Self::Pose(cause) => FormatError::Pose {
                path: origin.to_path_buf(),
                location,
                cause,
            },
        }
    }
}

/// A pose's translation within [`crate::MAX_COORDINATE_MM`].
fn within_reach(pose: &Isometry3<f64>) -> Result<(), String> {
    crate::in_reach(pose.translation.vector.as_slice(), "translation")
}

fn json_entry(v: &Value) -> Result<TimedPose, EntryError> {
    let (t_s, matrix) = match v {
        Value::Array(_) => (None, v),
        Value::Object(map) => {
            if let Some(k) = map.keys().find(|k| *k != "t_s" && *k != "matrix") {
                return Err(EntryError::Shape(format!(
                    "unknown key {k:?}; a pose object has \"t_s\" (seconds, optional) and \"matrix\""
                )));
            }
            let t_s = match map.get("t_s") {
                None | Some(Value::Null) => None,
                Some(t) => match t.as_f64() {
                    Some(t) if t.is_finite() => Some(t),
                    _ => {
                        return Err(EntryError::Shape(format!(
                            "\"t_s\" is {t}, expected a number of seconds"
                        )));
                    }
                },
            };
            let m = map
                .get("matrix")
                .ok_or_else(|| EntryError::Shape("object without \"matrix\"".into()))?;
            (t_s, m)
        }
        other => {
            return Err(EntryError::Shape(format!(
                "expected a 4x4 matrix (4 rows of 4 numbers) or {{\"t_s\", \"matrix\"}}, found {other}"
            )));
        }
    };
    let rows = json_rows(matrix).map_err(EntryError::Shape)?;
    let pose = from_matrix(&matrix_from_rows(&rows)).map_err(EntryError::Pose)?;
    within_reach(&pose).map_err(EntryError::Shape)?;
    Ok(TimedPose { t_s, pose })
}

fn json_rows(v: &Value) -> Result<[[f64; 4]; 4], String> {
    let rows = v
        .as_array()
        .ok_or_else(|| format!("matrix is {v}, expected 4 rows of 4 numbers"))?;
    if rows.len() != 4 {
        return Err(format!("matrix has {} rows, expected 4", rows.len()));
    }
    let mut out = [[0.0; 4]; 4];
    for (r, (row, dst)) in rows.iter().zip(out.iter_mut()).enumerate() {
        let cells = row
            .as_array()
            .filter(|c| c.len() == 4)
            .ok_or_else(|| format!("matrix row {r} is {row}, expected 4 numbers"))?;
        for (c, (cell, d)) in cells.iter().zip(dst.iter_mut()).enumerate() {
            *d = cell
                .as_f64()
                .ok_or_else(|| format!("matrix[{r}][{c}] is {cell}, expected a number"))?;
        }
    }
    Ok(out)
}

fn timestamps_all_or_none(poses: &[TimedPose]) -> Result<bool, FormatError> {
    let timed = poses.iter().filter(|p| p.t_s.is_some()).count();
    if timed != 0 && timed != poses.len() {
        return Err(unwritable(
            "pose list",
            format!(
                "{timed} of {} poses have a timestamp: give all or none",
                poses.len()
            ),
        ));
    }
    if let Some(t) = poses.iter().filter_map(|p| p.t_s).find(|t| !t.is_finite()) {
        return Err(unwritable(
            "pose list",
            format!("timestamp {t} is not finite"),
        ));
    }
    Ok(timed != 0)
}

fn rows_of(iso: &Isometry3<f64>, i: usize) -> Result<[[f64; 4]; 4], FormatError> {
    let rows = matrix_rows(&to_matrix(iso));
    if rows.iter().flatten().any(|v| !v.is_finite()) {
        return Err(unwritable(format!("pose {i}"), "non-finite number"));
    }
    Ok(rows)
}

fn json_matrix(rows: &[[f64; 4]; 4]) -> String {
    let r: Vec<String> = rows
        .iter()
        .map(|row| format!("[{:?}, {:?}, {:?}, {:?}]", row[0], row[1], row[2], row[3]))
        .collect();
    format!("[{}]", r.join(", "))
}

/// JSON text: an array of 4x4 matrices, or of `{"t_s", "matrix"}` objects when the poses have
/// timestamps (all or none must have one).
pub fn poses_to_json(poses: &[TimedPose]) -> Result<String, FormatError> {
    let timed = timestamps_all_or_none(poses)?;
    let mut lines = Vec::with_capacity(poses.len());
    for (i, p) in poses.iter().enumerate() {
        let m = json_matrix(&rows_of(&p.pose, i)?);
        lines.push(match p.t_s {
            Some(t) if timed => format!("  {{\"t_s\": {t:?}, \"matrix\": {m}}}"),
            _ => format!("  {m}"),
        });
    }
    Ok(format!("[\n{}\n]\n", lines.join(",\n")))
}

// ---- CSV ----------------------------------------------------------------------------------

const MATRIX_HEADER: &str = "m00,m01,m02,m03,m10,m11,m12,m13,m20,m21,m22,m23,m30,m31,m32,m33";
const POSE7_HEADER: &str = "x,y,z,q0,qx,qy,qz";

fn numbers(fields: &[&str]) -> Option<Vec<f64>> {
    fields.iter().map(|f| f.parse::<f64>().ok()).collect()
}

/// Parses a CSV pose list; `origin` names the text in errors, lines are counted from 1.
pub fn parse_poses_csv(text: &str, origin: &Path) -> Result<Vec<TimedPose>, FormatError> {
    let mut timed = false;
    let mut header_columns: Option<usize> = None;
    let mut width: Option<usize> = None;
    let mut out = Vec::new();
    let mut seen_first = false;
    for (n, raw) in text.lines().enumerate() {
        let line_no = n + 1;
        let at = || format!("line {line_no}");
        let line = raw.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        let values = numbers(&fields);
        let first = !seen_first;
        seen_first = true;
        let Some(values) = values else {
            // A header has no numeric field at all, so "1,2,abc" is a bad row, not a header.
            if first && fields.iter().all(|f| f.parse::<f64>().is_err()) {
                timed = fields.first().is_some_and(|f| *f == "t_s");
                header_columns = Some(fields.len());
                continue;
            }
            let bad = fields
                .iter()
                .find(|f| f.parse::<f64>().is_err())
                .unwrap_or(&"");
            return Err(invalid(origin, at(), format!("{bad:?} is not a number")));
        };
        if let Some(h) = header_columns.filter(|h| *h != values.len()) {
            return Err(invalid(
                origin,
                at(),
                format!("{} numbers but the header has {h} columns", values.len()),
            ));
        }
        if let Some(w) = width.filter(|w| *w != values.len()) {
            return Err(invalid(
                origin,
                at(),
                format!("{} numbers, but earlier rows have {w}", values.len()),
            ));
        }
        width = Some(values.len());
        let (t_s, body) = if timed {
            match values.split_first() {
                Some((t, rest)) => (Some(*t), rest),
                None => (None, &values[..]),
            }
        } else {
            (None, &values[..])
        };
        if let Some(t) = t_s.filter(|t| !t.is_finite()) {
            return Err(invalid(
                origin,
                at(),
                format!("timestamp {t} is not finite"),
            ));
        }
        let pose = match body.len() {
            16 => {
                let mut m = [0.0; 16];
                m.copy_from_slice(body);
                let rows: [[f64; 4]; 4] =
                    std::array::from_fn(|r| std::array::from_fn(|c| m[4 * r + c]));
                from_matrix(&matrix_from_rows(&rows))
            }
            7 => {
                let mut p = [0.0; 7];
                p.copy_from_slice(body);
                from_pose7(p)
            }
            k => {
                let hint = if !timed && (k == 17 || k == 8) {
                    "; a leading timestamp column needs a header line starting with t_s"
                } else {
                    ""
                };
                let expected = if timed {
                    "17 or 8 (t_s first)"
                } else {
                    "16 (4x4 row-major) or 7 (x, y, z, q0, qx, qy, qz)"
                };
                return Err(invalid(
                    origin,
                    at(),
                    format!("{} numbers, expected {expected}{hint}", values.len()),
                ));
            }
        }
        .map_err(|cause| FormatError::Pose {
            path: origin.to_path_buf(),
            location: at(),
            cause,
        })?;
        within_reach(&pose).map_err(|m| invalid(origin, at(), m))?;
        out.push(TimedPose { t_s, pose });
    }
    Ok(out)
}

/// CSV text with a header line; a `t_s` column first when the poses have timestamps (all or
/// none must have one). Numbers are written so that they read back exactly.
pub fn poses_to_csv(poses: &[TimedPose], layout: CsvLayout) -> Result<String, FormatError> {
    let timed = timestamps_all_or_none(poses)?;
    let mut out = csv_header(timed, layout);
    for (i, p) in poses.iter().enumerate() {
        out.push_str(&csv_line(p, i, timed, layout)?);
    }
    Ok(out)
}

/// The header line of a pose list CSV, with `t_s` first when `timed`.
fn csv_header(timed: bool, layout: CsvLayout) -> String {
    let columns = match layout {
        CsvLayout::Matrix16 => MATRIX_HEADER,
        CsvLayout::Pose7 => POSE7_HEADER,
    };
    format!("{}{columns}\n", if timed { "t_s," } else { "" })
}

/// Pose `i` as a CSV line; refused if a number is not finite.
fn csv_line(
    p: &TimedPose,
    i: usize,
    timed: bool,
    layout: CsvLayout,
) -> Result<String, FormatError> {
    let values: Vec<f64> = match layout {
        CsvLayout::Matrix16 => rows_of(&p.pose, i)?.iter().flatten().copied().collect(),
        CsvLayout::Pose7 => to_pose7(&p.pose).to_vec(),
    };
    if values.iter().any(|v| !v.is_finite()) || p.t_s.is_some_and(|t| !t.is_finite()) {
        return Err(unwritable(format!("pose {i}"), "non-finite number"));
    }
    let mut fields: Vec<String> = p
        .t_s
        .filter(|_| timed)
        .map(|t| format!("{t:?}"))
        .into_iter()
        .collect();
    fields.extend(values.iter().map(|v| format!("{v:?}")));
    Ok(fields.join(",") + "\n")
}

/// A timed pose list written as it is recorded: the CSV header when created, then a line per
/// pose, readable by [`read_poses`] at every flush (what was recorded survives an interrupt).
pub struct PoseCsvWriter {
    out: std::io::BufWriter<std::fs::File>,
    path: std::path::PathBuf,
    layout: CsvLayout,
    count: usize,
}

impl PoseCsvWriter {
    /// Creates (or truncates) `path` and writes the header of a timed list.
    pub fn create(path: &Path, layout: CsvLayout) -> Result<Self, FormatError> {
        let file = std::fs::File::create(path).map_err(|cause| FormatError::Write {
            path: path.to_path_buf(),
            cause,
        })?;
        let mut w = Self {
            out: std::io::BufWriter::new(file),
            path: path.to_path_buf(),
            layout,
            count: 0,
        };
        w.write(&csv_header(true, layout))?;
        Ok(w)
    }

    /// Appends one pose; it must carry its time.
    pub fn push(&mut self, pose: &TimedPose) -> Result<(), FormatError> {
        if pose.t_s.is_none() {
            return Err(unwritable(format!("pose {}", self.count), "no time"));
        }
        let line = csv_line(pose, self.count, true, self.layout)?;
        self.write(&line)?;
        self.count += 1;
        Ok(())
    }

    /// Hands what is buffered to the operating system.
    pub fn flush(&mut self) -> Result<(), FormatError> {
        use std::io::Write;
        self.out.flush().map_err(|cause| self.write_error(cause))
    }

    /// Poses written so far.
    pub fn count(&self) -> usize {
        self.count
    }

    fn write(&mut self, text: &str) -> Result<(), FormatError> {
        use std::io::Write;
        self.out
            .write_all(text.as_bytes())
            .map_err(|cause| self.write_error(cause))
    }

    fn write_error(&self, cause: std::io::Error) -> FormatError {
        FormatError::Write {
            path: self.path.clone(),
            cause,
        }
    }
}

/// Writes `poses`: `.csv` as CSV in the given layout, anything else as JSON.
pub fn write_poses(
    path: &Path,
    poses: &[TimedPose],
    csv_layout: CsvLayout,
) -> Result<(), FormatError> {
    let text = if is_csv(path) {
        poses_to_csv(poses, csv_layout)?
    } else {
        poses_to_json(poses)?
    };
    write_text(path, &text)
}
