//! The loop against real devices on the wall clock, each device on its own thread.
//!
//! **Threads.** The robot driver (KUKA RSI server or MELFA MXT client) is served by the robot's
//! thread: it waits on the driver's socket and answers each controller message the moment it
//! arrives, with the newest command the loop handed over (the protocol's hold when none), so
//! the controller's handshake never waits for the loop, the tracker or telemetry. The tracker
//! driver (DTrack receiver or NDI host) is polled on the tracker's thread. The loop's thread
//! ([`Realtime::exchange`]) sleeps until the cycle's time and takes what arrived: the newest
//! robot state and tracker frame, moved out of their slots (nothing is copied or allocated on
//! the loop's side). The slots are mutexes held only to move a value in or out.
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

use std::sync::{Arc, Condvar, Mutex, MutexGuard, PoisonError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use otodrill_devices::{
    DeviceError, Robot, RobotCommand, RobotState, Sample, TimeUs, Tracker, TrackerFrame,
};
use otodrill_drivers::melfa::MelfaDriver;
use otodrill_drivers::rsi::{Limited, RsiServer};

use crate::link::{Link, Tap};

/// The longest the robot's thread waits on its socket before it looks at the loop's requests.
const POLL_SLICE: Duration = Duration::from_millis(1);

/// How often the tracker's thread polls its driver.
const TRACKER_POLL: Duration = Duration::from_millis(1);

/// Link cycles the robot driver is serviced after [`Robot::stop`], so the stop goes out.
const STOP_CYCLES: i64 = 10;

/// A robot driver whose socket the link can wait on, so that each message of the controller
/// is answered as soon as it arrives. It moves to the robot's thread.
pub trait RealtimeRobot: Robot + Send {
    /// Waits up to `timeout` for a message, without reading it; whether one is there.
    fn wait_readable(&self, timeout: Duration) -> Result<bool, DeviceError>;
}

/// A tracker driver the link can poll from the tracker's thread.
pub type RealtimeTracker = Box<dyn Tracker + Send>;

impl RealtimeRobot for RsiServer {
    fn wait_readable(&self, timeout: Duration) -> Result<bool, DeviceError> {
        RsiServer::wait_readable(self, timeout)
    }
}

/// The step limits around a driver (the device factory puts every robot behind them).
impl<R: RealtimeRobot> RealtimeRobot for Limited<R> {
    fn wait_readable(&self, timeout: Duration) -> Result<bool, DeviceError> {
        self.inner().wait_readable(timeout)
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

/// A device's error other than a malformed message, kept for the report: which device, when
/// (link time) and what. Formatted only when asked for.
type DeviceFault = (&'static str, TimeUs, DeviceError);

/// What went wrong on a device's thread.
#[derive(Default)]
struct Faults {
    /// Messages the driver could not decode since the loop's last exchange.
    malformed: u32,
    /// The newest other error.
    error: Option<DeviceFault>,
}

impl Faults {
    /// Counts a malformed message or keeps another error.
    fn note(&mut self, device: &'static str, at: TimeUs, e: DeviceError) {
        match e {
            DeviceError::Protocol(_) => self.malformed += 1,
            other => self.error = Some((device, at, other)),
        }
    }
}

/// The robot's slot: what its thread received and what the loop asked of it.
#[derive(Default)]
struct RobotSlot {
    /// The newest state not yet taken by the loop (link time).
    state: Option<Sample<RobotState>>,
    /// The newest command not yet handed to the driver.
    command: Option<RobotCommand>,
    /// The loop asked the robot to stop.
    stop: bool,
    /// The link is being dropped: the thread ends.
    quit: bool,
    faults: Faults,
}

/// The tracker's slot.
#[derive(Default)]
struct TrackerSlot {
    frame: Option<TrackerFrame>,
    quit: bool,
    faults: Faults,
}

/// What one device's thread and the loop share.
struct Shared<T> {
    slot: Mutex<T>,
    /// Signalled when a new value arrives.
    arrived: Condvar,
}

impl<T: Default> Shared<T> {
    fn new() -> Arc<Self> {
        Arc::new(Self {
            slot: Mutex::new(T::default()),
            arrived: Condvar::new(),
        })
    }

    /// The slot; a thread that panicked holding it leaves its last values, still usable.
    fn lock(&self) -> MutexGuard<'_, T> {
        self.slot.lock().unwrap_or_else(PoisonError::into_inner)
    }
}

fn link_time(clock: Instant) -> TimeUs {
    TimeUs(clock.elapsed().as_micros() as i64)
}

/// The robot's thread: waits for each controller message and answers it with the loop's newest
/// command (or the stop), until told to quit.
fn serve_robot(mut robot: Box<dyn RealtimeRobot>, shared: Arc<Shared<RobotSlot>>, clock: Instant) {
    let mut stopped = false;
    loop {
        let waited = robot.wait_readable(POLL_SLICE);
        let now = link_time(clock);
        let (command, stop) = {
            let mut s = shared.lock();
            if s.quit {
                return;
            }
            (s.command.take(), s.stop)
        };
        let handed = if stop && !stopped {
            stopped = true;
            robot.stop(now)
        } else {
            match command {
                Some(c) if !stopped => robot.servo(now, c),
                _ => Ok(()),
            }
        };
        let polled = robot.poll(now);
        let mut s = shared.lock();
        if let Err(e) = handed {
            s.faults.note("robot", now, e);
        }
        match polled {
            Ok(Some(state)) => {
                s.state = Some(state);
                shared.arrived.notify_all();
            }
            Ok(None) => {}
            Err(e) => s.faults.note("robot", now, e),
        }
        drop(s);
        if waited.is_err() {
            std::thread::sleep(POLL_SLICE);
        }
    }
}

/// The tracker's thread: polls the driver and keeps its newest frame, until told to quit.
fn serve_tracker(mut tracker: RealtimeTracker, shared: Arc<Shared<TrackerSlot>>, clock: Instant) {
    loop {
        let now = link_time(clock);
        let polled = tracker.poll(now);
        let replaced = {
            let mut s = shared.lock();
            if s.quit {
                return;
            }
            match polled {
                Ok(Some(f)) => s.frame.replace(f),
                Ok(None) => None,
                Err(e) => {
                    s.faults.note("tracker", now, e);
                    None
                }
            }
        };
        // A frame the loop never took is freed here, not under the lock.
        drop(replaced);
        std::thread::sleep(TRACKER_POLL);
    }
}

/// Real devices on the wall clock; see the [module documentation](self).
pub struct Realtime {
    robot: Arc<Shared<RobotSlot>>,
    tracker: Arc<Shared<TrackerSlot>>,
    threads: Vec<JoinHandle<()>>,
    robot_cycle_us: i64,
    clock: Instant,
    /// The link time of the loop's time zero (set by [`Self::begin`]).
    zero_us: i64,
    spindle: Spindle,
    last_t: TimeUs,
    stats: RealtimeStats,
}

/// `f` with every time moved `by_us` earlier.
fn shifted_frame(mut f: TrackerFrame, by_us: i64) -> TrackerFrame {
    f.measured_at = TimeUs(f.measured_at.0 - by_us);
    f.received_at = TimeUs(f.received_at.0 - by_us);
    for m in &mut f.markers {
        m.pose = m.pose.shifted(by_us);
    }
    f
}

impl Realtime {
    /// The link over two connected drivers, each moved to its own thread; its clock starts now.
    /// `spindle` models the drill.
    pub fn new(robot: Box<dyn RealtimeRobot>, tracker: RealtimeTracker, spindle: Spindle) -> Self {
        let clock = Instant::now();
        let robot_cycle_us = robot.cycle_us();
        let (robot_slot, tracker_slot) = (Shared::new(), Shared::new());
        let threads = vec![
            spawn("otodrill-robot", {
                let s = robot_slot.clone();
                move || serve_robot(robot, s, clock)
            }),
            spawn("otodrill-tracker", {
                let s = tracker_slot.clone();
                move || serve_tracker(tracker, s, clock)
            }),
        ];
        Self {
            robot: robot_slot,
            tracker: tracker_slot,
            threads,
            robot_cycle_us,
            clock,
            zero_us: 0,
            spindle,
            last_t: TimeUs(0),
            stats: RealtimeStats::default(),
        }
    }

    /// The drivers' time now (the link's clock).
    fn link_now(&self) -> TimeUs {
        link_time(self.clock)
    }

    pub fn stats(&self) -> RealtimeStats {
        self.stats
    }

    /// The last error a driver reported other than a malformed message (a lost link, say), on
    /// the loop's time.
    pub fn last_error(&self) -> Option<String> {
        let robot = self.robot.lock().faults.error.clone();
        let tracker = self.tracker.lock().faults.error.clone();
        let (device, at, e) = match (robot, tracker) {
            (Some(r), Some(t)) => Some(if t.1 > r.1 { t } else { r }),
            (r, t) => r.or(t),
        }?;
        let at = TimeUs(at.0 - self.zero_us);
        Some(format!("{device} at {at} of the loop's time: {e}"))
    }

    /// Waits up to `timeout` for the robot's first state (the robot holds: no command is
    /// queued, so every answer is the protocol's hold).
    pub fn handshake(&mut self, timeout: Duration) -> Result<(), RealtimeError> {
        let slot = self.robot.lock();
        let (slot, _) = self
            .robot
            .arrived
            .wait_timeout_while(slot, timeout, |s| s.state.is_none())
            .unwrap_or_else(PoisonError::into_inner);
        match slot.state {
            Some(_) => Ok(()),
            None => Err(RealtimeError::NoRobot(timeout.as_secs_f64())),
        }
    }

    /// The loop's time zero is now: the next [`Link::exchange`] of the loop's first cycle
    /// waits one cycle from here.
    pub fn begin(&mut self) {
        self.zero_us = self.link_now().0;
        self.stats = RealtimeStats::default();
        {
            let mut r = self.robot.lock();
            r.state = None;
            r.faults.malformed = 0;
        }
        let old = {
            let mut t = self.tracker.lock();
            t.faults.malformed = 0;
            t.frame.take()
        };
        drop(old);
    }

    /// The loop's time now (the link's clock before [`Self::begin`]).
    pub fn now(&self) -> TimeUs {
        TimeUs(self.link_now().0 - self.zero_us)
    }

    /// Stops the robot (RSI `<Stop>1</Stop>`, MXT `END`): its thread sends the stop with the next
    /// answer and keeps answering the controller for a few of its cycles so that it goes out.
    pub fn finish(&mut self) {
        self.robot.lock().stop = true;
        std::thread::sleep(Duration::from_micros(
            (STOP_CYCLES * self.robot_cycle_us).max(0) as u64,
        ));
        self.quit();
    }

    /// Ends both devices' threads.
    fn quit(&mut self) {
        self.robot.lock().quit = true;
        self.tracker.lock().quit = true;
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }

    /// Sleeps until the link's clock reaches `due`.
    fn sleep_until(&self, due: TimeUs) {
        let left = due.since(self.link_now());
        if left > 0 {
            std::thread::sleep(Duration::from_micros(left as u64));
        }
    }

    /// The robot's newest state, waiting up to one of its cycles for one when none has come;
    /// and the malformed messages since the last exchange.
    fn take_robot(&mut self) -> (Option<Sample<RobotState>>, u32) {
        let mut slot = self.robot.lock();
        if slot.state.is_none() {
            self.stats.waited_for_robot += 1;
            let grace = Duration::from_micros(self.robot_cycle_us.max(0) as u64);
            slot = self
                .robot
                .arrived
                .wait_timeout_while(slot, grace, |s| s.state.is_none())
                .unwrap_or_else(PoisonError::into_inner)
                .0;
        }
        (
            slot.state.take(),
            std::mem::take(&mut slot.faults.malformed),
        )
    }
}

fn spawn(name: &str, f: impl FnOnce() + Send + 'static) -> JoinHandle<()> {
    std::thread::Builder::new()
        .name(name.into())
        .spawn(f)
        .expect("the operating system refused a device thread")
}

/// A link dropped without [`Realtime::finish`] (an error ended the session early) still tells
/// the robot to stop before its threads end.
impl Drop for Realtime {
    fn drop(&mut self) {
        if self.threads.is_empty() {
            return;
        }
        self.finish();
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
        if late > self.robot_cycle_us {
            self.stats.late_cycles += 1;
            self.stats.max_late_us = self.stats.max_late_us.max(late);
        }
        self.sleep_until(due);
        let (robot, robot_malformed) = self.take_robot();
        if robot.is_none() {
            self.stats.missed_handshakes += 1;
        }
        let (frame, tracker_malformed) = {
            let mut s = self.tracker.lock();
            (s.frame.take(), std::mem::take(&mut s.faults.malformed))
        };
        let malformed = robot_malformed + tracker_malformed;
        self.stats.malformed += u64::from(malformed);
        self.last_t = t;
        Tap {
            frame: frame.map(|f| shifted_frame(f, self.zero_us)),
            robot: robot.map(|s| s.shifted(self.zero_us)),
            malformed,
        }
    }

    fn send(&mut self, t: TimeUs, command: &RobotCommand, spindle_on: bool) {
        self.spindle.set(t, spindle_on);
        // The robot's thread hands it to the driver before it answers the controller next; a
        // refused command (the link stopped or lost) leaves the robot holding, and the loop sees
        // the silent link next cycle.
        self.robot.lock().command = Some(*command);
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
        assert_eq!(
            v.shifted(1_000),
            Sample::valid(3.0, TimeUs(4_000), TimeUs(5_000))
        );
        let m: Sample<f64> = Sample::unusable(Status::OutOfVolume, TimeUs(5), TimeUs(6));
        assert_eq!(m.shifted(10).status(), Status::OutOfVolume);
        assert_eq!(m.shifted(10).measured_at(), TimeUs(-5));
    }
}
