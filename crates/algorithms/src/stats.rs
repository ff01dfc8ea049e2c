//! Accuracy statistics of 2-D deviations (sec. 6.2, Table 1): mean, standard deviations per axis
//! and along the principal axes, and confidence radii in the paper's convention and as a true
//! 2-D ellipse.
//!
//! The paper's "99.9% confidence region, major axis" is the two-sided 1-D normal quantile
//! (3.29 at 99.9%) times the major-axis standard deviation, and "mean + confidence region" adds
//! the length of the mean vector (this reproduces Table 1's last two columns). A 2-D normal
//! puts probability p inside the ellipse of Mahalanobis radius sqrt(chi2(2, p)) =
//! sqrt(-2 ln(1 - p)) (3.717 at 99.9%); its major semi-axis is reported beside the paper's
//! radius.

use nalgebra::{Matrix2, SymmetricEigen, Vector2};
use statrs::distribution::{ContinuousCDF, Normal};

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StatsError {
    #[error("need at least 2 deviations for a standard deviation, got {0}")]
    TooFew(usize),
    #[error("deviation {0} is not finite")]
    NonFinite(usize),
    #[error("confidence must lie strictly between 0 and 1, got {0}")]
    BadConfidence(f64),
}

/// What `otodrill stats` prints (keys are the command's contract).
#[derive(Debug, Clone, PartialEq)]
pub struct DeviationStats {
    pub n: usize,
    pub mean_mm: [f64; 2],
    /// Sample standard deviation (n - 1) along x and y.
    pub std_mm: [f64; 2],
    /// Standard deviations along the principal axes: `[major, minor]`.
    pub std_principal_mm: [f64; 2],
    /// Direction of the major axis, from +x toward +y, in (-90, 90].
    pub major_axis_deg: f64,
    pub confidence: f64,
    pub radius_paper_mm: f64,
    pub radius_2d_mm: f64,
    pub mean_plus_radius_paper_mm: f64,
    pub mean_plus_radius_2d_mm: f64,
}

/// Confidence radii for a given mean, major-axis sigma and confidence (Table 1's last columns).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ConfidenceRadii {
    pub radius_paper_mm: f64,
    pub radius_2d_mm: f64,
    pub mean_plus_radius_paper_mm: f64,
    pub mean_plus_radius_2d_mm: f64,
}

fn check_confidence(p: f64) -> Result<(), StatsError> {
    match p > 0.0 && p < 1.0 {
        true => Ok(()),
        false => Err(StatsError::BadConfidence(p)),
    }
}

/// The paper's factor: the two-sided 1-D normal quantile z((1 + p) / 2); 3.2905 at p = 0.999.
pub fn paper_factor(confidence: f64) -> Result<f64, StatsError> {
    check_confidence(confidence)?;
    let normal = Normal::standard();
    Ok(normal.inverse_cdf((1.0 + confidence) / 2.0))
}

/// The 2-D factor sqrt(chi2(2, p)) = sqrt(-2 ln(1 - p)) (chi-squared with 2 degrees of freedom
/// has CDF 1 - exp(-x/2)); 3.7169 at p = 0.999.
pub fn ellipse_factor(confidence: f64) -> Result<f64, StatsError> {
    check_confidence(confidence)?;
    Ok((-2.0 * (-confidence).ln_1p()).sqrt())
}

/// Table 1's last two columns from the mean vector and the major-axis sigma.
pub fn confidence_radii(
    mean_mm: [f64; 2],
    sigma_major_mm: f64,
    confidence: f64,
) -> Result<ConfidenceRadii, StatsError> {
    let mean_len = mean_mm[0].hypot(mean_mm[1]);
    let radius_paper_mm = paper_factor(confidence)? * sigma_major_mm;
    let radius_2d_mm = ellipse_factor(confidence)? * sigma_major_mm;
    Ok(ConfidenceRadii {
        radius_paper_mm,
        radius_2d_mm,
        mean_plus_radius_paper_mm: mean_len + radius_paper_mm,
        mean_plus_radius_2d_mm: mean_len + radius_2d_mm,
    })
}

/// Sample covariance (n - 1) of 2-D deviations about their mean.
fn mean_and_covariance(d: &[[f64; 2]]) -> (Vector2<f64>, Matrix2<f64>) {
    let n = d.len() as f64;
    let mean = d
        .iter()
        .map(|v| Vector2::new(v[0], v[1]))
        .sum::<Vector2<f64>>()
        / n;
    let cov = d
        .iter()
        .map(|v| {
            let e = Vector2::new(v[0], v[1]) - mean;
            e * e.transpose()
        })
        .sum::<Matrix2<f64>>()
        / (n - 1.0);
    (mean, cov)
}

