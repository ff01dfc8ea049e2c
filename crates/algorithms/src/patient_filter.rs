//! The adaptive low-pass filter of the patient's marker (sec. 5.2): heavy filtering while the
//! patient is still, light filtering while it moves.
//!
//! - Position, eq. 7: p̄ₖ = α p̄ₖ₋₁ + (1 - α) pₖ; α weights the **previous** value, so the
//!   paper's static 0.9 is heavy and moving 0.05 light.
//! - Orientation, eq. 9: q̄ₖ = SLERP(q̄ₖ₋₁, qₖ, α); α weights the **new** sample, so heavy is
//!   small (static 0.05) and light large (moving 0.9). The two equations use α in opposite
//!   senses; both are implemented as written.
//! - Switching: static → moving as soon as a sample lies further than the threshold (mm or deg)
//!   from the last filtered pose; moving → static once `settle_samples` consecutive samples lie
//!   within the threshold (a hold time, so noise at the threshold does not chatter).

use nalgebra::{Isometry3, Translation3};
use otodrill_geometry::quaternion::slerp;

/// Parameters of [`PatientFilter`].
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PatientFilterParams {
    /// Eq. 7, weight of the previous value: static (heavy) and moving (light).
    pub static_alpha: f64,
    pub moving_alpha: f64,
    /// Eq. 9, weight of the new sample: static (heavy, small) and moving (light, large).
    pub slerp_static_alpha: f64,
    pub slerp_moving_alpha: f64,
    /// Deviation from the filtered pose that means the patient moves.
    pub threshold_mm: f64,
    pub threshold_rad: f64,
    /// Consecutive quiet samples before returning to the static state.
    pub settle_samples: u32,
}

impl PatientFilterParams {
    /// The paper's values (sec. 5.2) with the given thresholds and hold time.
    pub fn paper(threshold_mm: f64, threshold_rad: f64, settle_samples: u32) -> Self {
        Self {
            static_alpha: 0.9,
            moving_alpha: 0.05,
            slerp_static_alpha: 0.05,
            slerp_moving_alpha: 0.9,
            threshold_mm,
            threshold_rad,
            settle_samples,
        }
    }
}

/// Whether the filter currently treats the patient as still or moving.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Motion {
    Static,
    Moving,
}

/// The filter's state: a plain struct, fed one sample per tracker frame.
#[derive(Debug, Clone, PartialEq)]
pub struct PatientFilter {
    params: PatientFilterParams,
    filtered: Option<Isometry3<f64>>,
    motion: Motion,
    quiet: u32,
}

impl PatientFilter {
    pub fn new(params: PatientFilterParams) -> Self {
        Self {
            params,
            filtered: None,
            motion: Motion::Static,
            quiet: 0,
        }
    }

    /// Forgets the past (the next sample is taken as it is).
    pub fn reset(&mut self) {
        *self = Self::new(self.params);
    }

    pub fn motion(&self) -> Motion {
        self.motion
    }

    pub fn filtered(&self) -> Option<&Isometry3<f64>> {
        self.filtered.as_ref()
    }

    /// Feeds one measured `cam_T_pat` and returns the filtered pose.
    pub fn step(&mut self, measured: &Isometry3<f64>) -> Isometry3<f64> {
        let Some(last) = self.filtered else {
            self.filtered = Some(*measured);
            return *measured;
        };
        self.update_motion(&last, measured);
        let p = &self.params;
        let (alpha, beta) = match self.motion {
            Motion::Static => (p.static_alpha, p.slerp_static_alpha),
            Motion::Moving => (p.moving_alpha, p.slerp_moving_alpha),
        };
        let t = last.translation.vector * alpha + measured.translation.vector * (1.0 - alpha); // eq. 7
        let q = slerp(&last.rotation, &measured.rotation, beta); // eq. 9
        let out = Isometry3::from_parts(Translation3::from(t), q);
        self.filtered = Some(out);
        out
    }

    fn update_motion(&mut self, last: &Isometry3<f64>, measured: &Isometry3<f64>) {
        let d_mm = (measured.translation.vector - last.translation.vector).norm();
        let d_rad = measured.rotation.angle_to(&last.rotation);
        let outside = d_mm > self.params.threshold_mm || d_rad > self.params.threshold_rad;
        match (self.motion, outside) {
            (_, true) => {
                self.motion = Motion::Moving;
                self.quiet = 0;
            }
            (Motion::Moving, false) => {
                self.quiet += 1;
                if self.quiet >= self.params.settle_samples {
                    self.motion = Motion::Static;
                }
            }
            (Motion::Static, false) => {}
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use nalgebra::{UnitQuaternion, Vector3};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Normal};

    fn about_x(angle: f64) -> UnitQuaternion<f64> {
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), angle)
    }

    fn at(x: f64) -> Isometry3<f64> {
        Isometry3::translation(x, 0.0, 1500.0)
    }

    #[test]
    fn eq_7_and_eq_9_as_written() {
        let mut f = PatientFilter::new(PatientFilterParams::paper(0.5, 0.01, 5));
        f.step(&at(0.0));
        // A 0.1 mm step is within the threshold: static, p = 0.9 * 0 + 0.1 * 0.1.
        let out = f.step(&at(0.1));
        assert_eq!(f.motion(), Motion::Static);
        assert_relative_eq!(out.translation.x, 0.01, epsilon = 1e-12);
        // Orientation, static: SLERP with t = 0.05 toward the sample.
        let mut g = PatientFilter::new(PatientFilterParams::paper(0.5, 0.01, 5));
        g.step(&Isometry3::identity());
        let turned = Isometry3::from_parts(Translation3::identity(), about_x(0.005));
        let q = g.step(&turned).rotation;
        assert_relative_eq!(q.angle(), 0.05 * 0.005, epsilon = 1e-12);
    }

    #[test]
    fn a_jump_switches_to_light_filtering_and_quiet_returns_to_heavy() {
        let mut f = PatientFilter::new(PatientFilterParams::paper(0.5, 0.01, 3));
        f.step(&at(0.0));
        let out = f.step(&at(2.0));
        assert_eq!(f.motion(), Motion::Moving);
        assert_relative_eq!(out.translation.x, 0.95 * 2.0, epsilon = 1e-12);
        for k in 0..3 {
            assert_eq!(
                f.motion(),
                Motion::Moving,
                "still settling after {k} quiet samples"
            );
            f.step(&at(2.0));
        }
        assert_eq!(f.motion(), Motion::Static);
    }

    #[test]
    fn static_noise_is_reduced_and_never_switches() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let n = Normal::new(0.0, 0.1).unwrap();
        let mut f = PatientFilter::new(PatientFilterParams::paper(0.6, 0.02, 5));
        let (mut raw2, mut filt2) = (0.0, 0.0);
        for k in 0..5000 {
            let e = Vector3::new(n.sample(&mut rng), n.sample(&mut rng), n.sample(&mut rng));
            let m = Isometry3::translation(e.x, e.y, 1500.0 + e.z);
            let out = f.step(&m);
            if k > 100 {
                raw2 += e.norm_squared();
                filt2 += (out.translation.vector - Vector3::new(0.0, 0.0, 1500.0)).norm_squared();
                assert_eq!(
                    f.motion(),
                    Motion::Static,
                    "0.17 mm RMS noise under a 0.6 mm threshold"
                );
            }
        }
        // Eq. 7 with alpha 0.9 passes (1 - a) / (1 + a) = 1/19 of white noise power.
        let ratio = filt2 / raw2;
        assert!((ratio - 1.0 / 19.0).abs() < 0.01, "{ratio}");
    }
}
