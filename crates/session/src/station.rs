//! The devices as the set-up steps drive them: a [`Link`] stepped cycle by cycle, the robot
//! holding unless a step moves it. The same link the loop drills over, so real devices on the
//! wall clock and simulated ones in virtual time go through the same steps.
//!
//! Every cycle the link runs the devices to the cycle's time and the robot gets one command.
//! A robot silent for [`SILENT_CYCLES`] cycles ends the step that was waiting on it.

use nalgebra::{Isometry3, Vector3};
use otodrill_algorithms::control::steps_within;
use otodrill_devices::{MarkerId, RobotCommand, RobotState, Sample, TimeUs, TrackerFrame};
use otodrill_formats::system::SystemConfig;
use otodrill_geometry::Transform;
use otodrill_geometry::frames::{Base, Cam, Ee};
use otodrill_runtime::link::Link;

/// Cycles without a robot state after which the robot's link counts as lost.
pub const SILENT_CYCLES: u32 = 3;

/// The robot is at rest when this many of its states in a row lie within [`REST_MM`] and
/// [`REST_RAD`] of the first of them.
pub const REST_STATES: usize = 5;
pub const REST_MM: f64 = 0.005;
pub const REST_RAD: f64 = 1e-4;

/// Why the devices could not do what a step asked.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StationError {
    #[error("the robot has sent nothing for {0} of its cycles")]
    RobotSilent(u32),
    #[error("the robot did not come to rest within {0:.1} s")]
    NotSettled(f64),
    #[error("the tracker delivered {got} of {want} frames in {secs:.1} s with the robot at rest")]
    FewFrames { got: usize, want: usize, secs: f64 },
    #[error("{0} went out of the tracker's view during a move: the robot holds")]
    MarkerHidden(String),
    #[error("the tracker sent nothing for {0:.0} ms during a move: the robot holds")]
    TrackerSilent(f64),
}

/// How far the robot may move in one cycle (the system file's `robot.max_step_mm` and
/// `max_step_deg`): setup moves stay within the limits the supervisor enforces while drilling.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepLimits {
    pub max_step_mm: f64,
    pub max_step_rad: f64,
}

impl StepLimits {
    pub fn of(cfg: &SystemConfig) -> Self {
        Self {
            max_step_mm: cfg.robot.max_step_mm,
            max_step_rad: cfg.robot.max_step_deg.to_radians(),
        }
    }
}

/// What the devices reported with the robot at rest, from its arrival on: every robot state,
/// and the tracker frames measured after the arrival (older ones may show it still moving:
/// the tracker's latency).
#[derive(Debug, Clone, Default)]
pub struct AtRest {
    pub robot: Vec<Sample<RobotState>>,
    pub frames: Vec<TrackerFrame>,
}

/// Whether `states` end in [`REST_STATES`] poses close together.
pub fn at_rest(states: &[Sample<RobotState>]) -> bool {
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

/// A link driven one robot cycle per step.
pub struct Station<'a> {
    link: &'a mut dyn Link,
    cycle_us: i64,
    now: TimeUs,
    robot: Option<RobotState>,
    silent: u32,
    /// When the last tracker frame arrived, and how long the tracker may stay silent (three of
    /// its periods).
    last_frame: TimeUs,
    tracker_silent_us: i64,
}

/// What one cycle delivered.
struct Cycle {
    frame: Option<TrackerFrame>,
    robot: Option<Sample<RobotState>>,
}

impl<'a> Station<'a> {
    /// A station on `link` with the system's robot cycle, from the link's time now.
    pub fn new(link: &'a mut dyn Link, cfg: &SystemConfig) -> Self {
        let now = link.now();
        Self {
            link,
            cycle_us: (cfg.robot.cycle_ms * 1e3).round() as i64,
            now,
            robot: None,
            silent: 0,
            last_frame: now,
            tracker_silent_us: (3e6 / cfg.tracker.rate_hz).round() as i64,
        }
    }

    /// The time of the last cycle.
    pub fn now(&self) -> TimeUs {
        self.now
    }

    /// The link, for the loop once the set-up is done.
    pub fn link(&mut self) -> &mut dyn Link {
        self.link
    }

