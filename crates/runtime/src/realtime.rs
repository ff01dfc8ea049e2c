//! The loop against real devices on the wall clock. The robot
//! driver (KUKA RSI server or MELFA MXT client) and the tracker driver (DTrack receiver or NDI
//! host) are polled from one thread; [`Realtime::exchange`] sleeps until the wall clock reaches
//! the cycle's time, answering every robot message the moment it arrives (the controller's
//! handshake does not wait for the loop), then hands the loop what arrived.
//!
//! **Two clocks.** The drivers run on the link's monotonic clock from [`Realtime::new`] (they
//! keep their own timestamps, which must never jump). The loop's time starts at zero when
//! [`Realtime::begin`] is called, after the setup (handshake, static recording): the samples the
//! link delivers are shifted onto the loop's time, so that [`crate::virtual_time::run`], which
//! starts a run at zero, drives the real devices unchanged.
//!
//! **One handshake per cycle.** The supervisor stops on a cycle without a robot state (a
//! missed handshake, persistence 1). The loop's cycle and the controller's are the same length
//! but not in phase, so an exchange that finds no new state at its time waits for it, up to one
//! of the robot's link cycles more; a controller that stays silent longer has missed its
//! handshake, and the loop stops with `robot-link`.
//!
//! **The spindle has no device interface here.** [`Spindle`] only models what the procedure
//! needs: the drill is taken to turn at its set speed a configured spin-up time after the loop
//! asked for it, and never while the loop asks for it off. Nothing is switched and no speed is
//! measured: a site wires `Outputs::spindle_on` (in the recording) to its drill controller, or
//! the operator switches the drill as the procedure asks, and sets the spin-up time to at
//! least the drill's own.
//!
//! **Setup moves.** Before the loop's time starts, [`Realtime::move_by`] moves the robot within
//! the system's step limits and [`Realtime::record_at_rest`] waits for it to come to rest and
//! keeps what the devices report there (`otodrill run` calibrates the robot base so). Nothing
//! supervises these moves but their own checks (a silent robot, a robot that does not come to
//! rest, a tracker that delivers too little) and the controller's limits.

use std::time::{Duration, Instant};

use nalgebra::{Isometry3, Vector3};
use otodrill_algorithms::control::steps_within;
use otodrill_devices::{
    DeviceError, Robot, RobotCommand, RobotState, Sample, TimeUs, Tracker, TrackerFrame,
};
use otodrill_drivers::melfa::MelfaDriver;
use otodrill_drivers::rsi::RsiServer;

use crate::capture::{CaptureError, Hold};
use crate::link::{Link, Tap};

/// The longest the link waits on the robot's socket before it polls the tracker again.
const POLL_SLICE: Duration = Duration::from_millis(1);

/// Link cycles the robot driver is serviced after [`Robot::stop`], so the stop goes out.
const STOP_CYCLES: i64 = 10;

/// A robot driver whose socket the link can wait on, so that each message of the controller
/// is answered as soon as it arrives.
pub trait RealtimeRobot: Robot {
    /// Waits up to `timeout` for a message, without reading it; whether one is there.
    fn wait_readable(&self, timeout: Duration) -> Result<bool, DeviceError>;
}

impl RealtimeRobot for RsiServer {
    fn wait_readable(&self, timeout: Duration) -> Result<bool, DeviceError> {
        RsiServer::wait_readable(self, timeout)
    }
}

impl RealtimeRobot for MelfaDriver {
    fn wait_readable(&self, timeout: Duration) -> Result<bool, DeviceError> {
        MelfaDriver::wait_readable(self, timeout)
    }
}

/// The spindle as the procedure sees it: at speed `spin_up_us` after it was switched on (see
/// the [module documentation](self): nothing is measured).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Spindle {
    pub spin_up_us: i64,
    on_since: Option<TimeUs>,
}

impl Spindle {
    pub fn new(spin_up_us: i64) -> Self {
        Self {
            spin_up_us,
            on_since: None,
        }
    }

    /// The loop asks for the spindle on or off at `t`.
    pub fn set(&mut self, t: TimeUs, on: bool) {
        self.on_since = match (on, self.on_since) {
            (true, Some(since)) => Some(since),
            (true, None) => Some(t),
            (false, _) => None,
        };
    }