/// Angle of a direction from +x toward +y, folded into (-90, 90] degrees.
fn axis_angle_deg(v: Vector2<f64>) -> f64 {
    let a = v.y.atan2(v.x).to_degrees();
    if a > 90.0 {
        a - 180.0
    } else if a <= -90.0 {
        a + 180.0
    } else {
        a
    }
}

/// All of Table 1's columns for one set of deviations. For an isotropic spread the major axis
/// is undefined; the eigen solver's choice is reported then.
pub fn deviation_stats(
    deviations: &[[f64; 2]],
    confidence: f64,
) -> Result<DeviationStats, StatsError> {
    if deviations.len() < 2 {
        return Err(StatsError::TooFew(deviations.len()));
    }
    if let Some(i) = deviations
        .iter()
        .position(|d| !(d[0].is_finite() && d[1].is_finite()))
    {
        return Err(StatsError::NonFinite(i));
    }
    check_confidence(confidence)?;
    let (mean, cov) = mean_and_covariance(deviations);
    let eig = SymmetricEigen::new(cov);
    let major = eig.eigenvalues.imax();
    let minor = 1 - major;
    let sigma_major = eig.eigenvalues[major].max(0.0).sqrt();
    let sigma_minor = eig.eigenvalues[minor].max(0.0).sqrt();
    let radii = confidence_radii([mean.x, mean.y], sigma_major, confidence)?;
    Ok(DeviationStats {
        n: deviations.len(),
        mean_mm: [mean.x, mean.y],
        std_mm: [cov[(0, 0)].sqrt(), cov[(1, 1)].sqrt()],
        std_principal_mm: [sigma_major, sigma_minor],
        major_axis_deg: axis_angle_deg(eig.eigenvectors.column(major).into_owned()),
        confidence,
        radius_paper_mm: radii.radius_paper_mm,
        radius_2d_mm: radii.radius_2d_mm,
        mean_plus_radius_paper_mm: radii.mean_plus_radius_paper_mm,
        mean_plus_radius_2d_mm: radii.mean_plus_radius_2d_mm,
    })
}

/// One row of the paper's Table 1 (lateral accuracy, sec. 6.2), as printed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PaperRow {
    pub experiment: &'static str,
    pub mean_mm: [f64; 2],
    pub std_mm: [f64; 2],
    /// `[major, minor]`.
    pub std_principal_mm: [f64; 2],
    /// "99.9% confidence region (mm), major axis".
    pub radius_mm: f64,
    /// "Mean + confidence region (mm), maximum".
    pub mean_plus_radius_mm: f64,
}

/// The paper's Table 1, all four rows (confidence 0.999).
pub const PAPER_TABLE_1: [PaperRow; 4] = [
    row(
        "Hannover, top side",
        [-0.167, -0.080],
        [0.107, 0.121],
        [0.135, 0.089],
        0.444,
        0.629,
    ),
    row(
        "Hannover, bottom side",
        [-0.113, -0.125],
        [0.115, 0.128],
        [0.138, 0.103],
        0.455,
        0.624,
    ),
    row(
        "Vanderbilt, top side",
        [0.562, 0.105],
        [0.077, 0.041],
        [0.082, 0.031],
        0.268,
        0.840,
    ),
    row(
        "Vanderbilt, bottom side",
        [0.477, -0.087],
        [0.116, 0.088],
        [0.124, 0.076],
        0.408,
        0.893,
    ),
];

const fn row(
    experiment: &'static str,
    mean_mm: [f64; 2],
    std_mm: [f64; 2],
    std_principal_mm: [f64; 2],
    radius_mm: f64,
    mean_plus_radius_mm: f64,
) -> PaperRow {
    PaperRow {
        experiment,
        mean_mm,
        std_mm,
        std_principal_mm,
        radius_mm,
        mean_plus_radius_mm,
    }
}

