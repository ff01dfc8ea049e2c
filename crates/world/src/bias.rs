//! The tracker's volumetric error as a smooth field over space: a tracker's accuracy figure
//! (0.25 mm RMS for the Polaris Spectra) is mostly a position-dependent bias that repeats at the
//! same place, on top of a much smaller frame-to-frame jitter (0.08-0.10 mm static jitter of
//! NDI IR trackers including the Spectra: "Performance assessment of surgical tracking systems
//! based on statistical process control and longitudinal QA", Comput Assist Surg 2023).
//! A static marker therefore sees a constant error, and a moving one an error that changes
//! slowly with its position.
//!
//! The field is a sum of random plane waves, b(p) = Σₖ aₖ sin(wₖ · p + φₖ), with wave vectors of
//! length 2π / `length_scale_mm` in random directions, scaled to the given RMS per axis.

use nalgebra::{Point3, Vector3};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;

use crate::streams::gauss3;

/// Plane waves in the sum.
const WAVES: usize = 12;

/// A seeded smooth vector field over space.
#[derive(Debug, Clone, PartialEq)]
pub struct BiasField {
    waves: Vec<(Vector3<f64>, Vector3<f64>, f64)>,
}

impl BiasField {
    /// A field of `rms_mm` per axis varying over `length_scale_mm`; zero when `rms_mm` is 0.
    pub fn new(rms_mm: f64, length_scale_mm: f64, rng: &mut ChaCha8Rng) -> Self {
        if !(rms_mm > 0.0 && length_scale_mm > 0.0) {
            return Self { waves: Vec::new() };
        }
        let k = std::f64::consts::TAU / length_scale_mm;
        // Each axis of a sin wave with amplitude a has RMS a/√2; WAVES of them add in power.
        let amplitude = rms_mm * (2.0 / WAVES as f64).sqrt();
        let waves = (0..WAVES)
            .map(|_| {
                let dir = gauss3(rng, 1.0)
                    .try_normalize(1e-12)
                    .unwrap_or_else(Vector3::z);
                let a = gauss3(rng, amplitude);
                (dir * k, a, rng.random_range(0.0..std::f64::consts::TAU))
            })
            .collect();
        Self { waves }
    }

    /// The bias at `p` (camera coordinates, mm).
    pub fn at(&self, p: &Point3<f64>) -> Vector3<f64> {
        self.waves
            .iter()
            .map(|(w, a, phase)| a * (w.dot(&p.coords) + phase).sin())
            .sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn the_field_has_its_rms_and_is_smooth() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut total = 0.0;
        let fields = 200;
        for _ in 0..fields {
            let f = BiasField::new(0.2, 300.0, &mut rng);
            let p = Point3::new(
                rng.random_range(-500.0..500.0),
                rng.random_range(-500.0..500.0),
                rng.random_range(900.0..2000.0),
            );
            total += f.at(&p).norm_squared();
            // 0.1 mm apart the bias hardly changes; 1 m apart it is unrelated.
            let near = (f.at(&p) - f.at(&(p + Vector3::new(0.1, 0.0, 0.0)))).norm();
            assert!(near < 0.002, "{near}");
        }
        let rms_per_axis = (total / fields as f64 / 3.0).sqrt();
        assert!((rms_per_axis / 0.2 - 1.0).abs() < 0.15, "{rms_per_axis}");
        assert_eq!(
            BiasField::new(0.0, 300.0, &mut rng).at(&Point3::origin()),
            Vector3::zeros()
        );
    }
}