    /// Whether it turns at its set speed at `t`.
    pub fn at_speed(&self, t: TimeUs) -> bool {
        self.on_since.is_some_and(|s| t.since(s) >= self.spin_up_us)
    }
}

/// How the real-time link kept its schedule.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct RealtimeStats {
    /// Exchanges that began more than one loop cycle after their time (the machine was busy).
    pub late_cycles: u64,
    /// The largest such delay, µs.
    pub max_late_us: i64,
    /// Exchanges that waited past their time for the robot's message.
    pub waited_for_robot: u64,
    /// Exchanges without a robot state even after that wait (missed handshakes).
    pub missed_handshakes: u64,
    /// Messages the drivers could not decode.
    pub malformed: u64,
}

/// Why the real-time session could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum RealtimeError {
    #[error("the robot sent nothing for {0:.1} s")]
    NoRobot(f64),
    #[error("the robot stopped answering during a setup move")]
    RobotSilent,
    #[error("the robot refused a step: {0}")]
    Refused(DeviceError),
    #[error("the robot did not come to rest within {0:.1} s")]
    NotSettled(f64),
    #[error("the tracker delivered {got} of {want} frames in {secs:.1} s with the robot at rest")]
    FewFrames { got: usize, want: usize, secs: f64 },
}

/// How far the robot may move in one loop cycle, and how long a cycle is (the system file's
/// `robot.max_step_mm`, `max_step_deg` and `cycle_ms`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepLimits {
    pub max_step_mm: f64,
    pub max_step_rad: f64,
    pub cycle: Duration,
}

/// The robot is at rest when this many of its states in a row lie within [`REST_MM`] and
/// [`REST_RAD`] of the first of them.
const REST_STATES: usize = 5;
const REST_MM: f64 = 0.005;
const REST_RAD: f64 = 1e-4;

/// What the devices reported with the robot at rest, from its arrival on: every robot state,
/// and the tracker frames measured after the arrival (older ones may show it still moving:
/// the tracker's latency). Link clock.
#[derive(Debug, Clone, Default)]
pub struct AtRest {
    pub robot: Vec<Sample<RobotState>>,
    pub frames: Vec<TrackerFrame>,
}

/// Whether `states` (at least [`REST_STATES`]) end in [`REST_STATES`] poses close together.
fn at_rest(states: &[Sample<RobotState>]) -> bool {
    let Some(last) = states.len().checked_sub(REST_STATES).map(|k| &states[k..]) else {
        return false;
    };
    let poses: Vec<&Isometry3<f64>> = last
        .iter()
        .filter_map(|s| s.value().map(|v| v.measured_cp.isometry()))
        .collect();
    poses.len() == REST_STATES
        && poses.iter().all(|p| {
            let d = poses[0].inverse() * *p;
            d.translation.vector.norm() <= REST_MM && d.rotation.angle() <= REST_RAD
        })
}

/// Real devices on the wall clock; see the [module documentation](self).
pub struct Realtime {
    robot: Box<dyn RealtimeRobot>,
    tracker: Box<dyn Tracker>,
    clock: Instant,
    /// The link time of the loop's time zero (set by [`Self::begin`]).
    zero_us: i64,
    robot_state: Option<Sample<RobotState>>,
    /// When the robot's newest state arrived (link time).
    robot_heard: TimeUs,
    frame: Option<TrackerFrame>,
    malformed: u32,
    spindle: Spindle,
    last_t: TimeUs,
    stats: RealtimeStats,
    last_error: Option<String>,
}

/// `s` with its times moved `by_us` earlier.
fn shifted<T: Clone>(s: &Sample<T>, by_us: i64) -> Sample<T> {
    let m = TimeUs(s.measured_at().0 - by_us);
    let r = TimeUs(s.received_at().0 - by_us);
    match s.value() {
        Some(v) => Sample::valid(v.clone(), m, r),
        None => Sample::unusable(s.status(), m, r),
    }
}

/// `f` with every time moved `by_us` earlier.
fn shifted_frame(mut f: TrackerFrame, by_us: i64) -> TrackerFrame {
    f.measured_at = TimeUs(f.measured_at.0 - by_us);
    f.received_at = TimeUs(f.received_at.0 - by_us);
    for m in &mut f.markers {
        m.pose = shifted(&m.pose, by_us);
    }
    f
}

