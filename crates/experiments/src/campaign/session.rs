//! One run of a campaign: the site's set-up and one channel's drilling through the session's
//! own steps and loop, over every device's real protocol on loopback, with faults switched on at
//! their times on the loop's clock (the set-up's cycles included). What the run saw (when each
//! phase began, what stopped it, the evidence, the true tip) is kept for the judge.

use nalgebra::{Isometry3, Point3};
use otodrill_devices::{RobotCommand, TimeUs};
use otodrill_formats::system::SystemConfig;
use otodrill_runtime::cycle::Outputs;
use otodrill_runtime::link::{Link, Observer, Tap};
use otodrill_runtime::procedure::State;
use otodrill_runtime::safety::{StopReason, Supervisor};
use otodrill_runtime::virtual_time::{run, steady_operator};
use otodrill_session::drill::DrillError;
use otodrill_sim::faults::{Schedule, Timed};
use otodrill_sim::link::{FaultSwitch, SimLink};
use otodrill_sim::truth::Truth;
use otodrill_world::phantom::lateral_block_from;
use otodrill_world::seam::SharedWorld;
use otodrill_world::world::World;

use crate::lateral::{ExperimentError, Ideal, Pipeline, RunOptions, Wire, open_link};
use crate::setup::{channel_loop, prepare};

use super::path::TipPath;
use super::plan::Phase;

/// How long the robot is watched after a stop, µs: it must come to rest where it stopped.
const COAST_US: i64 = 500_000;

/// The time a robot stopped at full speed takes to close its servo lag, µs (a few of its
/// time constants; the simulated servos' is some milliseconds).
pub const SETTLE_US: i64 = 100_000;

/// The checks that saw evidence in one cycle, a bit each in the order of [`StopReason::ALL`],
/// and [`FRESH_FRAME`].
pub type Findings = u16;

/// The bit of a cycle in which a new tracker frame arrived.
pub const FRESH_FRAME: Findings = 1 << 15;

/// `r`'s bit in [`Findings`].
pub fn bit(r: StopReason) -> Findings {
    StopReason::ALL
        .iter()
        .position(|x| *x == r)
        .map_or(0, |k| 1 << k)
}

/// When each phase began in a run, on the loop's clock (`None`: never reached).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Phases {
    pub setup: Option<TimeUs>,
    pub static_recording: Option<TimeUs>,
    pub aligning: Option<TimeUs>,
    pub drilling: Option<TimeUs>,
    pub retracting: Option<TimeUs>,
    pub end: Option<TimeUs>,
}

impl Phases {
    /// The window of `phase`, `[start, end)`: from its start to the next phase's, or to the
    /// run's end where no later phase came; `None` when the run never reached it.
    pub fn window(&self, phase: Phase) -> Option<(TimeUs, TimeUs)> {
        let starts = [
            self.setup,
            self.static_recording,
            self.aligning,
            self.drilling,
            self.retracting,
        ];
        let k = Phase::ALL.iter().position(|p| *p == phase)?;
        let a = starts[k]?;
        let b = starts[k + 1..]
            .iter()
            .flatten()
            .next()
            .copied()
            .or(self.end)?;
        Some((a, b)).filter(|(a, b)| b > a)
    }

    /// The phase the run was in at `t`.
    pub fn at(&self, t: TimeUs) -> Option<Phase> {
        Phase::ALL
            .into_iter()
            .rev()
            .find(|p| self.window(*p).is_some_and(|(a, _)| t >= a))
    }
}

/// What one run did.
#[derive(Debug, Clone, PartialEq)]
pub struct Outcome {
    pub phases: Phases,
    /// The set-up's error, when a step ended with one.
    pub setup_error: Option<String>,
    /// How far the robot's motors moved the TCP after they had [`SETTLE_US`] to close their
    /// servo lag, in the half second after the set-up's error, mm (the encoders' pose: the
    /// transmission's own wander is no motion the workstation commands).
    pub moved_after_setup_error_mm: Option<f64>,
    pub final_state: Option<State>,
    pub stopped_by: Option<&'static str>,
    pub stop_time: Option<TimeUs>,
    /// The loop's cycles with evidence of some fault, and which checks saw it.
    pub evidence: Vec<(TimeUs, Findings)>,
    pub cycle_us: i64,
    pub max_true_lateral_mm: f64,
    pub max_true_depth_beyond_mm: Option<f64>,
    /// The true tip's path along the channel while drilling, retracting and coming to rest.
    pub path: TipPath,
}

