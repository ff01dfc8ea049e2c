//! A system's robot and tracker simulators on one shared world, in real time, each on its own
//! thread and behind its real protocol: what `otodrill sim world` serves and what the
//! real-time tests and benchmarks drive the workstation against.
//!
//! Who listens follows the protocols: the KUKA controller sends to the workstation's RSI
//! server and the DTrack controller to its receiver (give the workstation's address); the
//! MELFA controller and the NDI tracker wait for the workstation (give where to listen;
//! port 0 takes a free one). Each function returns the address the simulator uses.

use std::net::{SocketAddr, ToSocketAddrs};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::thread::JoinHandle;
use std::time::Duration;

use otodrill_devices::MarkerId;
use otodrill_formats::system::{CorrectionMode, RobotKind, SystemConfig, TrackerKind};
use otodrill_protocols::rsi::CorrectionMode as RsiMode;
use otodrill_world::seam::SharedWorld;

use crate::dtrack::{DtrackSim, DtrackSimConfig};
use crate::latency::LatencySummary;
use crate::melfa::{MelfaSim, MelfaSimConfig};
use crate::ndi::{NdiDevice, NdiDeviceConfig, NdiSim, geometry_of};
use crate::rsi::{RsiSim, RsiSimConfig};
use crate::seam::RobotTruth;

/// Why a simulator could not start.
#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    #[error("{0:?} resolves to no address")]
    Address(String),
    #[error("{device} simulator at {at}: {message}")]
    Start {
        device: &'static str,
        at: String,
        message: String,
    },
}

fn start(device: &'static str, at: &str, e: impl std::fmt::Display) -> ServeError {
    ServeError::Start {
        device,
        at: at.to_string(),
        message: e.to_string(),
    }
}

fn addr(s: &str) -> Result<SocketAddr, ServeError> {
    s.to_socket_addrs()
        .ok()
        .and_then(|mut a| a.next())
        .ok_or_else(|| ServeError::Address(s.to_string()))
}

/// How a robot simulator ended: its final state and the workstation's reply latency.
#[derive(Debug, Clone)]
pub struct RobotEnd {
    pub state: String,
    pub latency: LatencySummary,
}

/// A simulated robot controller that runs on the wall clock and times the workstation's
/// replies.
pub trait Controller: Send + 'static {
    /// Runs until the controller ends, `stop` is set or `duration` has passed; how it ended.
    fn run(&mut self, duration: Option<Duration>, stop: &AtomicBool) -> String;
    fn latency(&self) -> LatencySummary;
}

impl<T: RobotTruth + Send + 'static> Controller for RsiSim<T> {
    fn run(&mut self, duration: Option<Duration>, stop: &AtomicBool) -> String {
        format!("{:?}", self.run_realtime(duration, stop))
    }
    fn latency(&self) -> LatencySummary {
        RsiSim::latency(self).summary()
    }
}

impl<T: RobotTruth + Send + 'static> Controller for MelfaSim<T> {
    fn run(&mut self, duration: Option<Duration>, stop: &AtomicBool) -> String {
        format!("{:?}", self.run_realtime(duration, stop))
    }
    fn latency(&self) -> LatencySummary {
        MelfaSim::latency(self).summary()
    }
}

/// Runs `sim` on its own thread; how it ended, when joined.
pub fn spawn_controller(
    mut sim: impl Controller,
    stop: Arc<AtomicBool>,
    duration: Option<Duration>,
) -> JoinHandle<RobotEnd> {
    std::thread::spawn(move || RobotEnd {
        state: sim.run(duration, &stop),
        latency: sim.latency(),
    })
}

/// A simulator running on its thread.
pub struct Served<T> {
    /// Where the simulator listens (MELFA, NDI), sends from (KUKA) or sends to (DTrack).
    pub address: String,
    pub thread: JoinHandle<T>,
}

/// The robot's link cycle of `cfg`, µs.
fn link_cycle_us(cfg: &SystemConfig) -> i64 {
    (cfg.robot.link_cycle_ms.unwrap_or(cfg.robot.cycle_ms) * 1e3).round() as i64
}

/// Runs the robot simulator of `cfg` on `world` until `stop` or `duration`: the KUKA controller
/// sends to `at`, the MELFA controller listens there.
pub fn robot(
    cfg: &SystemConfig,
    world: SharedWorld,
    at: &str,
    stop: Arc<AtomicBool>,
    duration: Option<Duration>,
) -> Result<Served<RobotEnd>, ServeError> {
    let cycle_us = link_cycle_us(cfg);
    let target = addr(at)?;
    match cfg.robot.kind {
        RobotKind::KukaRsi => {
            let mode = match cfg.robot.correction_mode {
                Some(CorrectionMode::Absolute) => RsiMode::Absolute,
                _ => RsiMode::Relative,
            };
            let bind: SocketAddr = if target.ip().is_loopback() {
                SocketAddr::from(([127, 0, 0, 1], 0))
            } else {
                SocketAddr::from(([0, 0, 0, 0], 0))
            };
            let config = RsiSimConfig {
                cycle_us,
                mode,
                ..RsiSimConfig::default()
            };
            let sim = RsiSim::new(bind, target, config, world).map_err(|e| start("RSI", at, e))?;
            let address = sim.local_addr().map_err(|e| start("RSI", at, e))?;
            Ok(Served {
                address: address.to_string(),
                thread: spawn_controller(sim, stop, duration),
            })
        }
        RobotKind::MelfaMxt => {
            let config = MelfaSimConfig {
                cycle_us,
                ..MelfaSimConfig::default()
            };
            let sim = MelfaSim::bind(target, config, world).map_err(|e| start("MELFA", at, e))?;
            let address = sim.local_addr().map_err(|e| start("MELFA", at, e))?;
            Ok(Served {
                address: address.to_string(),
                thread: spawn_controller(sim, stop, duration),
            })
        }
    }
}

/// Runs the tracker simulator of `cfg` on `world` (every tool of the system file; NDI tools
/// identified by their geometry) until `stop` or `duration`: DTrack sends to `at`, NDI listens
/// there (TCP).
pub fn tracker(
    cfg: &SystemConfig,
    world: SharedWorld,
    at: &str,
    stop: Arc<AtomicBool>,
    duration: Option<Duration>,
) -> Result<Served<std::io::Result<()>>, ServeError> {
    let ids: Vec<MarkerId> = cfg.tools.iter().map(|t| MarkerId(t.name.clone())).collect();
    let rate = cfg.tracker.rate_hz;
    match cfg.tracker.kind {
        TrackerKind::Dtrack => {
            let config = DtrackSimConfig::for_system(cfg);
            let mut sim =
                DtrackSim::new(at, config, Box::new(world)).map_err(|e| start("DTrack", at, e))?;
            Ok(Served {
                address: sim.target().to_string(),
                thread: std::thread::spawn(move || sim.run(&stop, duration)),
            })
        }
        TrackerKind::Ndi => {
            let config = NdiDeviceConfig::split(&ids, 0, rate).with_geometry(geometry_of(cfg));
            let device = NdiDevice::new(config, Box::new(world));
            let mut sim = NdiSim::tcp(at, device).map_err(|e| start("NDI", at, e))?;
            Ok(Served {
                address: sim.address(),
                thread: std::thread::spawn(move || sim.run(&stop, duration)),
            })
        }
    }
}
