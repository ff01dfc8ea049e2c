//! A simulated assistant: what the hands do with the pointer and the detent marker, as a
//! deterministic timeline on the world's clock ([`World::now`]), so that the workstation's guided
//! capture (pivot the pointer, touch each fiducial and hold still, calibrate the drill) can be run
//! against the simulator.
//!
//! The world calls [`Assistant::act`] at each 1 ms physics step, before the tracker's capture.
//! Before the first act and after the last the assistant leaves the tools as they are. Each act
//! that seats the pointer (a pivot or a touch) draws one seating error (`SEATING_SIGMA_MM` per
//! axis, as [`World::touch_with_pointer`]) from the assistant's own stream ([`Source::Assistant`]),
//! all drawn when the assistant is made, so a seed gives the same hands however the world is
//! stepped and the world's own streams are not touched. The detent is pressed on the drill
//! exactly ([`World::place_detent_on_drill`]).
//!
//! Motions (orientations are of the tool in the camera):
//! - pivot: the tip seated, the marker swept on a cone about the tool's axis, tilted 10° to 25°,
//!   the cone's azimuth turning once every 2 s (the tilt breathes with a 5 s period);
//! - touch: the tip moves in a straight line (from where it was, or from 30 mm back along the
//!   pointer's axis if it was away) onto the target, then rests there while the hand trembles:
//!   the marker turns by about ±1° (0.5 Hz) about the seated tip, which stays.

use std::f64::consts::{PI, TAU};

use nalgebra::{Point3, Unit, UnitQuaternion, Vector3};

use crate::clock::TimeUs;
use crate::phantom::Block;
use crate::streams::{Source, Streams, gauss3};
use crate::world::{SEATING_SIGMA_MM, World};

/// The assistant's made-up divot for the pointer pivot, in the block frame of either phantom:
/// on the entry face, mid-length, 5 mm in from the front edge (clear of the lateral block's holes
/// and spheres and of the acrylic block's trajectories).
pub const DIVOT_IN_BLOCK_MM: [f64; 3] = [62.5, 5.0, 0.0];
/// The standard script's timing, s.
pub const PIVOT_S: f64 = 7.0;
pub const TOUCH_MOVE_S: f64 = 1.0;
pub const TOUCH_REST_S: f64 = 2.0;
pub const AWAY_S: f64 = 0.5;
/// The second detent pivot of the Vanderbilt calibration, behind the tip on the shaft, mm.
pub const DETENT_BACK_MM: f64 = 20.0;

/// Where a touch starts when the pointer was away: this far back along its axis, mm.
const APPROACH_MM: f64 = 30.0;
const CONE_PERIOD_S: f64 = 2.0;
const TILT_PERIOD_S: f64 = 5.0;
const TILT_DEG: [f64; 2] = [10.0, 25.0];
const TREMBLE_DEG: f64 = 1.0;
const TREMBLE_HZ: f64 = 0.5;

/// What a touch aims at.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Target {
    /// A point in the mounted phantom's block frame (nothing mounted: the pointer stays away).
    Phantom(Point3<f64>),
    /// The ball of the calibration bit of `length_mm` in the drill holder ([`World::bit_ball`]).
    BitBall { length_mm: f64 },
}

/// One thing the hands do, for a time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Act {
    /// Hands off: the pointer and the detent marker out of the scene.
    Away { s: f64 },
    /// The pointer's tip seated at `at` (block frame) and the marker swept on a cone.
    PivotPointer { at: Point3<f64>, s: f64 },
    /// The pointer's tip moves onto `at` for `move_s`, then rests there for `rest_s`.
    Touch {
        at: Target,
        move_s: f64,
        rest_s: f64,
    },
    /// The detent marker pressed on the drill `back_mm` behind its tip and swept on a cone about
    /// the drill's axis.
    PivotDetent { back_mm: f64, s: f64 },
}

impl Act {
    pub fn duration_s(&self) -> f64 {
        match *self {
            Act::Away { s } | Act::PivotPointer { s, .. } | Act::PivotDetent { s, .. } => s,
            Act::Touch { move_s, rest_s, .. } => move_s + rest_s,
        }
    }

