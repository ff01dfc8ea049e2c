//! `otodrill sim world --system FILE --robot HOST:PORT --tracker HOST:PORT`: the system's robot
//! and tracker simulators on one simulated world, so the tracker sees the
//! robot that the robot simulator moves. Both speak their real protocols; both run in real time
//! and advance the shared world to the wall clock.
//!
//! `--phantom lateral|absolute` mounts that block of the system file's `[sim.phantoms]` on the
//! patient's marker at the start. `--assistant` adds a simulated assistant
//! ([`otodrill_world::assistant`]) that performs the set-up for guided capture from
//! `--assistant-start-s` on the world clock: the pointer pivot in a made-up divot on the block
//! ([`otodrill_world::assistant::DIVOT_IN_BLOCK_MM`]), a touch-and-hold of each sphere in the
//! order of the block's `spheres_mm` (the fiducials' coordinates in the block frame), then the
//! drill calibration: the detent marker pivoted on the tip and 20 mm back if the system file
//! has a `detent` tool (Vanderbilt), else the balls of the two calibration bits of
//! `--bit-lengths-mm` touched (Hannover). Without `--phantom` the assistant works on the
//! lateral block. The timeline is printed to stderr at the start, one act a line.
//!
//! When it ends (`--duration-s`, Ctrl-C or SIGTERM) it prints on stdout the true errors of
//! what was drilled into the phantom, from the burr's path through the material:
//! `{"channels": [{"trajectory", "target_error_mm", "axis_error_mm",
//! "max_lateral_deviation_mm", "max_depth_beyond_target_mm"}]}`.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use anyhow::Context;
use otodrill_devices::TimeUs;
use otodrill_experiments::setup::{LONG_BIT_MM, SHORT_BIT_MM};
use otodrill_formats::system::{SystemConfig, ToolRole};
use otodrill_sim::serve;
use otodrill_sim::truth::drilled;
use otodrill_world::assistant::{Assistant, DrillCalibration};
use otodrill_world::phantom::{Block, absolute_block_from, lateral_block_from};
use otodrill_world::seam::SharedWorld;
use otodrill_world::world::World;

/// The phantoms of the system file's `[sim.phantoms]`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Phantom {
    Lateral,
    Absolute,
}

#[derive(clap::Args)]
pub struct Args {
    /// A system file, or `hannover` / `vanderbilt`.
    #[arg(long)]
    system: String,
    /// KUKA RSI: the workstation's RSI server to send `<Rob>` to; MELFA: where to listen. HOST:PORT.
    #[arg(long)]
    robot: String,
    /// DTrack: where to send the frames; NDI: where to listen for a host (TCP). HOST:PORT.
    #[arg(long)]
    tracker: String,
    /// Seed of the world.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Stop after this many seconds (default: until interrupted).
    #[arg(long)]
    duration_s: Option<f64>,
    /// Mount this block of the system file on the patient's marker at the start.
    #[arg(long, value_enum)]
    phantom: Option<Phantom>,
    /// A simulated assistant performs the set-up script (pointer pivot, sphere touches, drill
    /// calibration) on the phantom (the lateral block if `--phantom` is not given).
    #[arg(long)]
    assistant: bool,
    /// When the assistant's script starts, s on the world clock.
    #[arg(long, default_value_t = 1.0)]
    assistant_start_s: f64,
    /// The two-bit calibration's bits, SHORT,LONG in mm (Hannover).
    #[arg(long, value_delimiter = ',', default_values_t = [SHORT_BIT_MM, LONG_BIT_MM])]
    bit_lengths_mm: Vec<f64>,
}

fn block(cfg: &SystemConfig, p: Phantom) -> Block {
    match p {
        Phantom::Lateral => lateral_block_from(&cfg.sim.phantoms.lateral),
        Phantom::Absolute => absolute_block_from(&cfg.sim.phantoms.absolute),
    }
}

