//! Prediction before drilling (beyond the paper): for each planned trajectory
//! the predicted distribution of the target error and its 99.9% radius, from what the
//! workstation itself measured before the first hole, never from the simulator's
//! configuration. The model is [`otodrill_algorithms::prediction`]: independent zero-mean
//! Gaussian terms whose covariances add.
//!
//! | term | measured quantity | model |
//! |---|---|---|
//! | registration | the registration's FRE | FLE by `fle_from_fre` (Fitzpatrick, West and Maurer 1998, eq. 10), then the anisotropic TRE at the target (Fitzpatrick and West 2001; trace = eq. 46) |
//! | calibration | detent: the tip pivot's residual RMS and its poses; two-bit: the FLE of the same pointer touches | [`otodrill_algorithms::prediction::pivot_point_rms`], [`otodrill_algorithms::prediction::two_bit_tip_rms`] |
//! | jitter | the static recording's per-axis variance (R of the fusion) | times the noise fraction of the steady-state Kalman estimate, [`otodrill_algorithms::prediction::kalman_noise_fraction`] |
//! | control | optional: the loop's lateral tracking RMS from a dry run | across the trajectory only |
//! | tracker | the tracker's specified accuracy (3-D RMS per marker, the system file's `tracker.noise_rms_mm`) and the bodies' marker geometries | the TRE of each body's markers at its point (Fitzpatrick, West and Maurer 1998, eq. 46): the drill's at its calibrated tip, the patient reference's at the target, the pointer's at its tip (the registration's touches); isotropic |
//! | robot | the robot's specified repeatability | isotropic, 3-D RMS |
//!
//! The tracker term is the systematic one: a tracker's error is mostly a bias over its volume
//! that no residual and no static recording shows (a static marker sees a constant error), so
//! only the specification tells it. Without the site's hardware ([`Hardware`]) the prediction
//! sees the jitter and the residuals alone, and holds for the spread of holes, not their mean.
//!
//! Not modelled: the robot's base calibration (the loop closes on the tracker, so the
//! hand-eye error moves the encoders' propagation, not the tip's steady position), the
//! patient marker's jitter (its filter averages a still marker over tens of samples), and the
//! drill axis's angle error (the loop places the tip; the axis error tilts the hole about it).
//! Registration and calibration errors are drawn once per experiment, so they are shared by
//! all trajectories of one run: the spread of one run's holes is smaller than the predicted
//! distribution, which describes one trajectory over repeated preparations.

use nalgebra::{Matrix3, Point3, UnitQuaternion, Vector3};
use otodrill_algorithms::kalman::FusionConfig;
use otodrill_algorithms::kalman::noise::VALUE_RATIO;
use otodrill_algorithms::prediction::{self as model, PredictionError, TargetError};
use otodrill_algorithms::registration::fle_from_fre;

use otodrill_algorithms::registration::predicted_tre_rms;
use otodrill_formats::system::{SystemConfig, ToolRole};
use otodrill_geometry::Transform;
use otodrill_geometry::frames::{Img, Pat};

use crate::setup::{DrillCalibration, SetupPlan, SetupResult};

/// The confidence of the predicted radii (the paper's 99.9%).
pub const CONFIDENCE: f64 = 0.999;

/// How the drill tip was calibrated, with what the workstation measured of it.
#[derive(Debug, Clone, PartialEq)]
pub enum CalibrationEvidence {
    /// A pivot of the detent marker about the drill tip (Vanderbilt): the fit's residual RMS
    /// (`DetentResult::tip_rms_mm`) and the detent's rotations relative to the tool during it.
    Pivot {
        residual_rms_mm: f64,
        rotations: Vec<UnitQuaternion<f64>>,
    },
    /// Two bits' balls touched with the pointer (Hannover): the bit and drill lengths. Each
    /// ball centre is a pointer touch like the registration's, so its error is taken as the
    /// FLE that the FRE implies (an upper bound: that FLE holds the image side's error too).
    TwoBit {
        short_bit_mm: f64,
        long_bit_mm: f64,
        drill_mm: f64,
    },
}

/// The detent's orientations assumed for a calibration read from a file (which does not keep
/// them): 20 poses tilted up to 25° about two axes and turned about the shaft, the spread the
/// guided step asks for.
pub fn nominal_pivot_rotations() -> Vec<UnitQuaternion<f64>> {
    (0..20)
        .map(|k| {
            let a = std::f64::consts::TAU * k as f64 / 20.0;
            let t = 25f64.to_radians() * (0.5 + 0.5 * ((k % 3) as f64) / 2.0);
            UnitQuaternion::from_euler_angles(t * a.cos(), t * a.sin(), a)
        })
        .collect()
}

