//! Align, drill under the operator, retract: the control loop for one planned channel from the
//! set-up's results, its procedure past the gates, run over the station's link.

use nalgebra::{UnitQuaternion, Vector3};
use otodrill_algorithms::kalman::Components;
use otodrill_algorithms::trajectory::Channel;
use otodrill_devices::{TimeUs, TrackerFrame};
use otodrill_formats::system::SystemConfig;
use otodrill_geometry::Transform;
use otodrill_geometry::frames::{Cam, Img, Pat, Tool};
use otodrill_runtime::cycle::{ControlLoop, LoopConfig, Setup};
use otodrill_runtime::procedure::Refused;
use otodrill_runtime::safety::BadLimit;
use otodrill_runtime::virtual_time::loop_config;

use crate::roles::Roles;
use crate::setup::SetupResult;

/// Why the loop could not be made.
#[derive(Debug, thiserror::Error)]
pub enum DrillError {
    #[error("no frame saw the drill ({drill}) and the patient ({patient}) together")]
    NoRoll { drill: String, patient: String },
    #[error("the hand-eye calibration gives no rob_T_base")]
    NoBase,
    #[error("the gates")]
    Gate(#[from] Refused),
    #[error("the loop's limits")]
    Limits(#[from] BadLimit),
}

/// The loop's parameters of the site with the set-up's measured noise and the chosen fusion
/// components (`feed_forward`: the control candidate of `demo --compare`).
pub fn config(
    cfg: &SystemConfig,
    result: &SetupResult,
    components: Components,
    feed_forward: bool,
) -> LoopConfig {
    LoopConfig {
        feed_forward,
        ..loop_config(cfg, result.statics.fusion.with(components))
    }
}

/// The TCP's orientation along `channel` that keeps the drill's roll as it is now: from the
/// newest of `frames` that sees the drill and the patient, the TCP's x axis in image
/// coordinates.
pub fn facing(
    frames: &[TrackerFrame],
    roles: &Roles,
    pat_t_img: &Transform<Pat, Img>,
    result: &SetupResult,
    channel: &Channel,
) -> Result<UnitQuaternion<f64>, DrillError> {
    let tool_t_tcp = result.drill.tool_t_tcp;
    let img_t_tcp = frames
        .iter()
        .rev()
        .find_map(|f| {
            let tool = f.pose::<Tool>(&roles.drill)?;
            let pat = f.pose::<Pat>(&roles.patient)?;
            let cam_t_pat: Transform<Cam, Pat> = pat;
            Some(pat_t_img.inverse() * cam_t_pat.inverse() * tool * tool_t_tcp)
        })
        .ok_or_else(|| DrillError::NoRoll {
            drill: roles.drill.0.clone(),
            patient: roles.patient.0.clone(),
        })?;
    let roll_hint = img_t_tcp.rotation() * Vector3::x();
    Ok(channel.facing_rotation(&Vector3::x(), &roll_hint))
}

/// The loop for `channel` (image coordinates) at `at`, its procedure past the gates; the
/// drill's roll from `frames` (the newest seeing the drill and the patient).
pub fn control_loop(
    config: LoopConfig,
    roles: &Roles,
    result: &SetupResult,
    channel: Channel,
    frames: &[TrackerFrame],
    at: TimeUs,
) -> Result<ControlLoop, DrillError> {
    let pat_t_img = result.registration.matrix.inverse();
    let setup = Setup {
        tool_t_tcp: result.drill.tool_t_tcp,
        rob_t_base: result.hand_eye.rob_t_base.ok_or(DrillError::NoBase)?,
        pat_t_img,
        markers: roles.loop_markers(),
        channel,
        img_r_tcp: facing(frames, roles, &pat_t_img, result, &channel)?,
    };
    let procedure =
        crate::gates::passed(at, &result.registration, &result.drill, &result.hand_eye)?;
    Ok(ControlLoop::new(config, setup, procedure)?)
}
