//! `otodrill sim tracker ndi|dtrack`: the tracker simulators as commands. Each prints one line
//! to stdout when it is ready (its address, or the pty path), then runs in real time until
//! interrupted or `--duration-s` has passed; a summary goes to stderr at the end.

use std::io::Write;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use anyhow::Context;
use otodrill_devices::MarkerId;
use otodrill_sim::dtrack::{DtrackSim, DtrackSimConfig};
use otodrill_sim::ndi::{NdiDevice, NdiDeviceConfig, NdiSim};
use otodrill_sim::script::ScriptedTracker;
use otodrill_sim::seam::TrackerTruth;

#[derive(clap::Subcommand)]
pub enum Command {
    /// NDI Combined API device (Polaris/Vega) on TCP or a pseudo-terminal. Tools: three
    /// scripted ones (static; circling 20 mm / 10 s; circling and occluded 0.5 s of every 5 s).
    Ndi(NdiArgs),
    /// ART DTrack sender: one UDP datagram per frame to the target.
    Dtrack(DtrackArgs),
}

#[derive(clap::Args)]
pub struct NdiArgs {
    /// Listen on HOST:PORT (Vega: 8765). Prints the bound address.
    #[arg(long, required_unless_present = "pty", conflicts_with = "pty")]
    tcp: Option<String>,
    /// Open a pseudo-terminal standing in for the serial port. Prints its path.
    #[arg(long)]
    pty: bool,
    /// The device's frame clock [Hz].
    #[arg(long, default_value_t = 60.0)]
    rate_hz: f64,
    /// How many of the scripted tools are wired (plugged at port handles 0A, 0B, ...); the
    /// others are passive and get a handle when a host uploads a ROM file for them.
    #[arg(long, default_value_t = 3)]
    wired: usize,
    /// Stop after this many seconds (default: run until interrupted).
    #[arg(long)]
    duration_s: Option<f64>,
    /// Take the truth from the simulated world of this system file (or `hannover` /
    /// `vanderbilt`), with its tools, rate, noise and lag, instead of the scripted tools.
    #[arg(long)]
    system: Option<String>,
    /// Seed of that world.
    #[arg(long, default_value_t = 1)]
    seed: u64,
}

#[derive(clap::Args)]
pub struct DtrackArgs {
    /// Where to send the frames, HOST:PORT (the receiver's `dtrack://` address).
    #[arg(long)]
    target: String,
    /// Frames per second [Hz] (the paper's ARTrack2: 25).
    #[arg(long, default_value_t = 25.0)]
    rate_hz: f64,
    /// Send `ts2 sec usec latency` instead of `ts`.
    #[arg(long)]
    ts2: bool,
    /// The latency `ts2` reports [ms].
    #[arg(long, default_value_t = 40.0)]
    latency_ms: f64,
    /// Stop after this many seconds (default: run until interrupted).
    #[arg(long)]
    duration_s: Option<f64>,
    /// Take the truth from the simulated world of this system file (or `hannover` /
    /// `vanderbilt`), with its tools, rate, noise and lag, instead of the scripted tools.
    #[arg(long)]
    system: Option<String>,
    /// Seed of that world.
    #[arg(long, default_value_t = 1)]
    seed: u64,
}

/// The truth of a tracker simulator: the world of `--system`, or the scripted tools; with the
/// bodies' names and the frame rate it implies.
fn truth(
    system: Option<&str>,
    seed: u64,
    rate_hz: f64,
) -> anyhow::Result<(Box<dyn TrackerTruth + Send>, Vec<MarkerId>, f64)> {
    let Some(name) = system else {
        let t = ScriptedTracker::default_tools(rate_hz);
        let ids = t.tools.iter().map(|t| t.id.clone()).collect();
        return Ok((Box::new(t), ids, rate_hz));
    };
    let cfg = otodrill_formats::system::SystemConfig::load(name)?;
    let ids = cfg.tools.iter().map(|t| MarkerId(t.name.clone())).collect();
    let world = otodrill_world::world::World::from_system(&cfg, seed)?;
    Ok((
        Box::new(otodrill_world::seam::SharedWorld::new(world)),
        ids,
        cfg.tracker.rate_hz,
    ))
}

fn duration(s: Option<f64>) -> anyhow::Result<Option<Duration>> {
    match s {
        Some(s) if !(s.is_finite() && s >= 0.0) => anyhow::bail!("--duration-s must be >= 0"),
        Some(s) => Ok(Some(Duration::from_secs_f64(s))),
        None => Ok(None),
    }
}

fn ready(line: &str) -> anyhow::Result<()> {
    let mut out = std::io::stdout().lock();
    writeln!(out, "{line}")?;
    out.flush()?;
    Ok(())
}

fn check_rate(rate_hz: f64) -> anyhow::Result<()> {
    if !(rate_hz.is_finite() && rate_hz > 0.0 && rate_hz <= 10_000.0) {
        anyhow::bail!("--rate-hz must be in (0, 10000]");
    }
    Ok(())
}

pub fn run(command: Command) -> anyhow::Result<()> {
    let stop = AtomicBool::new(false);
    match command {
        Command::Ndi(a) => {
            check_rate(a.rate_hz)?;
            let (truth, ids, rate) = truth(a.system.as_deref(), a.seed, a.rate_hz)?;
            let device = NdiDevice::new(NdiDeviceConfig::split(&ids, a.wired, rate), truth);
            let mut sim = match &a.tcp {
                Some(addr) => {
                    NdiSim::tcp(addr, device).with_context(|| format!("listen on {addr}"))?
                }
                None => NdiSim::pty(device).context("open a pseudo-terminal")?,
            };
            ready(&sim.address())?;
            sim.run(&stop, duration(a.duration_s)?)?;
            let s = sim.device().stats();
            eprintln!(
                "ndi sim: {} commands, {} error replies, {} frames served, {} hosts",
                s.commands,
                s.errors,
                s.frames_served,
                sim.connections()
            );
        }
        Command::Dtrack(a) => {
            check_rate(a.rate_hz)?;
            let (truth, ids, rate) = truth(a.system.as_deref(), a.seed, a.rate_hz)?;
            let mut cfg = DtrackSimConfig::new(ids, rate);
            cfg.ts2 = a.ts2;
            cfg.latency_us = (a.latency_ms.max(0.0) * 1000.0).round() as u32;
            cfg.day_offset_s = std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0.0, |d| (d.as_secs_f64()).rem_euclid(86_400.0));
            let mut sim = DtrackSim::new(&a.target, cfg, truth)
                .with_context(|| format!("send to {}", a.target))?;
            ready(&sim.target().to_string())?;
            sim.run(&stop, duration(a.duration_s)?)?;
            eprintln!("dtrack sim: {} frames sent", sim.sent());
        }
    }
    Ok(())
}
