//! Guided capture of the set-up steps that need a hand with a tracked tool (`otodrill run`
//! performs the registration and the drill's calibration itself when no file gives them). The
//! workstation prompts, watches the tracker stream while the robot holds, and
//! takes each measurement when it sees the hand do it:
//!
//! - a **pivot** ([`PivotWatch`]): over the last [`CaptureConfig::pivot_window_s`] a point of
//!   the tool stayed still (the pivot solve's RMS and largest residual within
//!   [`CaptureConfig::pivot_max_rms_mm`] and [`CaptureConfig::pivot_max_residual_mm`]) while
//!   the line from the marker to that point swept [`CaptureConfig::pivot_min_tilt_deg`] or
//!   more (a spin about that line tells nothing about the point);
//! - a **dwell** ([`Dwell`]): for [`CaptureConfig::dwell_s`] the pointer's tip scattered by at
//!   most [`CaptureConfig::dwell_rms_mm`] about its mean and the means of the first and the
//!   second half of that time differ by at most [`CaptureConfig::dwell_drift_mm`] (the tip's
//!   jitter is not motion, a slow slide is), after it had left the point captured before by
//!   more than [`CaptureConfig::away_mm`] (so one rest is never taken twice, and a pointer left
//!   in the divot is not a fiducial).
//!
//! The steps: the pointer's pivot calibration ([`pivot_pointer`]), touching the image's
//! fiducials in any order ([`touch_fiducials`], identified by their geometry), the registration
//! ([`register_touched`]), and the drill's
//! calibration by the Hannover two bits ([`two_bit`]) or the Vanderbilt detent ([`detent`]).
//! Each step has a time limit; a step that the hand does not complete is an error naming what
//! the tracker saw.

use std::collections::VecDeque;

use nalgebra::{Point3, Vector3};
use otodrill_algorithms::calibration::{
    self as cal, BitLengths, CalibrationError, DetentResult, DetentSample, PivotResult,
    TwoBitResult,
};
use otodrill_algorithms::registration::{
    Registration, RegistrationError, fle_from_fre, predicted_tre_rms, register,
};
use otodrill_devices::{MarkerId, TimeUs, TrackerFrame};
use otodrill_formats::markups::Fiducial;
use otodrill_geometry::frames::{Cam, Detent, Img, Pat, Pointer, Tool};
use otodrill_geometry::{Frame, Transform};

use crate::identify::identify;

/// Where the frames come from: the robot held still while a person works.
pub trait Hold {
    /// Holds the robot a short while (about 0.1 s) and returns the time then and the tracker
    /// frames delivered meanwhile; an error if the robot's link is lost (the steps end).
    fn hold(&mut self) -> Result<(TimeUs, Vec<TrackerFrame>), CaptureError>;
}

/// The thresholds of the detectors and the steps' time limit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CaptureConfig {
    /// A rest lasts this long, s.
    pub dwell_s: f64,
    /// The tip positions' RMS distance from their mean in a rest, at most, mm (above the
    /// tip's jitter, 0.3 mm for the Hannover pointer; far below the moves between fiducials).
    /// The guided steps allow twice the pointer pivot's RMS where that is more.
    pub dwell_rms_mm: f64,
    /// The distance between the means of a rest's two halves, at most, mm.
    pub dwell_drift_mm: f64,
    /// Before the next rest counts, the tip leaves the last captured point by this much, mm.
    pub away_mm: f64,
    /// A pivot is looked for in the poses of this last stretch of time, s...
    pub pivot_window_s: f64,
    /// ...once they span this long, s.
    pub pivot_min_s: f64,
    /// The largest angle between the marker-to-pivot line of the window's first pose and of
    /// any other, at least, degrees.
    pub pivot_min_tilt_deg: f64,
    /// The pivot solve's RMS residual, at most, mm.
    pub pivot_max_rms_mm: f64,
    /// Its largest residual, at most, mm (a slip within the window shows here first).
    pub pivot_max_residual_mm: f64,
    /// Poses in the window, at least.
    pub pivot_min_poses: usize,
    /// Each step's time limit, s.
    pub timeout_s: f64,
}

impl Default for CaptureConfig {
    fn default() -> Self {
        Self {
            dwell_s: 1.0,
            dwell_rms_mm: 0.6,
            dwell_drift_mm: 0.5,
            away_mm: 5.0,
            pivot_window_s: 5.0,
            pivot_min_s: 3.0,
            pivot_min_tilt_deg: 20.0,
            pivot_max_rms_mm: 0.8,
            pivot_max_residual_mm: 1.5,
            pivot_min_poses: 30,
            timeout_s: 300.0,
        }
    }
}

