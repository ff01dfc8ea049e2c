//! The margin a plan keeps for the drill's positioning error: at each depth the predicted
//! 99.9 % radius of the error across the channel, and its covariance for the probability of
//! contact. From the session's prediction (registration, calibration, tracker, robot: see
//! `otodrill_session::prediction`) or a fixed radius.

use nalgebra::Matrix2;
use nalgebra::{Matrix3, Point3};
use otodrill_algorithms::prediction::radius_2d;
use otodrill_session::prediction::{Measured, predict_errors};

use crate::error::PlanError;

/// The predicted error at one point of a channel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ErrorAt {
    /// The 99.9 % radius across the channel, mm.
    pub radius_999_mm: f64,
    /// The error's covariance, LPS axes, mm².
    pub covariance_mm2: Matrix3<f64>,
}

/// The drill's positioning error at `point` of the channel `entry` -> `target`.
pub trait ErrorModel: Sync {
    fn at(
        &self,
        entry: &Point3<f64>,
        target: &Point3<f64>,
        point: &Point3<f64>,
    ) -> Result<ErrorAt, PlanError>;
    /// Where the error comes from, for the record.
    fn source(&self) -> String;
}

/// The 2-D 99.9 % radius of an isotropic Gaussian over its per-axis sigma: √(−2 ln 0.001).
fn radius_999_per_sigma() -> f64 {
    (-2.0 * 0.001f64.ln()).sqrt()
}

/// Points of the table of [`lateral_radius_999`] over the eigenvalue ratio.
const RATIO_STEPS: usize = 200;

/// The 99.9 % radius of a 2-D zero-mean Gaussian of covariance `c`: √λ₁ · F(λ₂/λ₁), with F
/// the radius of the unit-scale Gaussian of that ratio (`radius_2d`), tabulated once over the
/// ratio and interpolated (within 1e-4 relative): the search asks it thousands of times.
pub fn lateral_radius_999(c: &Matrix2<f64>) -> f64 {
    static TABLE: std::sync::OnceLock<Vec<f64>> = std::sync::OnceLock::new();
    let table = TABLE.get_or_init(|| {
        (0..=RATIO_STEPS)
            .map(|k| {
                let q = k as f64 / RATIO_STEPS as f64;
                radius_2d(&Matrix2::new(1.0, 0.0, 0.0, q), 0.999).unwrap_or(f64::NAN)
            })
            .collect()
    });
    let e = c.symmetric_eigenvalues();
    let (hi, lo) = (e.max().max(0.0), e.min().max(0.0));
    if hi == 0.0 {
        return 0.0;
    }
    let x = (lo / hi).clamp(0.0, 1.0) * RATIO_STEPS as f64;
    let k = (x.floor() as usize).min(RATIO_STEPS - 1);
    let w = x - k as f64;
    hi.sqrt() * (table[k] * (1.0 - w) + table[k + 1] * w)
}

/// A margin given in millimetres: the same at every depth, an isotropic error whose 99.9 %
/// radius across the channel it is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FixedMargin {
    pub radius_999_mm: f64,
}

impl ErrorModel for FixedMargin {
    fn at(&self, _: &Point3<f64>, _: &Point3<f64>, _: &Point3<f64>) -> Result<ErrorAt, PlanError> {
        let sigma = self.radius_999_mm / radius_999_per_sigma();
        Ok(ErrorAt {
            radius_999_mm: self.radius_999_mm,
            covariance_mm2: Matrix3::identity() * sigma * sigma,
        })
    }
    fn source(&self) -> String {
        format!("fixed: {} mm", self.radius_999_mm)
    }
}

/// The session's prediction at each point: from what the workstation measured (or expects)
/// of the registration, the calibration, the tracker and the robot.
#[derive(Debug, Clone, PartialEq)]
pub struct Predicted {
    pub measured: Measured,
    /// The registration's fiducials in image coordinates (their layout shapes the TRE).
    pub fiducials_img: Vec<Point3<f64>>,
    pub source: String,
}

impl ErrorModel for Predicted {
    fn at(
        &self,
        entry: &Point3<f64>,
        target: &Point3<f64>,
        point: &Point3<f64>,
    ) -> Result<ErrorAt, PlanError> {
        // A line of the channel's direction that ends at `point` (the prediction's "target").
        let from = point - (target - entry);
        let p = predict_errors(&self.measured, &self.fiducials_img, &[(from, *point)])
            .map_err(|e| PlanError::Prediction(e.to_string()))?;
        let e = &p[0].0;
        Ok(ErrorAt {
            radius_999_mm: lateral_radius_999(&e.lateral_covariance_mm2()),
            covariance_mm2: e.covariance_mm2,
        })
    }
    fn source(&self) -> String {
        self.source.clone()
    }
}

