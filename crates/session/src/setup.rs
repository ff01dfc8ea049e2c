//! The set-up a site goes through before drilling, in order, each step through the devices or
//! taken from its file:
//!
//! 1. the pointer's pivot (when a later step needs the pointer);
//! 2. the fiducials touched in any order and the registration ([`crate::capture`]);
//! 3. the drill's calibration, two-bit or detent;
//! 4. the gates of both, before the robot moves;
//! 5. the hand-held tools out of the tracker's view, then the robot base's calibration
//!    ([`crate::base`]) and its gate;
//! 6. the static recording for the fusion's noise ([`crate::noise`]).
//!
//! The same steps with the same parameters run for `otodrill run` against real devices and
//! for the demo against the simulated ones; only the devices behind the station and the hand
//! that acts at each prompt differ.

use nalgebra::{Point3, UnitQuaternion};
use otodrill_algorithms::calibration::{BitLengths, HandEyeOptions};
use otodrill_formats::markups::Fiducial;
use otodrill_formats::setup::{DrillFile, HandEyeFile, RegistrationFile, SCHEMA_VERSION};
use otodrill_formats::system::SystemConfig;
use otodrill_runtime::procedure::Refused;

use crate::base::{self, BaseCalibration, BaseError};
use crate::capture::{self, Bodies, CaptureConfig, CaptureError, PointerTip, TouchedRegistration};
use crate::noise::{self, NoiseError, StaticRecording};
use crate::roles::Roles;
use crate::station::{Station, StepLimits};

/// How the drill's tip is calibrated.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum DrillCalibration {
    /// Two calibration bits' balls touched with the pointer (Hannover, sec. 4.3).
    TwoBit(BitLengths),
    /// The detent marker pivoted on the tip and on the shaft (Vanderbilt, sec. 4.3).
    Detent,
}

impl DrillCalibration {
    /// The site's method: the detent where the system has a detent tool, else two-bit with
    /// `bits`.
    pub fn for_site(cfg: &SystemConfig, bits: BitLengths) -> Self {
        match cfg.tool(otodrill_formats::system::ToolRole::Detent) {
            Some(_) => Self::Detent,
            None => Self::TwoBit(bits),
        }
    }
}

/// What the set-up needs to know before it starts.
#[derive(Debug, Clone)]
pub struct SetupPlan {
    pub roles: Roles,
    /// The image's fiducials (LPS mm), for the registration when no file gives it.
    pub fiducials: Vec<Fiducial>,
    /// Where the TRE is predicted (image coordinates): the plan's targets.
    pub targets_img: Vec<Point3<f64>>,
    pub drill: DrillCalibration,
    pub capture: CaptureConfig,
    pub hand_eye: HandEyeOptions,
    pub limits: StepLimits,
    /// The static recording's length, µs.
    pub static_us: i64,
}

impl SetupPlan {
    /// The plan of `cfg`'s site: its roles, the default thresholds, the robot's step limits.
    pub fn for_site(
        cfg: &SystemConfig,
        fiducials: Vec<Fiducial>,
        targets_img: Vec<Point3<f64>>,
        drill: DrillCalibration,
    ) -> Result<Self, crate::roles::MissingRole> {
        let roles = Roles::of(cfg)?;
        Ok(Self {
            roles,
            fiducials,
            targets_img,
            drill,
            capture: CaptureConfig::default(),
            hand_eye: HandEyeOptions::default(),
            limits: StepLimits::of(cfg),
            static_us: noise::STATIC_US,
        })
    }
}

/// The steps' results that a file gives instead.
#[derive(Debug, Clone, Default)]
pub struct Given {
    pub registration: Option<RegistrationFile>,
    pub drill: Option<DrillFile>,
    pub hand_eye: Option<HandEyeFile>,
}