impl CalibrationEvidence {
    /// The evidence of the set-up's drill calibration: the bits' lengths, or the tip pivot's
    /// residual with the detent's orientations (nominal ones when the calibration came from a
    /// file).
    pub fn of(plan: &SetupPlan, result: &SetupResult) -> Self {
        match plan.drill {
            DrillCalibration::TwoBit(l) => Self::TwoBit {
                short_bit_mm: l.short_bit_mm,
                long_bit_mm: l.long_bit_mm,
                drill_mm: l.drill_mm,
            },
            DrillCalibration::Detent => Self::Pivot {
                residual_rms_mm: result.drill.gated_residual_mm(),
                rotations: match result.detent_rotations.is_empty() {
                    true => nominal_pivot_rotations(),
                    false => result.detent_rotations.clone(),
                },
            },
        }
    }

    /// 3-D RMS of the calibrated tip, given the registration's FLE for the two-bit method.
    fn tip_rms_mm(&self, fle_mm: f64) -> Result<f64, PredictionError> {
        match self {
            Self::Pivot {
                residual_rms_mm,
                rotations,
            } => model::pivot_point_rms(*residual_rms_mm, rotations),
            Self::TwoBit {
                short_bit_mm,
                long_bit_mm,
                drill_mm,
            } => model::two_bit_tip_rms(fle_mm, *short_bit_mm, *long_bit_mm, *drill_mm),
        }
    }
}

/// What the workstation measured before drilling, the prediction's only inputs.
#[derive(Debug, Clone, PartialEq)]
pub struct Measured {
    /// The registration's FRE (3-D RMS over the fiducials), as the registration reports it.
    pub fre_mm: f64,
    pub calibration: CalibrationEvidence,
    /// Per-axis variance of the optical TCP in a static recording, mm²: the R that
    /// static recording measured, `FusionConfig::translation.optical_var`.
    pub jitter_var_mm2: Vector3<f64>,
    /// The loop's lateral (2-D RMS) tracking error measured in a dry run, if one was made.
    pub control_lateral_rms_mm: Option<f64>,
    /// The site's hardware, for the systematic terms (none: jitter and residuals only).
    pub hardware: Option<Hardware>,
}

/// What the site's system file says of its hardware: the tracker's specified accuracy with
/// the bodies' marker geometries, and the robot's repeatability.
#[derive(Debug, Clone, PartialEq)]
pub struct Hardware {
    /// 3-D RMS of one marker's error over the volume (the data sheet's accuracy), mm.
    pub tracker_accuracy_rms_mm: f64,
    /// The drill's markers and its calibrated tip, in the drill marker's frame.
    pub drill_markers_mm: Vec<Point3<f64>>,
    pub drill_tip_mm: Point3<f64>,
    /// The patient reference's markers, and the registration into its frame.
    pub patient_markers_mm: Vec<Point3<f64>>,
    pub pat_t_img: Transform<Pat, Img>,
    /// The pointer's markers and its tip, where the site registers with one.
    pub pointer: Option<(Vec<Point3<f64>>, Point3<f64>)>,
    /// The robot's repeatability, mm.
    pub robot_repeatability_mm: f64,
}

fn points(v: &[[f64; 3]]) -> Vec<Point3<f64>> {
    v.iter().map(|p| Point3::new(p[0], p[1], p[2])).collect()
}

impl Hardware {
    /// From the system file and the set-up's results; `None` when a body's geometry is
    /// missing (a tracker that gives no marker positions to the site).
    pub fn of(cfg: &SystemConfig, result: &SetupResult) -> Option<Self> {
        let geometry = |role| {
            cfg.tool(role)
                .map(|t| points(&t.markers_mm))
                .filter(|m| m.len() >= 3)
        };
        let pointer = match (geometry(ToolRole::Pointer), &result.pointer) {
            (Some(m), Some(tip)) => Some((m, Point3::from(tip.tip_mm))),
            _ => None,
        };
        Some(Self {
            tracker_accuracy_rms_mm: cfg.tracker.noise_rms_mm,
            drill_markers_mm: geometry(ToolRole::Tool)?,
            drill_tip_mm: Point3::from(result.drill.tool_t_tcp.translation_mm()),
            patient_markers_mm: geometry(ToolRole::Patient)?,
            pat_t_img: result.registration.matrix.inverse(),
            pointer,
            robot_repeatability_mm: cfg.robot.repeatability_mm,
        })
    }

