//! The robot base's calibration (hand-eye, sec. 4.3: "known rotations of its EE frame"): the
//! robot turns its TCP about itself through [`TURNS_RAD`]; at each orientation, once the robot
//! is at rest, its reported pose and the frames that see the drill's and the base's markers
//! together are paired by time; back at the start, the solver gives `ee_T_tool`, `cam_T_base`
//! and `rob_T_base`. Every move goes through the robot's step limits.

use nalgebra::{UnitQuaternion, Vector3};
use otodrill_algorithms::calibration::{self as cal, HandEyeOptions, HandEyeResult, pair_by_time};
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
         and the robot base ({base}) together in none of {frames} frames"
    )]
    NotSeen {
        pose: usize,
        drill: String,
        base: String,
        frames: usize,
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
    /// Adds the frames of `rest` that saw both markers, each paired with the robot state
    /// nearest in time (within `max_dt_s`); how many.
    fn add(&mut self, rest: &AtRest, roles: &Roles, max_dt_s: f64) -> usize {
        let seen: Vec<(f64, (Transform<Cam, Tool>, Transform<Cam, Rob>))> = rest
            .frames
            .iter()
            .filter_map(|f| {
                let both = (f.pose(&roles.drill)?, f.pose(&roles.robot_base)?);
                Some((f.measured_at.as_secs_f64(), both))
            })
            .collect();
        let robot: Vec<(f64, Transform<Base, Ee>)> = rest
            .robot
            .iter()
            .filter_map(|s| Some((s.measured_at().as_secs_f64(), s.value()?.measured_cp)))
            .collect();
        let pairs = pair_by_time(&seen, &robot, max_dt_s);
        for ((tool, base), ee) in &pairs {
            self.robot.push(*ee);
            self.tool.push(*tool);
            self.base.push(*base);
        }
        pairs.len()
    }
}

/// Turns the TCP from the rotation `at` (from its start, BASE) to `goal`.
fn turn_to(
    st: &mut Station,
    at: &mut UnitQuaternion<f64>,
    goal: UnitQuaternion<f64>,
    limits: &StepLimits,
) -> Result<(), StationError> {
    let w = (goal * at.inverse()).scaled_axis();
    st.move_by(&Vector3::zeros(), &w, limits)?;
    *at = goal;
    Ok(())
}

/// Calibrates the robot base through `st`. `max_dt_s` pairs a frame with a robot state (the
/// robot's link cycle); `options` chooses the solver.
pub fn calibrate(
    st: &mut Station,
    roles: &Roles,
    limits: &StepLimits,
    max_dt_s: f64,
    options: &HandEyeOptions,
) -> Result<BaseCalibration, BaseError> {
    let mut samples = Samples::default();
    let mut at = UnitQuaternion::identity();
    for (pose, turn) in TURNS_RAD.iter().enumerate() {
        let devices = |cause| BaseError::Devices { pose, cause };
        let goal = UnitQuaternion::from_scaled_axis(Vector3::from(*turn));
        turn_to(st, &mut at, goal, limits).map_err(devices)?;
        let rest = st
            .record_at_rest(FRAMES_PER_POSE, REST_TIMEOUT_US)
            .map_err(devices)?;
        if samples.add(&rest, roles, max_dt_s) == 0 {
            return Err(BaseError::NotSeen {
                pose,
                drill: roles.drill.0.clone(),
                base: roles.robot_base.0.clone(),
                frames: rest.frames.len(),
            });
        }
    }
    turn_to(st, &mut at, UnitQuaternion::identity(), limits).map_err(|cause| {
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
