//! `otodrill sim robot kuka-rsi|melfa`: the robot controllers' side of RSI and MXT as commands.
//! Each prints one line to stdout when it is ready (its own address), then runs in real time
//! until interrupted, until `--duration-s` has passed, or until the protocol ends it (RSI: Stop,
//! the Timeout limit or the correction monitor; MXT: END or MXTTOUT); a summary goes to stderr.

use std::io::Write;
use std::net::{SocketAddr, ToSocketAddrs};
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use anyhow::Context;
use otodrill_protocols::rsi::CorrectionMode;
use otodrill_sim::melfa::{MelfaSim, MelfaSimConfig};
use otodrill_sim::pose::PoseIntegrator;
use otodrill_sim::rsi::{LateCounting, RsiSim, RsiSimConfig};
use otodrill_sim::seam::RobotTruth;

#[derive(clap::Subcommand)]
pub enum Command {
    /// KUKA RSI controller: sends <Rob> to the RSI server at --target every cycle.
    KukaRsi(KukaArgs),
    /// Mitsubishi MELFA controller: listens for the workstation's MXT commands.
    Melfa(MelfaArgs),
}

/// RSI correction mode (`RSI_ON(#RELATIVE)` or `RSI_ON(#ABSOLUTE)`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Correction {
    /// Increments per cycle.
    Relative,
    /// Total offset since RSI_ON.
    Absolute,
}

/// The correction mode of a command: its `--correction` flag, else the system file's
/// `robot.correction_mode` (a path or a built-in name), else relative.
pub fn correction_mode(
    flag: Option<Correction>,
    system: Option<&str>,
) -> anyhow::Result<Correction> {
    if let Some(c) = flag {
        return Ok(c);
    }
    let Some(name) = system else {
        return Ok(Correction::Relative);
    };
    let cfg = otodrill_formats::system::SystemConfig::load(name)?;
    Ok(match cfg.robot.correction_mode {
        Some(otodrill_formats::system::CorrectionMode::Absolute) => Correction::Absolute,
        _ => Correction::Relative,
    })
}

impl From<Correction> for CorrectionMode {
    fn from(c: Correction) -> Self {
        match c {
            Correction::Relative => CorrectionMode::Relative,
            Correction::Absolute => CorrectionMode::Absolute,
        }
    }
}

#[derive(clap::Args)]
pub struct KukaArgs {
    /// The RSI server (the workstation), HOST:PORT.
    #[arg(long)]
    target: String,
    /// RSI cycle: 4 (#IPO_FAST) or 12 (#IPO).
    #[arg(long, default_value_t = 12.0)]
    cycle_ms: f64,
    /// Correction mode; default: the system file's `robot.correction_mode`, else relative.
    #[arg(long, value_enum)]
    correction: Option<Correction>,
    /// A system file (or `hannover` / `vanderbilt`): its `robot.correction_mode` applies, and
    /// the truth is that system's simulated world instead of a scripted robot.
    #[arg(long)]
    system: Option<String>,
    /// Seed of that world.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// The ETHERNET object's Timeout: late replies before RSI stops.
    #[arg(long, default_value_t = 100)]
    timeout_limit: u32,
    /// Count only consecutive late replies toward the Timeout (default: cumulative).
    #[arg(long)]
    consecutive: bool,
    /// Per-cycle clamp of the applied translation, mm.
    #[arg(long, default_value_t = 1.0)]
    max_step_mm: f64,
    /// Per-cycle clamp of the applied rotation, degrees.
    #[arg(long, default_value_t = 0.5)]
    max_step_deg: f64,
    /// Total correction beyond which RSI stops, mm.
    #[arg(long, default_value_t = 500.0)]
    max_offset_mm: f64,
    /// RKorr without HOLDON: a reply without RKorr means zero.
    #[arg(long)]
    no_holdon: bool,
    /// Stop after this many seconds.
    #[arg(long)]
    duration_s: Option<f64>,
}

#[derive(clap::Args)]
pub struct MelfaArgs {
    /// Address to listen on, HOST:PORT (a real controller: port 10000; 0 picks a free port).
    #[arg(long)]
    listen: String,
    /// MXT link cycle: 7.1 (CR750/CR751) or 3.5 (CR800-R/D).
    #[arg(long, default_value_t = 7.1)]
    cycle_ms: f64,
    /// MXTTOUT in cycles without a command before Mxt ends (default: wait forever).
    #[arg(long)]
    timeout_cycles: Option<u32>,
    /// Largest move toward the target per cycle, mm.
    #[arg(long, default_value_t = 2.0)]
    max_step_mm: f64,
    /// Largest rotation toward the target per cycle, degrees.
    #[arg(long, default_value_t = 1.0)]
    max_step_deg: f64,
    /// Stop after this many seconds.
    #[arg(long)]
    duration_s: Option<f64>,
    /// A system file (or `hannover` / `vanderbilt`) whose simulated world is the truth
    /// instead of a scripted robot.
    #[arg(long)]
    system: Option<String>,
    /// Seed of that world.
    #[arg(long, default_value_t = 1)]
    seed: u64,
}

/// A robot simulator's truth: the scripted pose integrator, or the world of `--system`.
enum Truth {
    Script(PoseIntegrator),
    World(otodrill_world::seam::SharedWorld),
}