/// Why the set-up stopped.
#[derive(Debug, thiserror::Error)]
pub enum SetupError {
    #[error(transparent)]
    Capture(#[from] CaptureError),
    #[error(transparent)]
    Base(#[from] BaseError),
    #[error(transparent)]
    Noise(#[from] NoiseError),
    #[error("the {0} does not pass its gate: {1}")]
    Gate(&'static str, Refused),
    #[error("the registration needs the image's fiducials")]
    NoFiducials,
    #[error("the {0} needs the pointer: the system file has no tool with role \"pointer\"")]
    NoPointer(&'static str),
}

/// What the set-up established; each result in the shape of its file, and whether it was made
/// here or taken from a file.
#[derive(Debug, Clone)]
pub struct SetupResult {
    pub pointer: Option<PointerTip>,
    pub registration: RegistrationFile,
    pub registration_made: bool,
    pub drill: DrillFile,
    pub drill_made: bool,
    /// The detent's orientations during the tip pivot, when calibrated here by the detent.
    pub detent_rotations: Vec<UnitQuaternion<f64>>,
    pub hand_eye: HandEyeFile,
    pub hand_eye_made: bool,
    pub statics: StaticRecording,
}

/// The registration's file from what was touched.
pub fn registration_file(r: &TouchedRegistration, fids: &[Fiducial]) -> RegistrationFile {
    let reg = &r.registration;
    RegistrationFile {
        schema_version: SCHEMA_VERSION,
        matrix: reg.fixed_t_moving,
        fre_rms_mm: reg.fre_rms_mm,
        residuals_mm: reg.residuals_mm.clone(),
        fle_estimate_mm: Some(r.fle_mm),
        fle_used_mm: Some(r.fle_mm),
        predicted_tre_rms_mm: r.predicted_tre_mm.clone(),
        n: fids.len(),
        fiducials: fids.iter().map(|f| f.label.clone()).collect(),
    }
}

/// The hand-eye calibration's file.
pub fn hand_eye_file(b: &BaseCalibration, options: &HandEyeOptions) -> HandEyeFile {
    let r = &b.result;
    HandEyeFile {
        schema_version: SCHEMA_VERSION,
        ee_t_tool: Some(r.ee_t_tool),
        cam_t_base: Some(r.cam_t_base),
        rob_t_base: Some(b.rob_t_base),
        rotation_residual_deg: Some(r.rotation_residual_deg),
        translation_residual_mm: r.translation_residual_mm,
        method: Some(r.method.name().to_string()),
        refined: Some(options.refine),
        n: Some(b.samples),
    }
}

/// The pointer's bodies, or the error naming the step that needs it.
fn bodies(roles: &Roles, step: &'static str) -> Result<Bodies, SetupError> {
    Ok(Bodies {
        pointer: roles.pointer.clone().ok_or(SetupError::NoPointer(step))?,
        patient: roles.patient.clone(),
        tool: roles.drill.clone(),
        detent: roles.detent.clone(),
    })
}

/// The drill's calibration through the devices; its file and the detent's rotations.
fn calibrate_drill(
    st: &mut Station,
    plan: &SetupPlan,
    pointer: Option<(&PointerTip, Point3<f64>)>,
    say: &mut dyn FnMut(&str),
) -> Result<(DrillFile, Vec<UnitQuaternion<f64>>), SetupError> {
    let c = &plan.capture;
    let file = |tool_t_tcp| DrillFile {
        schema_version: SCHEMA_VERSION,
        tool_t_tcp,
        length_check_mm: None,
        ball_separation_mm: None,
        tip_rms_mm: None,
        shaft_rms_mm: None,
        detent_mismatch_mm: None,
    };
    match plan.drill {
        DrillCalibration::TwoBit(lengths) => {
            let b = bodies(&plan.roles, "two-bit calibration")?;
            let at = pointer.ok_or(SetupError::NoPointer("two-bit calibration"))?;
            let r = capture::two_bit(st, &b, at, &lengths, c, say)?;
            let d = DrillFile {
                length_check_mm: Some(r.length_check_mm),
                ball_separation_mm: Some(r.ball_separation_mm),
                ..file(r.tool_t_tcp)
            };
            Ok((d, Vec::new()))
        }
        DrillCalibration::Detent => {
            let b = Bodies {
                pointer: plan
                    .roles
                    .pointer
                    .clone()
                    .unwrap_or_else(|| plan.roles.drill.clone()),
                patient: plan.roles.patient.clone(),
                tool: plan.roles.drill.clone(),
                detent: plan.roles.detent.clone(),
            };
            let d = capture::detent(st, &b, c, say)?;
            let r = &d.result;
            let f = DrillFile {
                tip_rms_mm: Some(r.tip_rms_mm),
                shaft_rms_mm: Some(r.shaft_rms_mm),
                detent_mismatch_mm: Some(r.detent_mismatch_mm),
                ..file(r.tool_t_tcp)
            };
            Ok((f, d.rotations))
        }
    }
}

/// Runs the set-up through `st`, taking what `given` holds instead of making it; `say` gets
/// every prompt and report for the person at the workstation.
pub fn run(
    st: &mut Station,
    cfg: &SystemConfig,
    plan: &SetupPlan,
    given: Given,
    say: &mut dyn FnMut(&str),
) -> Result<SetupResult, SetupError> {
    let needs_pointer = given.registration.is_none()
        || (given.drill.is_none() && matches!(plan.drill, DrillCalibration::TwoBit(_)));
    let pointer = match needs_pointer {
        true => {
            let b = bodies(&plan.roles, "pointer's pivot")?;
            Some(capture::pivot_pointer(st, &b, &plan.capture, say)?)
        }
        false => None,
    };
    // Where the pointer was captured last: the next step must see it leave first.
    let mut last = pointer.as_ref().map(|t| t.divot_cam);
    let (registration, registration_made) = match (given.registration, &pointer) {
        (Some(r), _) => (r, false),
        (None, Some(tip)) => {
            if plan.fiducials.is_empty() {
                return Err(SetupError::NoFiducials);
            }
            let b = bodies(&plan.roles, "registration")?;
            let fids = &plan.fiducials;
            let (touched, left_at) =
                capture::touch_fiducials(st, &b, tip, fids, &plan.capture, say)?;
            last = Some(left_at);
            let r = capture::register_touched(fids, &touched, &plan.targets_img)?;
            say(&format!(
                "registered: FRE {:.2} mm, largest predicted TRE at the targets {:.2} mm",
                r.registration.fre_rms_mm,
                r.predicted_tre_mm.iter().copied().fold(0.0, f64::max)
            ));
            (registration_file(&r, fids), true)
        }
        (None, None) => return Err(SetupError::NoPointer("registration")),
    };
    crate::gates::check_registration(&registration)
        .map_err(|e| SetupError::Gate("registration", e))?;
    let (drill, drill_made, detent_rotations) = match given.drill {
        Some(d) => (d, false, Vec::new()),
        None => {
            let at = pointer.as_ref().zip(last);
            let (d, rotations) = calibrate_drill(st, plan, at, say)?;
            (d, true, rotations)
        }
    };
    crate::gates::check_drill(&drill).map_err(|e| SetupError::Gate("drill's calibration", e))?;
    let (hand_eye, hand_eye_made) = match given.hand_eye.filter(|h| h.rob_t_base.is_some()) {
        Some(h) => (h, false),
        None => {
            let tools: Vec<_> = [&plan.roles.pointer, &plan.roles.detent]
                .into_iter()
                .flatten()
                .cloned()
                .collect();
            capture::hands_clear(st, &tools, &plan.capture, say)?;
            say("calibrating the robot base: the robot turns the drill about its tip");
            let b = base::calibrate(st, &plan.roles, &plan.limits, &plan.hand_eye)?;
            say(&format!(
                "robot base calibrated: residual {:.3} mm over {} samples",
                b.result.translation_residual_mm, b.samples
            ));
            (hand_eye_file(&b, &plan.hand_eye), true)
        }
    };
    crate::gates::passed(st.now(), &registration, &drill, &hand_eye)
        .map_err(|e| SetupError::Gate("robot base's calibration", e))?;
    say("recording the tracker with the robot still");
    let statics = noise::record(st, &plan.roles, &drill.tool_t_tcp, plan.static_us, cfg)?;
    Ok(SetupResult {
        pointer,
        registration,
        registration_made,
        drill,
        drill_made,
        detent_rotations,
        hand_eye,
        hand_eye_made,
        statics,
    })
}
