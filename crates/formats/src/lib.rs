//! The files otodrill reads and writes. Used by every layer above the codecs; depends on
//! geometry only.
//!
//! # Internal convention
//!
//! Every coordinate handed out by this crate is in **millimetres**, and every image-space point
//! (fiducials, plans) is in **LPS** ([`otodrill_geometry::IMAGE_SPACE`]: x toward the patient's
//! Left, y Posterior, z Superior, as DICOM and 3D Slicer's markups files). Readers convert at
//! the file boundary (an RAS file has x and y negated); writers always write LPS mm and say so
//! in the file where the format can.
//!
//! # Formats
//!
//! | module | file | content |
//! |---|---|---|
//! | [`deviations`] | `*.csv`, `*.json` | 2-D deviations (mm): CSV with header `x,y` or `[[x, y], ...]` |
//! | [`mcap`] | `*.mcap` | logs for robotics viewers: MCAP, unchunked, JSON messages (the runtime's recordings) |
//! | [`points`] | `*.json`, `*.mrk.json` | point sets: `[[x, y, z], ...]` or a Slicer fiducial list |
//! | [`markups`] | `*.mrk.json` | 3D Slicer markups: fiducial lists and plans (one `Line` per trajectory, point 0 entry, point 1 target) |
//! | [`poses`] | `*.json`, `*.csv` | pose lists: 4x4 row-major matrices (JSON or 16-column CSV) or `x, y, z, q0, qx, qy, qz` (CSV), optional `t_s` timestamps |
//! | [`setup`] | `*.json` | the set-up's results: registration, drill and hand-eye calibration, with `schema_version` |
//! | [`system`] | `systems/*.toml` | a site's robot, tracker, tools and filter / controller parameters |
//!
//! Quaternions in our files are scalar first (`q0, qx, qy, qz`, the paper's eq. 1). Poses are
//! validated by `otodrill_geometry::pose` (orthonormal rotation, unit quaternion within 1e-3).
//!
//! # Errors
//!
//! All functions return [`FormatError`], whose messages name the file and the line, entry or
//! key at fault. Bad input never panics.

pub mod deviations;
pub mod error;
pub mod markups;
pub mod mcap;
pub mod points;
pub mod poses;
pub mod setup;
pub mod sim;
pub mod system;

pub use error::FormatError;

/// The largest coordinate, translation or deviation read from a file, mm (1 km): no tracker,
/// robot or CT measures further, and a larger number overflows the statistics built on it.
pub const MAX_COORDINATE_MM: f64 = 1e6;

/// Whether every value is finite and within [`MAX_COORDINATE_MM`]; the message says which not.
pub(crate) fn in_reach(values: &[f64], what: &str) -> Result<(), String> {
    match values
        .iter()
        .find(|v| !(v.is_finite() && v.abs() <= MAX_COORDINATE_MM))
    {
        Some(v) if v.is_finite() => Err(format!(
            "{what} {values:?}: {v} is beyond {MAX_COORDINATE_MM} mm"
        )),
        Some(_) => Err(format!("{what} {values:?} is not finite")),
        None => Ok(()),
    }
}
pub use markups::{Fiducial, Markup, MarkupType, Trajectory};
pub use points::read_points;
pub use poses::{CsvLayout, TimedPose, read_poses};
pub use system::{SystemConfig, embedded};
