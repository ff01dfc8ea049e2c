//! The one place drivers are made: a device URL and the system file give a robot or a
//! tracker. URLs: `kuka-rsi://LISTEN:PORT` (the workstation is the RSI server),
//! `melfa://ROBOT:PORT`, `dtrack://LISTEN:PORT`, `ndi-tcp://HOST:PORT`,
//! `ndi-serial:///dev/ttyUSB0?baud=115200`. The URL's kind must be the system's; the tracker's
//! bodies are named by the system file's tools (NDI passive tools by their tool-definition files,
//! relative to the system file's folder).
//!
//! Adding a device is a driver and one arm here (docs/adding-a-device.md).

use otodrill_devices::Tracker;
use otodrill_drivers::dtrack::{DtrackConfig, DtrackTracker};
use otodrill_drivers::melfa::{MelfaConfig, MelfaDriver};
use otodrill_drivers::ndi::{NdiConfig, NdiTracker, RomTool};
use otodrill_drivers::rsi::{RsiConfig, RsiServer};
use otodrill_drivers::url::{DeviceUrl, UrlError};
use otodrill_formats::system::{CorrectionMode, RobotKind, SystemConfig, TrackerId, TrackerKind};
use otodrill_protocols::rsi::CorrectionMode as RsiMode;

use crate::realtime::RealtimeRobot;

/// Why a device could not be made.
#[derive(Debug, thiserror::Error)]
pub enum ConnectError {
    #[error(transparent)]
    Url(#[from] UrlError),
    #[error("{url}: the system's {device} is {kind}")]
    Kind {
        device: &'static str,
        url: String,
        kind: String,
    },
    #[error("{url}: {message}")]
    Open { url: String, message: String },
    #[error("tool {0:?}: an NDI port handle must be below 256")]
    Handle(String),
}

fn open(url: &str, e: impl std::fmt::Display) -> ConnectError {
    ConnectError::Open {
        url: url.to_string(),
        message: e.to_string(),
    }
}

/// The system's NDI passive tools: each one's definition file and name.
pub fn rom_tools(cfg: &SystemConfig) -> Result<Vec<RomTool>, otodrill_formats::FormatError> {
    cfg.tools
        .iter()
        .filter_map(|t| match &t.tracker_id {
            TrackerId::Name(rom) => Some((rom, t)),
            TrackerId::Number(_) => None,
        })
        .map(|(rom, t)| {
            Ok(RomTool {
                path: rom.into(),
                image: Some(cfg.tool_definition(rom)?),
                name: Some(t.name.clone()),
            })
        })
        .collect()
}

/// The robot's link cycle, µs.
fn link_cycle_us(cfg: &SystemConfig) -> i64 {
    (cfg.robot.link_cycle_ms.unwrap_or(cfg.robot.cycle_ms) * 1e3).round() as i64
}

/// The robot driver for `url`, which must name the system's kind of robot.
pub fn robot(url: &str, cfg: &SystemConfig) -> Result<Box<dyn RealtimeRobot>, ConnectError> {
    match (DeviceUrl::parse(url)?, cfg.robot.kind) {
        (DeviceUrl::KukaRsi { listen }, RobotKind::KukaRsi) => {
            let mode = match cfg.robot.correction_mode {
                Some(CorrectionMode::Absolute) => RsiMode::Absolute,
                _ => RsiMode::Relative,
            };
            let config = RsiConfig {
                cycle_us: link_cycle_us(cfg),
                mode,
                ..RsiConfig::default()
            };
            let server = RsiServer::bind(listen.as_str(), config).map_err(|e| open(url, e))?;
            Ok(Box::new(server))
        }
        (DeviceUrl::Melfa { robot }, RobotKind::MelfaMxt) => {
            let bind = if robot.starts_with("127.") || robot.starts_with("localhost") {
                "127.0.0.1:0"
            } else {
                "0.0.0.0:0"
            };
            let config = MelfaConfig {
                link_cycle_us: link_cycle_us(cfg),
                ..MelfaConfig::default()
            };
            let driver =
                MelfaDriver::connect(bind, robot.as_str(), config).map_err(|e| open(url, e))?;
            Ok(Box::new(driver))
        }
        (_, kind) => Err(ConnectError::Kind {
            device: "robot",
            url: url.to_string(),
            kind: format!("{kind:?}"),
        }),
    }
}

/// The tracker driver for `url`, which must name the system's kind of tracker; its bodies named
/// by the system file's tools (NDI passive tools by their definition files).
pub fn tracker(url: &str, cfg: &SystemConfig) -> Result<Box<dyn Tracker>, ConnectError> {
    let rate_hz = cfg.tracker.rate_hz;
    let latency_us = (cfg.tracker.latency_ms * 1e3).round() as i64;
    let numbered = || {
        cfg.tools.iter().filter_map(|t| match t.tracker_id {
            TrackerId::Number(n) => Some((n, t.name.clone())),
            TrackerId::Name(_) => None,
        })
    };
    match (DeviceUrl::parse(url)?, cfg.tracker.kind) {
        (DeviceUrl::Dtrack { listen }, TrackerKind::Dtrack) => {
            let config = DtrackConfig {
                rate_hz,
                latency_us,
                names: numbered().collect(),
            };
            let rx = DtrackTracker::bind(listen.as_str(), config).map_err(|e| open(url, e))?;
            Ok(Box::new(rx))
        }
        (u @ (DeviceUrl::NdiTcp { .. } | DeviceUrl::NdiSerial { .. }), TrackerKind::Ndi) => {
            let roms = rom_tools(cfg).map_err(|e| open(url, e))?;
            let names = numbered()
                .map(|(h, n)| u8::try_from(h).map(|h| (h, n.clone())).map_err(|_| n))
                .collect::<Result<_, _>>()
                .map_err(ConnectError::Handle)?;
            let config = NdiConfig {
                rate_hz,
                latency_us,
                roms,
                names,
                ..NdiConfig::default()
            };
            let host = NdiTracker::connect(&u, config).map_err(|e| open(url, e))?;
            Ok(Box::new(host))
        }
        (_, kind) => Err(ConnectError::Kind {
            device: "tracker",
            url: url.to_string(),
            kind: format!("{kind:?}"),
        }),
    }
}
