//! The simplest robot truth for a robot simulator on its own: the TCP's Cartesian pose, moved
//! exactly by every correction.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector6};
use otodrill_devices::{RobotState, TimeUs};
use otodrill_drivers::rsi::motion::{apply_increment, increment_between, split6};
use otodrill_geometry::Transform;

use crate::seam::RobotTruth;

/// The simplest robot truth: a Cartesian pose integrator ("a robot simulator may move its
/// Cartesian pose directly until the world's kinematics exist"). Every correction is applied
/// exactly and at once; the joints are fixed numbers for the reports.
#[derive(Debug, Clone)]
pub struct PoseIntegrator {
    pose: Isometry3<f64>,
    start: Isometry3<f64>,
    joints_rad: [f64; 6],
    cycle: u64,
}

impl PoseIntegrator {
    /// Starts at `pose` (BASE to TCP) with these joint angles.
    pub fn new(pose: Isometry3<f64>, joints_rad: [f64; 6]) -> Self {
        Self {
            pose,
            start: pose,
            joints_rad,
            cycle: 0,
        }
    }

    /// A KR 3-like start: the TCP 540 mm in front of the base at 915 mm height, pointing down
    /// (the pose in KUKA's published `<Rob>` sample datagram).
    pub fn kr3_home() -> Self {
        let r = otodrill_geometry::euler::kuka_abc_deg_to_rotation([180.0, 0.0, 180.0]);
        Self::new(
            Isometry3::from_parts(
                Translation3::new(540.4, 0.0, 915.0),
                UnitQuaternion::from_rotation_matrix(&r),
            ),
            [
                0.0,
                -90f64.to_radians(),
                90f64.to_radians(),
                0.0,
                90f64.to_radians(),
                0.0,
            ],
        )
    }

    pub fn pose(&self) -> Isometry3<f64> {
        self.pose
    }

    pub fn start(&self) -> Isometry3<f64> {
        self.start
    }

    /// The total motion since the start, `[t; w]` in the convention of [`increment_between`].
    pub fn offset(&self) -> Vector6<f64> {
        increment_between(&self.start, &self.pose)
    }
}

impl RobotTruth for PoseIntegrator {
    fn state(&mut self, _now: TimeUs) -> RobotState {
        self.cycle += 1;
        RobotState {
            measured_cp: Transform::from_isometry(self.pose),
            joints_rad: self.joints_rad,
            cycle: self.cycle,
        }
    }

    fn correct(&mut self, increment: &Vector6<f64>) {
        if increment.iter().all(|x| x.is_finite()) {
            let (d, w) = split6(increment);
            self.pose = apply_increment(&self.pose, &d, &w);
        }
    }
}