    fn describe(&self, start_s: f64) -> String {
        let xyz = |p: &Point3<f64>| format!("({:.1}, {:.1}, {:.1})", p.x, p.y, p.z);
        match self {
            Act::Away { .. } => "away: hands off the pointer and the detent".into(),
            Act::PivotPointer { at, .. } => {
                format!("pivot the pointer in the divot at {} mm (block)", xyz(at))
            }
            Act::Touch { at, move_s, .. } => {
                let what = match at {
                    Target::Phantom(p) => format!("the phantom at {} mm (block)", xyz(p)),
                    Target::BitBall { length_mm } => {
                        format!("the ball of the {length_mm} mm calibration bit")
                    }
                };
                format!("touch {what}, resting from {:.3} s", start_s + move_s)
            }
            Act::PivotDetent { back_mm, .. } => {
                format!("pivot the detent marker on the drill, {back_mm} mm behind the tip")
            }
        }
    }
}

/// How the drill is calibrated (sec. 4.3).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum DrillCalibration {
    /// Hannover: touch the ball of the short bit in the drill holder, then the long bit's.
    TwoBit { short_mm: f64, long_mm: f64 },
    /// Vanderbilt: pivot the detent marker on the tip, then [`DETENT_BACK_MM`] back on the shaft.
    Detent,
}

/// An act at its place on the clock, with the seating error it uses.
#[derive(Debug, Clone, Copy)]
struct Step {
    act: Act,
    start: TimeUs,
    end: TimeUs,
    seat: Vector3<f64>,
}

/// The assistant's script and where it is in it.
#[derive(Debug, Clone)]
pub struct Assistant {
    steps: Vec<Step>,
    /// The step performed at the last call.
    current: Option<usize>,
    /// Where the current touch's move started: the tip (camera) and the pointer's orientation
    /// (None: the pointer was away).
    from: Option<(Point3<f64>, UnitQuaternion<f64>)>,
}

impl Assistant {
    /// `acts` one after the other from `start`, with seating errors drawn from `seed`.
    pub fn new(start: TimeUs, acts: Vec<Act>, seed: u64) -> Self {
        let mut rng = Streams::new(seed).stream(Source::Assistant);
        let mut t = start;
        let steps = acts
            .into_iter()
            .map(|act| {
                let end = TimeUs(t.0 + TimeUs::from_secs_f64(act.duration_s().max(0.0)).0);
                let s = Step {
                    act,
                    start: t,
                    end,
                    seat: gauss3(&mut rng, SEATING_SIGMA_MM),
                };
                t = end;
                s
            })
            .collect();
        Self {
            steps,
            current: None,
            from: None,
        }
    }

    /// The standard set-up script for `block` mounted in the world: the pointer pivot in the
    /// divot ([`DIVOT_IN_BLOCK_MM`]), a touch of each of `block.spheres` in order, then the drill
    /// calibration; hands away for [`AWAY_S`] after each.
    pub fn setup_script(start: TimeUs, block: &Block, drill: DrillCalibration, seed: u64) -> Self {
        let away = Act::Away { s: AWAY_S };
        let touch = |at| Act::Touch {
            at,
            move_s: TOUCH_MOVE_S,
            rest_s: TOUCH_REST_S,
        };
        let at = Point3::from(DIVOT_IN_BLOCK_MM);
        let mut acts = vec![Act::PivotPointer { at, s: PIVOT_S }];
        let mut tasks: Vec<Act> = block
            .spheres
            .iter()
            .map(|p| touch(Target::Phantom(*p)))
            .collect();
        match drill {
            DrillCalibration::TwoBit { short_mm, long_mm } => tasks
                .extend([short_mm, long_mm].map(|length_mm| touch(Target::BitBall { length_mm }))),
            DrillCalibration::Detent => {
                tasks.extend([0.0, DETENT_BACK_MM].map(|back_mm| Act::PivotDetent {
                    back_mm,
                    s: PIVOT_S,
                }))
            }
        }
        for t in tasks {
            acts.extend([away, t]);
        }
        acts.push(away);
        Self::new(start, acts, seed)
    }

    /// When the last act ends.
    pub fn end(&self) -> TimeUs {
        self.steps.last().map_or(TimeUs(0), |s| s.end)
    }

    /// Each act's start and end (s, world clock) and what it is, for printing.
    pub fn timeline(&self) -> Vec<(f64, f64, String)> {
        self.steps
            .iter()
            .map(|s| {
                let (a, b) = (s.start.as_secs_f64(), s.end.as_secs_f64());
                (a, b, s.act.describe(a))
            })
            .collect()
    }