    /// One robot cycle: the devices exchange, then `command` goes to the robot.
    fn cycle(&mut self, command: &RobotCommand) -> Result<Cycle, StationError> {
        self.now = TimeUs(self.now.0 + self.cycle_us);
        let tap = self.link.exchange(self.now);
        match tap.robot.as_ref() {
            Some(s) => {
                self.silent = 0;
                if let Some(v) = s.value() {
                    self.robot = Some(v.clone());
                }
            }
            None => self.silent += 1,
        }
        self.link.send(self.now, command, false);
        if tap.frame.is_some() {
            self.last_frame = self.now;
        }
        if self.silent >= SILENT_CYCLES {
            return Err(StationError::RobotSilent(self.silent));
        }
        Ok(Cycle {
            frame: tap.frame,
            robot: tap.robot,
        })
    }

    /// Every frame delivered while the robot holds for `us`.
    pub fn record(&mut self, us: i64) -> Result<Vec<TrackerFrame>, StationError> {
        let end = self.now.0 + us;
        let mut frames = Vec::new();
        while self.now.0 < end {
            frames.extend(self.cycle(&RobotCommand::Hold)?.frame);
        }
        Ok(frames)
    }

    /// Moves the robot by `translation_mm` and the rotation vector `rotation_rad` (BASE, about
    /// the TCP) in equal steps within `limits`, one a cycle, while the tracker sees every marker
    /// of `needs`: a frame without one of them valid, or a silent tracker, ends the move there
    /// (no further step is sent: the robot holds).
    pub fn move_by(
        &mut self,
        translation_mm: &Vector3<f64>,
        rotation_rad: &Vector3<f64>,
        limits: &StepLimits,
        needs: &[&MarkerId],
    ) -> Result<(), StationError> {
        let n = steps_within(
            translation_mm,
            rotation_rad,
            limits.max_step_mm,
            limits.max_step_rad,
        );
        let command = RobotCommand::Step {
            translation_mm: translation_mm / f64::from(n),
            rotation_rad: rotation_rad / f64::from(n),
        };
        for _ in 0..n {
            let c = self.cycle(&command)?;
            if let Some(f) = &c.frame
                && let Some(hidden) = needs.iter().find(|id| f.pose::<Cam>(id).is_none())
            {
                return Err(StationError::MarkerHidden(hidden.0.clone()));
            }
            let quiet = self.now.since(self.last_frame);
            if quiet > self.tracker_silent_us {
                return Err(StationError::TrackerSilent(quiet as f64 * 1e-3));
            }
        }
        Ok(())
    }

    /// Holds until the robot is at rest (its reported pose unchanged for [`REST_STATES`]
    /// states), then collects its states and the tracker frames measured after its arrival
    /// until `frames` of them are in; each wait at most `timeout_us`.
    pub fn record_at_rest(
        &mut self,
        frames: usize,
        timeout_us: i64,
    ) -> Result<AtRest, StationError> {
        let mut rest = AtRest::default();
        let secs = timeout_us as f64 * 1e-6;
        let until = self.now.0 + timeout_us;
        while !at_rest(&rest.robot) {
            if self.now.0 >= until {
                return Err(StationError::NotSettled(secs));
            }
            rest.robot.extend(self.cycle(&RobotCommand::Hold)?.robot);
        }
        let arrived = rest.robot[rest.robot.len() - REST_STATES].measured_at();
        rest.robot.drain(..rest.robot.len() - REST_STATES);
        let until = self.now.0 + timeout_us;
        while rest.frames.len() < frames {
            if self.now.0 >= until {
                return Err(StationError::FewFrames {
                    got: rest.frames.len(),
                    want: frames,
                    secs,
                });
            }
            let c = self.cycle(&RobotCommand::Hold)?;
            rest.robot.extend(c.robot);
            rest.frames
                .extend(c.frame.filter(|f| f.measured_at > arrived));
        }
        Ok(rest)
    }

    /// The robot's pose as its driver last reported it (`base_T_ee`, the controller's TOOL).
    pub fn robot_pose(&self) -> Option<Transform<Base, Ee>> {
        self.robot.as_ref().map(|s| s.measured_cp)
    }
}

