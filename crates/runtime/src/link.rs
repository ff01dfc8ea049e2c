//! Where the loop's device data comes from and where its commands go. The loop sees its devices
//! through [`Link`]: the real-time link talks to real devices on the wall clock; the simulation
//! crate's links put simulated devices behind the same trait (the world read directly, or every
//! device behind its real protocol on loopback, stepped in lockstep). Nothing here knows which.

use otodrill_devices::{RobotCommand, RobotState, Sample, TimeUs, TrackerFrame};

use crate::cycle::Outputs;

/// What the devices delivered in one cycle.
#[derive(Debug, Clone, PartialEq)]
pub struct Tap {
    pub frame: Option<TrackerFrame>,
    pub robot: Option<Sample<RobotState>>,
    /// Messages the drivers could not decode this cycle.
    pub malformed: u32,
}

/// The devices of one session, as the loop sees them.
pub trait Link {
    /// The devices' time now, on the loop's clock: a run's first cycle comes one cycle later.
    fn now(&self) -> TimeUs;
    /// Runs the devices to `t` and returns what the drivers delivered since the last call.
    fn exchange(&mut self, t: TimeUs) -> Tap;
    /// Hands the cycle's command to the robot (it acts in the robot's next cycle) and switches
    /// the spindle.
    fn send(&mut self, t: TimeUs, command: &RobotCommand, spindle_on: bool);
    /// Whether the spindle turns at its set speed.
    fn spindle_at_speed(&mut self) -> bool;
}

/// What attaches to the loop from outside without being one of its devices: a simulation that
/// injects faults before a cycle and keeps the truth after it, or a display. It sees the cycle's
/// time and outputs and cannot change them.
pub trait Observer {
    /// Before the cycle at `t` runs the devices.
    fn before_cycle(&mut self, _t: TimeUs) {}
    /// After the cycle's command went to the robot.
    fn after_cycle(&mut self, _t: TimeUs, _out: &Outputs) {}
}

/// No observer.
impl Observer for () {}