impl RobotTruth for Truth {
    fn state(&mut self, now: otodrill_devices::TimeUs) -> otodrill_devices::RobotState {
        match self {
            Self::Script(p) => p.state(now),
            Self::World(w) => w.state(now),
        }
    }
    fn correct(&mut self, increment: &nalgebra::Vector6<f64>) {
        match self {
            Self::Script(p) => p.correct(increment),
            Self::World(w) => w.correct(increment),
        }
    }
}

impl Truth {
    /// The world of `system` when given (seeded), else the scripted KR 3 at home.
    fn of(system: Option<&str>, seed: u64) -> anyhow::Result<Self> {
        let Some(name) = system else {
            return Ok(Self::Script(PoseIntegrator::kr3_home()));
        };
        let cfg = otodrill_formats::system::SystemConfig::load(name)?;
        Ok(Self::World(otodrill_world::seam::SharedWorld::new(
            otodrill_world::world::World::from_system(&cfg, seed)?,
        )))
    }

    /// The offset the robot has moved since the start, [mm; rad] (scripted truth only).
    fn offset(&self) -> Option<nalgebra::Vector6<f64>> {
        match self {
            Self::Script(p) => Some(p.offset()),
            Self::World(_) => None,
        }
    }
}

fn resolve(addr: &str) -> anyhow::Result<SocketAddr> {
    addr.to_socket_addrs()
        .with_context(|| format!("{addr:?} is not HOST:PORT"))?
        .next()
        .with_context(|| format!("{addr:?} resolves to nothing"))
}

fn cycle_us(ms: f64) -> anyhow::Result<i64> {
    anyhow::ensure!(
        ms.is_finite() && ms > 0.0 && ms <= 1000.0,
        "--cycle-ms must be in (0, 1000]"
    );
    Ok((ms * 1000.0).round() as i64)
}

fn duration(s: Option<f64>) -> anyhow::Result<Option<Duration>> {
    s.map(|s| {
        anyhow::ensure!(s.is_finite() && s >= 0.0, "--duration-s must be >= 0");
        Ok(Duration::from_secs_f64(s))
    })
    .transpose()
}

fn ready(line: &str) -> anyhow::Result<()> {
    let mut out = std::io::stdout().lock();
    writeln!(out, "{line}")?;
    out.flush()?;
    Ok(())
}

pub fn run(command: Command) -> anyhow::Result<()> {
    let stop = AtomicBool::new(false);
    match command {
        Command::KukaRsi(a) => {
            let target = resolve(&a.target)?;
            let bind: SocketAddr = if target.ip().is_loopback() {
                "127.0.0.1:0".parse()?
            } else {
                "0.0.0.0:0".parse()?
            };
            let config = RsiSimConfig {
                cycle_us: cycle_us(a.cycle_ms)?,
                mode: correction_mode(a.correction, a.system.as_deref())?.into(),
                timeout_limit: a.timeout_limit,
                late_counting: if a.consecutive {
                    LateCounting::Consecutive
                } else {
                    LateCounting::Cumulative
                },
                holdon: !a.no_holdon,
                max_step_mm: a.max_step_mm,
                max_step_deg: a.max_step_deg,
                max_offset_mm: a.max_offset_mm,
                ..RsiSimConfig::default()
            };
            let mut sim = RsiSim::new(
                bind,
                target,
                config,
                Truth::of(a.system.as_deref(), a.seed)?,
            )
            .map_err(|e| anyhow::anyhow!("RSI simulator: {e}"))?;
            let local = sim.local_addr().map_err(|e| anyhow::anyhow!("{e}"))?;
            ready(&local.to_string())?;
            let end = sim.run_realtime(duration(a.duration_s)?, &stop);
            let s = sim.stats();
            let o = sim
                .truth()
                .offset()
                .unwrap_or_else(nalgebra::Vector6::zeros);
            eprintln!(
                "kuka-rsi sim: {end:?}; {} <Rob> sent, {} applied, {} late, {} wrong IPOC, {} malformed, {} clamped; offset [{:.4}, {:.4}, {:.4}] mm",
                s.sent, s.applied, s.late, s.wrong_ipoc, s.malformed, s.clamped, o[0], o[1], o[2]
            );
        }
        Command::Melfa(a) => {
            let listen = resolve(&a.listen)?;
            let config = MelfaSimConfig {
                cycle_us: cycle_us(a.cycle_ms)?,
                timeout_cycles: a.timeout_cycles,
                max_step_mm: a.max_step_mm,
                max_step_deg: a.max_step_deg,
                ..MelfaSimConfig::default()
            };
            let mut sim = MelfaSim::bind(listen, config, Truth::of(a.system.as_deref(), a.seed)?)
                .map_err(|e| anyhow::anyhow!("MELFA simulator on {listen}: {e}"))?;
            let local = sim.local_addr().map_err(|e| anyhow::anyhow!("{e}"))?;
            ready(&local.to_string())?;
            let end = sim.run_realtime(duration(a.duration_s)?, &stop);
            let s = sim.stats();
            let o = sim
                .truth()
                .offset()
                .unwrap_or_else(nalgebra::Vector6::zeros);
            eprintln!(
                "melfa sim: {end:?}; {} monitor packets, {} commands, {} moves, {} missed (TCount), {} malformed; offset [{:.4}, {:.4}, {:.4}] mm",
                s.sent, s.commands, s.moves, s.missed, s.malformed, o[0], o[1], o[2]
            );
        }
    }
    Ok(())
}
