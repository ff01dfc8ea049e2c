//! Prediction of the target error before drilling (beyond the paper; the safety margins of
//! sec. 7 from prediction rather than hindsight): a model of the error at a planned target as
//! a sum of independent zero-mean 3-D Gaussians, each from a quantity the workstation measured.
//!
//! Terms (all covariances in mm², in the frame of the planned target):
//! - **registration**, [`registration_tre_covariance`]: the anisotropic TRE of point-based
//!   rigid registration to first order in an isotropic FLE (Fitzpatrick and West 2001, "The
//!   distribution of target registration error in rigid-body point-based registration", IEEE
//!   TMI 20(9)): `Σ = σ²/N I + σ² [r]ₓ M⁻¹ [r]ₓᵀ` with `σ² = FLE²/3` per axis, `r` the target
//!   about the fiducials' centroid and `M = Σᵢ (|xᵢ|² I - xᵢxᵢᵀ)` their inertia tensor about
//!   it. Its trace is eq. 46 of Fitzpatrick, West and Maurer 1998
//!   ([`crate::registration::predicted_tre_rms`]).
//! - **calibration** of the drill tip, as the standard error of its least-squares fit:
//!   [`pivot_point_rms`] for a pivot (the detent method), [`two_bit_tip_rms`] for the two-bit
//!   method. Taken as isotropic ([`isotropic_covariance`]): the tool frame turns against the
//!   target frame from one pose of the drill to the next.
//! - **tracker jitter** through the control loop's estimate, [`jitter_covariance`]: the raw
//!   jitter of a static recording times the fraction of it left in the Kalman estimate,
//!   [`kalman_noise_fraction`].
//! - **control**, optional: the loop's lateral tracking error measured in a dry run,
//!   [`lateral_covariance`].
//!
//! The combined covariance gives the distribution of the error's magnitude, [`TargetError`]:
//! `P(|X| ≤ R)` for `X ~ N(0, Σ)` by quadrature over the unit sphere (see
//! [`magnitude_cdf_3d`]), its radii by bisection, and the same in 2-D for the lateral error
//! (perpendicular to the trajectory, the quantity of the paper's Table 1).

use nalgebra::{
    Matrix2, Matrix3, Matrix3x2, Point3, SymmetricEigen, Unit, UnitQuaternion, Vector2, Vector3,
};
use statrs::function::erf::erf;

use crate::registration::RegistrationError;

/// Below this ratio of the smallest to the largest inertia eigenvalue the fiducials are
/// collinear (the rotation about their line is undetermined).
const COLLINEAR_RATIO: f64 = 1e-10;
/// Gauss-Legendre nodes in cos θ and midpoints in φ per octant of the sphere.
const POLAR_NODES: usize = 24;
const AZIMUTH_NODES: usize = 24;
/// Bisection of a radius stops at this relative width.
const RADIUS_TOLERANCE: f64 = 1e-10;

