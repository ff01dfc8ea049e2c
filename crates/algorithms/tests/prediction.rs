//! The target error prediction (`otodrill_algorithms::prediction`): closed forms and Monte
//! Carlo checks against simulated registrations and calibrations.

use nalgebra::{Matrix2, Matrix3, Point3, Unit, UnitQuaternion, Vector3};
use otodrill_algorithms::calibration::{BitLengths, pivot, two_bit};
use otodrill_algorithms::prediction::*;
use otodrill_algorithms::registration::{predicted_tre_rms, register};
use otodrill_geometry::Transform;
use otodrill_geometry::frames::{Cam, Img, Pat, Tool};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

/// sqrt(chi2_3(0.999)) = sqrt(16.266236), sqrt(chi2_3(0.5)) = sqrt(2.365974),
/// sqrt(chi2_2(0.999)) = sqrt(13.815511).
const CHI3_999: f64 = 4.033143;
const CHI3_50: f64 = 1.538173;
const CHI2_999: f64 = 3.716922;

/// Five spheres on a 125 x 75 mm block, as in the lateral experiment (mm, block frame).
fn lateral_spheres() -> Vec<Point3<f64>> {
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

/// The empirical `p` quantile of `values` (sorted in place).
fn quantile(values: &mut [f64], p: f64) -> f64 {
    values.sort_by(f64::total_cmp);
    values[((values.len() as f64) * p) as usize]
}

fn rms(values: &[f64]) -> f64 {
    (values.iter().map(|v| v * v).sum::<f64>() / values.len() as f64).sqrt()
}

#[test]
fn isotropic_radii_are_the_chi_quantiles() {
    for sigma in [0.05, 0.3, 2.0] {
        let cov = Matrix3::identity() * (sigma * sigma);
        let r = radius_3d(&cov, 0.999).unwrap();
        assert!((r / sigma - CHI3_999).abs() < 1e-5, "{r} for sigma {sigma}");
        let r50 = radius_3d(&cov, 0.5).unwrap();
        assert!((r50 / sigma - CHI3_50).abs() < 1e-5, "{r50}");
        let r2 = radius_2d(&(Matrix2::identity() * (sigma * sigma)), 0.999).unwrap();
        assert!((r2 / sigma - CHI2_999).abs() < 1e-5, "{r2}");
        assert!((magnitude_cdf_3d(&cov, CHI3_999 * sigma) - 0.999).abs() < 1e-7);
        let cov2 = Matrix2::identity() * (sigma * sigma);
        assert!((magnitude_cdf_2d(&cov2, CHI2_999 * sigma) - 0.999).abs() < 1e-7);
    }
    assert!(radius_3d(&Matrix3::identity(), 1.0).is_err());
    assert_eq!(radius_3d(&Matrix3::zeros(), 0.999).unwrap(), 0.0);
}

#[test]
fn tre_covariance_trace_is_eq_46() {
    let fiducials = lateral_spheres();
    let targets = [
        Point3::new(62.5, 37.5, -35.0),
        Point3::new(0.0, 0.0, 0.0),
        Point3::new(300.0, -120.0, 80.0),
    ];
    for t in targets {
        for fle in [0.1, 0.4] {
            let cov = registration_tre_covariance(&fiducials, fle, &t).unwrap();
            let eq46 = predicted_tre_rms(&fiducials, fle, &t).unwrap();
            assert!((cov.trace().sqrt() / eq46 - 1.0).abs() < 1e-12, "{t:?}");
            assert!((cov - cov.transpose()).norm() < 1e-15);
        }
    }
    // At the centroid the TRE is the mean FLE, isotropic: FLE²/(3N) per axis.
    let c = fiducials.iter().map(|p| p.coords).sum::<Vector3<f64>>() / 5.0;
    let cov = registration_tre_covariance(&fiducials, 0.3, &Point3::from(c)).unwrap();
    assert!((cov - Matrix3::identity() * (0.09 / 15.0)).norm() < 1e-15);
    let line: Vec<_> = (0..4).map(|k| Point3::new(k as f64, 0.0, 0.0)).collect();
    assert!(registration_tre_covariance(&line, 0.3, &Point3::origin()).is_err());
}

#[test]
fn independent_terms_add_variances() {
    let entry = Point3::new(0.0, 0.0, 0.0);
    let target = Point3::new(0.0, 30.0, -40.0);
    let d = Unit::new_normalize(target - entry);
    let reg = registration_tre_covariance(&lateral_spheres(), 0.3, &target).unwrap();
    let terms = [
        reg,
        isotropic_covariance(0.2).unwrap(),
        jitter_covariance(&Vector3::new(0.01, 0.02, 0.06), 0.05).unwrap(),
        lateral_covariance(0.1, &d).unwrap(),
    ];
    let e = TargetError::new(&terms, &entry, &target).unwrap();
    let sum: f64 = terms.iter().map(|c| c.trace()).sum();
    assert!((e.rms_mm().powi(2) - sum).abs() < 1e-14);
    // The lateral term adds nothing along the trajectory and its whole RMS across it.
    let lat = lateral_covariance(0.1, &d).unwrap();
    assert!((d.dot(&(lat * d.into_inner()))).abs() < 1e-15);
    let only_lat = TargetError::new(&[lat], &entry, &target).unwrap();
    assert!((only_lat.lateral_rms_mm() - 0.1).abs() < 1e-12);
    // The isotropic 3-D RMS r has 2/3 of its variance across the trajectory.
    let iso = TargetError::new(&terms[1..2], &entry, &target).unwrap();
    assert!((iso.lateral_rms_mm() - 0.2 * (2.0f64 / 3.0).sqrt()).abs() < 1e-12);
    assert!(TargetError::new(&terms, &entry, &entry).is_err());
}

#[test]
fn jitter_fraction_is_the_steady_state_smoother() {
    // Iterate the scalar Kalman recursion of a local-level model (q = r / 100) to its steady
    // state, then the output variance of the smoother with that gain on white noise.
    let (r, q) = (1.0, 0.01);
    let mut p: f64 = r;
    for _ in 0..10_000 {
        let prior = p + q;
        p = prior * r / (prior + r);
    }
    let k = (p + q) / (p + q + r);
    let expected = k * k / (1.0 - (1.0 - k) * (1.0 - k));
    let f = kalman_noise_fraction(100.0).unwrap();
    assert!((f - expected).abs() < 1e-12, "{f} vs {expected}");
    assert!((f - 0.0499).abs() < 1e-3);
    let cov = jitter_covariance(&Vector3::new(0.01, 0.02, 0.03), f).unwrap();
    assert!((cov.trace() - 0.06 * f).abs() < 1e-15);
}

/// Radii of strongly anisotropic covariances against direct sampling (1e6 draws; the 99.9%
/// quantile of 1e6 samples is good to about 0.3%).
#[test]
fn anisotropic_radii_match_sampling() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let normal = Normal::new(0.0, 1.0).unwrap();
    for sig in [[1.0, 0.1, 0.1], [1.0, 1.0, 0.01], [0.5, 0.2, 0.05]] {
        let cov = Matrix3::from_diagonal(&Vector3::from(sig).map(|s| s * s));
        let mut mags: Vec<f64> = (0..1_000_000)
            .map(|_| Vector3::from_fn(|k, _| sig[k] * normal.sample(&mut rng)).norm())
            .collect();
        let mc = quantile(&mut mags, 0.999);
        let r = radius_3d(&cov, 0.999).unwrap();
        assert!((r / mc - 1.0).abs() < 0.01, "{sig:?}: {r} vs MC {mc}");
        let mut lat: Vec<f64> = (0..1_000_000)
            .map(|_| (sig[0] * normal.sample(&mut rng)).hypot(sig[2] * normal.sample(&mut rng)))
            .collect();
        let mc2 = quantile(&mut lat, 0.999);
        let cov2 = Matrix2::new(sig[0] * sig[0], 0.0, 0.0, sig[2] * sig[2]);
        let r2 = radius_2d(&cov2, 0.999).unwrap();
        assert!((r2 / mc2 - 1.0).abs() < 0.01, "{sig:?}: {r2} vs MC {mc2}");
    }
}