impl PaperRow {
    /// The major axis angle magnitude (degrees, in [0, 90]) that the row's per-axis and
    /// principal standard deviations imply: σx² = a² cos²θ + b² sin²θ. The table does not give
    /// the sign; it is 0 when the principal sigmas are equal.
    pub fn implied_major_axis_deg(&self) -> f64 {
        let [a, b] = self.std_principal_mm;
        let spread = a * a - b * b;
        if spread <= 0.0 {
            return 0.0;
        }
        let cos2 = ((self.std_mm[0].powi(2) - b * b) / spread).clamp(0.0, 1.0);
        cos2.sqrt().acos().to_degrees()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn table_1_last_two_columns_are_reproduced() {
        for r in PAPER_TABLE_1 {
            let got = confidence_radii(r.mean_mm, r.std_principal_mm[0], 0.999).unwrap();
            let row = r.experiment;
            assert!(
                (got.radius_paper_mm - r.radius_mm).abs() < 0.002,
                "{row}: {got:?}"
            );
            assert!(
                (got.mean_plus_radius_paper_mm - r.mean_plus_radius_mm).abs() < 0.002,
                "{row}: {got:?}"
            );
        }
    }

    #[test]
    fn table_1_rows_are_consistent_covariances() {
        // Rotating to principal axes keeps the total variance: σx² + σy² = a² + b², to the
        // table's rounding, and the implied angle reproduces σy too.
        for r in PAPER_TABLE_1 {
            let total = r.std_mm[0].powi(2) + r.std_mm[1].powi(2);
            let principal = r.std_principal_mm[0].powi(2) + r.std_principal_mm[1].powi(2);
            assert!(
                (total - principal).abs() < 4e-4,
                "{}: {total} vs {principal}",
                r.experiment
            );
            let t = r.implied_major_axis_deg().to_radians();
            let [a, b] = r.std_principal_mm;
            let sy = (a * a * t.sin().powi(2) + b * b * t.cos().powi(2)).sqrt();
            assert!((sy - r.std_mm[1]).abs() < 0.003, "{}: {sy}", r.experiment);
        }
    }

    #[test]
    fn quantiles_match_published_tables() {
        // Standard normal table: z(0.9995) = 3.290527, z(0.975) = 1.959964, z(0.995) = 2.575829.
        assert_relative_eq!(paper_factor(0.999).unwrap(), 3.290527, epsilon = 1e-6);
        assert_relative_eq!(paper_factor(0.95).unwrap(), 1.959964, epsilon = 1e-6);
        assert_relative_eq!(paper_factor(0.99).unwrap(), 2.575829, epsilon = 1e-6);
        // chi2(2) quantiles: 13.8155 at 0.999, 5.9915 at 0.95.
        assert_relative_eq!(
            ellipse_factor(0.999).unwrap().powi(2),
            13.815511,
            epsilon = 1e-6
        );
        assert_relative_eq!(
            ellipse_factor(0.95).unwrap().powi(2),
            5.991465,
            epsilon = 1e-6
        );
        assert!(paper_factor(1.0).is_err());
        assert!(ellipse_factor(0.0).is_err());
    }

    #[test]
    fn principal_axes_of_a_rotated_spread() {
        // Points on a line through the mean at +30 degrees, plus a small symmetric cross spread.
        let (s, c) = 30f64.to_radians().sin_cos();
        let mut d = Vec::new();
        for t in [-2.0, -1.0, 1.0, 2.0] {
            d.push([1.0 + t * c, -0.5 + t * s]);
        }
        for u in [-0.5, 0.5] {
            d.push([1.0 - u * s, -0.5 + u * c]);
        }
        let st = deviation_stats(&d, 0.999).unwrap();
        assert_relative_eq!(st.mean_mm[0], 1.0, epsilon = 1e-12);
        assert_relative_eq!(st.major_axis_deg, 30.0, epsilon = 1e-9);
        assert_relative_eq!(
            st.std_principal_mm[0],
            (10.0f64 / 5.0).sqrt(),
            epsilon = 1e-12
        );
        assert_relative_eq!(
            st.std_principal_mm[1],
            (0.5f64 / 5.0).sqrt(),
            epsilon = 1e-12
        );
        // Total variance is preserved by the rotation to principal axes.
        let total = st.std_mm[0].powi(2) + st.std_mm[1].powi(2);
        let principal = st.std_principal_mm[0].powi(2) + st.std_principal_mm[1].powi(2);
        assert_relative_eq!(total, principal, epsilon = 1e-12);
        assert_relative_eq!(
            st.radius_paper_mm,
            3.290527 * st.std_principal_mm[0],
            epsilon = 1e-5
        );
    }

    #[test]
    fn axis_angle_range_is_minus_90_exclusive_to_90_inclusive() {
        assert_relative_eq!(axis_angle_deg(Vector2::new(0.0, -1.0)), 90.0);
        assert_relative_eq!(axis_angle_deg(Vector2::new(0.0, 1.0)), 90.0);
        assert_relative_eq!(axis_angle_deg(Vector2::new(-1.0, -1.0)), 45.0);
        assert_relative_eq!(axis_angle_deg(Vector2::new(-1.0, 1.0)), -45.0);
        let vertical = [[0.0, -1.0], [0.0, 1.0], [0.01, 0.0], [-0.01, 0.0]];
        assert_relative_eq!(
            deviation_stats(&vertical, 0.9).unwrap().major_axis_deg,
            90.0
        );
    }

    #[test]
    fn bad_input_is_refused() {
        assert_eq!(
            deviation_stats(&[[0.0, 0.0]], 0.999),
            Err(StatsError::TooFew(1))
        );
        assert_eq!(
            deviation_stats(&[[0.0, 0.0], [f64::NAN, 1.0]], 0.999),
            Err(StatsError::NonFinite(1))
        );
        assert!(deviation_stats(&[[0.0, 0.0], [1.0, 1.0]], 1.5).is_err());
    }
}