/// The predicted error at points along a channel, interpolated in depth between them.
#[derive(Debug, Clone, PartialEq)]
pub struct Profile {
    /// (distance from the target toward the entry, mm; the error there).
    pub points: Vec<(f64, ErrorAt)>,
}

/// Spacing of the profile's points along the channel, mm: the error changes over centimetres.
pub const PROFILE_STEP_MM: f64 = 5.0;

impl Profile {
    /// The error at the target, every [`PROFILE_STEP_MM`], and at the entry.
    pub fn along(
        model: &dyn ErrorModel,
        target: &Point3<f64>,
        entry: &Point3<f64>,
    ) -> Result<Self, PlanError> {
        let length = (entry - target).norm();
        let n = (length / PROFILE_STEP_MM).ceil().max(1.0) as usize;
        let points = (0..=n)
            .map(|k| {
                let t = length * k as f64 / n as f64;
                let p = target + (entry - target) * (t / length.max(1e-12));
                Ok((t, model.at(entry, target, &p)?))
            })
            .collect::<Result<_, PlanError>>()?;
        Ok(Self { points })
    }

    /// The error at distance `t` from the target, linear between the profile's points.
    pub fn at(&self, t: f64) -> ErrorAt {
        let k = self.points.partition_point(|(d, _)| *d <= t);
        match (
            k.checked_sub(1).map(|i| &self.points[i]),
            self.points.get(k),
        ) {
            (Some((t0, a)), Some((t1, b))) => {
                let w = ((t - t0) / (t1 - t0)).clamp(0.0, 1.0);
                ErrorAt {
                    radius_999_mm: a.radius_999_mm + (b.radius_999_mm - a.radius_999_mm) * w,
                    covariance_mm2: a.covariance_mm2 + (b.covariance_mm2 - a.covariance_mm2) * w,
                }
            }
            (Some((_, a)), None) => *a,
            (None, Some((_, b))) => *b,
            (None, None) => unreachable!("a profile has at least two points"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_tabulated_radius_matches_the_exact_one() {
        for (a, b, c) in [
            (1.0, 0.0, 1.0),
            (0.04, 0.01, 0.02),
            (0.3, -0.05, 0.001),
            (2.0, 0.0, 0.0),
        ] {
            let m = Matrix2::new(a, b, b, c);
            let exact = radius_2d(&m, 0.999).unwrap();
            let fast = lateral_radius_999(&m);
            assert!(
                (fast - exact).abs() < 1e-4 * exact,
                "{m}: {fast} vs {exact}"
            );
        }
    }

    #[test]
    fn a_fixed_margin_is_its_own_radius() {
        let m = FixedMargin { radius_999_mm: 0.5 };
        let o = Point3::origin();
        let e = m.at(&o, &Point3::new(0.0, 0.0, 1.0), &o).unwrap();
        let sigma = e.covariance_mm2[(0, 0)].sqrt();
        // A 2-D isotropic Gaussian: P(r > R) = exp(-R² / 2σ²) = 0.001.
        assert!(((-(0.5f64.powi(2)) / (2.0 * sigma * sigma)).exp() - 0.001).abs() < 1e-9);
    }

    #[test]
    fn the_profile_interpolates_between_its_points() {
        struct Deeper;
        impl ErrorModel for Deeper {
            fn at(
                &self,
                e: &Point3<f64>,
                _: &Point3<f64>,
                p: &Point3<f64>,
            ) -> Result<ErrorAt, PlanError> {
                Ok(ErrorAt {
                    radius_999_mm: (e - p).norm(),
                    covariance_mm2: Matrix3::identity(),
                })
            }
            fn source(&self) -> String {
                "test".into()
            }
        }
        let target = Point3::origin();
        let entry = Point3::new(0.0, 0.0, 12.0);
        let p = Profile::along(&Deeper, &target, &entry).unwrap();
        assert_eq!(p.points.len(), 4);
        assert!((p.at(0.0).radius_999_mm - 12.0).abs() < 1e-12);
        assert!((p.at(7.0).radius_999_mm - 5.0).abs() < 1e-12);
        assert!((p.at(12.0).radius_999_mm).abs() < 1e-12);
    }
}

/// What the site knows of its errors before drilling, for [`expected`]: each file's values
/// where given, the system file's expectation where not.
#[derive(Debug, Clone)]
pub struct Known<'a> {
    pub system: &'a otodrill_formats::system::SystemConfig,
    /// The registration's fiducials in the image, LPS mm.
    pub fiducials_img: Vec<Point3<f64>>,
    pub registration: Option<&'a otodrill_formats::setup::RegistrationFile>,
    pub drill: Option<&'a otodrill_formats::setup::DrillFile>,
}

/// The drill tip's distance from its markers' centroid when no calibration gives it, mm
/// (assumption: a handpiece and burr of the paper's kind, the markers on the handpiece).
pub const EXPECTED_TIP_OFFSET_MM: f64 = 150.0;
/// The patient reference's distance from the target when no registration places it, mm
/// (assumption: a reference fixed to the skull beside the ear).
pub const EXPECTED_REFERENCE_DISTANCE_MM: f64 = 100.0;

fn centroid(points: &[Point3<f64>]) -> Point3<f64> {
    Point3::from(
        points
            .iter()
            .map(|p| p.coords)
            .sum::<nalgebra::Vector3<f64>>()
            / points.len().max(1) as f64,
    )
}

/// The session's prediction from what is known (`otodrill_session::prediction` explains each
/// term). Where a file is missing:
/// - the registration's FRE is what the tracker's accuracy as the FLE gives on these fiducials
///   (E[FRE²] = (1 − 2/N) FLE², Fitzpatrick, West and Maurer 1998);
/// - the drill calibration's residual is the tracker's accuracy (a pivot's poses);
/// - the tip sits [`EXPECTED_TIP_OFFSET_MM`] from the drill's markers, the patient reference
///   [`EXPECTED_REFERENCE_DISTANCE_MM`] from the target;
/// - the jitter is the tracker's whole accuracy figure, per axis (an upper bound).
pub fn expected(k: &Known, target: &Point3<f64>) -> Result<Predicted, PlanError> {
    use otodrill_formats::system::ToolRole;
    use otodrill_session::prediction::{CalibrationEvidence, Hardware, nominal_pivot_rotations};
    let cfg = k.system;
    let n = k.fiducials_img.len();
    if n < 3 {
        return Err(PlanError::Input(format!(
            "the predicted margin needs at least 3 registration fiducials in the image, got {n}"
        )));
    }
    let accuracy = cfg.tracker.noise_rms_mm;
    let fre = match k.registration {
        Some(r) => r.fre_rms_mm,
        None => accuracy * (1.0 - 2.0 / n as f64).max(0.0).sqrt(),
    };
    let residual = k.drill.map_or(accuracy, |d| d.gated_residual_mm());
    let calibration = CalibrationEvidence::Pivot {
        residual_rms_mm: if residual.is_finite() {
            residual
        } else {
            accuracy
        },
        rotations: nominal_pivot_rotations(),
    };
    let markers = |role| {
        cfg.tool(role)
            .map(|t| {
                t.markers_mm
                    .iter()
                    .map(|m| Point3::from(*m))
                    .collect::<Vec<_>>()
            })
            .filter(|m| m.len() >= 3)
    };
    let hardware = match (markers(ToolRole::Tool), markers(ToolRole::Patient)) {
        (Some(drill), Some(patient)) => {
            let drill_tip_mm = match k.drill {
                Some(d) => Point3::from(d.tool_t_tcp.translation_mm()),
                None => {
                    centroid(&drill) + nalgebra::Vector3::new(0.0, 0.0, -EXPECTED_TIP_OFFSET_MM)
                }
            };
            let pat_t_img = match k.registration {
                Some(r) => r.matrix.inverse(),
                None => {
                    let at = centroid(&patient)
                        + nalgebra::Vector3::new(0.0, 0.0, -EXPECTED_REFERENCE_DISTANCE_MM);
                    otodrill_geometry::Transform::from_parts(
                        at - target,
                        nalgebra::UnitQuaternion::identity(),
                    )
                }
            };
            let pointer = cfg.tool(ToolRole::Pointer).and_then(|t| {
                let m = markers(ToolRole::Pointer)?;
                Some((m, Point3::from(t.tip_mm?)))
            });
            Some(Hardware {
                tracker_accuracy_rms_mm: accuracy,
                drill_markers_mm: drill,
                drill_tip_mm,
                patient_markers_mm: patient,
                pat_t_img,
                pointer,
                robot_repeatability_mm: cfg.robot.repeatability_mm,
            })
        }
        _ => None,
    };
    let measured = Measured {
        fre_mm: fre,
        calibration,
        jitter_var_mm2: nalgebra::Vector3::repeat(accuracy * accuracy / 3.0),
        control_lateral_rms_mm: None,
        hardware,
    };
    let from = |given: bool, what: &str| match given {
        true => format!("{what} (file)"),
        false => format!("{what} (expected)"),
    };
    Ok(Predicted {
        measured,
        fiducials_img: k.fiducials_img.clone(),
        source: format!(
            "predicted (session prediction, 99.9 %): {}, {}, tracker {} mm and robot {} mm of {}",
            from(
                k.registration.is_some(),
                &format!("registration FRE {fre:.3} mm on {n} fiducials")
            ),
            from(k.drill.is_some(), "drill calibration"),
            accuracy,
            cfg.robot.repeatability_mm,
            cfg.name
        ),
    })
}