    /// The tracker's and the robot's covariances at `target_img`.
    fn terms(&self, target_img: &Point3<f64>) -> Result<[Matrix3<f64>; 2], PredictionError> {
        let acc = self.tracker_accuracy_rms_mm;
        let tre = |m: &[Point3<f64>], p: &Point3<f64>| predicted_tre_rms(m, acc, p);
        let mut power = tre(&self.drill_markers_mm, &self.drill_tip_mm)?.powi(2)
            + tre(
                &self.patient_markers_mm,
                &self.pat_t_img.transform_point(target_img),
            )?
            .powi(2);
        if let Some((m, tip)) = &self.pointer {
            power += tre(m, tip)?.powi(2);
        }
        Ok([
            model::isotropic_covariance(power.sqrt())?,
            model::isotropic_covariance(self.robot_repeatability_mm)?,
        ])
    }
}

impl Measured {
    /// From the set-up: the registration's FRE, the drill calibration's evidence and the static
    /// recording's noise; no dry run.
    pub fn of(plan: &SetupPlan, result: &SetupResult) -> Self {
        Self::new(
            result.registration.fre_rms_mm,
            CalibrationEvidence::of(plan, result),
            &result.statics.fusion,
        )
    }

    pub fn new(fre_mm: f64, calibration: CalibrationEvidence, fusion: &FusionConfig) -> Self {
        Self {
            fre_mm,
            calibration,
            jitter_var_mm2: fusion.translation.optical_var,
            control_lateral_rms_mm: None,
            hardware: None,
        }
    }
}

/// Each term's 3-D RMS at a target, mm (the terms add in quadrature).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TermRms {
    pub registration_mm: f64,
    pub calibration_mm: f64,
    pub jitter_mm: f64,
    pub control_mm: f64,
    pub tracker_mm: f64,
    pub robot_mm: f64,
}

/// The prediction for one planned trajectory, at its target.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TargetPrediction {
    pub target_img: Point3<f64>,
    pub terms: TermRms,
    /// The combined covariance, image axes, mm².
    pub covariance_mm2: Matrix3<f64>,
    /// 3-D RMS and radii of the error's magnitude (50%, 95%, 99%, 99.9%).
    pub rms_mm: f64,
    pub median_mm: f64,
    pub radius_95_mm: f64,
    pub radius_99_mm: f64,
    pub radius_999_mm: f64,
    /// The same across the trajectory (2-D, Table 1's quantity).
    pub lateral_rms_mm: f64,
    pub lateral_radius_99_mm: f64,
    pub lateral_radius_999_mm: f64,
}

/// The terms' covariances that do not depend on the target: calibration and jitter.
fn common_terms(m: &Measured, fle_mm: f64) -> Result<[Matrix3<f64>; 2], PredictionError> {
    let calibration = model::isotropic_covariance(m.calibration.tip_rms_mm(fle_mm)?)?;
    let fraction = model::kalman_noise_fraction(VALUE_RATIO)?;
    Ok([
        calibration,
        model::jitter_covariance(&m.jitter_var_mm2, fraction)?,
    ])
}

fn summarise(
    e: &TargetError,
    target_img: Point3<f64>,
    terms: TermRms,
) -> Result<TargetPrediction, PredictionError> {
    Ok(TargetPrediction {
        target_img,
        terms,
        covariance_mm2: e.covariance_mm2,
        rms_mm: e.rms_mm(),
        median_mm: e.radius_mm(0.5)?,
        radius_95_mm: e.radius_mm(0.95)?,
        radius_99_mm: e.radius_mm(0.99)?,
        radius_999_mm: e.radius_mm(CONFIDENCE)?,
        lateral_rms_mm: e.lateral_rms_mm(),
        lateral_radius_99_mm: e.lateral_radius_mm(0.99)?,
        lateral_radius_999_mm: e.lateral_radius_mm(CONFIDENCE)?,
    })
}

