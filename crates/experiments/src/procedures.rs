//! What the operator does before drilling, performed through the devices (a [`Station`]) with the
//! workstation's own algorithms: record tracker frames, pivot the pointer, touch fiducials,
//! calibrate the drill (two-bit or detent) and the robot base (hand-eye).

use nalgebra::{Point3, UnitQuaternion, Vector3, Vector6};
use otodrill_algorithms::calibration::{self as cal, BitLengths, HandEyeOptions};
use otodrill_algorithms::registration::{Registration, register};
use otodrill_devices::{MarkerId, TrackerFrame};
use otodrill_geometry::frames::{Cam, Detent, Img, Pat, Pointer, Rob, Tool};
use otodrill_geometry::{Frame, Transform};
use otodrill_world::assistant::{pointer_down, pointer_touching};
use otodrill_world::world::{DRILL_LENGTH_MM, World};

use crate::station::Station;

/// Why a procedure failed.
#[derive(Debug, thiserror::Error)]
pub enum ProcedureError {
    #[error("the tracker did not see `{0}` while it was needed")]
    NotSeen(String),
    #[error("calibration: {0}")]
    Calibration(#[from] cal::CalibrationError),
    #[error("registration: {0}")]
    Registration(#[from] otodrill_algorithms::registration::RegistrationError),
}

/// Poses and largest tilt of the detent's tip pivot (the prediction uses them too: the
/// rotations set the pivot's dilution).
pub const DETENT_POSES: usize = 20;
pub const DETENT_TILT_DEG: f64 = 25.0;
/// The calibration bits of the two-bit method, mm.
pub const SHORT_BIT_MM: f64 = 40.0;
pub const LONG_BIT_MM: f64 = 55.0;

/// The tracker's names of the bodies the procedures use.
#[derive(Debug, Clone, PartialEq)]
pub struct Bodies {
    pub tool: MarkerId,
    pub base: MarkerId,
    pub patient: MarkerId,
    pub pointer: MarkerId,
    pub detent: MarkerId,
}

impl Default for Bodies {
    fn default() -> Self {
        let id = |s: &str| MarkerId(s.into());
        Self {
            tool: id("drill"),
            base: id("robot-base"),
            patient: id("patient"),
            pointer: id("pointer"),
            detent: id("detent"),
        }
    }
}

/// The pose of `id` in `frame`, if valid.
pub fn pose_in<A: Frame>(frame: &TrackerFrame, id: &MarkerId) -> Option<Transform<Cam, A>> {
    frame.pose(id)
}

/// A spread of orientations for pivoting and touching: tilts up to `tilt_deg` about x and y
/// around `base`, and turns about the axis.
pub fn orientations(
    base: &UnitQuaternion<f64>,
    n: usize,
    tilt_deg: f64,
) -> Vec<UnitQuaternion<f64>> {
    (0..n)
        .map(|k| {
            let a = std::f64::consts::TAU * k as f64 / n as f64;
            let t = tilt_deg.to_radians() * (0.5 + 0.5 * ((k % 3) as f64) / 2.0);
            base * UnitQuaternion::from_euler_angles(t * a.cos(), t * a.sin(), a)
        })
        .collect()
}

/// Pivot calibration of the pointer (its tip in its own frame) in a divot at `divot` (camera).
pub fn pivot_pointer(
    st: &mut Station,
    b: &Bodies,
    divot: &Point3<f64>,
) -> Result<Vector3<f64>, ProcedureError> {
    let down = pointer_down();
    let mut poses: Vec<Transform<Cam, Pointer>> = Vec::new();
    for q in orientations(&down, 24, 25.0) {
        st.world().touch_with_pointer(divot, &q);
        let f = st
            .wait_frame(120)
            .ok_or_else(|| ProcedureError::NotSeen(b.pointer.0.clone()))?;
        poses.extend(pose_in::<Pointer>(&f, &b.pointer));
    }
    st.world().remove_pointer();
    Ok(cal::pivot(&poses)?.tip_in_tool_mm)
}

/// Touches `points` (camera frame) with the pointer, each for a few frames, and returns each
/// point in the frame of body `reference` (eq. 3): `(cam_T_ref)⁻¹ cam_T_pointer tip`.
pub fn touch<R: Frame>(
    st: &mut Station,
    b: &Bodies,
    reference: &MarkerId,
    tip: &Vector3<f64>,
    points: &[Point3<f64>],
) -> Result<Vec<Point3<f64>>, ProcedureError> {
    let down = pointer_touching();
    let mut out = Vec::new();
    for p in points {
        let mut acc = Vec::new();
        for q in orientations(&down, 4, 10.0) {
            st.world().touch_with_pointer(p, &q);
            let f = st
                .wait_frame(120)
                .ok_or_else(|| ProcedureError::NotSeen(b.pointer.0.clone()))?;
            if let (Some(ptr), Some(r)) = (
                pose_in::<Pointer>(&f, &b.pointer),
                pose_in::<R>(&f, reference),
            ) {
                acc.push(
                    (r.inverse() * ptr)
                        .transform_point(&Point3::from(*tip))
                        .coords,
                );
            }
        }
        if acc.is_empty() {
            return Err(ProcedureError::NotSeen(b.pointer.0.clone()));
        }
        out.push(Point3::from(
            acc.iter().sum::<Vector3<f64>>() / acc.len() as f64,
        ));
    }
    st.world().remove_pointer();
    Ok(out)
}

/// Registers image space to the patient: `img` points (sphere centres in image coordinates)
/// against the same spheres touched in the patient frame; returns `img_T_pat` and its FRE.
pub fn register_spheres(
    st: &mut Station,
    b: &Bodies,
    tip: &Vector3<f64>,
    img_points: &[Point3<f64>],
    true_cam_points: &[Point3<f64>],
) -> Result<Registration<Img, Pat>, ProcedureError> {
    let pat_points = touch::<Pat>(st, b, &b.patient, tip, true_cam_points)?;
    Ok(register::<Img, Pat>(img_points, &pat_points, None)?)
}

/// The Hannover two-bit calibration of `tool_T_tcp` (sec. 4.3): each bit's ball touched with
/// the pointer in the drill holder.
pub fn calibrate_two_bit(
    st: &mut Station,
    b: &Bodies,
    tip: &Vector3<f64>,
) -> Result<cal::TwoBitResult, ProcedureError> {
    let lengths = BitLengths {
        short_bit_mm: SHORT_BIT_MM,
        long_bit_mm: LONG_BIT_MM,
        drill_mm: DRILL_LENGTH_MM,
    };
    let mut balls = Vec::new();
    for l in [lengths.short_bit_mm, lengths.long_bit_mm] {
        let ball = st.world().bit_ball(l);
        balls.push(touch::<Tool>(st, b, &b.tool, tip, &[ball])?[0].coords);
    }
    Ok(cal::two_bit(&balls[0], &balls[1], &lengths)?)
}

/// The Vanderbilt detent calibration of `tool_T_tcp` (sec. 4.3): the detent marker pivoted
/// about the drill tip, then about a point 20 mm back on the shaft.
pub fn calibrate_detent(st: &mut Station, b: &Bodies) -> Result<cal::DetentResult, ProcedureError> {
    let mut sessions = Vec::new();
    for back_mm in [0.0, 20.0] {
        let tcp = st.world().true_tcp();
        let mut samples: Vec<(Transform<Cam, Tool>, Transform<Cam, Detent>)> = Vec::new();
        for q in orientations(&tcp.rotation, DETENT_POSES, DETENT_TILT_DEG) {
            st.world().place_detent_on_drill(back_mm, &q);
            let f = st
                .wait_frame(120)
                .ok_or_else(|| ProcedureError::NotSeen(b.detent.0.clone()))?;
            if let (Some(t), Some(d)) = (
                pose_in::<Tool>(&f, &b.tool),
                pose_in::<Detent>(&f, &b.detent),
            ) {
                samples.push((t, d));
            }
        }
        sessions.push(samples);
    }
    st.world().remove_detent();
    Ok(cal::detent(&sessions[0], &sessions[1])?)
}

/// The end effector's orientations of the hand-eye calibration: rotation vectors (rad, BASE)
/// of the TCP from where it started, the first the start itself. They turn about different
/// axes (the solver needs two or more rotation axes; sec. 4.3) and by at most 0.2 rad, so the
/// markers stay in view. `otodrill run` calibrates the robot base with the first of them,
/// scaled down to keep the motion short.
pub const HAND_EYE_TURNS_RAD: [[f64; 3]; 8] = [
    [0.0, 0.0, 0.0],
    [0.15, 0.0, 0.0],
    [0.0, 0.15, 0.0],
    [0.0, 0.0, 0.2],
    [-0.1, 0.1, 0.1],
    [0.1, 0.1, -0.15],
    [0.0, -0.12, 0.1],
    [-0.08, -0.08, -0.08],
];

/// Hand-eye calibration (sec. 4.3, "known rotations of its EE frame"): the robot turns its TCP
/// about several axes; the controller's poses, the drill marker's and the base marker's give
/// `ee_T_tool`, `cam_T_base` and `rob_T_base`.
pub fn calibrate_hand_eye(
    st: &mut Station,
    b: &Bodies,
    step_mm: f64,
    step_rad: f64,
    options: &HandEyeOptions,
) -> Result<cal::HandEyeResult, ProcedureError> {
    let (mut robot, mut tool, mut rob) = (Vec::new(), Vec::new(), Vec::new());
    let mut at = Vector3::zeros();
    for t in HAND_EYE_TURNS_RAD {
        let goal = Vector3::from(t);
        let d = goal - at;
        at = goal;
        st.move_by(
            &Vector6::new(0.0, 0.0, 0.0, d.x, d.y, d.z),
            step_mm,
            step_rad,
        );
        let f = st
            .wait_frame(120)
            .ok_or_else(|| ProcedureError::NotSeen(b.tool.0.clone()))?;
        // The robot's pose as its driver reports it, the markers' as the tracker's does.
        if let (Some(t), Some(r), Some(e)) = (
            pose_in::<Tool>(&f, &b.tool),
            pose_in::<Rob>(&f, &b.base),
            st.robot_pose(),
        ) {
            robot.push(e);
            tool.push(t);
            rob.push(r);
        }
    }
    st.move_by(
        &Vector6::new(0.0, 0.0, 0.0, -at.x, -at.y, -at.z),
        step_mm,
        step_rad,
    );
    Ok(cal::hand_eye(&robot, &tool, Some(&rob), options)?)
}

/// The camera-frame positions of points given in the mounted phantom's frame (the truth the
/// operator's hand finds by touch).
pub fn block_points_in_cam(world: &World, points: &[Point3<f64>]) -> Vec<Point3<f64>> {
    let Some(cam_t_block) = world.cam_t_block() else {
        return Vec::new();
    };
    points.iter().map(|p| cam_t_block * p).collect()
}