impl Realtime {
    /// The link over two connected drivers; its clock starts now. `spindle` models the drill.
    pub fn new(robot: Box<dyn RealtimeRobot>, tracker: Box<dyn Tracker>, spindle: Spindle) -> Self {
        Self {
            robot,
            tracker,
            clock: Instant::now(),
            zero_us: 0,
            robot_state: None,
            robot_heard: TimeUs(0),
            frame: None,
            malformed: 0,
            spindle,
            last_t: TimeUs(0),
            stats: RealtimeStats::default(),
            last_error: None,
        }
    }

    /// The drivers' time now (the link's clock).
    fn link_now(&self) -> TimeUs {
        TimeUs(self.clock.elapsed().as_micros() as i64)
    }

    pub fn stats(&self) -> RealtimeStats {
        self.stats
    }

    /// The last error a driver reported other than a malformed message (a lost link, say).
    pub fn last_error(&self) -> Option<&str> {
        self.last_error.as_deref()
    }

    /// Polls both drivers once, keeping the newest robot state and tracker frame.
    fn poll_devices(&mut self) {
        let now = self.link_now();
        match self.robot.poll(now) {
            Ok(Some(s)) => {
                self.robot_state = Some(s);
                self.robot_heard = now;
            }
            Ok(None) => {}
            Err(e) => self.device_error("robot", now, e),
        }
        match self.tracker.poll(now) {
            Ok(Some(f)) => self.frame = Some(f),
            Ok(None) => {}
            Err(e) => self.device_error("tracker", now, e),
        }
    }

    /// A driver's error: a protocol error counts as malformed (as on loopback), others are
    /// kept for the report (the loop sees the silence itself).
    fn device_error(&mut self, device: &str, now: TimeUs, e: DeviceError) {
        match e {
            DeviceError::Protocol(_) => {
                self.malformed += 1;
                self.stats.malformed += 1;
            }
            other => {
                let at = TimeUs(now.0 - self.zero_us);
                self.last_error = Some(format!("{device} at {at} of the loop's time: {other}"));
            }
        }
    }

    /// Services both devices until the link's clock reaches `until`, or `done` holds.
    fn service_until(&mut self, until: TimeUs, done: impl Fn(&Self) -> bool) {
        loop {
            self.poll_devices();
            let now = self.link_now();
            if now >= until || done(self) {
                return;
            }
            let slice = Duration::from_micros(until.since(now) as u64).min(POLL_SLICE);
            if self.robot.wait_readable(slice).is_err() {
                std::thread::sleep(slice);
            }
        }
    }

    /// Waits up to `timeout` for the robot's first state (the robot holds: no command is
    /// queued, so every answer is the protocol's hold).
    pub fn handshake(&mut self, timeout: Duration) -> Result<(), RealtimeError> {
        let until = TimeUs(self.link_now().0 + timeout.as_micros() as i64);
        self.service_until(until, |s| s.robot_state.is_some());
        match self.robot_state {
            Some(_) => Ok(()),
            None => Err(RealtimeError::NoRobot(timeout.as_secs_f64())),
        }
    }

    /// Records every tracker frame for `duration` while the robot holds still (the loop has
    /// not run: every answer to the controller is a hold). For the fusion's noise.
    pub fn record_static(&mut self, duration: Duration) -> Vec<TrackerFrame> {
        let until = TimeUs(self.link_now().0 + duration.as_micros() as i64);
        let mut frames = Vec::new();
        while self.link_now() < until {
            let next = TimeUs(self.link_now().0 + 5_000);
            self.service_until(next.min(until), |s| s.frame.is_some());
            frames.extend(self.frame.take());
        }
        self.malformed = 0;
        frames
    }

