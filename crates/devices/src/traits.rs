//! The [`Robot`] and [`Tracker`] traits, in CRTK's vocabulary (`measured_cp`, `servo_cp`,
//! `operating_state`) as used by dVRK and SAW.
//!
//! Every call is non-blocking: a driver returns what arrived since the last poll and queues a
//! command for the next handshake of its protocol. The runtime passes the time in; drivers never
//! read a clock, so the same driver runs in virtual and in real time.

use otodrill_geometry::frames::{Base, Cam, Ee, Marker};
use otodrill_geometry::{Transform, Vector3};

use crate::sample::{Sample, TimeUs};

/// Why a device call failed. A bad packet is an error value, never a panic.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DeviceError {
    #[error("I/O error: {0}")]
    Io(String),
    #[error("malformed message: {0}")]
    Protocol(String),
    #[error("device silent for {silent_us} us (more than three of its cycles): link lost")]
    Lost { silent_us: i64 },
    #[error("device refused the command: {0}")]
    Refused(String),
    #[error("device is not connected")]
    NotConnected,
}

/// A tracker's name for one rigid body: `Tool0A` for NDI port handle 0A, `Body3` for DTrack
/// body 3 (PLUS naming), or a name from the system file.
#[derive(
    Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize, serde::Deserialize,
)]
pub struct MarkerId(pub String);

/// One rigid body in a tracker frame: `cam_T_marker` with its times and status.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TrackedMarker {
    pub id: MarkerId,
    pub pose: Sample<Transform<Cam, Marker>>,
    /// The device's own fit error or quality figure, when it reports one (NDI RMS error in mm,
    /// DTrack quality 0..1).
    pub quality: Option<f64>,
}

/// Everything one tracker frame reported.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TrackerFrame {
    /// The device's frame counter; a repeated number is not a new frame.
    pub frame_number: u64,
    pub measured_at: TimeUs,
    pub received_at: TimeUs,
    pub markers: Vec<TrackedMarker>,
}

impl TrackerFrame {
    /// The valid pose of body `id` in this frame, `cam_T_id`, labelled as frame `A` (None: the
    /// body is not in the frame, or not valid in it).
    pub fn pose<A: otodrill_geometry::Frame>(&self, id: &MarkerId) -> Option<Transform<Cam, A>> {
        let m = self.markers.iter().find(|m| &m.id == id)?;
        m.pose.value().map(|p| p.relabel())
    }
}

/// What a robot controller reported in one cycle.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RobotState {
    /// `measured_cp`: the pose of the controller's configured tool frame (here called `ee`) in
    /// its kinematic base, as its nominal model computes it from the encoders.
    pub measured_cp: Transform<Base, Ee>,
    /// Encoder joint angles, rad (linear axes in mm).
    pub joints_rad: [f64; 6],
    /// The controller's own cycle counter (RSI IPOC, MXT CCount).
    pub cycle: u64,
}

/// A differential command for one cycle (`servo_cp` as an increment), for the TCP as the
/// robot's TOOL, expressed in the robot's BASE frame.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum RobotCommand {
    /// No motion this cycle. The driver sends its protocol's hold (a zero increment in RSI
    /// relative mode, the last offset in absolute mode, the current pose on MELFA).
    Hold,
    /// Move by `translation_mm` and rotate by the rotation vector `rotation_rad` about the TCP.
    Step {
        translation_mm: Vector3<f64>,
        rotation_rad: Vector3<f64>,
    },
}

/// A robot driven by differential Cartesian commands.
pub trait Robot {
    /// The newest state received since the last poll, if any. `Err(Lost)` once the controller
    /// has been silent for more than three of its cycles.
    fn poll(&mut self, now: TimeUs) -> Result<Option<Sample<RobotState>>, DeviceError>;
    /// Queues this cycle's command for the next handshake.
    fn servo(&mut self, now: TimeUs, command: RobotCommand) -> Result<(), DeviceError>;
    /// Stops all motion and keeps it stopped until the link is started again.
    fn stop(&mut self, now: TimeUs) -> Result<(), DeviceError>;
    /// The controller's cycle, microseconds.
    fn cycle_us(&self) -> i64;
}

/// An optical tracker.
pub trait Tracker {
    /// The newest frame received since the last poll, if any (a repeated frame number is not
    /// returned twice). `Err(Lost)` once silent for more than three frame periods.
    fn poll(&mut self, now: TimeUs) -> Result<Option<TrackerFrame>, DeviceError>;
    /// The configured frame rate, Hz.
    fn rate_hz(&self) -> f64;
}
