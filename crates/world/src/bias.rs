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
//!
//! [`DriftField`] is the same kind of field whose amplitudes wander in time (each an
//! Ornstein-Uhlenbeck process): an error that changes slowly both over space and over time, as a
//! camera's calibration does when it warms or the air between it and the markers moves. Markers
//! a few centimetres apart (one body's) drift nearly together.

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

/// `WAVES` random plane waves of length scale `length_scale_mm` with amplitudes for `rms_mm`
/// per axis: (wave vector, amplitude, phase); none when either is 0.
fn waves(
    rms_mm: f64,
    length_scale_mm: f64,
    rng: &mut ChaCha8Rng,
) -> Vec<(Vector3<f64>, Vector3<f64>, f64)> {
    if !(rms_mm > 0.0 && length_scale_mm > 0.0) {
        return Vec::new();
    }
    let k = std::f64::consts::TAU / length_scale_mm;
    (0..WAVES)
        .map(|_| {
            let dir = gauss3(rng, 1.0)
                .try_normalize(1e-12)
                .unwrap_or_else(Vector3::z);
            let a = gauss3(rng, amplitude_sd(rms_mm));
            (dir * k, a, rng.random_range(0.0..std::f64::consts::TAU))
        })
        .collect()
}

/// Each axis of a sin wave with amplitude a has RMS a/√2; WAVES of them add in power.
fn amplitude_sd(rms_mm: f64) -> f64 {
    rms_mm * (2.0 / WAVES as f64).sqrt()
}

impl BiasField {
    /// A field of `rms_mm` per axis varying over `length_scale_mm`; zero when `rms_mm` is 0.
    pub fn new(rms_mm: f64, length_scale_mm: f64, rng: &mut ChaCha8Rng) -> Self {
        Self {
            waves: waves(rms_mm, length_scale_mm, rng),
        }
    }

    /// The bias at `p` (camera coordinates, mm).
    pub fn at(&self, p: &Point3<f64>) -> Vector3<f64> {
        self.waves
            .iter()
            .map(|(w, a, phase)| a * (w.dot(&p.coords) + phase).sin())
            .sum()
    }
}

/// A smooth field whose amplitudes wander in time with time constant τ, stationary at `rms_mm`
/// per axis.
#[derive(Debug, Clone, PartialEq)]
pub struct DriftField {
    field: BiasField,
    /// Per step: the amplitudes' decay and the innovation's sd.
    decay: f64,
    innovation_mm: f64,
}

impl DriftField {
    /// A field of `rms_mm` per axis over `length_scale_mm`, stepped every `step_s` with time
    /// constant `tau_s`, started from its stationary distribution.
    pub fn new(
        rms_mm: f64,
        length_scale_mm: f64,
        tau_s: f64,
        step_s: f64,
        rng: &mut ChaCha8Rng,
    ) -> Self {
        let decay = if tau_s > 0.0 {
            (-step_s / tau_s).exp()
        } else {
            0.0
        };
        Self {
            field: BiasField::new(rms_mm, length_scale_mm, rng),
            decay,
            innovation_mm: amplitude_sd(rms_mm) * (1.0 - decay * decay).sqrt(),
        }
    }

    /// One step on: each amplitude decays and takes a new innovation.
    pub fn step(&mut self, rng: &mut ChaCha8Rng) {
        for (_, a, _) in &mut self.field.waves {
            *a = *a * self.decay + gauss3(rng, self.innovation_mm);
        }
    }

    /// The drift at `p` now.
    pub fn at(&self, p: &Point3<f64>) -> Vector3<f64> {
        self.field.at(p)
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

    #[test]
    fn the_drift_keeps_its_rms_forgets_over_its_time_constant_and_moves_a_body_together() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let p = Point3::new(30.0, -20.0, 1500.0);
        let near = p + Vector3::new(30.0, 0.0, 0.0);
        let (mut xs, mut same, mut total) = (Vec::new(), 0.0, 0.0);
        for _ in 0..40 {
            let mut f = DriftField::new(0.1, 300.0, 10.0, 0.04, &mut rng);
            for _ in 0..2500 {
                f.step(&mut rng);
                xs.push(f.at(&p).x);
                same += (f.at(&p) - f.at(&near)).norm_squared();
                total += f.at(&p).norm_squared();
            }
        }
        let var = xs.iter().map(|x| x * x).sum::<f64>() / xs.len() as f64;
        assert!((var.sqrt() / 0.1 - 1.0).abs() < 0.2, "{}", var.sqrt());
        // 250 steps = 10 s = one time constant: the correlation has fallen to about 1/e.
        let lag = 250;
        let rho = xs
            .chunks(2500)
            .flat_map(|c| c.windows(lag + 1).map(|w| w[0] * w[lag]))
            .sum::<f64>()
            / (40 * (2500 - lag)) as f64
            / var;
        assert!((rho - (-1f64).exp()).abs() < 0.15, "{rho}");
        // Two markers 30 mm apart share most of it (1 - sin(kd)/(kd) of a random direction).
        assert!(same / total < 0.25, "{}", same / total);
    }
}
