//! Differential motion of the TCP in BASE, shared by the robot drivers and simulators.
//!
//! Convention (the correction frame and mode are explicit): a correction moves the TCP,
//! which is the robot's TOOL frame, and is expressed in the robot's BASE frame. An increment is
//! `[dx, dy, dz]` mm plus a rotation vector `w` rad, both in BASE; the rotation turns the tool
//! about its own origin (the drill tip), so the tip moves by `dx, dy, dz` only:
//! `p' = p + d`, `R' = exp(w) · R`. A total (absolute) offset `(t, Q)` composes increments the
//! same way: `t = Σ d`, `Q = exp(w_n) ··· exp(w_1)`, so the commanded pose is `(p0 + t, Q · R0)`.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3, Vector6};
use otodrill_devices::{DeviceError, Robot, RobotCommand, RobotState, Sample, TimeUs};

/// `pose` moved by the increment `d` (mm, BASE) and turned by the rotation vector `w` (rad,
/// BASE) about its own origin.
pub fn apply_increment(
    pose: &Isometry3<f64>,
    d: &Vector3<f64>,
    w: &Vector3<f64>,
) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::from(pose.translation.vector + d),
        UnitQuaternion::from_scaled_axis(*w) * pose.rotation,
    )
}

/// The increment `[d; w]` that takes `from` to `to` in the convention of [`apply_increment`].
pub fn increment_between(from: &Isometry3<f64>, to: &Isometry3<f64>) -> Vector6<f64> {
    let d = to.translation.vector - from.translation.vector;
    let w = (to.rotation * from.rotation.inverse()).scaled_axis();
    Vector6::new(d.x, d.y, d.z, w.x, w.y, w.z)
}

/// `[d; w]` as a 6-vector.
pub fn increment6(d: &Vector3<f64>, w: &Vector3<f64>) -> Vector6<f64> {
    Vector6::new(d.x, d.y, d.z, w.x, w.y, w.z)
}

/// Splits a 6-vector increment.
pub fn split6(v: &Vector6<f64>) -> (Vector3<f64>, Vector3<f64>) {
    (
        Vector3::new(v[0], v[1], v[2]),
        Vector3::new(v[3], v[4], v[5]),
    )
}

/// Scales the translation to at most `max_mm` and the rotation to at most `max_rad` (each
/// keeping its direction). Returns the limited increment and whether anything was cut.
/// A non-finite increment becomes zero (and counts as cut).
pub fn clamp_increment(v: &Vector6<f64>, max_mm: f64, max_rad: f64) -> (Vector6<f64>, bool) {
    if v.iter().any(|x| !x.is_finite()) {
        return (Vector6::zeros(), true);
    }
    let (mut d, mut w) = split6(v);
    let mut cut = false;
    let (nd, nw) = (d.norm(), w.norm());
    if nd > max_mm {
        d *= max_mm / nd;
        cut = true;
    }
    if nw > max_rad {
        w *= max_rad / nw;
        cut = true;
    }
    (increment6(&d, &w), cut)
}

/// A decorator that limits every [`RobotCommand::Step`] to `max_step_mm` and `max_step_rad`
/// per call before it reaches the wrapped robot: limits wrap the command sink, so every robot
/// driver gets the same checks without knowing of them. Everything else passes through.
#[derive(Debug)]
pub struct Limited<R> {
    inner: R,
    max_step_mm: f64,
    max_step_rad: f64,
    clamped: u64,
}

impl<R: Robot> Limited<R> {
    pub fn new(inner: R, max_step_mm: f64, max_step_rad: f64) -> Self {
        Self {
            inner,
            max_step_mm,
            max_step_rad,
            clamped: 0,
        }
    }

    /// Steps that were cut to the limit (or refused as non-finite).
    pub fn clamped(&self) -> u64 {
        self.clamped
    }

    pub fn inner(&self) -> &R {
        &self.inner
    }

    pub fn inner_mut(&mut self) -> &mut R {
        &mut self.inner
    }

    pub fn into_inner(self) -> R {
        self.inner
    }
}

impl<R: Robot> Robot for Limited<R> {
    fn poll(&mut self, now: TimeUs) -> Result<Option<Sample<RobotState>>, DeviceError> {
        self.inner.poll(now)
    }

    fn servo(&mut self, now: TimeUs, command: RobotCommand) -> Result<(), DeviceError> {
        let command = match command {
            RobotCommand::Hold => RobotCommand::Hold,
            RobotCommand::Step {
                translation_mm,
                rotation_rad,
            } => {
                let (v, cut) = clamp_increment(
                    &increment6(&translation_mm, &rotation_rad),
                    self.max_step_mm,
                    self.max_step_rad,
                );
                if cut {
                    self.clamped += 1;
                }
                let (translation_mm, rotation_rad) = split6(&v);
                RobotCommand::Step {
                    translation_mm,
                    rotation_rad,
                }
            }
        };
        self.inner.servo(now, command)
    }

    fn stop(&mut self, now: TimeUs) -> Result<(), DeviceError> {
        self.inner.stop(now)
    }

    fn cycle_us(&self) -> i64 {
        self.inner.cycle_us()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn increments_compose_and_invert() {
        let p0 = Isometry3::from_parts(
            Translation3::new(540.4, 0.0, 915.0),
            UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0),
        );
        let d = Vector3::new(1.0, -2.0, 0.5);
        let w = Vector3::new(0.01, 0.02, -0.03);
        let p1 = apply_increment(&p0, &d, &w);
        // The tip moves by d only: the rotation is about the tip.
        assert_relative_eq!(
            p1.translation.vector - p0.translation.vector,
            d,
            epsilon = 1e-12
        );
        assert_relative_eq!(
            increment_between(&p0, &p1),
            increment6(&d, &w),
            epsilon = 1e-12
        );
    }

    #[test]
    fn clamping_keeps_direction_and_refuses_nan() {
        let (v, cut) = clamp_increment(&Vector6::new(3.0, 4.0, 0.0, 0.0, 0.0, 0.2), 1.0, 0.1);
        assert!(cut);
        assert_relative_eq!(
            v,
            Vector6::new(0.6, 0.8, 0.0, 0.0, 0.0, 0.1),
            epsilon = 1e-12
        );
        let (v, cut) = clamp_increment(&Vector6::new(f64::NAN, 0.0, 0.0, 0.0, 0.0, 0.0), 1.0, 0.1);
        assert!(cut);
        assert_eq!(v, Vector6::zeros());
    }
}
