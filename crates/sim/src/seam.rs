//! The seam between device simulators and whatever knows the truth.
//!
//! A robot simulator asks its [`RobotTruth`] for the controller's state and hands it the
//! corrections it received; a tracker simulator asks its [`TrackerTruth`] for frames. Small
//! scripted models ([`crate::script`], [`crate::pose::PoseIntegrator`]) implement them for a
//! simulator on its own; the simulated world ([`SharedWorld`]) implements them too, so that the
//! tracker sees the robot that the robot simulator moves. Each simulator advances the world to
//! its own time; time only moves forward, so in lockstep (one thread stepping both) and in real
//! time (each on its own thread) the world stays one world. Every device message still passes
//! through its codec as bytes.

use nalgebra::Vector6;
use otodrill_devices::{RobotState, TimeUs, TrackerFrame};
use otodrill_geometry::Transform;
pub use otodrill_world::seam::SharedWorld;

/// The robot side's truth: the controller's reported state and the effect of corrections.
pub trait RobotTruth {
    /// Advances to `now` (virtual or real time) and returns what the controller reports.
    fn state(&mut self, now: TimeUs) -> RobotState;
    /// Applies a differential correction of the TCP, [mm; rotation vector rad] in BASE, for
    /// the controller's next cycle.
    fn correct(&mut self, increment: &Vector6<f64>);
}

/// The tracker side's truth: the frames a tracker would deliver.
pub trait TrackerTruth {
    /// Advances to `now` and returns the newest frame delivered by then, if a new one exists.
    fn frame(&mut self, now: TimeUs) -> Option<TrackerFrame>;
}

impl RobotTruth for SharedWorld {
    fn state(&mut self, now: TimeUs) -> RobotState {
        let w = self.advanced(now);
        let r = w.robot();
        RobotState {
            measured_cp: Transform::from_isometry(r.measured_cp()),
            joints_rad: r.encoders(),
            cycle: r.cycles(),
        }
    }

    fn correct(&mut self, increment: &Vector6<f64>) {
        self.lock().robot_mut().correct(increment);
    }
}

impl TrackerTruth for SharedWorld {
    fn frame(&mut self, now: TimeUs) -> Option<TrackerFrame> {
        self.advanced(now).tracker_mut().poll(now)
    }
}
