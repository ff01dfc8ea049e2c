//! Benchmarks of the foundation's algorithms: `cargo bench -p otodrill-algorithms`.
//!
//! Goals: registration of 100 points and a 1000-pose pivot calibration well under a
//! millisecond each.

use divan::{Bencher, black_box};
use nalgebra::{Point3, Vector3};
use otodrill_algorithms::calibration::pivot;
use otodrill_algorithms::registration::register;
use otodrill_algorithms::stats::deviation_stats;
use otodrill_geometry::frames::{Cam, Img, Pat, Tool};
use otodrill_geometry::{Transform, UnitQuaternion};

fn main() {
    divan::main();
}

/// Deterministic pseudo-random numbers in [-1, 1) without a dependency on a seeded RNG's API.
fn lcg(state: &mut u64) -> f64 {
    *state = state
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    ((*state >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
}

#[divan::bench]
fn register_100_points(b: Bencher) {
    let mut s = 1;
    let moving: Vec<_> = (0..100)
        .map(|_| Point3::new(lcg(&mut s) * 60.0, lcg(&mut s) * 60.0, lcg(&mut s) * 60.0))
        .collect();
    let t: Transform<Img, Pat> = Transform::from_parts(
        Vector3::new(10.0, 20.0, 30.0),
        UnitQuaternion::from_euler_angles(0.1, 0.2, 0.3),
    );
    let fixed: Vec<_> = moving
        .iter()
        .map(|p| t.transform_point(p) + Vector3::repeat(0.1 * lcg(&mut s)))
        .collect();
    b.bench(|| register::<Img, Pat>(black_box(&fixed), black_box(&moving), None));
}

#[divan::bench]
fn pivot_1000_poses(b: Bencher) {
    let mut s = 2;
    let tip = Vector3::new(2.0, -5.0, 150.0);
    let pivot_point = Vector3::new(10.0, 20.0, -800.0);
    let poses: Vec<Transform<Cam, Tool>> = (0..1000)
        .map(|_| {
            let q = UnitQuaternion::from_scaled_axis(
                Vector3::new(lcg(&mut s), lcg(&mut s), lcg(&mut s)) * 0.5,
            );
            Transform::from_parts(pivot_point - q * tip, q)
        })
        .collect();
    b.bench(|| pivot(black_box(&poses)));
}

#[divan::bench]
fn table_1_statistics_24_holes(b: Bencher) {
    let mut s = 3;
    let d: Vec<[f64; 2]> = (0..24)
        .map(|_| [0.1 * lcg(&mut s), 0.1 * lcg(&mut s)])
        .collect();
    b.bench(|| deviation_stats(black_box(&d), 0.999));
}