    /// Sets the hand tools for `world.now()`.
    pub(crate) fn act(&mut self, world: &mut World) {
        let now = world.now();
        let Some(i) = self
            .steps
            .iter()
            .position(|s| s.start <= now && now < s.end)
        else {
            return;
        };
        if self.current != Some(i) {
            self.current = Some(i);
            let tip = world.pointer_tip_true();
            self.from = world
                .cam_t_pointer()
                .map(|p| (p * Point3::from(tip), p.rotation));
        }
        let step = self.steps[i];
        let t_s = now.since(step.start) as f64 * 1e-6;
        match step.act {
            Act::Away { .. } => {
                world.remove_pointer();
                world.remove_detent();
            }
            Act::PivotPointer { at, .. } => match in_phantom(world, &at) {
                Some(p) => world.hold_pointer(&(p + step.seat), &(pointer_down() * cone(t_s))),
                None => world.remove_pointer(),
            },
            Act::Touch { at, move_s, .. } => self.touch(world, &step, at, t_s, move_s),
            Act::PivotDetent { back_mm, .. } => {
                let q = world.true_tcp().rotation * cone(t_s);
                world.place_detent_on_drill(back_mm, &q);
            }
        }
    }

    /// A touch `t_s` into its step: moving for `move_s`, then resting with a tremble.
    fn touch(&self, world: &mut World, step: &Step, at: Target, t_s: f64, move_s: f64) {
        let goal = match at {
            Target::Phantom(p) => in_phantom(world, &p),
            Target::BitBall { length_mm } => Some(world.bit_ball(length_mm)),
        };
        let Some(goal) = goal.map(|g| g + step.seat) else {
            world.remove_pointer();
            return;
        };
        let q = pointer_touching();
        if t_s >= move_s {
            world.hold_pointer(&goal, &(q * tremble(t_s - move_s)));
            return;
        }
        let (p0, q0) = self.from.unwrap_or_else(|| {
            let axis = world
                .pointer_tip_true()
                .try_normalize(1e-9)
                .unwrap_or(-Vector3::z());
            (goal - q * axis * APPROACH_MM, q)
        });
        let f = t_s / move_s;
        let turn = q0.try_slerp(&q, f, 1e-9).unwrap_or(q);
        world.hold_pointer(&(p0 + (goal - p0) * f), &turn);
    }
}

/// A point of the mounted phantom's block frame in the camera now.
fn in_phantom(world: &World, p: &Point3<f64>) -> Option<Point3<f64>> {
    world.cam_t_block().map(|t| t * p)
}

/// The pointer's orientation in the camera for pivoting and for touching, the assistant's and
/// the experiments' procedures' alike: its shaft pointing away from the camera.
pub fn pointer_down() -> UnitQuaternion<f64> {
    UnitQuaternion::from_euler_angles(PI, 0.0, 0.0)
}

pub fn pointer_touching() -> UnitQuaternion<f64> {
    UnitQuaternion::from_euler_angles(0.9 * PI, 0.2, 0.0)
}

/// The pivot's sweep `t_s` into it, in the tool's frame: a tilt about a horizontal axis that
/// turns once per cone period, so the tool's z axis runs round a cone.
fn cone(t_s: f64) -> UnitQuaternion<f64> {
    let a = TAU * t_s / CONE_PERIOD_S;
    let breathe = 0.5 - 0.5 * (TAU * t_s / TILT_PERIOD_S).cos();
    let tilt = TILT_DEG[0] + (TILT_DEG[1] - TILT_DEG[0]) * breathe;
    let axis = Unit::new_unchecked(Vector3::new(a.cos(), a.sin(), 0.0));
    UnitQuaternion::from_axis_angle(&axis, tilt.to_radians())
}

/// The hand's tremble `t_s` into a rest (none at its start, so the rest starts where the move
/// ended), in the pointer's frame.
fn tremble(t_s: f64) -> UnitQuaternion<f64> {
    let w = TAU * TREMBLE_HZ * t_s;
    let turn = Vector3::new(w.sin(), 0.5 * (0.6 * w).sin(), 0.0) * TREMBLE_DEG.to_radians();
    UnitQuaternion::from_scaled_axis(turn)
}

#[cfg(test)]
mod tests;
