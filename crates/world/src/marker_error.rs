//! The error of one tracked marker's measured position, as three parts that add in power to
//! the tracker's accuracy figure (its RMS over the volume and over time):
//!
//! - **jitter**, white from frame to frame;
//! - **drift**, temporally correlated: a smooth field over space like the bias, whose amplitudes
//!   wander with a time constant of seconds ([`crate::bias::DriftField`]), which a filter cannot
//!   average away within one hole (optical tracker noise is not white: Skurowski and Pawlyta
//!   2019, Sensors 19:4435); one body's markers drift nearly together;
//! - **bias**, a smooth field over space that repeats at the same place ([`crate::bias`]).
//!
//! Each part is shaped by where the marker sits: a stereo camera triangulates, so its error
//! along the line of sight is `depth_ratio` times its error across it (σ_depth/σ_lateral ≈
//! √2·Z/B for baseline B at distance Z; 0.74 against 0.12 mm measured by Krumpek et al. 2025,
//! arXiv 2502.21189), and the lateral error grows as Z, the depth error as Z², from the
//! reference distance at which the accuracy figure holds. A room of cameras around the scene
//! (ART's) has no single line of sight: its `depth_ratio` is 1 and its reference distance 0
//! (no distance law).

use nalgebra::{Point3, Vector3};
use rand_chacha::ChaCha8Rng;

use crate::bias::{BiasField, DriftField};

/// How one marker's error is made.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MarkerErrorParams {
    /// 3-D RMS of all the parts together at the reference distance (the accuracy figure), mm.
    pub accuracy_rms_mm: f64,
    /// 3-D RMS of the white part, mm.
    pub jitter_rms_mm: f64,
    /// 3-D RMS of the correlated part and its time constant.
    pub drift_rms_mm: f64,
    pub drift_time_constant_s: f64,
    /// Over how far the bias changes, mm.
    pub bias_length_scale_mm: f64,
    /// The error along the line of sight over the error across it (1: isotropic).
    pub depth_ratio: f64,
    /// Where the accuracy figure holds, mm from the camera; 0: everywhere (no distance law).
    pub reference_distance_mm: f64,
}

impl MarkerErrorParams {
    /// 3-D RMS of the jitter and the drift, each at most what the accuracy leaves.
    fn white_and_drift(&self) -> (f64, f64) {
        let jitter = self.jitter_rms_mm.clamp(0.0, self.accuracy_rms_mm.max(0.0));
        let room = (self.accuracy_rms_mm.powi(2) - jitter.powi(2))
            .max(0.0)
            .sqrt();
        (jitter, self.drift_rms_mm.clamp(0.0, room))
    }

    /// 3-D RMS of the bias: what the accuracy leaves after the jitter and the drift.
    pub fn bias_rms_mm(&self) -> f64 {
        let (j, d) = self.white_and_drift();
        (self.accuracy_rms_mm.powi(2) - j * j - d * d)
            .max(0.0)
            .sqrt()
    }
}

/// The error state of a tracker's markers: the bias and the drift over the volume.
#[derive(Debug, Clone)]
pub struct MarkerErrors {
    params: MarkerErrorParams,
    bias: BiasField,
    drift: DriftField,
}

impl MarkerErrors {
    /// `period_s` is the frame period; the drift starts from its stationary distribution.
    pub fn new(
        params: MarkerErrorParams,
        period_s: f64,
        bias_rng: &mut ChaCha8Rng,
        drift_rng: &mut ChaCha8Rng,
    ) -> Self {
        let (_, drift_rms) = params.white_and_drift();
        Self {
            bias: BiasField::new(
                params.bias_rms_mm() / 3f64.sqrt(),
                params.bias_length_scale_mm,
                bias_rng,
            ),
            drift: DriftField::new(
                drift_rms / 3f64.sqrt(),
                params.bias_length_scale_mm,
                params.drift_time_constant_s,
                period_s,
                drift_rng,
            ),
            params,
        }
    }

    /// Moves the drift on by one frame (every frame, whatever is seen).
    pub fn step(&mut self, rng: &mut ChaCha8Rng) {
        self.drift.step(rng);
    }

    /// The per-axis sd of this frame's white jitter, before shaping (draw it with
    /// [`gauss3`] and pass it to [`Self::error`]).
    pub fn jitter_sigma_mm(&self) -> f64 {
        self.params.white_and_drift().0 / 3f64.sqrt()
    }

