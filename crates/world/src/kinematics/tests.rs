use super::*;
use approx::assert_relative_eq;
use rand::{Rng, RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn tool(z_mm: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(0.0, 0.0, z_mm),
        UnitQuaternion::identity(),
    )
}

/// Uniform joint angles over the middle half of each range (the pose set the presets'
/// TCP errors were computed on).
fn middle_half<R: Rng>(chain: &Chain, rng: &mut R) -> [f64; 6] {
    std::array::from_fn(|i| {
        let [lo, hi] = chain.joints[i].limits_rad;
        let (c, h) = (0.5 * (lo + hi), 0.25 * (hi - lo));
        rng.random_range(c - h..c + h)
    })
}

#[test]
fn kr3_candle_pose_matches_the_urdf_dimensions() {
    // From the URDF's joint origins: shoulder offset 100 mm; base to A2 350 mm, upper arm
    // 265 mm, forearm 45 + 225 = 270 mm, wrist to flange 75 mm: 960 mm up.
    let f = kr3().forward(&[0.0; 6], &Isometry3::identity());
    assert_relative_eq!(
        f.translation.vector,
        Vector3::new(100.0, 0.0, 960.0),
        epsilon = 1e-9
    );
    // The flange faces up, along the A6 axis.
    assert_relative_eq!(f.rotation * Vector3::z(), Vector3::z(), epsilon = 1e-12);
}

#[test]
fn rv3s_zero_pose_matches_the_dh_table() {
    // From the DH table: at q = 0 the wrist centre is at (95 + 270, 0, 350 + 245 + 135) =
    // (365, 0, 730) mm and the flange 85 mm beyond it along the flange z axis, at (450, 0, 730).
    let f = rv3s().forward(&[0.0; 6], &Isometry3::identity());
    assert_relative_eq!(
        f.translation.vector,
        Vector3::new(450.0, 0.0, 730.0),
        epsilon = 1e-9
    );
    let wrist = rv3s().forward(&[0.0; 6], &tool(-85.0));
    assert_relative_eq!(
        wrist.translation.vector,
        Vector3::new(365.0, 0.0, 730.0),
        epsilon = 1e-9
    );
}

#[test]
fn jacobian_matches_finite_differences() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for chain in [kr3(), rv3s()] {
        let q = middle_half(&chain, &mut rng);
        let t = tool(120.0);
        let j = chain.jacobian(&q, &t);
        let h = 1e-6;
        for i in 0..6 {
            let (mut qp, mut qm) = (q, q);
            qp[i] += h;
            qm[i] -= h;
            let d = pose_error(&chain.forward(&qp, &t), &chain.forward(&qm, &t)) / (2.0 * h);
            assert!(
                (d - j.column(i)).norm() < 1e-5,
                "{} joint {i}: {d} vs {}",
                chain.name,
                j.column(i)
            );
        }
    }
}

#[test]
fn inverse_round_trips_over_the_workspace() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for chain in [kr3(), rv3s()] {
        let t = tool(100.0);
        for _ in 0..100 {
            let q = middle_half(&chain, &mut rng);
            let target = chain.forward(&q, &t);
            let seed: [f64; 6] = std::array::from_fn(|i| q[i] + rng.random_range(-0.05..0.05));
            let back = chain.inverse(&target, &t, &seed).unwrap();
            let err = pose_error(&target, &chain.forward(&back, &t));
            assert!(
                err.fixed_rows::<3>(0).norm() < 1e-6 && err.fixed_rows::<3>(3).norm() < 1e-9,
                "{err}"
            );
        }
    }
}

#[test]
fn joint_limits_are_enforced() {
    let chain = rv3s();
    let mut q = chain.mid_range();
    q[2] = (-25f64).to_radians();
    assert!(matches!(
        chain.check_limits(q),
        Err(KinematicsError::OutOfLimits { joint: 3, .. })
    ));
    assert!(chain.check_limits(chain.mid_range()).is_ok());
}

#[test]
fn increments_rotate_about_the_tcp() {
    let p = Isometry3::from_parts(
        Translation3::new(10.0, 0.0, 0.0),
        UnitQuaternion::identity(),
    );
    let d = Vector6::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.3);
    let q = apply_increment(&p, &d);
    assert_relative_eq!(q.translation.vector, p.translation.vector);
    assert_relative_eq!(pose_error(&q, &p), d, epsilon = 1e-12);
}

/// The actual robot's open-loop error at the TCP over its workspace (same joint angles, nominal
/// versus as-built model, 100 mm tool, 40 robots x 50 poses), per preset.
fn absolute_error_rms(chain: &Chain, e: &KinematicErrors, seed: u64) -> f64 {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let t = tool(100.0);
    let mut sum = 0.0;
    let n = 40 * 50;
    for _ in 0..40 {
        let actual = perturbed(chain, e, &mut rng);
        for _ in 0..50 {
            let q = middle_half(chain, &mut rng);
            let d = chain.forward(&q, &t).translation.vector
                - actual.forward(&q, &t).translation.vector;
            sum += d.norm_squared();
        }
    }
    (sum / n as f64).sqrt()
}

#[test]
fn uncalibrated_absolute_error_is_of_the_order_of_a_millimetre() {
    for chain in [rv3s(), kr3()] {
        let good = absolute_error_rms(&chain, &KinematicErrors::GOOD, 1);
        let default = absolute_error_rms(&chain, &KinematicErrors::DEFAULT, 1);
        let poor = absolute_error_rms(&chain, &KinematicErrors::POOR, 1);
        // The presets' RMS computed on the RV-3S with only the DH parameters perturbed: 0.48,
        // 0.96 and 2.21 mm. Our
        // errors perturb all three origin components and two twist axes, so allow some excess.
        eprintln!(
            "{}: absolute error RMS good {good:.3}, default {default:.3}, poor {poor:.3} mm",
            chain.name
        );
        assert!((0.35..0.7).contains(&good), "{}: good {good}", chain.name);
        assert!(
            (0.75..1.4).contains(&default),
            "{}: default {default}",
            chain.name
        );
        assert!((1.8..3.3).contains(&poor), "{}: poor {poor}", chain.name);
        assert_eq!(absolute_error_rms(&chain, &KinematicErrors::NONE, 1), 0.0);
    }
}
