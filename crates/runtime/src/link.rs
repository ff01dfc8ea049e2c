//! Where the loop's device data comes from and where its commands go: the seam between the
//! control loop and the three ways to run it (issue 5, item 8). [`Direct`] reads the simulated
//! world without any protocol (virtual time); [`crate::lockstep::Loopback`] puts every device
//! behind its real protocol on loopback and steps the simulators in lockstep; the real-time
//! link talks to real devices on the wall clock.

use nalgebra::Vector6;
use otodrill_devices::{RobotCommand, RobotState, Sample, TimeUs, TrackerFrame};
use otodrill_geometry::Transform;
use otodrill_protocols::{dtrack, rsi};
use otodrill_world::seam::SharedWorld;
use otodrill_world::world::World;

/// Drill speed in the lateral experiment (sec. 6.1), r/min.
pub const SPINDLE_RPM: f64 = 10_000.0;

/// What the devices delivered in one cycle.
#[derive(Debug, Clone, PartialEq)]
pub struct Tap {
    pub frame: Option<TrackerFrame>,
    pub robot: Option<Sample<RobotState>>,
    /// Messages the drivers could not decode this cycle.
    pub malformed: u32,
}

/// Faults that live on the wire, for one cycle (issue 5, item 9). A link realises them where
/// the bytes are: the loopback link makes its simulators send damaged datagrams or nothing.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct WireFaults {
    /// The robot controller sends nothing.
    pub robot_silent: bool,
    /// The tracker sends nothing.
    pub tracker_silent: bool,
    /// The robot controller sends a damaged message instead of its state.
    pub robot_garbage: bool,
    /// The tracker sends a frame with a NaN in a pose instead of its frame.
    pub nan_pose: bool,
}

/// The devices of one session, as the loop sees them.
pub trait Link {
    /// The simulated world behind the devices, if there is one (for the truth and faults).
    fn world(&self) -> Option<&SharedWorld>;
    /// Runs the devices to `t` and returns what the drivers delivered since the last call.
    fn exchange(&mut self, t: TimeUs, faults: WireFaults) -> Tap;
    /// Hands the cycle's command to the robot (it acts in the robot's next cycle) and switches
    /// the spindle.
    fn send(&mut self, t: TimeUs, command: &RobotCommand, spindle_on: bool);
    /// Whether the spindle turns at its set speed.
    fn spindle_at_speed(&mut self) -> bool;
}

/// The world without protocols: the first way to run the loop. Wire faults are emulated by
/// handing the codecs damaged bytes (as a driver would count them) and dropping the message.
#[derive(Debug, Clone)]
pub struct Direct {
    world: SharedWorld,
}

impl Direct {
    pub fn new(world: SharedWorld) -> Self {
        Self { world }
    }
}

/// The robot's state as its driver would deliver it this cycle.
pub fn robot_sample(world: &World) -> Sample<RobotState> {
    let r = world.robot();
    let state = RobotState {
        measured_cp: Transform::from_isometry(r.measured_cp()),
        joints_rad: r.encoders(),
        cycle: r.cycles(),
    };
    Sample::valid(state, world.now(), world.now())
}

/// A `<Rob>` cut in the middle, as a robot with a broken sender would send it.
pub const GARBAGE_ROB: &[u8] = b"<Rob Type=\"KUKA\"><RIst X=\"1.0\" Y=\"2";

/// A DTrack frame with NaN in a body's position.
pub const NAN_DTRACK_FRAME: &[u8] = b"fr 10\n6d 1 [0 1.000][nan 0 0 0 0 0][1 0 0 0 1 0 0 0 1]\n";

impl Link for Direct {
    fn world(&self) -> Option<&SharedWorld> {
        Some(&self.world)
    }

    fn exchange(&mut self, t: TimeUs, faults: WireFaults) -> Tap {
        let mut w = self.world.lock();
        w.advance_to(t);
        let mut tap = Tap {
            frame: w.tracker_mut().poll(t),
            robot: Some(robot_sample(&w)),
            malformed: 0,
        };
        if faults.robot_silent || faults.robot_garbage {
            tap.robot = None;
        }
        if faults.robot_garbage {
            tap.malformed += u32::from(rsi::decode_rob(GARBAGE_ROB).is_err());
        }
        if faults.tracker_silent {
            tap.frame = None;
        }
        if faults.nan_pose && tap.frame.take().is_some() {
            tap.malformed += u32::from(dtrack::decode(NAN_DTRACK_FRAME).is_err());
        }
        tap
    }

    fn send(&mut self, _t: TimeUs, command: &RobotCommand, spindle_on: bool) {
        let mut w = self.world.lock();
        w.spindle_mut()
            .set(if spindle_on { SPINDLE_RPM } else { 0.0 });
        if let RobotCommand::Step {
            translation_mm: t,
            rotation_rad: r,
        } = command
        {
            w.robot_mut()
                .correct(&Vector6::new(t.x, t.y, t.z, r.x, r.y, r.z));
        }
    }

    fn spindle_at_speed(&mut self) -> bool {
        self.world.lock().spindle_mut().cutting()
    }
}