/// Why a prediction cannot be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PredictionError {
    #[error(transparent)]
    Registration(#[from] RegistrationError),
    #[error("{0} must be finite and >= 0, got {1}")]
    Negative(&'static str, f64),
    #[error("confidence must lie strictly between 0 and 1, got {0}")]
    BadConfidence(f64),
    #[error("the trajectory has no direction (entry and target coincide or are not finite)")]
    NoDirection,
    #[error("{0}: need {1} samples or more, got {2}")]
    TooFew(&'static str, usize, usize),
    #[error("the two-bit lengths must satisfy 0 < short < long")]
    BadLengths,
}

fn check_non_negative(what: &'static str, v: f64) -> Result<f64, PredictionError> {
    match v.is_finite() && v >= 0.0 {
        true => Ok(v),
        false => Err(PredictionError::Negative(what, v)),
    }
}

/// The fiducials' centroid and inertia tensor about it, `M = Σᵢ (|xᵢ|² I - xᵢxᵢᵀ)`.
fn inertia_about_centroid(fiducials: &[Point3<f64>]) -> (Vector3<f64>, Matrix3<f64>) {
    let n = fiducials.len() as f64;
    let c = fiducials.iter().map(|p| p.coords).sum::<Vector3<f64>>() / n;
    let m = fiducials
        .iter()
        .map(|p| {
            let x = p.coords - c;
            Matrix3::identity() * x.norm_squared() - x * x.transpose()
        })
        .sum();
    (c, m)
}

fn check_fiducials(
    fiducials: &[Point3<f64>],
    target: &Point3<f64>,
    fle_rms_mm: f64,
) -> Result<(), RegistrationError> {
    if fiducials.len() < 3 {
        return Err(RegistrationError::TooFewPoints(fiducials.len()));
    }
    let finite = |p: &Point3<f64>| p.coords.iter().all(|v| v.is_finite());
    if !fiducials.iter().all(finite) {
        return Err(RegistrationError::NonFinite("fiducials"));
    }
    if !finite(target) {
        return Err(RegistrationError::NonFinite("target"));
    }
    if !fle_rms_mm.is_finite() || fle_rms_mm < 0.0 {
        return Err(RegistrationError::BadFle(fle_rms_mm));
    }
    Ok(())
}

/// Covariance of the TRE at `target` (mm²) for fiducials localised with an isotropic FLE of
/// 3-D RMS `fle_rms_mm` (the FLE of both spaces together, as [`crate::registration::fle_from_fre`]
/// gives it). To first order in FLE (Fitzpatrick and West 2001): the translation error at the
/// centroid is the mean FLE, covariance `σ²/N I`; the rotation error `δθ` has covariance
/// `σ² M⁻¹` and is uncorrelated with it; the target moves by `δθ × r`, so
/// `Σ = σ²/N I + σ² [r]ₓ M⁻¹ [r]ₓᵀ`, `σ² = FLE²/3`. In the principal axes of `M` its trace is
/// `FLE²/N (1 + ⅓ Σₖ dₖ²/fₖ²)`, eq. 46 of Fitzpatrick, West and Maurer 1998.
pub fn registration_tre_covariance(
    fiducials: &[Point3<f64>],
    fle_rms_mm: f64,
    target: &Point3<f64>,
) -> Result<Matrix3<f64>, RegistrationError> {
    check_fiducials(fiducials, target, fle_rms_mm)?;
    let (centroid, m) = inertia_about_centroid(fiducials);
    let eig = SymmetricEigen::new(m);
    if eig.eigenvalues.min() <= COLLINEAR_RATIO * eig.eigenvalues.max() {
        return Err(RegistrationError::Collinear("fiducial"));
    }
    let m_inv = eig.eigenvectors
        * Matrix3::from_diagonal(&eig.eigenvalues.map(|l| 1.0 / l))
        * eig.eigenvectors.transpose();
    let sigma2 = fle_rms_mm * fle_rms_mm / 3.0;
    let rx = (target.coords - centroid).cross_matrix();
    let n = fiducials.len() as f64;
    Ok(Matrix3::identity() * (sigma2 / n) + rx * m_inv * rx.transpose() * sigma2)
}

/// An isotropic covariance with 3-D RMS `rms_mm` (per-axis variance `rms²/3`).
pub fn isotropic_covariance(rms_mm: f64) -> Result<Matrix3<f64>, PredictionError> {
    let r = check_non_negative("an RMS", rms_mm)?;
    Ok(Matrix3::identity() * (r * r / 3.0))
}

/// A covariance in the plane perpendicular to `direction` with 2-D RMS `rms_mm` (variance
/// `rms²/2` along each perpendicular axis, none along the trajectory).
pub fn lateral_covariance(
    rms_mm: f64,
    direction: &Unit<Vector3<f64>>,
) -> Result<Matrix3<f64>, PredictionError> {
    let r = check_non_negative("a lateral RMS", rms_mm)?;
    let d = direction.into_inner();
    Ok((Matrix3::identity() - d * d.transpose()) * (r * r / 2.0))
}

/// 3-D RMS standard error of the fixed point of a pivot calibration (the drill tip in the
/// tool frame for the detent method, whose pivoting body is the detent marker), from the fit's
/// residual RMS `residual_rms_mm` (3-D, over the poses) and the poses' rotations `rotations`
/// (pivoting body to fixed frame; a common rotation of all of them does not matter).
///
/// Model: the least squares `[Rᵢ -I][p; q] = -tᵢ` (see [`crate::calibration::pivot`]) with
/// i.i.d. isotropic noise on `tᵢ`. Its per-axis variance is estimated from the residual as
/// `σ² = ρ² N / (3N - 6)` (6 fitted parameters), and the fixed point's covariance is the
/// Schur complement of the normal equations, `σ²/N (I - R̄R̄ᵀ)⁻¹` with `R̄` the mean rotation
/// matrix: its trace is the variance returned. Narrow pivoting makes `I - R̄R̄ᵀ` small and the
/// error large (twice the naive `ρ/√N` for 20 poses tilted 12-25°, the detent procedure's).
pub fn pivot_point_rms(
    residual_rms_mm: f64,
    rotations: &[UnitQuaternion<f64>],
) -> Result<f64, PredictionError> {
    let rho = check_non_negative("the pivot residual", residual_rms_mm)?;
    let n = rotations.len();
    if n < 3 {
        return Err(PredictionError::TooFew("pivot calibration", 3, n));
    }
    let mean: Matrix3<f64> = rotations
        .iter()
        .map(|q| q.to_rotation_matrix().into_inner())
        .sum::<Matrix3<f64>>()
        / n as f64;
    let spread = Matrix3::identity() - mean * mean.transpose();
    let dilution = spread
        .try_inverse()
        .map_or(f64::INFINITY, |inv| inv.trace());
    let sigma2 = rho * rho * n as f64 / (3 * n - 6).max(1) as f64;
    Ok((sigma2 / n as f64 * dilution).sqrt())
}

/// 3-D RMS error of the two-bit tip (sec. 4.3, [`crate::calibration::two_bit`]): the tip is
/// extrapolated from the short and the long bit's ball centres, `tip = b_long + z (L_drill -
/// L_long)`, `z` the unit vector from the short ball to the long one. With each ball centre
/// in error by an isotropic `point_rms_mm` (3-D RMS, per-axis `σ² = point_rms²/3`) and
/// `k = (L_drill - L_long) / (L_long - L_short)`, to first order
/// `δtip = (I + k P⊥) δb_long - k P⊥ δb_short` (`P⊥` projects across the axis), so
/// `Σ = σ² (zzᵀ + ((1 + k)² + k²) P⊥)` and the variance is `σ² (1 + 2(1 + k)² + 2k²)`.
pub fn two_bit_tip_rms(
    point_rms_mm: f64,
    short_bit_mm: f64,
    long_bit_mm: f64,
    drill_mm: f64,
) -> Result<f64, PredictionError> {
    let e = check_non_negative("the ball centre error", point_rms_mm)?;
    let finite = [short_bit_mm, long_bit_mm, drill_mm]
        .iter()
        .all(|v| v.is_finite());
    if !finite || short_bit_mm <= 0.0 || long_bit_mm <= short_bit_mm {
        return Err(PredictionError::BadLengths);
    }
    let k = (drill_mm - long_bit_mm) / (long_bit_mm - short_bit_mm);
    let sigma2 = e * e / 3.0;
    Ok((sigma2 * (1.0 + 2.0 * (1.0 + k).powi(2) + 2.0 * k * k)).sqrt())
}

/// The fraction of a white measurement noise's variance left in a steady-state Kalman
/// estimate of a slowly wandering value (local-level model, process to measurement noise
/// ratio `q/r = 1/value_ratio` per sample, as [`crate::kalman::noise`] sets it).
///
/// The steady-state prior variance `x = P⁻/r` solves `x² - (q/r) x - q/r = 0`, the gain is
/// `K = x / (1 + x)`, and the estimate is then the exponential smoother
/// `x̂ₖ = (1 - K) x̂ₖ₋₁ + K zₖ`, whose output variance for white input is `K / (2 - K)` of the
/// input's (0.050 for `value_ratio = 100`: a noise of 0.22 of the raw jitter).
pub fn kalman_noise_fraction(value_ratio: f64) -> Result<f64, PredictionError> {
    let ratio = check_non_negative("the value ratio", value_ratio)?;
    if ratio == 0.0 {
        return Ok(1.0);
    }
    let qr = 1.0 / ratio;
    let x = (qr + (qr * qr + 4.0 * qr).sqrt()) / 2.0;
    let k = x / (1.0 + x);
    Ok(k / (2.0 - k))
}

/// The jitter left in the control loop's estimate: the per-axis variance of a static
/// recording `static_var_mm2` (in the tracker's or the robot's axes) times `fraction`
/// (e.g. [`kalman_noise_fraction`]). The recording's axes are not the target's, so the total
/// variance (the trace, which every frame shares) is spread isotropically.
pub fn jitter_covariance(
    static_var_mm2: &Vector3<f64>,
    fraction: f64,
) -> Result<Matrix3<f64>, PredictionError> {
    for v in static_var_mm2.iter() {
        check_non_negative("a jitter variance", *v)?;
    }
    let f = check_non_negative("the jitter fraction", fraction)?;
    Ok(Matrix3::identity() * (static_var_mm2.sum() * f / 3.0))
}

/// CDF of the 3-D chi distribution (the norm of a standard normal 3-vector):
/// `erf(x/√2) - √(2/π) x e^{-x²/2}`.
fn chi3_cdf(x: f64) -> f64 {
    if x.is_infinite() {
        return 1.0;
    }
    erf(x / std::f64::consts::SQRT_2)
        - (2.0 / std::f64::consts::PI).sqrt() * x * (-x * x / 2.0).exp()
}

/// CDF of the 2-D chi (Rayleigh) distribution: `1 - e^{-x²/2}`.
fn chi2_cdf(x: f64) -> f64 {
    -(-x * x / 2.0).exp_m1()
}

/// Gauss-Legendre nodes and weights on [0, 1] (Newton on the Legendre recurrence).
fn gauss_legendre_unit(n: usize) -> Vec<(f64, f64)> {
    (0..n)
        .map(|i| {
            let mut x = (std::f64::consts::PI * (i as f64 + 0.75) / (n as f64 + 0.5)).cos();
            let mut dp = 1.0;
            for _ in 0..100 {
                let (p, d) = legendre(n, x);
                dp = d;
                let dx = p / d;
                x -= dx;
                if dx.abs() < 1e-15 {
                    break;
                }
            }
            ((x + 1.0) / 2.0, 1.0 / ((1.0 - x * x) * dp * dp))
        })
        .collect()
}

/// `P_n(x)` and its derivative.
fn legendre(n: usize, x: f64) -> (f64, f64) {
    let (mut p0, mut p1) = (1.0, x);
    for k in 2..=n {
        let p2 = ((2 * k - 1) as f64 * x * p1 - (k - 1) as f64 * p0) / k as f64;
        p0 = p1;
        p1 = p2;
    }
    (p1, n as f64 * (x * p1 - p0) / (x * x - 1.0))
}

/// Squared components of unit vectors in one octant of the sphere and their weights
/// (summing to 1, the octant standing for all eight).
fn octant_nodes() -> Vec<(Vector3<f64>, f64)> {
    let polar = gauss_legendre_unit(POLAR_NODES);
    let dphi = std::f64::consts::FRAC_PI_2 / AZIMUTH_NODES as f64;
    let mut nodes = Vec::with_capacity(POLAR_NODES * AZIMUTH_NODES);
    for (z, wz) in polar {
        let s2 = 1.0 - z * z;
        for j in 0..AZIMUTH_NODES {
            let phi = dphi * (j as f64 + 0.5);
            let u2 = Vector3::new(s2 * phi.cos().powi(2), s2 * phi.sin().powi(2), z * z);
            nodes.push((u2, wz / AZIMUTH_NODES as f64));
        }
    }
    nodes
}

/// Eigenvalues of a symmetric matrix, clamped at 0 (a covariance's rounding).
fn variances3(cov: &Matrix3<f64>) -> Vector3<f64> {
    SymmetricEigen::new(*cov).eigenvalues.map(|l| l.max(0.0))
}

fn variances2(cov: &Matrix2<f64>) -> Vector2<f64> {
    SymmetricEigen::new(*cov).eigenvalues.map(|l| l.max(0.0))
}

/// `P(|X| ≤ r)` for `X ~ N(0, Σ)` in 3-D, `Σ` with eigenvalues `lambda`. Writing the
/// whitened `Z = Σ^{-1/2} X = ρu` with `ρ ~ χ₃` independent of the direction `u` (uniform on
/// the sphere), `|X| = ρ √(uᵀΛu)`, so `P = (1/4π) ∫ F_χ₃(r / √(uᵀΛu)) du`: a smooth integrand
/// for any anisotropy (no peak along the major axis), integrated by Gauss-Legendre in cos θ
/// and midpoints in φ over one octant (the integrand depends on the squared components).
fn cdf3_eigen(lambda: &Vector3<f64>, r: f64, nodes: &[(Vector3<f64>, f64)]) -> f64 {
    nodes
        .iter()
        .map(|(u2, w)| w * chi3_cdf(r / u2.dot(lambda).sqrt()))
        .sum()
}

/// The 2-D analogue of [`cdf3_eigen`]: `P = (1/2π) ∫ F_χ₂(r / √(λ₁cos²φ + λ₂sin²φ)) dφ`,
/// by the midpoint rule (spectrally accurate for a smooth periodic integrand).
fn cdf2_eigen(lambda: &Vector2<f64>, r: f64) -> f64 {
    let n = POLAR_NODES * AZIMUTH_NODES;
    let dphi = std::f64::consts::FRAC_PI_2 / n as f64;
    (0..n)
        .map(|j| {
            let phi = dphi * (j as f64 + 0.5);
            let s = lambda[0] * phi.cos().powi(2) + lambda[1] * phi.sin().powi(2);
            chi2_cdf(r / s.sqrt())
        })
        .sum::<f64>()
        / n as f64
}

/// `P(|X| ≤ r_mm)` for `X ~ N(0, cov)` in 3-D (see [`cdf3_eigen`]).
pub fn magnitude_cdf_3d(cov: &Matrix3<f64>, r_mm: f64) -> f64 {
    cdf3_eigen(&variances3(cov), r_mm, &octant_nodes())
}

/// `P(|X| ≤ r_mm)` for `X ~ N(0, cov)` in 2-D.
pub fn magnitude_cdf_2d(cov: &Matrix2<f64>, r_mm: f64) -> f64 {
    cdf2_eigen(&variances2(cov), r_mm)
}

/// The `r` in `[lo, hi]` where the increasing `cdf(r)` reaches `p`, by bisection.
fn bisect(cdf: impl Fn(f64) -> f64, p: f64, mut lo: f64, mut hi: f64) -> f64 {
    while hi - lo > RADIUS_TOLERANCE * hi {
        let mid = 0.5 * (lo + hi);
        if cdf(mid) < p {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

fn check_confidence(p: f64) -> Result<f64, PredictionError> {
    match p > 0.0 && p < 1.0 {
        true => Ok(p),
        false => Err(PredictionError::BadConfidence(p)),
    }
}

/// The radius containing probability `confidence` of a 3-D `N(0, cov)`. It lies between the
/// isotropic radii of the smallest and the largest principal sigma, `σ √χ²₃(p)`, so the
/// bisection starts there (4.0331σ at 0.999 for an isotropic covariance).
pub fn radius_3d(cov: &Matrix3<f64>, confidence: f64) -> Result<f64, PredictionError> {
    let p = check_confidence(confidence)?;
    let lambda = variances3(cov);
    let iso = bisect(chi3_cdf, p, 0.0, 40.0);
    let nodes = octant_nodes();
    let (lo, hi) = (lambda.min().sqrt() * iso, lambda.max().sqrt() * iso);
    Ok(bisect(|r| cdf3_eigen(&lambda, r, &nodes), p, lo, hi))
}

/// The radius containing probability `confidence` of a 2-D `N(0, cov)` (3.7169σ at 0.999
/// for an isotropic one, [`crate::stats::ellipse_factor`]).
pub fn radius_2d(cov: &Matrix2<f64>, confidence: f64) -> Result<f64, PredictionError> {
    let p = check_confidence(confidence)?;
    let lambda = variances2(cov);
    let iso = (-2.0 * (-p).ln_1p()).sqrt();
    let (lo, hi) = (lambda.min().sqrt() * iso, lambda.max().sqrt() * iso);
    Ok(bisect(|r| cdf2_eigen(&lambda, r), p, lo, hi))
}

/// An orthonormal basis (columns) of the plane perpendicular to `d`.
fn perpendicular_basis(d: &Unit<Vector3<f64>>) -> Matrix3x2<f64> {
    let helper = match d.x.abs() < 0.9 {
        true => Vector3::x(),
        false => Vector3::y(),
    };
    let u = d.cross(&helper).normalize();
    let v = d.cross(&u);
    Matrix3x2::from_columns(&[u, v])
}

/// The unit direction from `entry` to `target`.
pub fn trajectory_direction(
    entry: &Point3<f64>,
    target: &Point3<f64>,
) -> Result<Unit<Vector3<f64>>, PredictionError> {
    let d = target - entry;
    if !d.iter().all(|v| v.is_finite()) {
        return Err(PredictionError::NoDirection);
    }
    Unit::try_new(d, 1e-9).ok_or(PredictionError::NoDirection)
}

/// The predicted error at one target: a zero-mean 3-D Gaussian and the trajectory's direction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TargetError {
    /// The sum of the independent terms' covariances, mm².
    pub covariance_mm2: Matrix3<f64>,
    /// The trajectory's direction at the target (entry toward target).
    pub direction: Unit<Vector3<f64>>,
}

impl TargetError {
    /// Sums independent zero-mean terms (their covariances add) for a trajectory from
    /// `entry` to `target`.
    pub fn new(
        terms: &[Matrix3<f64>],
        entry: &Point3<f64>,
        target: &Point3<f64>,
    ) -> Result<Self, PredictionError> {
        Ok(Self {
            covariance_mm2: terms.iter().sum(),
            direction: trajectory_direction(entry, target)?,
        })
    }

    /// 3-D RMS, `√tr Σ`.
    pub fn rms_mm(&self) -> f64 {
        self.covariance_mm2.trace().max(0.0).sqrt()
    }

    /// `P(|error| ≤ r_mm)`: the distribution of the error's magnitude.
    pub fn probability_within(&self, r_mm: f64) -> f64 {
        magnitude_cdf_3d(&self.covariance_mm2, r_mm)
    }

    /// The radius that contains the 3-D error with probability `confidence`.
    pub fn radius_mm(&self, confidence: f64) -> Result<f64, PredictionError> {
        radius_3d(&self.covariance_mm2, confidence)
    }

    /// The 2-D covariance across the trajectory (in some orthonormal basis of that plane).
    pub fn lateral_covariance_mm2(&self) -> Matrix2<f64> {
        let b = perpendicular_basis(&self.direction);
        b.transpose() * self.covariance_mm2 * b
    }

    /// 2-D RMS of the lateral error.
    pub fn lateral_rms_mm(&self) -> f64 {
        self.lateral_covariance_mm2().trace().max(0.0).sqrt()
    }

    /// The radius that contains the lateral error with probability `confidence`.
    pub fn lateral_radius_mm(&self, confidence: f64) -> Result<f64, PredictionError> {
        radius_2d(&self.lateral_covariance_mm2(), confidence)
    }
}
