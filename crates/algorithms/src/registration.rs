//! Point-based rigid registration (sec. 4.2, eq. 4) and the error statistics that go with it:
//! FRE, the FLE it implies, and the predicted TRE at any target.
//!
//! FLE, FRE and TRE are 3-D RMS values throughout (root of the expected squared 3-D distance),
//! never per-axis sigmas.

use nalgebra::{Matrix3, Point3, SymmetricEigen, Vector3};
use otodrill_geometry::{Frame, Transform, UnitQuaternion};

/// Below this ratio of the second to the largest principal variance a point set is collinear.
const COLLINEAR_RATIO: f64 = 1e-10;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RegistrationError {
    #[error("need at least 3 point pairs, got {0}")]
    TooFewPoints(usize),
    #[error("{fixed} fixed points but {moving} moving points: corresponding points must pair up")]
    CountMismatch { fixed: usize, moving: usize },
    #[error(
        "the {0} points are collinear (or coincide): rotation about their line is undetermined"
    )]
    Collinear(&'static str),
    #[error("non-finite coordinate in {0}")]
    NonFinite(&'static str),
    #[error("weights must be {0} finite numbers >= 0 with a positive sum")]
    BadWeights(usize),
    #[error("FLE is not finite and >= 0: {0}")]
    BadFle(f64),
}

/// The result of registering `moving` points onto `fixed` points: `fixed_T_moving`.
#[derive(Debug, Clone, PartialEq)]
pub struct Registration<F: Frame, M: Frame> {
    pub fixed_t_moving: Transform<F, M>,
    /// RMS over the fiducials of [`Self::residuals_mm`] (unweighted, even for a weighted fit).
    pub fre_rms_mm: f64,
    /// Per fiducial: |fixed_i - fixed_T_moving · moving_i|.
    pub residuals_mm: Vec<f64>,
}

fn check_finite(points: &[Point3<f64>], what: &'static str) -> Result<(), RegistrationError> {
    match points
        .iter()
        .all(|p| p.coords.iter().all(|v| v.is_finite()))
    {
        true => Ok(()),
        false => Err(RegistrationError::NonFinite(what)),
    }
}

fn weights_or_ones(weights: Option<&[f64]>, n: usize) -> Result<Vec<f64>, RegistrationError> {
    let Some(w) = weights else {
        return Ok(vec![1.0; n]);
    };
    let valid = w.len() == n && w.iter().all(|v| v.is_finite() && *v >= 0.0);
    if !valid || w.iter().sum::<f64>() <= 0.0 {
        return Err(RegistrationError::BadWeights(n));
    }
    Ok(w.to_vec())
}

fn weighted_centroid(points: &[Point3<f64>], w: &[f64]) -> Vector3<f64> {
    let sum: Vector3<f64> = points.iter().zip(w).map(|(p, wi)| p.coords * *wi).sum();
    sum / w.iter().sum::<f64>()
}

/// Principal variances (descending) and axes (columns) of a point set about its centroid.
fn principal_axes(points: &[Point3<f64>]) -> (Vector3<f64>, Matrix3<f64>) {
    let c = weighted_centroid(points, &vec![1.0; points.len()]);
    let scatter: Matrix3<f64> = points
        .iter()
        .map(|p| (p.coords - c) * (p.coords - c).transpose())
        .sum::<Matrix3<f64>>()
        / points.len() as f64;
    let eig = SymmetricEigen::new(scatter);
    let mut order = [0usize, 1, 2];
    order.sort_by(|a, b| eig.eigenvalues[*b].total_cmp(&eig.eigenvalues[*a]));
    let values = Vector3::from_fn(|i, _| eig.eigenvalues[order[i]]);
    let axes = Matrix3::from_fn(|r, c| eig.eigenvectors[(r, order[c])]);
    (values, axes)
}

fn check_not_collinear(
    points: &[Point3<f64>],
    what: &'static str,
) -> Result<(), RegistrationError> {
    let (var, _) = principal_axes(points);
    if var[0] <= 0.0 || var[1] <= COLLINEAR_RATIO * var[0] {
        return Err(RegistrationError::Collinear(what));
    }
    Ok(())
}

/// Rigid registration minimising eq. 4, Σ wᵢ |fixedᵢ - R·movingᵢ - t|², by the SVD method of
/// Arun, Huang and Blostein (1987) with Umeyama's (1991) reflection correction, so the result
/// is always a proper rotation. Optional non-negative weights per pair.
pub fn register<F: Frame, M: Frame>(
    fixed: &[Point3<f64>],
    moving: &[Point3<f64>],
    weights: Option<&[f64]>,
) -> Result<Registration<F, M>, RegistrationError> {
    if fixed.len() != moving.len() {
        return Err(RegistrationError::CountMismatch {
            fixed: fixed.len(),
            moving: moving.len(),
        });
    }
    if fixed.len() < 3 {
        return Err(RegistrationError::TooFewPoints(fixed.len()));
    }
    check_finite(fixed, "fixed points")?;
    check_finite(moving, "moving points")?;
    let w = weights_or_ones(weights, fixed.len())?;
    check_not_collinear(fixed, "fixed")?;
    check_not_collinear(moving, "moving")?;

    let cf = weighted_centroid(fixed, &w);
    let cm = weighted_centroid(moving, &w);
    // H = Σ w (m - cm)(f - cf)ᵀ; with H = U S Vᵀ, R = V diag(1, 1, det(V Uᵀ)) Uᵀ.
    let h: Matrix3<f64> = fixed
        .iter()
        .zip(moving)
        .zip(&w)
        .map(|((f, m), wi)| (m.coords - cm) * (f.coords - cf).transpose() * *wi)
        .sum();
    let svd = h.svd(true, true);
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
        return Err(RegistrationError::Collinear("moving"));
    };
    let v = v_t.transpose();
    let mut d = Matrix3::identity();
    d[(2, 2)] = (v * u.transpose()).determinant().signum();
    let r = v * d * u.transpose();
    let rotation =
        UnitQuaternion::from_rotation_matrix(&nalgebra::Rotation3::from_matrix_unchecked(r));
    let translation = cf - rotation * cm;
    let fixed_t_moving = Transform::from_parts(translation, rotation);
    let residuals_mm: Vec<f64> = fixed
        .iter()
        .zip(moving)
        .map(|(f, m)| (f - fixed_t_moving.transform_point(m)).norm())
        .collect();
    let fre_rms_mm = rms(&residuals_mm);
    if !(fre_rms_mm.is_finite() && fixed_t_moving.to_pose7().iter().all(|v| v.is_finite())) {
        return Err(RegistrationError::NonFinite(
            "the result: coordinates too large to square",
        ));
    }
    Ok(Registration {
        fixed_t_moving,
        fre_rms_mm,
        residuals_mm,
    })
}

