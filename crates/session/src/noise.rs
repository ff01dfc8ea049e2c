//! The static recording (sec. 5.3): the tracker watched with the robot still, the jitter of the
//! optical TCP giving the fusion's measurement noise R.

use otodrill_algorithms::kalman::FusionConfig;
use otodrill_devices::TrackerFrame;
use otodrill_formats::system::SystemConfig;
use otodrill_geometry::Transform;
use otodrill_geometry::frames::{Tcp, Tool};
use otodrill_runtime::virtual_time::fusion_from_static;

use crate::roles::Roles;
use crate::station::{Station, StationError};

/// How long the tracker is recorded, µs.
pub const STATIC_US: i64 = 2_000_000;

/// Why the static recording gave no noise.
#[derive(Debug, thiserror::Error)]
pub enum NoiseError {
    #[error("the static recording")]
    Devices(#[from] StationError),
    #[error(
        "the tracker saw the drill ({drill}) and the robot base ({base}) together in fewer than \
         two of {frames} frames of the static recording"
    )]
    NotSeen {
        drill: String,
        base: String,
        frames: usize,
    },
}

/// The frames of the static recording and the paper's fusion with the R they show.
#[derive(Debug, Clone)]
pub struct StaticRecording {
    pub frames: Vec<TrackerFrame>,
    pub fusion: FusionConfig,
}

/// Records the tracker for `duration_us` with the robot holding and measures the noise of the
/// optical TCP (`tool_t_tcp` the drill's calibration).
pub fn record(
    st: &mut Station,
    roles: &Roles,
    tool_t_tcp: &Transform<Tool, Tcp>,
    duration_us: i64,
    cfg: &SystemConfig,
) -> Result<StaticRecording, NoiseError> {
    let frames = st.record(duration_us)?;
    let fusion =
        fusion_from_static(&frames, &roles.loop_markers(), tool_t_tcp, cfg).ok_or_else(|| {
            NoiseError::NotSeen {
                drill: roles.drill.0.clone(),
                base: roles.robot_base.0.clone(),
                frames: frames.len(),
            }
        })?;
    Ok(StaticRecording { frames, fusion })
}