/// Predicted (RMS, 99.9% radius, lateral 99.9% radius) and the same from `trials` simulated
/// registrations with FLE-perturbed fiducials (half the FLE variance on each side), at
/// `target` on a trajectory from `entry`.
fn simulate(
    img: &[Point3<f64>],
    (entry, target): (Point3<f64>, Point3<f64>),
    fle: f64,
    trials: usize,
) -> ([f64; 3], [f64; 3]) {
    let truth: Transform<Pat, Img> = Transform::from_parts(
        Vector3::new(-40.0, 250.0, 900.0),
        UnitQuaternion::from_euler_angles(0.3, -0.5, 1.2),
    );
    let side = Normal::new(0.0, fle / 6f64.sqrt()).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(2010);
    let cov = registration_tre_covariance(img, fle, &target).unwrap();
    let e = TargetError::new(&[cov], &entry, &target).unwrap();
    let mut jitter = |p: &Point3<f64>| p + Vector3::from_fn(|_, _| side.sample(&mut rng));
    let d = e.direction.into_inner();
    let (mut mags, mut lats) = (Vec::new(), Vec::new());
    for _ in 0..trials {
        let fixed: Vec<_> = img.iter().map(&mut jitter).collect();
        let moving: Vec<_> = img
            .iter()
            .map(|p| jitter(&truth.transform_point(p)))
            .collect();
        let reg = register::<Img, Pat>(&fixed, &moving, None).unwrap();
        let err = reg
            .fixed_t_moving
            .transform_point(&truth.transform_point(&target))
            - target;
        mags.push(err.norm());
        lats.push((err - d * d.dot(&err)).norm());
    }
    let predicted = [
        e.rms_mm(),
        e.radius_mm(0.999).unwrap(),
        e.lateral_radius_mm(0.999).unwrap(),
    ];
    let rms_mc = rms(&mags);
    let simulated = [
        rms_mc,
        quantile(&mut mags, 0.999),
        quantile(&mut lats, 0.999),
    ];
    (predicted, simulated)
}