/// How long one [`crate::capture::Hold::hold`] holds the robot, µs.
const HOLD_US: i64 = 100_000;

/// The guided steps watch the tracker while the robot holds.
impl crate::capture::Hold for Station<'_> {
    fn hold(&mut self) -> Result<(TimeUs, Vec<TrackerFrame>), crate::capture::CaptureError> {
        let frames = self
            .record(HOLD_US)
            .map_err(|e| crate::capture::CaptureError::Link(e.to_string()))?;
        Ok((self.now, frames))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use otodrill_devices::TrackedMarker;
    use otodrill_runtime::link::Tap;

    /// A robot that answers every cycle and a tracker that sees the drill until cycle `hidden`
    /// and sends frames until cycle `silent`; it counts the steps the robot was sent.
    struct Devices {
        cycle: u32,
        hidden: u32,
        silent: u32,
        steps: u32,
    }

    fn body(name: &str, t: TimeUs) -> TrackedMarker {
        TrackedMarker {
            id: MarkerId(name.into()),
            pose: Sample::valid(Transform::from_isometry(Isometry3::identity()), t, t),
            quality: None,
        }
    }

    impl Link for Devices {
        fn now(&self) -> TimeUs {
            TimeUs(0)
        }
        fn exchange(&mut self, t: TimeUs) -> Tap {
            self.cycle += 1;
            let mut markers = vec![body("robot-base", t)];
            if self.cycle < self.hidden {
                markers.push(body("drill", t));
            }
            let frame = (self.cycle < self.silent).then(|| TrackerFrame {
                frame_number: u64::from(self.cycle),
                measured_at: t,
                received_at: t,
                markers,
            });
            let state = RobotState {
                measured_cp: Transform::from_isometry(Isometry3::identity()),
                joints_rad: [0.0; 6],
                cycle: u64::from(self.cycle),
            };
            Tap {
                frame,
                robot: Some(Sample::valid(state, t, t)),
                malformed: 0,
            }
        }
        fn send(&mut self, _: TimeUs, command: &RobotCommand, _: bool) {
            if matches!(command, RobotCommand::Step { .. }) {
                self.steps += 1;
            }
        }
        fn spindle_at_speed(&mut self) -> bool {
            false
        }
    }

    fn turn(devices: &mut Devices) -> Result<(), StationError> {
        let cfg = SystemConfig::from_embedded("hannover").unwrap().unwrap();
        let limits = StepLimits::of(&cfg);
        let mut st = Station::new(devices, &cfg);
        let (drill, base) = (MarkerId("drill".into()), MarkerId("robot-base".into()));
        let w = Vector3::new(0.0, 0.0, 40.0 * limits.max_step_rad);
        st.move_by(&Vector3::zeros(), &w, &limits, &[&drill, &base])
    }

    #[test]
    fn a_move_goes_through_while_its_markers_are_seen() {
        let mut d = Devices {
            cycle: 0,
            hidden: u32::MAX,
            silent: u32::MAX,
            steps: 0,
        };
        turn(&mut d).unwrap();
        assert_eq!(d.steps, 40);
    }

    #[test]
    fn a_move_stops_at_the_first_frame_without_a_marker_it_needs() {
        let mut d = Devices {
            cycle: 0,
            hidden: 6,
            silent: u32::MAX,
            steps: 0,
        };
        assert_eq!(
            turn(&mut d),
            Err(StationError::MarkerHidden("drill".into()))
        );
        assert_eq!(d.steps, 6, "no step after the frame that showed it");
    }

    #[test]
    fn a_move_stops_when_the_tracker_falls_silent() {
        let mut d = Devices {
            cycle: 0,
            hidden: u32::MAX,
            silent: 4,
            steps: 0,
        };
        let e = turn(&mut d).unwrap_err();
        assert!(matches!(e, StationError::TrackerSilent(_)), "{e}");
        assert!(d.steps < 40, "{}", d.steps);
    }

    #[test]
    fn the_robot_is_at_rest_after_five_states_in_one_place() {
        let state = |x_mm: f64| {
            let pose = Isometry3::translation(x_mm, 0.0, 0.0);
            let s = RobotState {
                measured_cp: Transform::from_isometry(pose),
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
}
