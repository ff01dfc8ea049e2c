//! Kalman fusion of the optical TCP with the robot's encoders (sec. 5.3, eq. 10-12).
//!
//! Inputs are the TCP in the `rob` frame: from the tracker by eq. 5
//! (`(cam_T_rob)^-1 cam_T_tool tool_T_tcp`, [`OpticalPose`], true at `measured_at_us`) and from
//! the encoders through the nominal kinematics and the calibrated `rob_T_base`
//! ([`EncoderPose`], at the robot's cycle). Times are integer microseconds on the runtime's
//! clock (`TimeUs.0`; this layer does not depend on the device crate). Every filter is a plain
//! struct with `new`, `reset` and `step`; nothing here reads a clock.
//!
//! - [`PoseFusion`]: translation and orientation together, its variant chosen by
//!   [`Components`]: [`Components::PAPER`] is the paper's filter exactly (two 12-state filters
//!   of eq. 10-12, orientation on Z-Y-X Euler angles), and each improvement can be switched on
//!   alone so that its gain can be measured alone:
//!   - `timestamped-lag`: an optical sample is placed at its `measured_at` instead of two 20 ms
//!     cycles before the step that received it;
//!   - `encoder-propagation`: the encoders carry the pose at the robot's rate and the optical
//!     samples correct their offset at the time they were true ([`offset`]), instead of a
//!     velocity measured once per step;
//!   - `quaternion-orientation`: orientation as a unit quaternion with a multiplicative error
//!     state (no Euler singularity at pitch = 90 deg, no wrap-around).
//! - [`DelayedFilter`] and [`OffsetFilter`]: the two filter structures on their own, for one
//!   quantity ([`space::Position`], [`space::EulerZyx`] or [`space::Quat`]).
//! - [`noise`]: R from a static recording, and how Q is chosen.
//! - [`LowPass`]: the first-order low-pass that Fig. 7 compares against (3 Hz).

pub mod delayed;
pub mod fusion;
pub mod lowpass;
pub mod noise;
pub mod offset;
pub mod space;

#[cfg(test)]
mod tests;

use nalgebra::Vector3;
use otodrill_geometry::Transform;
use otodrill_geometry::frames::{Rob, Tcp};

pub use delayed::DelayedFilter;
pub use fusion::{Components, FusionConfig, PoseEstimate, PoseFusion};
pub use lowpass::LowPass;
pub use noise::{StaticNoise, estimate_static_noise, per_axis_variance};
pub use offset::OffsetFilter;

/// The paper's Kalman sample time (sec. 5.3: 0.02 s), µs.
pub const PAPER_STEP_US: i64 = 20_000;

/// An optical TCP pose in `rob` (eq. 5), true at `measured_at_us`, received at `received_at_us`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OpticalPose {
    pub measured_at_us: i64,
    pub received_at_us: i64,
    pub pose: Transform<Rob, Tcp>,
}

/// The TCP in `rob` from the encoders (nominal kinematics, calibrated `rob_T_base`), at `at_us`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EncoderPose {
    pub at_us: i64,
    pub pose: Transform<Rob, Tcp>,
}

/// Where a filter places an optical sample in time.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LagRule {
    /// The paper: the sample is p(k-2), two filter steps before the step that received it.
    TwoCycles,
    /// At its `measured_at_us` (the tracker's lag measured from timestamps).
    Timestamped,
}

/// The noise of one quantity (translation or rotation), per axis, in its units: mm or rad
/// for values, mm/s or rad/s for velocities; all variances. See [`noise`] for how each is set.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ChannelNoise {
    /// R of an optical sample (from a static recording).
    pub optical_var: Vector3<f64>,
    /// R of an encoder velocity.
    pub velocity_var: Vector3<f64>,
    /// Q of p(k) (or of the encoders' offset) per filter step.
    pub q_value: Vector3<f64>,
    /// Q of v(k) per filter step.
    pub q_velocity: Vector3<f64>,
}
