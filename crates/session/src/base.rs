//! The robot base's calibration (hand-eye, sec. 4.3: "known rotations of its EE frame"): the
//! robot turns its TCP about itself through [`TURNS_RAD`]; at each orientation, once the robot
//! is at rest, its reported pose goes with every frame that sees the drill's and the base's
//! markers together (a moving robot would need them paired by time; a still one does not, and
//! the robot's and the tracker's cycles need not line up); back at the start, the solver gives
//! `ee_T_tool`, `cam_T_base` and `rob_T_base`. Every move goes through the robot's step limits.

use nalgebra::{UnitQuaternion, Vector3};
use otodrill_algorithms::calibration::{self as cal, HandEyeOptions, HandEyeResult};
use otodrill_geometry::Transform;
use otodrill_geometry::frames::{Base, Cam, Ee, Rob, Tool};

use crate::roles::Roles;
use crate::station::{AtRest, Station, StationError, StepLimits};

/// The TCP's orientations, rotation vectors (rad, BASE) from where it started, the first the
/// start itself. They turn about different axes (the solver needs two or more rotation axes)
/// by at most 0.12 rad (7°), so the markers stay in view and the motion stays short.
pub const TURNS_RAD: [[f64; 3]; 6] = [
    [0.0, 0.0, 0.0],
    [0.09, 0.0, 0.0],
    [0.0, 0.09, 0.0],
    [0.0, 0.0, 0.12],
    [-0.06, 0.06, 0.06],
    [0.06, 0.06, -0.09],
];

/// Frames that see both markers, at least, at each orientation.
pub const FRAMES_PER_POSE: usize = 4;

/// How long the robot may take to come to rest, and the tracker to deliver those frames, µs.
pub const REST_TIMEOUT_US: i64 = 3_000_000;

/// Why the base's calibration failed.
#[derive(Debug, thiserror::Error)]
pub enum BaseError {
    #[error("at orientation {pose} of the robot base's calibration: {cause}")]
    Devices { pose: usize, cause: StationError },
    #[error(
        "at orientation {pose} of the robot base's calibration the tracker saw the drill ({drill}) \
         and the robot base ({base}) together in none of {frames} frames (the drill: {drill_status}; \
         the base: {base_status}): keep both markers in the tracker's volume"
    )]
    NotSeen {
        pose: usize,
        drill: String,
        base: String,
        frames: usize,
        drill_status: String,
        base_status: String,
    },
    #[error("the robot base's hand-eye calibration")]
    Solve(#[from] cal::CalibrationError),
    #[error("the hand-eye solver gave no rob_T_base")]
    NoBase,
}

/// The calibration with what it was made from.
#[derive(Debug, Clone)]
pub struct BaseCalibration {
    pub rob_t_base: Transform<Rob, Base>,
    pub result: HandEyeResult,
    /// Orientations visited and samples paired.
    pub poses: usize,
    pub samples: usize,
}

/// The robot's `base_T_ee` with the drill's and the base's markers seen at the same time.
#[derive(Default)]
struct Samples {
    robot: Vec<Transform<Base, Ee>>,
    tool: Vec<Transform<Cam, Tool>>,
    base: Vec<Transform<Cam, Rob>>,
}

impl Samples {
    /// Adds the frames of `rest` that saw both markers, each with the robot's pose at rest (it
    /// was still before the frames were taken and held still while they were: any of its states
    /// then is the pose); how many.
    fn add(&mut self, rest: &AtRest, roles: &Roles) -> usize {
        let Some(ee) = rest
            .robot
            .iter()
            .rev()
            .find_map(|s| s.value().map(|v| v.measured_cp))
        else {
            return 0;
        };
        let mut n = 0;
        for f in &rest.frames {
            if let (Some(tool), Some(base)) = (f.pose(&roles.drill), f.pose(&roles.robot_base)) {
                self.robot.push(ee);
                self.tool.push(tool);
                self.base.push(base);
                n += 1;
            }
        }
        n
    }
}

/// How `id` was reported in `frames`: each status with its count ("valid 2, out-of-volume 2").
fn statuses(frames: &[otodrill_devices::TrackerFrame], id: &otodrill_devices::MarkerId) -> String {
    let mut counts: Vec<(String, usize)> = Vec::new();
    for f in frames {
        let s = f
            .markers
            .iter()
            .find(|m| &m.id == id)
            .map_or("not reported".to_string(), |m| {
                format!("{:?}", m.pose.status())
            });
        match counts.iter_mut().find(|(k, _)| *k == s) {
            Some((_, n)) => *n += 1,
            None => counts.push((s, 1)),
        }
    }
    let parts: Vec<String> = counts.iter().map(|(s, n)| format!("{s} {n}")).collect();
    parts.join(", ")
}

/// Turns the TCP from the rotation `at` (from its start, BASE) to `goal`, the drill's and the
/// base's markers in view throughout.
fn turn_to(
    st: &mut Station,
    at: &mut UnitQuaternion<f64>,
    goal: UnitQuaternion<f64>,
    (limits, roles): (&StepLimits, &Roles),
) -> Result<(), StationError> {
    let w = (goal * at.inverse()).scaled_axis();
    let needs = [&roles.drill, &roles.robot_base];
    st.move_by(&Vector3::zeros(), &w, limits, &needs)?;
    *at = goal;
    Ok(())
}

/// Calibrates the robot base through `st`; `options` chooses the solver.
pub fn calibrate(
    st: &mut Station,
    roles: &Roles,
    limits: &StepLimits,
    options: &HandEyeOptions,
) -> Result<BaseCalibration, BaseError> {
    let mut samples = Samples::default();
    let mut at = UnitQuaternion::identity();
    for (pose, turn) in TURNS_RAD.iter().enumerate() {
        let devices = |cause| BaseError::Devices { pose, cause };
        let goal = UnitQuaternion::from_scaled_axis(Vector3::from(*turn));
        turn_to(st, &mut at, goal, (limits, roles)).map_err(devices)?;
        let rest = st
            .record_at_rest(FRAMES_PER_POSE, REST_TIMEOUT_US)
            .map_err(devices)?;
        if samples.add(&rest, roles) == 0 {
            return Err(BaseError::NotSeen {
                pose,
                drill: roles.drill.0.clone(),
                base: roles.robot_base.0.clone(),
                frames: rest.frames.len(),
                drill_status: statuses(&rest.frames, &roles.drill),
                base_status: statuses(&rest.frames, &roles.robot_base),
            });
        }
    }
    turn_to(st, &mut at, UnitQuaternion::identity(), (limits, roles)).map_err(|cause| {
        BaseError::Devices {
            pose: TURNS_RAD.len(),
            cause,
        }
    })?;
    let result = cal::hand_eye(&samples.robot, &samples.tool, Some(&samples.base), options)?;
    Ok(BaseCalibration {
        rob_t_base: result.rob_t_base.ok_or(BaseError::NoBase)?,
        poses: TURNS_RAD.len(),
        samples: samples.robot.len(),
        result,
    })
}