impl Outcome {
    /// A run with `phases` on a `cycle_us` loop that has done nothing yet.
    pub fn new(phases: Phases, cycle_us: i64) -> Self {
        Self {
            phases,
            setup_error: None,
            moved_after_setup_error_mm: None,
            final_state: None,
            stopped_by: None,
            stop_time: None,
            evidence: Vec::new(),
            cycle_us,
            max_true_lateral_mm: 0.0,
            max_true_depth_beyond_mm: None,
            path: TipPath::default(),
        }
    }
}

/// A link whose faults follow a schedule on its own clock, so that they hit the set-up's steps
/// as they hit the loop.
struct Scheduled {
    inner: Box<dyn SimLink>,
    schedule: Schedule,
}

impl Link for Scheduled {
    fn now(&self) -> TimeUs {
        self.inner.now()
    }

    fn exchange(&mut self, t: TimeUs) -> Tap {
        self.schedule.before_cycle(t);
        self.inner.exchange(t)
    }

    fn send(&mut self, t: TimeUs, command: &RobotCommand, spindle_on: bool) {
        self.inner.send(t, command, spindle_on);
    }

    fn spindle_at_speed(&mut self) -> bool {
        self.inner.spindle_at_speed()
    }
}

impl SimLink for Scheduled {
    fn world(&self) -> &SharedWorld {
        self.inner.world()
    }

    fn faults(&self) -> &FaultSwitch {
        self.inner.faults()
    }

    fn as_link(&mut self) -> &mut dyn Link {
        self
    }
}

/// The truth and the tip's path, the phases the loop passed and the checks' evidence, after
/// every cycle.
struct Watch<'a> {
    truth: Truth,
    channel: (Point3<f64>, Point3<f64>),
    path: TipPath,
    supervisor: Supervisor,
    evidence: Vec<(TimeUs, Findings)>,
    phases: &'a mut Phases,
}

impl Watch<'_> {
    /// Takes the true tip into the truth and the path (`outward`: on the way out).
    fn sample(&mut self, outward: bool) {
        if let Some(tip) = self.truth.sample() {
            let (entry, target) = &self.channel;
            self.path.push(&tip, (entry, target), outward);
        }
    }
}

impl Observer for Watch<'_> {
    fn after_cycle(&mut self, t: TimeUs, out: &Outputs) {
        let found = self.supervisor.findings(&out.evidence);
        if !found.is_empty() {
            let fresh = if out.evidence.fresh_frame {
                FRESH_FRAME
            } else {
                0
            };
            let bits = found.into_iter().fold(fresh, |b, r| b | bit(r));
            self.evidence.push((t, bits));
        }
        if matches!(out.state, State::Drilling | State::Retracting) {
            self.sample(out.state == State::Retracting);
        }
        match out.state {
            State::Drilling => {
                self.phases.drilling.get_or_insert(t);
            }
            State::Retracting => {
                self.phases.retracting.get_or_insert(t);
            }
            _ => {}
        }
    }
}

