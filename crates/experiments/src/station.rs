//! The devices as the procedures before drilling use them, so that every device stays behind
//! its real protocol (issue 6, item 3): tracker frames and the robot's state come through the
//! link (the workstation's drivers on loopback in the demo), robot motion goes out through it,
//! one robot cycle at a time, and what the operator's hands do (pointer, detent, calibration
//! bits) acts on the world behind it.

use std::sync::MutexGuard;

use nalgebra::Vector6;
use otodrill_algorithms::control::steps_within;
use otodrill_devices::{RobotCommand, RobotState, TimeUs, TrackerFrame};
use otodrill_geometry::Transform;
use otodrill_geometry::frames::{Base, Ee};
use otodrill_runtime::capture::{CaptureError, Hold};
use otodrill_sim::link::SimLink;
use otodrill_world::seam::SharedWorld;
use otodrill_world::world::World;

/// How long the robot is left to settle after a move, µs (its servo lag and the tracker's
/// latency).
const SETTLE_US: i64 = 300_000;

/// A link driven cycle by cycle, and the world behind it.
pub struct Station<'a> {
    link: &'a mut dyn SimLink,
    world: SharedWorld,
    cycle_us: i64,
    now: TimeUs,
    robot: Option<RobotState>,
}

/// How long one [`Hold::hold`] holds the robot, µs.
const HOLD_US: i64 = 100_000;

/// The guided set-up steps (`otodrill_runtime::capture`) in virtual time.
impl Hold for Station<'_> {
    fn hold(&mut self) -> Result<(TimeUs, Vec<TrackerFrame>), CaptureError> {
        let frames = self.record(HOLD_US);
        Ok((self.now, frames))
    }
}

impl<'a> Station<'a> {
    /// A station on `link`; the procedures' hands act on the world behind it.
    pub fn new(link: &'a mut dyn SimLink, cycle_us: i64) -> Self {
        let world = link.world().clone();
        let now = world.lock().now();
        Self {
            link,
            world,
            cycle_us,
            now,
            robot: None,
        }
    }

    /// The world, for what the operator does by hand and for the truth.
    pub fn world(&self) -> MutexGuard<'_, World> {
        self.world.lock()
    }

    /// One robot cycle: the devices exchange, then `command` goes to the robot.
    fn cycle(&mut self, command: &RobotCommand) -> Option<TrackerFrame> {
        self.now = TimeUs(self.now.0 + self.cycle_us);
        let tap = self.link.exchange(self.now);
        if let Some(s) = tap.robot.as_ref().and_then(|s| s.value()) {
            self.robot = Some(s.clone());
        }
        self.link.send(self.now, command, false);
        tap.frame
    }

    /// Holds the robot for `ms` and returns the newest frame measured after the call began (a
    /// frame from before is stale for what just changed).
    pub fn wait_frame(&mut self, ms: i64) -> Option<TrackerFrame> {
        let start = self.now;
        let end = start.0 + ms * 1000;
        let mut newest = None;
        while self.now.0 < end {
            if let Some(f) = self
                .cycle(&RobotCommand::Hold)
                .filter(|f| f.measured_at > start)
            {
                newest = Some(f);
            }
        }
        newest
    }

    /// Every frame delivered while the robot holds for `us`.
    pub fn record(&mut self, us: i64) -> Vec<TrackerFrame> {
        let end = self.now.0 + us;
        let mut frames = Vec::new();
        while self.now.0 < end {
            frames.extend(self.cycle(&RobotCommand::Hold));
        }
        frames
    }

    /// Moves the robot open loop by `increment` (BASE, about the TCP) in steps within
    /// `step_mm` and `step_rad`, one per cycle, then lets it settle.
    pub fn move_by(&mut self, increment: &Vector6<f64>, step_mm: f64, step_rad: f64) {
        let (d, w) = (
            increment.fixed_rows::<3>(0).into_owned(),
            increment.fixed_rows::<3>(3).into_owned(),
        );
        let n = steps_within(&d, &w, step_mm, step_rad);
        let command = RobotCommand::Step {
            translation_mm: d / f64::from(n),
            rotation_rad: w / f64::from(n),
        };
        for _ in 0..n {
            self.cycle(&command);
        }
        self.record(SETTLE_US);
    }

    /// The robot's pose as its driver last reported it (`base_T_ee`, the controller's TOOL).
    pub fn robot_pose(&self) -> Option<Transform<Base, Ee>> {
        self.robot.as_ref().map(|s| s.measured_cp)
    }
}