/// Root mean square of a list of distances.
pub fn rms(values: &[f64]) -> f64 {
    if values.is_empty() {
        return 0.0;
    }
    (values.iter().map(|v| v * v).sum::<f64>() / values.len() as f64).sqrt()
}

/// The FLE implied by an observed FRE with N fiducials: ⟨FRE²⟩ = (1 - 2/N) ⟨FLE²⟩
/// (Fitzpatrick, West and Maurer 1998, eq. 10). Needs N >= 3.
pub fn fle_from_fre(fre_rms_mm: f64, n: usize) -> Result<f64, RegistrationError> {
    if n < 3 {
        return Err(RegistrationError::TooFewPoints(n));
    }
    if !fre_rms_mm.is_finite() || fre_rms_mm < 0.0 {
        return Err(RegistrationError::BadFle(fre_rms_mm));
    }
    Ok(fre_rms_mm / (1.0 - 2.0 / n as f64).sqrt())
}

/// Predicted RMS TRE at `target` (Fitzpatrick, West and Maurer 1998, eq. 46):
/// ⟨TRE²(r)⟩ ≈ ⟨FLE²⟩/N · (1 + ⅓ Σₖ dₖ²/fₖ²), where dₖ is the target's distance from the k-th
/// principal axis of the fiducial configuration and fₖ the RMS distance of the fiducials from
/// that axis. The axes pass through the fiducials' centroid, so the fiducials may lie anywhere.
/// Fiducials and target are in the same (moving) frame; FLE is isotropic and 3-D RMS. For many
/// targets, [`TrePredictor`] analyses the fiducials once.
pub fn predicted_tre_rms(
    fiducials: &[Point3<f64>],
    fle_rms_mm: f64,
    target: &Point3<f64>,
) -> Result<f64, RegistrationError> {
    TrePredictor::new(fiducials, fle_rms_mm)?.at(target)
}

/// Eq. 46 for one fiducial configuration: its principal axes computed once, each target then
/// in constant time (N fiducials and T targets cost N + T, not N · T).
#[derive(Debug, Clone)]
pub struct TrePredictor {
    centroid: Vector3<f64>,
    variances: Vector3<f64>,
    axes: Matrix3<f64>,
    fle_rms_mm: f64,
    n: f64,
}

impl TrePredictor {
    pub fn new(fiducials: &[Point3<f64>], fle_rms_mm: f64) -> Result<Self, RegistrationError> {
        if fiducials.len() < 3 {
            return Err(RegistrationError::TooFewPoints(fiducials.len()));
        }
        check_finite(fiducials, "fiducials")?;
        if !fle_rms_mm.is_finite() || fle_rms_mm < 0.0 {
            return Err(RegistrationError::BadFle(fle_rms_mm));
        }
        check_not_collinear(fiducials, "fiducial")?;
        let (variances, axes) = principal_axes(fiducials);
        Ok(Self {
            centroid: weighted_centroid(fiducials, &vec![1.0; fiducials.len()]),
            variances,
            axes,
            fle_rms_mm,
            n: fiducials.len() as f64,
        })
    }

    /// The predicted RMS TRE at `target`, mm.
    pub fn at(&self, target: &Point3<f64>) -> Result<f64, RegistrationError> {
        check_finite(std::slice::from_ref(target), "target")?;
        let r = target.coords - self.centroid;
        // Squared distance from axis k is |r|² - (r·eₖ)²; for the fiducials, the mean of that
        // is the sum of the other two principal variances.
        let total: f64 = self.variances.sum();
        let ratio: f64 = (0..3)
            .map(|k| {
                let along = r.dot(&self.axes.column(k));
                (r.norm_squared() - along * along) / (total - self.variances[k])
            })
            .sum();
        let fle = self.fle_rms_mm;
        Ok((fle * fle / self.n * (1.0 + ratio / 3.0)).sqrt())
    }
}

#[cfg(test)]
mod tests;