    /// The error of a marker at `p` (camera frame) with this frame's isotropic `jitter` drawn.
    pub fn error(&self, p: &Point3<f64>, jitter: Vector3<f64>) -> Vector3<f64> {
        self.shape(p, jitter + self.drift.at(p) + self.bias.at(p))
    }

    /// An isotropic error turned into the camera's: stretched along the line of sight by the
    /// depth ratio, both parts scaled with the distance, the 3-D RMS kept at the reference
    /// distance.
    fn shape(&self, p: &Point3<f64>, e: Vector3<f64>) -> Vector3<f64> {
        let k = self.params.depth_ratio.max(0.0);
        let (reference, distance) = (self.params.reference_distance_mm, p.coords.norm());
        let z = if reference > 0.0 && distance > 0.0 {
            distance / reference
        } else {
            1.0
        };
        if k == 1.0 && z == 1.0 {
            return e;
        }
        let Some(u) = p.coords.try_normalize(1e-9) else {
            return e;
        };
        // σ_lateral per axis = r/√(2 + k²) keeps 2σ_l² + (kσ_l)² = r², the isotropic 3-D RMS.
        let lateral = 3f64.sqrt() / (2.0 + k * k).sqrt();
        let along = e.dot(&u);
        (e - u * along) * (lateral * z) + u * (along * lateral * k * z * z)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::streams::gauss3;
    use rand::SeedableRng;

    fn params() -> MarkerErrorParams {
        MarkerErrorParams {
            accuracy_rms_mm: 0.25,
            jitter_rms_mm: 0.09,
            drift_rms_mm: 0.1,
            drift_time_constant_s: 10.0,
            bias_length_scale_mm: 300.0,
            depth_ratio: 1.0,
            reference_distance_mm: 0.0,
        }
    }

    fn rngs(seed: u64) -> (ChaCha8Rng, ChaCha8Rng) {
        (
            ChaCha8Rng::seed_from_u64(seed),
            ChaCha8Rng::seed_from_u64(seed + 1000),
        )
    }

    #[test]
    fn the_three_parts_add_in_power_to_the_accuracy() {
        let p = params();
        let b = p.bias_rms_mm();
        assert!((0.09f64.powi(2) + 0.1f64.powi(2) + b * b - 0.0625).abs() < 1e-12);
        // A drift larger than the accuracy leaves is cut to it, and the bias is then zero.
        let greedy = MarkerErrorParams {
            drift_rms_mm: 1.0,
            ..p
        };
        assert!(greedy.bias_rms_mm() < 1e-9);
        assert!((greedy.white_and_drift().1 - (0.0625f64 - 0.0081).sqrt()).abs() < 1e-12);
    }

    #[test]
    fn the_error_is_stretched_along_the_line_of_sight_and_keeps_its_rms() {
        let p = MarkerErrorParams {
            depth_ratio: 4.0,
            reference_distance_mm: 1600.0,
            ..params()
        };
        let (mut b, mut d) = rngs(4);
        let e = MarkerErrors::new(p, 0.04, &mut b, &mut d);
        let at = Point3::new(0.0, 0.0, 1600.0);
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let (mut lat, mut dep, n) = (0.0, 0.0, 20_000);
        for _ in 0..n {
            let v = e.shape(&at, gauss3(&mut rng, 0.1));
            lat += v.x * v.x + v.y * v.y;
            dep += v.z * v.z;
        }
        let (lat, dep) = ((lat / (2 * n) as f64).sqrt(), (dep / n as f64).sqrt());
        assert!((dep / lat / 4.0 - 1.0).abs() < 0.05, "{dep} / {lat}");
        let rms = (2.0 * lat * lat + dep * dep).sqrt();
        assert!((rms / (0.1 * 3f64.sqrt()) - 1.0).abs() < 0.03, "{rms}");
        // Twice as far: the lateral error doubles, the depth error quadruples.
        let far = Point3::new(0.0, 0.0, 3200.0);
        let v = e.shape(&far, Vector3::new(1.0, 0.0, 1.0));
        let w = e.shape(&at, Vector3::new(1.0, 0.0, 1.0));
        assert!((v.x / w.x - 2.0).abs() < 1e-9 && (v.z / w.z - 4.0).abs() < 1e-9);
    }
}
