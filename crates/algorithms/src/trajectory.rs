//! Trajectory planning and execution (sec. 4.1): a straight channel from an entry point on the
//! skull to a target, both in image coordinates; the desired TCP pose at the operator's
//! insertion depth along it.
//!
//! The TCP's z axis points along the drill shaft toward the tip, so along the channel from
//! entry to target. The rotation about that axis is free for drilling; it is chosen to keep the
//! tool marker facing the tracker.

use nalgebra::{Isometry3, Point3, Translation3, Unit, UnitQuaternion, Vector3};

/// Why a channel cannot be planned.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TrajectoryError {
    #[error("entry and target are {0:.3} mm apart: a channel needs at least 1 mm")]
    TooShort(f64),
    #[error("non-finite coordinate in the plan")]
    NonFinite,
}

/// A planned straight channel, in image coordinates (mm).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Channel {
    pub entry: Point3<f64>,
    pub target: Point3<f64>,
    direction: Unit<Vector3<f64>>,
    length_mm: f64,
}

impl Channel {
    pub fn new(entry: Point3<f64>, target: Point3<f64>) -> Result<Self, TrajectoryError> {
        if !(entry.iter().chain(target.iter()).all(|v| v.is_finite())) {
            return Err(TrajectoryError::NonFinite);
        }
        let d = target - entry;
        let length_mm = d.norm();
        if length_mm < 1.0 {
            return Err(TrajectoryError::TooShort(length_mm));
        }
        Ok(Self {
            entry,
            target,
            direction: Unit::new_normalize(d),
            length_mm,
        })
    }

    /// Unit direction from entry to target.
    pub fn direction(&self) -> Unit<Vector3<f64>> {
        self.direction
    }

    pub fn length_mm(&self) -> f64 {
        self.length_mm
    }

    /// The point at `depth_mm` along the channel (0 at the entry, negative before it).
    pub fn point_at(&self, depth_mm: f64) -> Point3<f64> {
        self.entry + self.direction.into_inner() * depth_mm
    }

    /// `img_T_tcp,des` at `depth_mm`: on the line, z along the channel, turned about it by the
    /// orientation [`Self::facing_rotation`] gives (or any rotation the caller chose).
    pub fn desired_tcp(&self, depth_mm: f64, rotation: &UnitQuaternion<f64>) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::from(self.point_at(depth_mm).coords),
            *rotation,
        )
    }

    /// The TCP orientation with z along the channel whose rotation about z turns the marker's
    /// facing direction (`marker_normal_in_tcp`, in the TCP frame) as close as possible toward
    /// `to_camera` (a direction in image coordinates from the tool toward the tracker).
    pub fn facing_rotation(
        &self,
        marker_normal_in_tcp: &Vector3<f64>,
        to_camera: &Vector3<f64>,
    ) -> UnitQuaternion<f64> {
        let z = self.direction;
        // Any orientation with z along the channel, then the best roll about it.
        let base = UnitQuaternion::rotation_between(&Vector3::z(), &z).unwrap_or_else(|| {
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
        });
        let flat = |v: Vector3<f64>| v - z.into_inner() * v.dot(&z);
        let (n, c) = (flat(base * marker_normal_in_tcp), flat(*to_camera));
        if n.norm() < 1e-9 || c.norm() < 1e-9 {
            return base; // the marker faces along the axis, or the camera sits on it: any roll
        }
        let angle = n.cross(&c).dot(&z).atan2(n.dot(&c));
        UnitQuaternion::from_axis_angle(&z, angle) * base
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn the_desired_tcp_walks_down_the_line_with_z_along_it() {
        let c = Channel::new(Point3::new(10.0, 20.0, 0.0), Point3::new(10.0, 50.0, -40.0)).unwrap();
        assert_relative_eq!(c.length_mm(), 50.0, epsilon = 1e-12);
        let r = c.facing_rotation(&Vector3::x(), &Vector3::new(1.0, 0.0, 1.0));
        let p = c.desired_tcp(25.0, &r);
        assert_relative_eq!(
            p.translation.vector,
            Vector3::new(10.0, 35.0, -20.0),
            epsilon = 1e-12
        );
        assert_relative_eq!(
            p.rotation * Vector3::z(),
            Vector3::new(0.0, 0.6, -0.8),
            epsilon = 1e-12
        );
        assert!(Channel::new(Point3::origin(), Point3::new(0.0, 0.0, 0.5)).is_err());
        assert!(Channel::new(Point3::origin(), Point3::new(f64::NAN, 0.0, 9.0)).is_err());
    }

    #[test]
    fn the_marker_is_turned_toward_the_camera() {
        let c = Channel::new(Point3::new(0.0, 0.0, 0.0), Point3::new(0.0, 0.0, -30.0)).unwrap();
        let to_camera = Vector3::new(-1.0, 1.0, 2.0);
        let r = c.facing_rotation(&Vector3::x(), &to_camera);
        let n = r * Vector3::x();
        // Best roll: the marker normal's horizontal part points where the camera's does.
        let flat = Vector3::new(n.x, n.y, 0.0).normalize();
        assert_relative_eq!(
            flat,
            Vector3::new(-1.0, 1.0, 0.0).normalize(),
            epsilon = 1e-9
        );
        assert_relative_eq!(r * Vector3::z(), -Vector3::z(), epsilon = 1e-12);
    }
}