/// Why a guided step failed.
#[derive(Debug, thiserror::Error)]
pub enum CaptureError {
    #[error(
        "{step}: not done within {timeout_s} s ({frames} tracker frames, {seen} of them seeing {needs})"
    )]
    Timeout {
        step: String,
        timeout_s: f64,
        frames: usize,
        seen: usize,
        needs: String,
    },
    #[error("calibration")]
    Calibration(#[from] CalibrationError),
    #[error("registration")]
    Registration(#[from] RegistrationError),
    #[error("the detent calibration needs a tool with role \"detent\" in the system file")]
    NoDetent,
    #[error("{0}")]
    Link(String),
    #[error("the touched fiducials")]
    Identify(#[from] crate::identify::IdentifyError),
}

/// The tracker's names of the bodies the steps watch.
#[derive(Debug, Clone, PartialEq)]
pub struct Bodies {
    pub pointer: MarkerId,
    pub patient: MarkerId,
    pub tool: MarkerId,
    pub detent: Option<MarkerId>,
}

/// A rest of the tip found by [`Dwell`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rest {
    /// The mean tip position in the reference frame, mm.
    pub point: Point3<f64>,
    /// Where the tip rested in the camera (what the next rest must leave).
    pub at_cam: Point3<f64>,
    pub samples: usize,
    /// RMS distance of the samples from their mean, mm.
    pub scatter_rms_mm: f64,
}

/// Finds rests of the tip: see the [module documentation](self).
#[derive(Debug, Clone, Default)]
pub struct Dwell {
    /// (time s, tip in the reference frame, tip in the camera)
    window: VecDeque<(f64, Vector3<f64>, Vector3<f64>)>,
    away_from: Option<Vector3<f64>>,
}

impl Dwell {
    /// A detector whose first rest must leave `away_from` (camera frame) first.
    pub fn new(away_from: Option<Point3<f64>>) -> Self {
        Self {
            window: VecDeque::new(),
            away_from: away_from.map(|p| p.coords),
        }
    }

    /// One frame's tip (None: the pointer or the reference was not seen, which ends a rest).
    pub fn push(
        &mut self,
        cfg: &CaptureConfig,
        t_s: f64,
        tip: Option<(Point3<f64>, Point3<f64>)>,
    ) -> Option<Rest> {
        let Some((in_ref, in_cam)) = tip else {
            self.window.clear();
            return None;
        };
        if let Some(q) = self.away_from {
            if (in_cam.coords - q).norm() <= cfg.away_mm {
                return None;
            }
            self.away_from = None;
        }
        self.window.push_back((t_s, in_ref.coords, in_cam.coords));
        while self.window.front().is_some_and(|w| t_s - w.0 > cfg.dwell_s) {
            self.window.pop_front();
        }
        let rest = self.still(cfg, t_s)?;
        self.window.clear();
        self.away_from = Some(rest.at_cam.coords);
        Some(rest)
    }

    /// The window as a rest, if it spans the dwell, scatters little and does not drift.
    fn still(&self, cfg: &CaptureConfig, t_s: f64) -> Option<Rest> {
        let first = self.window.front()?.0;
        // Frames come at the tracker's period: a window that has lost its oldest frame to the
        // dwell's time spans a little less than it.
        if self.window.len() < 6 || t_s - first < 0.9 * cfg.dwell_s {
            return None;
        }
        let tips: Vec<Vector3<f64>> = self.window.iter().map(|w| w.1).collect();
        let half = tips.len() / 2;
        let (early, late) = (spread(&tips[..half]), spread(&tips[half..]));
        let drift = (early.0 - late.0).norm();
        if spread(&tips).1 > cfg.dwell_rms_mm || drift > cfg.dwell_drift_mm {
            return None;
        }
        // The rest is taken as soon as the window passes, so its oldest frames may still be
        // arriving: the measurement is the second half's.
        let in_cam: Vec<Vector3<f64>> = self.window.iter().skip(half).map(|w| w.2).collect();
        Some(Rest {
            point: Point3::from(late.0),
            at_cam: Point3::from(spread(&in_cam).0),
            samples: tips.len() - half,
            scatter_rms_mm: late.1,
        })
    }
}

/// The mean of `points` and their RMS distance from it.
fn spread(points: &[Vector3<f64>]) -> (Vector3<f64>, f64) {
    let n = points.len() as f64;
    let mean = points.iter().sum::<Vector3<f64>>() / n;
    let ss: f64 = points.iter().map(|p| (p - mean).norm_squared()).sum();
    (mean, (ss / n).sqrt())
}

/// A pivot found by [`PivotWatch`]: the solve and the samples it used.
#[derive(Debug, Clone)]
pub struct Pivoted<S> {
    pub result: PivotResult,
    pub samples: Vec<S>,
    /// The largest angle between the marker-to-pivot line of the first pose and of any
    /// other, degrees.
    pub tilt_deg: f64,
}

/// How far the line from the marker to the pivot point `p` (frame `b`) swept over `poses`:
/// the largest angle between its direction in the first pose and in any other, degrees. A
/// point at the marker's origin has no line; then the marker's own rotation counts.
fn sweep_deg<A: Frame, B: Frame>(poses: &[Transform<A, B>], p: &Vector3<f64>) -> f64 {
    let Some(first) = poses.first() else {
        return 0.0;
    };
    let angle = |t: &Transform<A, B>| match p.norm() > 1.0 {
        true => (first.rotation() * p).angle(&(t.rotation() * p)),
        false => first.rotation().angle_to(&t.rotation()),
    };
    poses.iter().map(angle).fold(0.0, f64::max).to_degrees()
}

/// How many new samples between two pivot solves (a solve is cheap; this only keeps it from
/// running at every frame).
const SOLVE_EVERY: usize = 5;

/// Finds a pivot in a stream of samples `S` with poses `a_T_b`: see the
/// [module documentation](self).
#[derive(Debug, Clone)]
pub struct PivotWatch<S> {
    window: VecDeque<(f64, S)>,
    pushed: usize,
    /// The pivot point (frame `a`) must lie at least this far from that point, mm.
    distinct_from: Option<(Vector3<f64>, f64)>,
}

impl<S: Clone> PivotWatch<S> {
    /// `distinct_from`: a point (frame `a`) and a distance the pivot point must keep from it
    /// (the detent's second pivot is on the shaft, not on the tip again).
    pub fn new(distinct_from: Option<(Vector3<f64>, f64)>) -> Self {
        Self {
            window: VecDeque::new(),
            pushed: 0,
            distinct_from,
        }
    }

    /// One sample (None: not seen; the window keeps what it has).
    pub fn push<A: Frame, B: Frame>(
        &mut self,
        cfg: &CaptureConfig,
        t_s: f64,
        sample: Option<S>,
        pose: impl Fn(&S) -> Transform<A, B>,
    ) -> Option<Pivoted<S>> {
        self.window.push_back((t_s, sample?));
        while self
            .window
            .front()
            .is_some_and(|w| t_s - w.0 > cfg.pivot_window_s)
        {
            self.window.pop_front();
        }
        self.pushed += 1;
        let span = t_s - self.window.front().map_or(t_s, |w| w.0);
        let enough = self.window.len() >= cfg.pivot_min_poses && span >= cfg.pivot_min_s;
        if !self.pushed.is_multiple_of(SOLVE_EVERY) || !enough {
            return None;
        }
        let poses: Vec<Transform<A, B>> = self.window.iter().map(|w| pose(&w.1)).collect();
        let result = cal::pivot(&poses).ok()?;
        let tilt = sweep_deg(&poses, &result.tip_in_tool_mm);
        let still =
            result.rms_mm <= cfg.pivot_max_rms_mm && result.max_mm <= cfg.pivot_max_residual_mm;
        let distinct = self
            .distinct_from
            .is_none_or(|(q, d)| (result.pivot_in_tracker_mm - q).norm() >= d);
        (tilt >= cfg.pivot_min_tilt_deg && still && distinct).then(|| Pivoted {
            result,
            samples: self.window.iter().map(|w| w.1.clone()).collect(),
            tilt_deg: tilt,
        })
    }
}

/// Holds until `each` returns a result for a frame, or the step's time is up. `needs` names
/// what `seen` looks for in a frame (for the time-out's message).
fn watch<T>(
    h: &mut dyn Hold,
    cfg: &CaptureConfig,
    step: &str,
    needs: (&str, &dyn Fn(&TrackerFrame) -> bool),
    mut each: impl FnMut(&TrackerFrame) -> Option<T>,
) -> Result<T, CaptureError> {
    let (mut frames, mut seen) = (0, 0);
    let mut start = None;
    loop {
        let (now, batch) = h.hold()?;
        let start = *start.get_or_insert(now);
        for f in &batch {
            frames += 1;
            seen += usize::from(needs.1(f));
            if let Some(t) = each(f) {
                return Ok(t);
            }
        }
        if now.since(start) as f64 * 1e-6 > cfg.timeout_s {
            return Err(CaptureError::Timeout {
                step: step.into(),
                timeout_s: cfg.timeout_s,
                frames,
                seen,
                needs: needs.0.into(),
            });
        }
    }
}

/// The hand-held tools must have left the tracker's view this long before the robot moves, s.
pub const CLEAR_S: f64 = 0.5;

/// Prompts to put the hand-held tools away and holds until no frame has seen any of `tools`
/// for [`CLEAR_S`] (the robot is about to move; a tool in the hand near it must not be).
pub fn hands_clear(
    h: &mut dyn Hold,
    tools: &[MarkerId],
    cfg: &CaptureConfig,
    say: &mut dyn FnMut(&str),
) -> Result<(), CaptureError> {
    if tools.is_empty() {
        return Ok(());
    }
    let names: Vec<&str> = tools.iter().map(|t| t.0.as_str()).collect();
    say(&format!(
        "put the {} away: the robot is about to move",
        names.join(" and ")
    ));
    let in_view = |f: &TrackerFrame| tools.iter().any(|t| f.pose::<Cam>(t).is_some());
    let mut clear_since: Option<f64> = None;
    let step = "putting the hand-held tools away";
    watch(h, cfg, step, ("none of them", &|f| !in_view(f)), |f| {
        let t = f.measured_at.as_secs_f64();
        match in_view(f) {
            true => clear_since = None,
            false => {
                let since = *clear_since.get_or_insert(t);
                if t - since >= CLEAR_S {
                    return Some(());
                }
            }
        }
        None
    })
}

/// The pointer's pivot calibration.
#[derive(Debug, Clone)]
pub struct PointerTip {
    /// The tip in the pointer's frame, mm.
    pub tip_mm: Vector3<f64>,
    /// The divot in the camera, mm.
    pub divot_cam: Point3<f64>,
    pub rms_mm: f64,
    pub condition: f64,
    pub poses: usize,
    pub tilt_deg: f64,
}

impl PointerTip {
    /// The tip in the camera for `cam_T_pointer`.
    fn tip(&self, cam_t_pointer: &Transform<Cam, Pointer>) -> Point3<f64> {
        cam_t_pointer.transform_point(&Point3::from(self.tip_mm))
    }
}

/// Prompts for and detects the pointer's pivot in a divot; its tip in its own frame.
pub fn pivot_pointer(
    h: &mut dyn Hold,
    b: &Bodies,
    cfg: &CaptureConfig,
    say: &mut dyn FnMut(&str),
) -> Result<PointerTip, CaptureError> {
    say(&format!(
        "pivot the pointer ({}) in a divot: keep its tip still and sweep it through {}° or more",
        b.pointer.0, cfg.pivot_min_tilt_deg
    ));
    let mut w = PivotWatch::new(None);
    let seen = |f: &TrackerFrame| f.pose::<Pointer>(&b.pointer).is_some();
    let p = watch(h, cfg, "the pointer's pivot", ("the pointer", &seen), |f| {
        let pose = f.pose::<Pointer>(&b.pointer);
        w.push(cfg, f.measured_at.as_secs_f64(), pose, |p| *p)
    })?;
    let tip = PointerTip {
        tip_mm: p.result.tip_in_tool_mm,
        divot_cam: Point3::from(p.result.pivot_in_tracker_mm),
        rms_mm: p.result.rms_mm,
        condition: p.result.condition,
        poses: p.samples.len(),
        tilt_deg: p.tilt_deg,
    };
    say(&format!(
        "pointer pivot: {} poses over {:.0}° of tilt, RMS {:.2} mm",
        tip.poses, tip.tilt_deg, tip.rms_mm
    ));
    Ok(tip)
}

/// The pointer's tip in `reference`'s frame `R` and in the camera, when both are seen.
fn tip_in<R: Frame>(
    f: &TrackerFrame,
    b: &Bodies,
    reference: &MarkerId,
    tip: &PointerTip,
) -> Option<(Point3<f64>, Point3<f64>)> {
    let cam = tip.tip(&f.pose::<Pointer>(&b.pointer)?);
    let r = f.pose::<R>(reference)?;
    Some((r.inverse().transform_point(&cam), cam))
}

/// Holds until the pointer's tip rests (in `reference`'s frame `R`) after leaving `away_from`.
fn rest_on<R: Frame>(
    h: &mut dyn Hold,
    b: &Bodies,
    reference: &MarkerId,
    tip: &PointerTip,
    away_from: Option<Point3<f64>>,
    cfg: &CaptureConfig,
    step: &str,
) -> Result<Rest, CaptureError> {
    // A pointer noisier than the default allows for still rests: twice its pivot's RMS.
    let cfg = &CaptureConfig {
        dwell_rms_mm: cfg.dwell_rms_mm.max(2.0 * tip.rms_mm),
        ..*cfg
    };
    let mut dwell = Dwell::new(away_from);
    let seen = |f: &TrackerFrame| tip_in::<R>(f, b, reference, tip).is_some();
    let needs = format!("the pointer and {}", reference.0);
    watch(h, cfg, step, (&needs, &seen), |f| {
        dwell.push(
            cfg,
            f.measured_at.as_secs_f64(),
            tip_in::<R>(f, b, reference, tip),
        )
    })
}

/// Prompts for the fiducials (image coordinates, LPS), touched in any order, and takes the
/// pointer's rest on each (its `point` in the patient's frame). The first rest must leave the
/// divot, each later one the rest before; a rest within [`CaptureConfig::away_mm`] of one taken
/// already is the same fiducial again and is refused. Once all are in, their geometry tells
/// which is which ([`crate::identify`]); the rests come back in the image's order, with where
/// the pointer rested last (what the next step must see it leave).
pub fn touch_fiducials(
    h: &mut dyn Hold,
    b: &Bodies,
    tip: &PointerTip,
    fids: &[Fiducial],
    cfg: &CaptureConfig,
    say: &mut dyn FnMut(&str),
) -> Result<(Vec<Rest>, Point3<f64>), CaptureError> {
    let labels: Vec<&str> = fids.iter().map(|f| f.label.as_str()).collect();
    say(&format!(
        "touch each of the {} fiducials ({}) with the pointer, in any order, and hold it still",
        fids.len(),
        labels.join(", ")
    ));
    let mut touched: Vec<Rest> = Vec::new();
    let mut leave = Some(tip.divot_cam);
    while touched.len() < fids.len() {
        let k = touched.len() + 1;
        let step = format!("touching fiducial {k} of {}", fids.len());
        let rest = rest_on::<Pat>(h, b, &b.patient, tip, leave, cfg, &step)?;
        leave = Some(rest.at_cam);
        if let Some(again) = touched
            .iter()
            .position(|r| (r.point - rest.point).norm() <= cfg.away_mm)
        {
            say(&format!(
                "refused: that is the fiducial touched {} again",
                ordinal(again + 1)
            ));
            continue;
        }
        say(&format!(
            "fiducial {k} of {}: {} frames, scatter {:.2} mm",
            fids.len(),
            rest.samples,
            rest.scatter_rms_mm
        ));
        touched.push(rest);
    }
    let img: Vec<Point3<f64>> = fids.iter().map(|f| f.position_lps_mm).collect();
    let points: Vec<Point3<f64>> = touched.iter().map(|r| r.point).collect();
    let a = identify(&img, &points)?;
    let named: Vec<&str> = a.image_index.iter().map(|&i| labels[i]).collect();
    say(&format!(
        "identified by their geometry: {} (FRE {:.2} mm, the next assignment's {:.2} mm)",
        named.join(", "),
        a.fre_mm,
        a.second_fre_mm
    ));
    let mut in_image_order = touched.clone();
    for (k, &i) in a.image_index.iter().enumerate() {
        in_image_order[i] = touched[k];
    }
    Ok((in_image_order, leave.unwrap_or(tip.divot_cam)))
}

fn ordinal(k: usize) -> String {
    match k {
        1 => "first".into(),
        2 => "second".into(),
        3 => "third".into(),
        k => format!("{k}th"),
    }
}

/// The registration of touched fiducials with its predicted TRE at the targets.
#[derive(Debug, Clone)]
pub struct TouchedRegistration {
    pub registration: Registration<Img, Pat>,
    /// Estimated from the FRE (Fitzpatrick 1998, eq. 10's expectation).
    pub fle_mm: f64,
    /// At each target, RMS, mm.
    pub predicted_tre_mm: Vec<f64>,
}

/// `img_T_pat` from the image fiducials and the rests on them (same order), with the TRE
/// predicted at `targets_img`.
pub fn register_touched(
    fids: &[Fiducial],
    rests: &[Rest],
    targets_img: &[Point3<f64>],
) -> Result<TouchedRegistration, CaptureError> {
    let img: Vec<Point3<f64>> = fids.iter().map(|f| f.position_lps_mm).collect();
    let touched: Vec<Point3<f64>> = rests.iter().map(|r| r.point).collect();
    let registration = register::<Img, Pat>(&img, &touched, None)?;
    let fle_mm = fle_from_fre(registration.fre_rms_mm, img.len())?;
    let pat_t_img = registration.fixed_t_moving.inverse();
    let predicted_tre_mm = targets_img
        .iter()
        .map(|t| predicted_tre_rms(&touched, fle_mm, &pat_t_img.transform_point(t)))
        .collect::<Result<_, _>>()?;
    Ok(TouchedRegistration {
        registration,
        fle_mm,
        predicted_tre_mm,
    })
}

/// The Hannover two-bit calibration (sec. 4.3), guided: the pointer rests on the short bit's
/// ball in the drill holder, then on the long bit's (tool frame). The first rest must leave
/// `leave` (camera frame: where the pointer was captured last, a fiducial or the divot).
pub fn two_bit(
    h: &mut dyn Hold,
    b: &Bodies,
    (tip, leave): (&PointerTip, Point3<f64>),
    lengths: &BitLengths,
    cfg: &CaptureConfig,
    say: &mut dyn FnMut(&str),
) -> Result<TwoBitResult, CaptureError> {
    let mut leave = Some(leave);
    let mut balls = Vec::new();
    for (bit, mm) in [
        ("short", lengths.short_bit_mm),
        ("long", lengths.long_bit_mm),
    ] {
        say(&format!(
            "put the {bit} calibration bit ({mm} mm) in the drill holder, touch its ball with \
             the pointer and hold it still"
        ));
        let step = format!("touching the {bit} bit's ball");
        let rest = rest_on::<Tool>(h, b, &b.tool, tip, leave, cfg, &step)?;
        say(&format!(
            "{bit} bit: {} frames, scatter {:.2} mm",
            rest.samples, rest.scatter_rms_mm
        ));
        leave = Some(rest.at_cam);
        balls.push(rest.point.coords);
    }
    let r = cal::two_bit(&balls[0], &balls[1], lengths)?;
    say(&format!(
        "two-bit calibration: length check {:+.2} mm",
        r.length_check_mm
    ));
    Ok(r)
}

/// `(cam_T_tool, cam_T_detent)` of a frame that sees both.
fn detent_sample(f: &TrackerFrame, b: &Bodies, detent: &MarkerId) -> Option<DetentSample> {
    Some((f.pose::<Tool>(&b.tool)?, f.pose::<Detent>(detent)?))
}

/// The Vanderbilt detent calibration (sec. 4.3), guided: the detent marker pivoted on the
/// drill's tip, then on a point of its shaft (the second pivot at least twice
/// [`CaptureConfig::away_mm`] from the first).
pub fn detent(
    h: &mut dyn Hold,
    b: &Bodies,
    cfg: &CaptureConfig,
    say: &mut dyn FnMut(&str),
) -> Result<Detented, CaptureError> {
    let Some(det) = &b.detent else {
        return Err(CaptureError::NoDetent);
    };
    let places = [
        ("tip", "on the drill's tip"),
        ("shaft", "on the drill's shaft, about 20 mm behind the tip"),
    ];
    let mut sessions: Vec<Vec<DetentSample>> = Vec::new();
    let mut first_point = None;
    for (name, place) in places {
        say(&format!(
            "press the detent marker ({}) {place} and sweep it through {}° or more",
            det.0, cfg.pivot_min_tilt_deg
        ));
        let mut w = PivotWatch::new(first_point.map(|p| (p, 2.0 * cfg.away_mm)));
        let seen = |f: &TrackerFrame| detent_sample(f, b, det).is_some();
        let step = format!("the detent's pivot on the {name}");
        let p = watch(h, cfg, &step, ("the drill and the detent", &seen), |f| {
            let s = detent_sample(f, b, det);
            w.push(cfg, f.measured_at.as_secs_f64(), s, |s| s.0.inverse() * s.1)
        })?;
        say(&format!(
            "detent on the {name}: {} poses over {:.0}° of tilt, RMS {:.2} mm",
            p.samples.len(),
            p.tilt_deg,
            p.result.rms_mm
        ));
        first_point = Some(p.result.pivot_in_tracker_mm);
        sessions.push(p.samples);
    }
    let rotations = sessions[0]
        .iter()
        .map(|(tool, det)| (tool.inverse() * *det).rotation())
        .collect();
    Ok(Detented {
        result: cal::detent(&sessions[0], &sessions[1])?,
        rotations,
    })
}

/// The detent calibration with the detent's orientations relative to the drill during the tip
/// pivot (they set the pivot's dilution in the prediction).
#[derive(Debug, Clone)]
pub struct Detented {
    pub result: DetentResult,
    pub rotations: Vec<nalgebra::UnitQuaternion<f64>>,
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::UnitQuaternion;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Normal};

    const PERIOD_S: f64 = 0.04;

    fn noise(rng: &mut ChaCha8Rng, sigma: f64) -> Vector3<f64> {
        let n = Normal::new(0.0, sigma).unwrap();
        Vector3::from_fn(|_, _| n.sample(rng))
    }

    /// Feeds `points` (one per tracker period from `t0`) and returns each rest with its time.
    fn rests(d: &mut Dwell, t0: f64, points: &[Point3<f64>]) -> Vec<(f64, Rest)> {
        let cfg = CaptureConfig::default();
        let mut out = Vec::new();
        for (k, p) in points.iter().enumerate() {
            let t = t0 + k as f64 * PERIOD_S;
            out.extend(d.push(&cfg, t, Some((*p, *p))).map(|r| (t, r)));
        }
        out
    }

    fn still(rng: &mut ChaCha8Rng, at: Point3<f64>, s: f64) -> Vec<Point3<f64>> {
        let n = (s / PERIOD_S) as usize;
        (0..n).map(|_| at + noise(rng, 0.1)).collect()
    }

    fn moving(from: Point3<f64>, to: Point3<f64>, s: f64) -> Vec<Point3<f64>> {
        let n = (s / PERIOD_S) as usize;
        (0..n)
            .map(|k| from + (to - from) * (k as f64 / n as f64))
            .collect()
    }

    #[test]
    fn a_rest_is_taken_once_after_a_second_and_not_while_moving() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let (a, b) = (Point3::new(0.0, 0.0, 0.0), Point3::new(40.0, 10.0, 0.0));
        let mut d = Dwell::new(None);
        let mut pts = moving(a, b, 2.0);
        pts.extend(still(&mut rng, b, 3.0));
        let found = rests(&mut d, 0.0, &pts);
        assert_eq!(found.len(), 1, "one rest in 3 s of stillness: {found:?}");
        let (t, r) = found[0];
        assert!(
            (2.9..=3.1).contains(&t),
            "taken after a second of rest, at {t}"
        );
        assert!((r.point - b).norm() < 0.1, "{:?}", r.point);
        assert!(r.scatter_rms_mm > 0.05 && r.scatter_rms_mm <= 0.6);
    }

    #[test]
    fn the_next_rest_must_leave_the_last_one() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let a = Point3::new(10.0, 0.0, 0.0);
        let mut d = Dwell::new(Some(a));
        // Resting where the last capture was, then 3 mm off, counts as not having left.
        let mut pts = still(&mut rng, a, 2.0);
        pts.extend(still(&mut rng, a + Vector3::x() * 3.0, 2.0));
        assert!(rests(&mut d, 0.0, &pts).is_empty());
        // 8 mm off it does.
        let c = a + Vector3::y() * 8.0;
        let found = rests(&mut d, 4.0, &still(&mut rng, c, 2.0));
        assert_eq!(found.len(), 1);
        assert!((found[0].1.point - c).norm() < 0.1);
    }

    #[test]
    fn a_gap_in_sight_a_tremor_or_a_slow_slide_is_no_rest() {
        let cfg = CaptureConfig::default();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let p = Point3::new(0.0, 0.0, 0.0);
        let mut d = Dwell::new(None);
        for k in 0..60 {
            let t = k as f64 * PERIOD_S;
            // Unseen every 20th frame: never a full second in sight.
            let tip = (k % 20 != 19).then(|| p + noise(&mut rng, 0.05));
            assert!(d.push(&cfg, t, tip.map(|q| (q, q))).is_none(), "at {t}");
        }
        let mut d = Dwell::new(None);
        let wobble: Vec<Point3<f64>> = (0..60)
            .map(|k| p + Vector3::x() * (1.5 * (k as f64 * 0.7).sin()))
            .collect();
        assert!(rests(&mut d, 0.0, &wobble).is_empty());
        // 1.5 mm/s: little scatter in a second, but the halves' means 0.75 mm apart.
        let mut d = Dwell::new(None);
        let slide = moving(p, p + Vector3::x() * 4.5, 3.0);
        assert!(rests(&mut d, 0.0, &slide).is_empty());
    }

    /// `cam_T_pointer` poses pivoting about `divot` with the tip at `tip` (pointer frame),
    /// on a cone of `tilt_deg` around straight down, plus marker noise.
    fn pivoting(
        rng: &mut ChaCha8Rng,
        divot: Vector3<f64>,
        tip: Vector3<f64>,
        tilt_deg: f64,
        n: usize,
    ) -> Vec<Transform<Cam, Pointer>> {
        (0..n)
            .map(|k| {
                let a = k as f64 * 0.25;
                let t = tilt_deg.to_radians();
                let q = UnitQuaternion::from_euler_angles(
                    std::f64::consts::PI + t * a.cos(),
                    t * a.sin(),
                    0.3 * a,
                );
                Transform::from_parts(divot - q * tip + noise(rng, 0.05), q)
            })
            .collect()
    }

    fn first_pivot(
        w: &mut PivotWatch<Transform<Cam, Pointer>>,
        t0: f64,
        poses: &[Transform<Cam, Pointer>],
    ) -> Option<(f64, Pivoted<Transform<Cam, Pointer>>)> {
        let cfg = CaptureConfig::default();
        poses.iter().enumerate().find_map(|(k, p)| {
            let t = t0 + k as f64 * PERIOD_S;
            w.push(&cfg, t, Some(*p), |p| *p).map(|r| (t, r))
        })
    }

    #[test]
    fn a_wide_pivot_is_found_and_a_narrow_one_is_not() {
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let (divot, tip) = (
            Vector3::new(5.0, -20.0, 900.0),
            Vector3::new(0.0, 0.0, -120.0),
        );
        let mut w = PivotWatch::new(None);
        let narrow = pivoting(&mut rng, divot, tip, 6.0, 200);
        assert!(first_pivot(&mut w, 0.0, &narrow).is_none());
        let mut w = PivotWatch::new(None);
        let wide = pivoting(&mut rng, divot, tip, 20.0, 200);
        let (t, p) = first_pivot(&mut w, 0.0, &wide).expect("a pivot");
        assert!(
            (3.0..3.5).contains(&t),
            "found at {t} s, its window spans 3 s"
        );
        assert!((p.result.tip_in_tool_mm - tip).norm() < 0.3);
        assert!((p.result.pivot_in_tracker_mm - divot).norm() < 0.3);
        assert!((20.0..=41.0).contains(&p.tilt_deg), "{}", p.tilt_deg);
    }

    #[test]
    fn a_slipped_pivot_is_taken_only_once_the_slip_has_left_the_window() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let tip = Vector3::new(0.0, 0.0, -120.0);
        let d0 = Vector3::new(0.0, 0.0, 900.0);
        // 2 s in one divot (too narrow a sweep to count), then the tip slips 4 mm and pivots
        // on widely.
        let mut poses = pivoting(&mut rng, d0, tip, 6.0, 50);
        poses.extend(pivoting(&mut rng, d0 + Vector3::x() * 4.0, tip, 20.0, 250));
        let mut w = PivotWatch::new(None);
        let (t, p) = first_pivot(&mut w, 0.0, &poses).expect("a pivot after the slip");
        assert!(t > 2.0, "at {t} s, before the slip left the window");
        assert!((p.result.pivot_in_tracker_mm - d0 - Vector3::x() * 4.0).norm() < 0.3);
        // The same pivot is refused where it must be distinct from a point.
        let mut w = PivotWatch::new(Some((d0 + Vector3::x() * 4.0, 10.0)));
        assert!(first_pivot(&mut w, 0.0, &poses).is_none());
    }
}