    /// Moves the robot by `translation_mm` and the rotation vector `rotation_rad` (BASE, about
    /// the TCP) in equal steps within `limits`, one a cycle, each answering a message of the
    /// controller that followed the previous step (so that none is overwritten unsent). Before
    /// the loop runs (setup moves such as the base's calibration).
    pub fn move_by(
        &mut self,
        translation_mm: &Vector3<f64>,
        rotation_rad: &Vector3<f64>,
        limits: &StepLimits,
    ) -> Result<(), RealtimeError> {
        let n = steps_within(
            translation_mm,
            rotation_rad,
            limits.max_step_mm,
            limits.max_step_rad,
        );
        let step = RobotCommand::Step {
            translation_mm: translation_mm / f64::from(n),
            rotation_rad: rotation_rad / f64::from(n),
        };
        let cycle_us = limits.cycle.as_micros() as i64;
        let mut due = self.link_now();
        for _ in 0..n {
            due = TimeUs(due.0 + cycle_us);
            self.service_until(due, |_| false);
            let grace = TimeUs(self.link_now().0 + self.robot.cycle_us().max(cycle_us));
            self.service_until(grace, |s| s.robot_state.is_some());
            if self.robot_state.take().is_none() {
                return Err(RealtimeError::RobotSilent);
            }
            let now = self.link_now();
            self.robot
                .servo(now, step)
                .map_err(RealtimeError::Refused)?;
        }
        Ok(())
    }

    /// Waits up to `timeout` for the robot to come to rest (its reported pose unchanged for a
    /// few of its cycles), then collects its states and the tracker frames measured after its
    /// arrival until `frames` of them are in (again up to `timeout`).
    pub fn record_at_rest(
        &mut self,
        frames: usize,
        timeout: Duration,
    ) -> Result<AtRest, RealtimeError> {
        let mut rest = AtRest::default();
        let until = TimeUs(self.link_now().0 + timeout.as_micros() as i64);
        while !at_rest(&rest.robot) {
            if !self.next_robot_state(until, &mut rest.robot)? {
                return Err(RealtimeError::NotSettled(timeout.as_secs_f64()));
            }
        }
        let arrived = rest.robot[rest.robot.len() - REST_STATES].measured_at();
        rest.robot.drain(..rest.robot.len() - REST_STATES);
        let until = TimeUs(self.link_now().0 + timeout.as_micros() as i64);
        while rest.frames.len() < frames {
            if !self.next_robot_state(until, &mut rest.robot)? {
                return Err(RealtimeError::FewFrames {
                    got: rest.frames.len(),
                    want: frames,
                    secs: timeout.as_secs_f64(),
                });
            }
            let fresh = self.frame.take().filter(|f| f.measured_at > arrived);
            rest.frames.extend(fresh);
        }
        Ok(rest)
    }

    /// Services the devices until the robot's next state, appended to `states` (`true`), or
    /// until `until` (`false`); the robot must answer within a few of its cycles.
    fn next_robot_state(
        &mut self,
        until: TimeUs,
        states: &mut Vec<Sample<RobotState>>,
    ) -> Result<bool, RealtimeError> {
        let silent = TimeUs(self.link_now().0 + 3 * self.robot.cycle_us());
        self.service_until(until.min(silent), |s| s.robot_state.is_some());
        match self.robot_state.take() {
            Some(s) => {
                states.push(s);
                Ok(true)
            }
            None if self.link_now() >= until => Ok(false),
            None => Err(RealtimeError::RobotSilent),
        }
    }

    /// The loop's time zero is now: the next [`Link::exchange`] of the loop's first cycle
    /// waits one cycle from here.
    pub fn begin(&mut self) {
        self.zero_us = self.link_now().0;
        self.robot_state = None;
        self.frame = None;
        self.malformed = 0;
    }

    /// The loop's time now (negative before [`Self::begin`]).
    pub fn now(&self) -> TimeUs {
        TimeUs(self.link_now().0 - self.zero_us)
    }

    /// Stops the robot (RSI `<Stop>1</Stop>`, MXT `END`) and keeps answering the controller
    /// for a few of its cycles so that the stop goes out.
    pub fn finish(&mut self) {
        let now = self.link_now();
        if let Err(e) = self.robot.stop(now) {
            self.device_error("robot", now, e);
        }
        let until = TimeUs(now.0 + STOP_CYCLES * self.robot.cycle_us());
        self.service_until(until, |_| false);
    }
}

/// How long one [`Hold::hold`] holds the robot before it returns the frames.
const HOLD_SLICE: Duration = Duration::from_millis(100);

