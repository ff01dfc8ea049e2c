//! `otodrill sim robot ...` and `otodrill sim tracker ...`: each device's side of its protocol,
//! as a command; `sim world`, `sim run`, and `sim tool-definitions` (the simulated NDI tools'
//! definition files).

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
    /// Writes the NDI tool-definition files of the system's simulated passive tools (their
    /// `markers_mm`), where the system file's `tracker_id` names them under OUT.
    ToolDefinitions(ToolDefinitionsArgs),
}

#[derive(clap::Args)]
pub struct ToolDefinitionsArgs {
    /// A system file, or `hannover` / `vanderbilt`.
    #[arg(long)]
    system: String,
    /// The folder the `tracker_id` paths are relative to (the system file's folder).
    #[arg(long)]
    out: std::path::PathBuf,
}

fn tool_definitions(a: ToolDefinitionsArgs) -> anyhow::Result<()> {
    use anyhow::Context;
    let cfg = otodrill_formats::SystemConfig::load(&a.system)?;
    let files = otodrill_sim::ndi::tool_definitions(&cfg)?;
    let mut written = Vec::new();
    for (rel, image) in &files {
        let path = a.out.join(rel);
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        }
        std::fs::write(&path, image).with_context(|| format!("writing {}", path.display()))?;
        written.push(path.display().to_string());
    }
    crate::output::print(&serde_json::json!({ "written": written }))
}

pub fn run(sim: Sim) -> anyhow::Result<()> {
    match sim {
        Sim::Robot(c) => sim_robot::run(c),
        Sim::Tracker(c) => sim_tracker::run(c),
        Sim::World(a) => sim_world::run(a),
        Sim::Run(a) => sim_run::run(a),
        Sim::ToolDefinitions(a) => tool_definitions(a),
    }
}