/// The lateral block's five spheres with a channel through the block, and three spheres
/// (as in the absolute experiment) with a target 60 mm outside them.
#[test]
fn predicted_tre_distribution_matches_simulated_registrations() {
    let three = [
        Point3::new(0.0, 0.0, 0.0),
        Point3::new(50.0, 5.0, 0.0),
        Point3::new(20.0, 40.0, 5.0),
    ];
    let cases = [
        (
            lateral_spheres(),
            (Point3::new(30.0, 20.0, 0.0), Point3::new(40.0, 55.0, -35.0)),
        ),
        (
            three.to_vec(),
            (
                Point3::new(20.0, 15.0, 10.0),
                Point3::new(80.0, 40.0, -30.0),
            ),
        ),
    ];
    for (img, line) in cases {
        let (p, mc) = simulate(&img, line, 0.35, 200_000);
        println!("predicted [RMS, r99.9, lateral r99.9] {p:.4?} vs simulated {mc:.4?}");
        assert!((p[0] / mc[0] - 1.0).abs() < 0.015, "RMS {p:?} vs {mc:?}");
        assert!((p[1] / mc[1] - 1.0).abs() < 0.03, "radius {p:?} vs {mc:?}");
        assert!((p[2] / mc[2] - 1.0).abs() < 0.03, "lateral {p:?} vs {mc:?}");
    }
}

/// The drill calibration's rotations (as the detent procedure makes them: 20 poses tilted
/// 12.5-25 degrees about the tip, turning about the shaft).
fn pivot_rotations() -> Vec<UnitQuaternion<f64>> {
    (0..20)
        .map(|k| {
            let a = std::f64::consts::TAU * k as f64 / 20.0;
            let t = 25f64.to_radians() * (0.5 + 0.25 * (k % 3) as f64);
            UnitQuaternion::from_euler_angles(t * a.cos(), t * a.sin(), a)
        })
        .collect()
}

#[test]
fn pivot_standard_error_matches_simulated_calibrations() {
    let rotations = pivot_rotations();
    let (tip, fixed) = (
        Vector3::new(3.0, -2.0, 150.0),
        Vector3::new(10.0, 20.0, 800.0),
    );
    let noise = Normal::new(0.0, 0.15).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let (mut err2, mut pred2) = (0.0, 0.0);
    let trials = 4000;
    for _ in 0..trials {
        let poses: Vec<Transform<Cam, Tool>> = rotations
            .iter()
            .map(|q| {
                let t = fixed - q * tip + Vector3::from_fn(|_, _| noise.sample(&mut rng));
                Transform::from_parts(t, *q)
            })
            .collect();
        let r = pivot(&poses).unwrap();
        err2 += (r.pivot_in_tracker_mm - fixed).norm_squared();
        pred2 += pivot_point_rms(r.rms_mm, &rotations).unwrap().powi(2);
    }
    let (mc, pred) = (
        (err2 / trials as f64).sqrt(),
        (pred2 / trials as f64).sqrt(),
    );
    println!("pivot point: predicted {pred:.4} vs MC {mc:.4}");
    assert!((pred / mc - 1.0).abs() < 0.04, "{pred} vs {mc}");
}

#[test]
fn two_bit_tip_error_matches_simulation() {
    let lengths = BitLengths {
        short_bit_mm: 40.0,
        long_bit_mm: 55.0,
        drill_mm: 60.0,
    };
    let axis = Vector3::new(0.1, -0.2, 1.0).normalize();
    let holder = Vector3::new(5.0, 8.0, 90.0);
    let point_rms = 0.2;
    let noise = Normal::new(0.0, point_rms / 3f64.sqrt()).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let mut ball = |l: f64| holder + axis * l + Vector3::from_fn(|_, _| noise.sample(&mut rng));
    let trials = 20_000;
    let mut err2 = 0.0;
    for _ in 0..trials {
        let (s, l) = (ball(lengths.short_bit_mm), ball(lengths.long_bit_mm));
        let Ok(r) = two_bit(&s, &l, &lengths) else {
            continue;
        };
        err2 += (r.tip_in_tool_mm - (holder + axis * 60.0)).norm_squared();
    }
    let mc = (err2 / trials as f64).sqrt();
    let pred = two_bit_tip_rms(point_rms, 40.0, 55.0, 60.0).unwrap();
    println!("two-bit tip: predicted {pred:.4} vs MC {mc:.4}");
    assert!((pred / mc - 1.0).abs() < 0.03, "{pred} vs {mc}");
}
