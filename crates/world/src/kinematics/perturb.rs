//! The *actual* robot: the nominal chain with the small geometric errors of an uncalibrated
//! industrial arm, so that its absolute error is of the order of a millimetre while its
//! repeatability stays the data sheet's. Uncalibrated arms are of the order of 20 times less
//! accurate than repeatable, and geometric parameter errors make most of the difference
//! (Slamani, Nubiola and Bonev 2012, "Assessment of the positioning performance of an
//! industrial robot", Industrial Robot 39(1): an uncalibrated ABB IRB 1600 repeatable within
//! 0.037 mm and accurate within 0.65 mm; Klimchik et al., "Optimization of measurement
//! configurations for geometrical calibration of industrial robot": about 90 % geometric). The
//! presets' per-parameter magnitudes are our assumption, of the size calibration studies
//! usually find (joint zeros 0.01-0.1°, lengths 0.05-0.5 mm, twists 0.01-0.05°; not taken from
//! one source). Their TCP errors were computed by perturbing the RV-3S's DH
//! table (40 robots x 200 poses over the middle half of each joint range, 100 mm tool).

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::Rng;
use rand_distr::{Distribution, Normal};

use super::Chain;

/// Standard deviations of the zero-mean Gaussian errors added to every joint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KinematicErrors {
    /// Joint zero offset.
    pub offset_deg: f64,
    /// Each component of each link's origin (and of the flange).
    pub length_mm: f64,
    /// Twist of each link about its x and y axes.
    pub twist_deg: f64,
}

impl KinematicErrors {
    /// "Good": TCP error RMS about 0.48 mm.
    pub const GOOD: Self = Self {
        offset_deg: 0.02,
        length_mm: 0.1,
        twist_deg: 0.01,
    };
    /// "Default": TCP error RMS about 0.96 mm, about 20x the KR 3 repeatability.
    pub const DEFAULT: Self = Self {
        offset_deg: 0.05,
        length_mm: 0.2,
        twist_deg: 0.02,
    };
    /// "Poor": TCP error RMS about 2.2 mm.
    pub const POOR: Self = Self {
        offset_deg: 0.10,
        length_mm: 0.5,
        twist_deg: 0.05,
    };
    /// A perfectly built robot.
    pub const NONE: Self = Self {
        offset_deg: 0.0,
        length_mm: 0.0,
        twist_deg: 0.0,
    };
}

fn gauss<R: Rng + ?Sized>(rng: &mut R, sigma: f64) -> f64 {
    // Normal::new fails only for a negative or non-finite sigma; such errors mean "none".
    Normal::new(0.0, sigma).map_or(0.0, |n| n.sample(rng))
}

fn perturb_origin<R: Rng + ?Sized>(
    o: &Isometry3<f64>,
    e: &KinematicErrors,
    rng: &mut R,
) -> Isometry3<f64> {
    let dt = Vector3::from_fn(|_, _| gauss(rng, e.length_mm));
    let tw = e.twist_deg.to_radians();
    let twist = UnitQuaternion::from_euler_angles(gauss(rng, tw), gauss(rng, tw), 0.0);
    Isometry3::from_parts(
        Translation3::from(o.translation.vector + dt),
        o.rotation * twist,
    )
}

/// A copy of `nominal` with errors drawn from `rng`: every joint origin's position and twist,
/// every joint's zero offset (a rotation about its own axis) and the flange position.
pub fn perturbed<R: Rng + ?Sized>(nominal: &Chain, e: &KinematicErrors, rng: &mut R) -> Chain {
    let mut actual = nominal.clone();
    let off = e.offset_deg.to_radians();
    for j in actual.joints.iter_mut() {
        let zero = UnitQuaternion::from_axis_angle(&j.axis, gauss(rng, off));
        j.origin = perturb_origin(&j.origin, e, rng) * zero;
    }
    let dt = Vector3::from_fn(|_, _| gauss(rng, e.length_mm));
    actual.flange = Isometry3::from_parts(
        Translation3::from(actual.flange.translation.vector + dt),
        actual.flange.rotation,
    );
    actual.name = format!("{} (as built)", nominal.name);
    actual
}
