//! The truth of what was drilled, kept from the simulated world while the loop runs: the true
//! tip's largest distance from the planned line inside the material, its largest depth beyond
//! the target, and where it was at its deepest.

use nalgebra::{Isometry3, Point3};
use otodrill_devices::TimeUs;
use otodrill_runtime::cycle::Outputs;
use otodrill_runtime::link::Observer;
use otodrill_runtime::procedure::State;
use otodrill_world::seam::SharedWorld;

/// The true deviations of one channel (the mounted block's frame), updated after every cycle
/// in which the loop drills or retracts.
#[derive(Debug, Clone)]
pub struct Truth {
    world: SharedWorld,
    entry: Point3<f64>,
    target: Point3<f64>,
    /// The true tip's largest distance from the planned line while inside the material.
    pub max_lateral_deviation_mm: f64,
    /// Its largest depth beyond the target; `-inf` if it never entered.
    pub max_depth_beyond_target_mm: f64,
    /// The true tip at its deepest along the channel, for the target error.
    pub deepest_tip: Option<Point3<f64>>,
}

impl Truth {
    /// The truth of the channel from `entry` to `target` (block frame) in `world`.
    pub fn new(world: SharedWorld, (entry, target): (Point3<f64>, Point3<f64>)) -> Self {
        Self {
            world,
            entry,
            target,
            max_lateral_deviation_mm: 0.0,
            max_depth_beyond_target_mm: f64::NEG_INFINITY,
            deepest_tip: None,
        }
    }

    /// The depth beyond the target, `None` if the drill never entered the material.
    pub fn depth_beyond_target_mm(&self) -> Option<f64> {
        Some(self.max_depth_beyond_target_mm).filter(|d| d.is_finite())
    }

    /// The distance of the deepest tip from the target.
    pub fn target_error_mm(&self) -> Option<f64> {
        self.deepest_tip.map(|tip| (tip - self.target).norm())
    }
}

impl Observer for Truth {
    fn after_cycle(&mut self, _t: TimeUs, out: &Outputs) {
        if !matches!(out.state, State::Drilling | State::Retracting) {
            return;
        }
        let world = self.world.lock();
        let Some(cam_t_block) = world.cam_t_block() else {
            return;
        };
        let tip: Isometry3<f64> = cam_t_block.inverse() * world.true_tcp();
        drop(world);
        let p = Point3::from(tip.translation.vector);
        let dir = (self.target - self.entry).normalize();
        let along = (p - self.entry).dot(&dir);
        if along < 0.0 {
            return;
        }
        let lateral = ((p - self.entry) - dir * along).norm();
        self.max_lateral_deviation_mm = self.max_lateral_deviation_mm.max(lateral);
        let beyond = along - (self.target - self.entry).norm();
        if beyond > self.max_depth_beyond_target_mm {
            self.max_depth_beyond_target_mm = beyond;
            self.deepest_tip = Some(p);
        }
    }
}

/// Several observers in turn.
pub struct Both<'a>(pub &'a mut dyn Observer, pub &'a mut dyn Observer);

impl Observer for Both<'_> {
    fn before_cycle(&mut self, t: TimeUs) {
        self.0.before_cycle(t);
        self.1.before_cycle(t);
    }

    fn after_cycle(&mut self, t: TimeUs, out: &Outputs) {
        self.0.after_cycle(t, out);
        self.1.after_cycle(t, out);
    }
}
