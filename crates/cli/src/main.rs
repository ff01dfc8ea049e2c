//! `otodrill`: the control workstation's command line. JSON results go to stdout; errors go to
//! stderr with a non-zero exit code.

mod commands;
mod output;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(name = "otodrill", version, about, long_about = None)]
#[command(
    after_help = "Every command prints JSON on stdout; lengths are in mm, transforms are \
4x4 row-major nested arrays (a_T_b maps coordinates in b to a)."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Point-based rigid registration of two corresponding point sets (sec. 4.2).
    Register(commands::register::Args),
    /// Tool calibration: pivot, hand-eye (ee_T_tool), two-bit and detent (sec. 4.3).
    #[command(subcommand)]
    Calibrate(commands::calibrate::Command),
    /// Accuracy statistics of 2-D deviations, as in the paper's Table 1 (sec. 6.2).
    Stats(commands::stats::Args),
    /// Check a system file (systems/*.toml) and print it as JSON with its defaults filled in.
    System(commands::system::Args),
    /// Run the main job on the embedded defaults and write a report with figures.
    Demo(commands::demo::Args),
    /// Find spherical fiducials in a CT volume (NIfTI or NRRD), LPS mm (sec. 4.2, 6.3).
    Fiducials(commands::fiducials::Args),
    /// Post-drill evaluation: target and axis errors from pre- and post-drill CT (sec. 6.4).
    Evaluate(commands::evaluate::Args),
    /// Device simulators (`sim tracker ndi|dtrack`); each prints one line when ready.
    #[command(subcommand)]
    Sim(commands::sim::Sim),
    /// Serve a tracker's tool poses over OpenIGTLink as TRANSFORM `<Tool>ToTracker`.
    Track(commands::track::Args),
    /// Move a robot's TCP by an offset in BASE through differential corrections, then hold.
    Jog(commands::jog::Args),
    /// A fault campaign: many simulated sessions with random faults, judged by the supervisor's
    /// promises (docs/campaign.md).
    Campaign(commands::campaign::Args),
    /// Studies over many seeds: `study accuracy` (Table 1 as distributions beside the paper's)
    /// and `study fit` (the simulator's unknown magnitudes against Table 1); docs/simulator.md.
    #[command(subcommand)]
    Study(commands::study::Study),
    /// Replay a recorded control loop from its inputs and compare its commands bit for bit.
    Replay(commands::replay::Args),
    /// Plan the channel: the straight line to the target that keeps the most clearance from
    /// the facial nerve, the chorda and their neighbours beyond the predicted error
    /// (docs/planning.md).
    Plan(commands::plan::Args),
    /// Drill in real time against real devices, recorded to MCAP (docs/run.md).
    Run(Box<commands::run::Args>),
    /// The paper's figures on the simulated systems (`figure fusion`: Fig. 7), PNG + SVG + CSV.
    #[command(subcommand)]
    Figure(commands::figure::Command),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Register(a) => commands::register::run(a),
        Command::Calibrate(c) => commands::calibrate::run(c),
        Command::Stats(a) => commands::stats::run(a),
        Command::System(a) => commands::system::run(a),
        Command::Demo(a) => commands::demo::run(a),
        Command::Fiducials(a) => commands::fiducials::run(a),
        Command::Evaluate(a) => commands::evaluate::run(a),
        Command::Sim(s) => commands::sim::run(s),
        Command::Track(a) => commands::track::run(a),
        Command::Jog(a) => commands::jog::run(a),
        Command::Replay(a) => commands::replay::run(a),
        Command::Campaign(a) => commands::campaign::run(a),
        Command::Study(s) => commands::study::run(s),
        Command::Plan(a) => commands::plan::run(a),
        Command::Run(a) => commands::run::run(*a),
        Command::Figure(c) => commands::figure::run(c),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
