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
//! **Setup.** Before the loop's time starts, the session's set-up steps drive this link cycle by
//! cycle like the loop does (the session crate's station): every exchange waits for its
//! cycle's time and for the controller's message, so the set-up's moves answer the controller
//! as the loop's do.

use std::time::{Duration, Instant};

use otodrill_devices::{
    DeviceError, Robot, RobotCommand, RobotState, Sample, TimeUs, Tracker, TrackerFrame,
};
use otodrill_drivers::melfa::MelfaDriver;
use otodrill_drivers::rsi::RsiServer;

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

    /// The loop's time zero is now: the next [`Link::exchange`] of the loop's first cycle
    /// waits one cycle from here.
    pub fn begin(&mut self) {
        self.zero_us = self.link_now().0;
        self.stats = RealtimeStats::default();
        self.robot_state = None;
        self.frame = None;
        self.malformed = 0;
    }

    /// The loop's time now (the link's clock before [`Self::begin`]).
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

impl Link for Realtime {
    /// The loop's time starts at zero at [`Realtime::begin`].
    fn now(&self) -> TimeUs {
        Realtime::now(self)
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
    fn shifting_keeps_the_value_and_the_status() {
        let v = Sample::valid(3.0, TimeUs(5_000), TimeUs(6_000));
        let s = shifted(&v, 1_000);
        assert_eq!(s, Sample::valid(3.0, TimeUs(4_000), TimeUs(5_000)));
        let m: Sample<f64> = Sample::unusable(Status::OutOfVolume, TimeUs(5), TimeUs(6));
        assert_eq!(shifted(&m, 10).status(), Status::OutOfVolume);
        assert_eq!(shifted(&m, 10).measured_at(), TimeUs(-5));
    }
}
