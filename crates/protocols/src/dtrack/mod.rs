//! ART DTrack2/DTRACK3 ASCII UDP output: one datagram per frame, one record per line (CR
//! and/or LF). Parsed: `fr`, `ts`, `ts2` (with latency), `6dcal`, `6d` (location with 3 or 6
//! values), `6di`, `3d`; every other line is ignored and counted (DTrackSDK's parser: such lines
//! "could be valid in future DTracks"). Extra values inside a block are ignored, as DTrackSDK's
//! `string_get_block` does. [`encode`] writes frames for the tracker simulator.
//!
//! A body absent from `6d` is not tracked (as DTrackSDK's `parseLine_6d` and `endFrame` treat
//! it): [`Frame::body`] says so for every id below `6dcal`. Rotation: `b0..b8` column-wise,
//! R = Rx(η)·Ry(θ)·Rz(φ) for the optional Euler triple, via [`otodrill_geometry::euler`].
//! Locations mm; angles radians here, degrees on the wire.
//!
//! Sources: ART's DTrack2 / DTRACK3 output format as implemented by ART's own SDK
//! (`ar-tracking/DTrackSDK`: `src/DTrackParser.cpp`, `src/DTrackParse.cpp`,
//! `include/DTrackDataTypes.hpp`, `doc/DTrackSDK_Programmers-Guide.pdf`). See
//! `docs/devices/art-dtrack.md`.

mod encode;
mod parse;

pub use encode::encode;
pub use parse::decode;

use nalgebra::{Isometry3, Matrix3, Translation3};
use otodrill_geometry::GeometryError;
use otodrill_geometry::euler::dtrack_columnwise_to_rotation;
use otodrill_geometry::pose::rotation_from_matrix;

/// DTrackSDK's default receive buffer (`DEFAULT_UDP_BUFSIZE`); longer datagrams are refused.
pub const MAX_DATAGRAM: usize = 32_768;

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DtrackError {
    #[error("datagram is {0} bytes, over the 32768-byte limit")]
    Oversize(usize),
    #[error("datagram is not ASCII")]
    NotAscii,
    #[error("`{0}` line ends early")]
    Truncated(&'static str),
    #[error("`{0}` line has a malformed number or block")]
    Garbage(&'static str),
    #[error("`{0}` line has a NaN or infinite value")]
    NonFinite(&'static str),
    #[error("`{0}` line appears twice")]
    Duplicate(&'static str),
}

/// `ts2 <sec> <usec> <latency_usec>`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Ts2 {
    pub sec: u64,
    pub usec: u32,
    pub latency_us: u32,
}

/// A `6d` standard body.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Body {
    /// 0-based.
    pub id: u32,
    /// 0..1.
    pub quality: f64,
    pub location_mm: [f64; 3],
    /// η, θ, φ in radians when the location block carried them (DTrack2).
    pub euler_rad: Option<[f64; 3]>,
    /// `b0..b8`, column-wise.
    pub rotation_b: [f64; 9],
}

impl Body {
    pub fn rotation_matrix(&self) -> Matrix3<f64> {
        dtrack_columnwise_to_rotation(self.rotation_b)
    }

    /// `room_T_body`; refuses a matrix that is not a rotation within the geometry tolerance.
    pub fn to_isometry(&self) -> Result<Isometry3<f64>, GeometryError> {
        let q = rotation_from_matrix(&self.rotation_matrix())?;
        let [x, y, z] = self.location_mm;
        Ok(Isometry3::from_parts(Translation3::new(x, y, z), q))
    }
}

/// `6di` tracking state.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum InertialState {
    NotTracked,
    Inertial,
    Optical,
    Both,
}

/// A `6di` hybrid body.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InertialBody {
    pub id: u32,
    pub state: InertialState,
    /// Drift estimate, radians (degrees on the wire).
    pub drift_rad: f64,
    pub location_mm: [f64; 3],
    pub rotation_b: [f64; 9],
}

/// A `3d` single marker.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Marker {
    pub id: u32,
    pub quality: f64,
    pub position_mm: [f64; 3],
}

/// One frame; lines absent from the datagram are `None` or empty.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Frame {
    pub frame_counter: Option<u32>,
    /// `ts`: seconds since midnight (UTC according to ART; not confirmed in DTrackSDK).
    pub timestamp_s: Option<f64>,
    pub ts2: Option<Ts2>,
    /// `6dcal`: number of calibrated bodies.
    pub calibrated_bodies: Option<u32>,
    pub bodies: Vec<Body>,
    pub inertial: Vec<InertialBody>,
    pub markers: Vec<Marker>,
    /// Lines with an identifier this codec does not parse.
    pub unknown_lines: u16,
}

/// Whether a calibrated body was seen in a frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum BodyState<'a> {
    Tracked(&'a Body),
    /// Calibrated (id below `6dcal`) but not listed in `6d`: DTrackSDK's quality −1.
    NotTracked,
}

impl Frame {
    /// The state of body `id`: tracked if listed in `6d`; not tracked if calibrated (id below
    /// `6dcal`, or any id when no `6dcal` line came) but absent; `None` if not calibrated.
    pub fn body(&self, id: u32) -> Option<BodyState<'_>> {
        if let Some(b) = self.bodies.iter().find(|b| b.id == id) {
            return Some(BodyState::Tracked(b));
        }
        match self.calibrated_bodies {
            Some(n) if id >= n => None,
            _ => Some(BodyState::NotTracked),
        }
    }
}

#[cfg(test)]
mod tests;