/// The site's drill calibration: detent where the system has a detent marker (Vanderbilt).
fn drill_calibration(cfg: &SystemConfig, bits: &[f64]) -> anyhow::Result<DrillCalibration> {
    if cfg.tool(ToolRole::Detent).is_some() {
        return Ok(DrillCalibration::Detent);
    }
    match *bits {
        [short_mm, long_mm] if short_mm > 0.0 && long_mm > 0.0 && short_mm != long_mm => {
            Ok(DrillCalibration::TwoBit { short_mm, long_mm })
        }
        _ => anyhow::bail!("--bit-lengths-mm takes two different positive lengths, SHORT,LONG"),
    }
}

/// The world of `a`: the phantom mounted and the assistant set, its timeline on stderr.
fn world(cfg: &SystemConfig, a: &Args) -> anyhow::Result<World> {
    let mut w = World::from_system(cfg, a.seed)?;
    // The drill turns at its set speed throughout: the real-time link has no spindle output, so
    // the operator switches the drill on as the procedure asks (docs/run.md).
    w.spindle_mut().set(otodrill_sim::link::SPINDLE_RPM);
    let phantom = a.phantom.or(a.assistant.then_some(Phantom::Lateral));
    let Some(p) = phantom else {
        return Ok(w);
    };
    let block = block(cfg, p);
    w.mount(block.clone());
    if !a.assistant {
        return Ok(w);
    }
    anyhow::ensure!(
        a.assistant_start_s.is_finite() && a.assistant_start_s >= 0.0,
        "--assistant-start-s must be 0 or more"
    );
    let start = TimeUs::from_secs_f64(a.assistant_start_s);
    let drill = drill_calibration(cfg, &a.bit_lengths_mm)?;
    let assistant = Assistant::setup_script(start, &block, drill, a.seed);
    for (from, to, what) in assistant.timeline() {
        eprintln!("assistant {from:7.3} s to {to:7.3} s: {what}");
    }
    w.set_assistant(Some(assistant));
    Ok(w)
}

pub fn run(a: Args) -> anyhow::Result<()> {
    let cfg = SystemConfig::load(&a.system)?;
    let world = SharedWorld::new(world(&cfg, &a)?);
    let d = a.duration_s.map(Duration::from_secs_f64);
    let stop = Arc::new(AtomicBool::new(false));
    // Ctrl-C or SIGTERM ends the simulators as the duration would, so the report is printed.
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, stop.clone()).context("installing the signal handlers")?;
    }
    let robot = serve::robot(&cfg, world.clone(), &a.robot, stop.clone(), d)?;
    println!("robot {}", robot.address);
    let tracker = serve::tracker(&cfg, world.clone(), &a.tracker, stop.clone(), d)?;
    println!("tracker {}", tracker.address);
    let tracked = tracker.thread.join();
    stop.store(true, Ordering::Relaxed);
    let end = robot
        .thread
        .join()
        .map_err(|_| anyhow::anyhow!("the robot simulator panicked"))?;
    eprintln!("robot: {}", end.state);
    let l = end.latency;
    if let (Some(median), Some(p99), Some(max)) = (l.median_us, l.p99_us, l.max_us) {
        eprintln!(
            "robot: the workstation answered {} messages: median {median} us, p99 {p99} us, \
             max {max} us",
            l.replies
        );
    }
    tracked
        .map_err(|_| anyhow::anyhow!("the tracker simulator panicked"))?
        .context("tracker simulator")?;
    print_drilled(&world)
}

/// The true errors of what was drilled into the mounted phantom, one line of JSON on stdout.
fn print_drilled(world: &SharedWorld) -> anyhow::Result<()> {
    let w = world.lock();
    let channels: Vec<serde_json::Value> = w
        .phantom()
        .map(|m| drilled(&m.block, &m.cuts))
        .unwrap_or_default()
        .iter()
        .map(|d| {
            serde_json::json!({
                "trajectory": d.trajectory,
                "target_error_mm": d.target_error_mm,
                "axis_error_mm": d.axis_error_mm,
                "max_lateral_deviation_mm": d.max_lateral_deviation_mm,
                "max_depth_beyond_target_mm": d.max_depth_beyond_target_mm,
            })
        })
        .collect();
    crate::output::print(&serde_json::json!({ "channels": channels }))
}