/// The guided set-up steps ([`crate::capture`]) watch the tracker while the robot holds; a
/// robot silent for three of its cycles ends them.
impl Hold for Realtime {
    fn hold(&mut self) -> Result<(TimeUs, Vec<TrackerFrame>), CaptureError> {
        let frames = self.record_static(HOLD_SLICE);
        let silent_us = self.link_now().since(self.robot_heard);
        if silent_us > 3 * self.robot.cycle_us() {
            return Err(CaptureError::Link(format!(
                "the robot has sent nothing for {} ms",
                silent_us / 1000
            )));
        }
        Ok((self.now(), frames))
    }
}

impl Link for Realtime {
    /// The loop's time starts at zero at [`Realtime::begin`].
    fn loop_start(&self) -> TimeUs {
        TimeUs(0)
    }

    fn exchange(&mut self, t: TimeUs) -> Tap {
        let due = TimeUs(t.0 + self.zero_us);
        let late = self.link_now().since(due);
        if late > self.robot.cycle_us() {
            self.stats.late_cycles += 1;
            self.stats.max_late_us = self.stats.max_late_us.max(late);
        }
        self.service_until(due, |_| false);
        if self.robot_state.is_none() {
            self.stats.waited_for_robot += 1;
            let grace = TimeUs(self.link_now().0 + self.robot.cycle_us());
            self.service_until(grace, |s| s.robot_state.is_some());
        }
        if self.robot_state.is_none() {
            self.stats.missed_handshakes += 1;
        }
        self.last_t = t;
        Tap {
            frame: self.frame.take().map(|f| shifted_frame(f, self.zero_us)),
            robot: self.robot_state.take().map(|s| shifted(&s, self.zero_us)),
            malformed: std::mem::take(&mut self.malformed),
        }
    }

    fn send(&mut self, t: TimeUs, command: &RobotCommand, spindle_on: bool) {
        self.spindle.set(t, spindle_on);
        // A refused command (the link stopped or lost) leaves the robot holding; the loop sees
        // the silent link next cycle.
        let now = self.link_now();
        if let Err(e) = self.robot.servo(now, *command) {
            self.device_error("robot", now, e);
        }
    }

    fn spindle_at_speed(&mut self) -> bool {
        self.spindle.at_speed(self.last_t)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use otodrill_devices::Status;

    #[test]
    fn the_spindle_is_at_speed_only_after_its_spin_up() {
        let mut s = Spindle::new(200_000);
        assert!(!s.at_speed(TimeUs(0)));
        s.set(TimeUs(1_000_000), true);
        s.set(TimeUs(1_100_000), true);
        assert!(!s.at_speed(TimeUs(1_199_999)));
        assert!(s.at_speed(TimeUs(1_200_000)));
        s.set(TimeUs(1_300_000), false);
        assert!(!s.at_speed(TimeUs(1_300_000)), "off at once");
    }

    #[test]
    fn the_robot_is_at_rest_after_five_states_in_one_place() {
        let state = |x_mm: f64| {
            let pose = Isometry3::translation(x_mm, 0.0, 0.0);
            let s = RobotState {
                measured_cp: otodrill_geometry::Transform::from_isometry(pose),
                joints_rad: [0.0; 6],
                cycle: 0,
            };
            Sample::valid(s, TimeUs(0), TimeUs(0))
        };
        let moving: Vec<_> = (0..8).map(|k| state(k as f64 * 0.01)).collect();
        assert!(!at_rest(&moving));
        let mut arrived = moving.clone();
        arrived.extend((0..4).map(|_| state(0.2001)));
        assert!(!at_rest(&arrived), "four states are not enough");
        arrived.push(state(0.2002));
        assert!(at_rest(&arrived));
    }

    #[test]
    fn shifting_keeps_the_value_and_the_status() {
        let v = Sample::valid(3.0, TimeUs(5_000), TimeUs(6_000));
        let s = shifted(&v, 1_000);
        assert_eq!(s, Sample::valid(3.0, TimeUs(4_000), TimeUs(5_000)));
        let m: Sample<f64> = Sample::unusable(Status::OutOfVolume, TimeUs(5), TimeUs(6));
        assert_eq!(shifted(&m, 10).status(), Status::OutOfVolume);
        assert_eq!(shifted(&m, 10).measured_at(), TimeUs(-5));
    }
}