/// Runs the set-up and hole H33 of the lateral block on `cfg`'s system with world seed `seed`
/// and `faults`. The set-up's registration and calibrations are replaced by the truth after
/// their steps and gates ran, so that the true tip's excursions measure what faults and control
/// do, not the set-up's accuracy (Table 1 measures that).
pub fn run_once(
    cfg: &SystemConfig,
    seed: u64,
    faults: &[Timed],
) -> Result<Outcome, ExperimentError> {
    let shared = SharedWorld::new(World::from_system(cfg, seed)?);
    let block = lateral_block_from(&cfg.sim.phantoms.lateral);
    shared.lock().mount(block.clone());
    let img = crate::lateral::calliper_spheres(cfg, &block, seed);
    let (entry, target) = (block.channels[10].entry, block.channels[10].target);
    let inner = open_link(cfg, &shared, Wire::Loopback)?;
    let schedule = Schedule::timed(shared.clone(), inner.faults().clone(), faults);
    let mut link = Scheduled { inner, schedule };
    let opts = RunOptions {
        ideal: Ideal {
            calibration: true,
            registration: true,
        },
        ..RunOptions::new(Pipeline::IMPROVED)
    };
    let mut phases = Phases {
        setup: Some(link.now()),
        ..Phases::default()
    };
    let mut out = Outcome::new(phases, (cfg.robot.cycle_ms * 1e3).round() as i64);
    let set_up = prepare(
        &mut link,
        cfg,
        &opts,
        (&img, &Isometry3::identity()),
        &[target],
        seed,
    )
    .and_then(|p| {
        let at = p.result.statics.frames.first().map(|f| f.received_at);
        phases.static_recording = at;
        let (lp, start) = channel_loop(&mut link, cfg, &p, entry, target)?;
        Ok((lp, start))
    });
    let (mut lp, start) = match set_up {
        Ok(x) => x,
        Err(e) => {
            out.setup_error = Some(error_chain(&e));
            out.moved_after_setup_error_mm = Some(settled_motion(&mut link, out.cycle_us));
            phases.end = Some(link.now());
            out.phases = phases;
            return Ok(out);
        }
    };
    phases.aligning = Some(start);
    let supervisor = Supervisor::new(lp.config().safety).map_err(DrillError::from)?;
    let mut watch = Watch {
        truth: Truth::new(shared.clone(), (entry, target)),
        channel: (entry, target),
        path: TipPath::default(),
        supervisor,
        evidence: Vec::new(),
        phases: &mut phases,
    };
    let s = run(
        &mut link,
        &mut lp,
        &mut steady_operator(start, 1.0),
        TimeUs(start.0 + 300_000_000),
        None,
        &mut watch,
    );
    let inside = matches!(s.outputs_last.map(|o| o.state), Some(State::Fault))
        && watch.phases.drilling.is_some();
    if s.stop_time.is_some() {
        // The robot held after the stop, its true tip kept while it comes to rest when the tip
        // may be in the material.
        let outward = watch.phases.retracting.is_some();
        hold(&mut link, out.cycle_us, |_, _| {
            if inside {
                watch.sample(outward);
            }
        });
    }
    let Watch {
        truth,
        path,
        evidence,
        ..
    } = watch;
    out.path = path;
    out.evidence = evidence;
    phases.end = Some(
        s.stop_time
            .unwrap_or(TimeUs(start.0 + s.cycles as i64 * out.cycle_us)),
    );
    out.phases = phases;
    out.final_state = Some(s.final_state);
    out.stopped_by = s.stopped_by;
    out.stop_time = s.stop_time;
    out.max_true_lateral_mm = truth.max_lateral_deviation_mm;
    out.max_true_depth_beyond_mm = truth.depth_beyond_target_mm();
    Ok(out)
}

/// The workstation holding the robot for [`COAST_US`] cycle by cycle; `each` sees the link and
/// the time after every cycle.
fn hold(link: &mut Scheduled, cycle_us: i64, mut each: impl FnMut(&Scheduled, TimeUs)) {
    let mut t = link.now();
    let end = TimeUs(t.0 + COAST_US);
    while t < end {
        t = TimeUs(t.0 + cycle_us);
        link.exchange(t);
        link.send(t, &RobotCommand::Hold, false);
        each(link, t);
    }
}

/// How far the motors moved the TCP, once settled, while the workstation held the robot after
/// a step's error.
fn settled_motion(link: &mut Scheduled, cycle_us: i64) -> f64 {
    let settled = TimeUs(link.now().0 + SETTLE_US);
    let mut at_rest: Option<Point3<f64>> = None;
    let mut farthest: f64 = 0.0;
    hold(link, cycle_us, |l, t| {
        if t >= settled {
            let p = Point3::from(l.world().lock().robot().measured_cp().translation.vector);
            farthest = farthest.max((p - *at_rest.get_or_insert(p)).norm());
        }
    });
    farthest
}

/// An error with its causes, as one line.
fn error_chain(e: &dyn std::error::Error) -> String {
    let mut s = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        s.push_str(": ");
        s.push_str(&c.to_string());
        cause = c.source();
    }
    s
}
