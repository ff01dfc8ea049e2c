//! `otodrill sim robot ...` and `otodrill sim tracker ...`: each device's side of its protocol,
//! as a command.

use super::{sim_robot, sim_run, sim_tracker, sim_world};

#[derive(clap::Subcommand)]
pub enum Sim {
    /// A robot controller's side: KUKA RSI (sends <Rob>, applies RKorr) or MELFA MXT.
    #[command(subcommand)]
    Robot(sim_robot::Command),
    /// A tracker's side: NDI Combined API (TCP or pty) or ART DTrack (UDP).
    #[command(subcommand)]
    Tracker(sim_tracker::Command),
    /// The system's robot and tracker simulators on one simulated world.
    World(sim_world::Args),
    /// A drilling in virtual time against the world, with faults injected; prints a summary.
    Run(sim_run::Args),
}

pub fn run(sim: Sim) -> anyhow::Result<()> {
    match sim {
        Sim::Robot(c) => sim_robot::run(c),
        Sim::Tracker(c) => sim_tracker::run(c),
        Sim::World(a) => sim_world::run(a),
        Sim::Run(a) => sim_run::run(a),
    }
}