/// The predicted error at each trajectory's target (see [`predict_targets`]) as its
/// distribution and each term's RMS, without the radii (each a root-finding): what a search
/// over many lines needs.
pub fn predict_errors(
    m: &Measured,
    fiducials_img: &[Point3<f64>],
    trajectories_img: &[(Point3<f64>, Point3<f64>)],
) -> Result<Vec<(TargetError, TermRms)>, PredictionError> {
    let fle_mm = fle_from_fre(m.fre_mm, fiducials_img.len())?;
    let [calibration, jitter] = common_terms(m, fle_mm)?;
    trajectories_img
        .iter()
        .map(|(entry, target)| {
            let registration = model::registration_tre_covariance(fiducials_img, fle_mm, target)?;
            let direction = model::trajectory_direction(entry, target)?;
            let control =
                model::lateral_covariance(m.control_lateral_rms_mm.unwrap_or(0.0), &direction)?;
            let [tracker, robot] = match &m.hardware {
                Some(h) => h.terms(target)?,
                None => [Matrix3::zeros(); 2],
            };
            let terms = [registration, calibration, jitter, control, tracker, robot];
            let rms = |c: &Matrix3<f64>| c.trace().max(0.0).sqrt();
            let t = TermRms {
                registration_mm: rms(&registration),
                calibration_mm: rms(&calibration),
                jitter_mm: rms(&jitter),
                control_mm: rms(&control),
                tracker_mm: rms(&tracker),
                robot_mm: rms(&robot),
            };
            Ok((TargetError::new(&terms, entry, target)?, t))
        })
        .collect()
}

