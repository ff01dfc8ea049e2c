//! One seeded random stream per error source. A run is a function of its seed; switching one
//! source off (or drawing more from it) leaves every other source's numbers unchanged, because
//! each source owns its own ChaCha stream (version-stable across platforms and rand releases).

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// The error sources of the world, each with its own stream (new sources go at the end, so
/// that the streams of the others keep their numbers).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Source {
    /// The as-built robot's kinematic errors.
    RobotBuild,
    /// The robot's repeatability (servo and transmission errors the encoders do not see).
    RobotRepeatability,
    /// Noise on each tracked marker's position.
    TrackerNoise,
    /// Line-of-sight occlusion episodes.
    TrackerOcclusion,
    /// Frames the tracker drops.
    TrackerDrops,
    /// Latency jitter of the tracker.
    TrackerJitter,
    /// The patient's motion episodes.
    PatientMotion,
    /// Errors of tool manufacture and calibration set-ups (drill deflection, pointer tip).
    Tools,
    /// Everything the CT scanner adds (noise).
    Ct,
    /// Fault injection and scripted disturbances.
    Faults,
    /// The tracker's volumetric bias field.
    TrackerBias,
    /// The simulated assistant's seating errors ([`crate::assistant`]).
    Assistant,
    /// The tracker's temporally correlated marker drift ([`crate::marker_error`]).
    TrackerDrift,
    /// The calliper's error on the lateral block's sphere positions.
    Calliper,
    /// The coordinate measuring machine's probing error.
    Cmm,
}

/// The streams of one run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Streams {
    seed: u64,
}

impl Streams {
    pub fn new(seed: u64) -> Self {
        Self { seed }
    }

    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// A fresh generator for `source`: the same seed and source always give the same numbers.
    pub fn stream(&self, source: Source) -> ChaCha8Rng {
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
        rng.set_stream(source as u64 + 1);
        rng
    }
}

/// Isotropic Gaussian noise with standard deviation `sigma` per axis.
pub fn gauss3<R: rand::Rng + ?Sized>(rng: &mut R, sigma: f64) -> nalgebra::Vector3<f64> {
    use rand_distr::{Distribution, StandardNormal};
    nalgebra::Vector3::from_fn(|_, _| {
        let z: f64 = StandardNormal.sample(rng);
        sigma * z
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::RngExt;

    #[test]
    fn streams_are_reproducible_and_independent() {
        let s = Streams::new(42);
        let a: Vec<u64> = (0..4)
            .map(|_| s.stream(Source::TrackerNoise).random())
            .collect();
        assert!(
            a.windows(2).all(|w| w[0] == w[1]),
            "same seed and source, same numbers"
        );
        let mut noise = s.stream(Source::TrackerNoise);
        let mut patient = s.stream(Source::PatientMotion);
        assert_ne!(noise.random::<u64>(), patient.random::<u64>());
        // Drawing from one source does not shift another.
        let mut p2 = s.stream(Source::PatientMotion);
        let _ = (0..1000).map(|_| noise.random::<u64>()).count();
        assert_eq!(patient.random::<u64>(), {
            let _: u64 = p2.random();
            p2.random::<u64>()
        });
        assert_ne!(
            Streams::new(43)
                .stream(Source::TrackerNoise)
                .random::<u64>(),
            s.stream(Source::TrackerNoise).random::<u64>()
        );
    }
}