/// The predicted error at each trajectory's target. `fiducials_img`: the registration's
/// fiducials in image coordinates (the points registered, in the order registered: their
/// count turns the FRE into the FLE); `trajectories_img`: `(entry, target)` per planned
/// trajectory in image coordinates (any point along it can stand for the target, e.g. where
/// it crosses a face of the block).
pub fn predict_targets(
    m: &Measured,
    fiducials_img: &[Point3<f64>],
    trajectories_img: &[(Point3<f64>, Point3<f64>)],
) -> Result<Vec<TargetPrediction>, PredictionError> {
    predict_errors(m, fiducials_img, trajectories_img)?
        .into_iter()
        .zip(trajectories_img)
        .map(|((e, t), (_, target))| summarise(&e, *target, t))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use otodrill_algorithms::kalman::ChannelNoise;

    const SHORT_BIT_MM: f64 = 40.0;
    const LONG_BIT_MM: f64 = 55.0;
    const DRILL_LENGTH_MM: f64 = 60.0;

    fn pivot(tool_rms_mm: f64) -> CalibrationEvidence {
        CalibrationEvidence::Pivot {
            residual_rms_mm: tool_rms_mm,
            rotations: nominal_pivot_rotations(),
        }
    }

    fn two_bit() -> CalibrationEvidence {
        CalibrationEvidence::TwoBit {
            short_bit_mm: SHORT_BIT_MM,
            long_bit_mm: LONG_BIT_MM,
            drill_mm: DRILL_LENGTH_MM,
        }
    }

    fn fusion(var: f64) -> FusionConfig {
        let c = ChannelNoise::from_measured(Vector3::repeat(var), Vector3::repeat(var), 1.0, 0.02);
        FusionConfig::paper(c, c)
    }

    fn spheres() -> Vec<Point3<f64>> {
        [
            [10.0, 10.0, 5.0],
            [115.0, 10.0, 5.0],
            [115.0, 65.0, 5.0],
            [10.0, 65.0, 5.0],
            [62.5, 37.5, 15.0],
        ]
        .iter()
        .map(|c| Point3::new(c[0], c[1], c[2]))
        .collect()
    }

    #[test]
    fn terms_add_and_radii_follow() {
        let m = Measured {
            control_lateral_rms_mm: Some(0.05),
            ..Measured::new(0.2, pivot(0.1), &fusion(0.004))
        };
        let lines = [
            (Point3::new(30.0, 20.0, 0.0), Point3::new(30.0, 20.0, -37.0)),
            (Point3::new(90.0, 50.0, 0.0), Point3::new(95.0, 55.0, -37.0)),
        ];
        let out = predict_targets(&m, &spheres(), &lines).unwrap();
        assert_eq!(out.len(), 2);
        for t in &out {
            let s = t.terms;
            let sum = s.registration_mm.powi(2)
                + s.calibration_mm.powi(2)
                + s.jitter_mm.powi(2)
                + s.control_mm.powi(2);
            assert!((t.rms_mm.powi(2) - sum).abs() < 1e-12);
            assert!((s.control_mm - 0.05).abs() < 1e-12);
            assert!(t.median_mm < t.radius_95_mm && t.radius_95_mm < t.radius_99_mm);
            assert!(t.radius_99_mm < t.radius_999_mm);
            assert!(t.lateral_radius_99_mm < t.lateral_radius_999_mm);
            assert!(t.lateral_radius_999_mm < t.radius_999_mm);
            // Between the isotropic radii of the smallest and the largest principal sigma.
            assert!(
                t.radius_999_mm < 4.034 * t.rms_mm
                    && t.radius_999_mm > 4.033 * t.rms_mm / 3f64.sqrt()
            );
        }
        // The same measurements on the two-bit site: its tip error comes from the FLE.
        let two_bit = Measured::new(0.2, two_bit(), &fusion(0.004));
        let fle = fle_from_fre(0.2, 5).unwrap();
        let t = predict_targets(&two_bit, &spheres(), &lines[..1]).unwrap()[0];
        let expected =
            model::two_bit_tip_rms(fle, SHORT_BIT_MM, LONG_BIT_MM, DRILL_LENGTH_MM).unwrap();
        assert!((t.terms.calibration_mm - expected).abs() < 1e-12);
    }

    fn hardware(accuracy_mm: f64) -> Hardware {
        let body = |s: f64| {
            vec![
                Point3::new(0.0, 0.0, 0.0),
                Point3::new(0.0, 45.0 * s, 30.0),
                Point3::new(0.0, 0.0, 95.0),
                Point3::new(0.0, -55.0 * s, 40.0),
            ]
        };
        Hardware {
            tracker_accuracy_rms_mm: accuracy_mm,
            drill_markers_mm: body(1.0),
            drill_tip_mm: Point3::new(0.0, 0.0, -150.0),
            patient_markers_mm: body(1.5),
            pat_t_img: Transform::identity(),
            pointer: Some((body(0.8), Point3::new(0.0, 0.0, -120.0))),
            robot_repeatability_mm: 0.05,
        }
    }

    #[test]
    fn the_sites_hardware_adds_the_trackers_bias_and_the_robots_play() {
        let base = Measured::new(0.2, pivot(0.1), &fusion(0.004));
        let line = [(Point3::new(30.0, 20.0, 0.0), Point3::new(30.0, 20.0, -37.0))];
        let without = predict_targets(&base, &spheres(), &line).unwrap()[0];
        let with = |acc: f64| {
            let m = Measured {
                hardware: Some(hardware(acc)),
                ..base.clone()
            };
            predict_targets(&m, &spheres(), &line).unwrap()[0]
        };
        let (a, b) = (with(0.25), with(0.5));
        assert_eq!(without.terms.tracker_mm, 0.0);
        // The tracker's term is the TRE of each body at its point, in power.
        let h = hardware(0.25);
        let tre = |m: &[Point3<f64>], p: &Point3<f64>| predicted_tre_rms(m, 0.25, p).unwrap();
        let (pm, pt) = h.pointer.clone().unwrap();
        let want = (tre(&h.drill_markers_mm, &h.drill_tip_mm).powi(2)
            + tre(&h.patient_markers_mm, &line[0].1).powi(2)
            + tre(&pm, &pt).powi(2))
        .sqrt();
        assert!((a.terms.tracker_mm - want).abs() < 1e-12);
        assert!((a.terms.robot_mm - 0.05).abs() < 1e-12);
        // Twice the specified accuracy, twice the term; the radius grows with it.
        assert!((b.terms.tracker_mm / a.terms.tracker_mm - 2.0).abs() < 1e-9);
        assert!(without.radius_99_mm < a.radius_99_mm && a.radius_99_mm < b.radius_99_mm);
        assert!(without.lateral_radius_99_mm < a.lateral_radius_99_mm);
    }

    #[test]
    fn bad_inputs_are_refused() {
        let m = Measured::new(0.2, pivot(0.1), &fusion(0.004));
        let same = [(Point3::origin(), Point3::origin())];
        assert!(predict_targets(&m, &spheres(), &same).is_err());
        assert!(predict_targets(&m, &spheres()[..2], &[]).is_err());
        let bad = Measured {
            fre_mm: f64::NAN,
            ..m
        };
        assert!(predict_targets(&bad, &spheres(), &[]).is_err());
    }
}
