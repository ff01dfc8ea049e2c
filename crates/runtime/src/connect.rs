//! The one place drivers are made: a device URL and the system file give a robot or a
//! tracker. URLs: `kuka-rsi://LISTEN:PORT` (the workstation is the RSI server),
//! `melfa://ROBOT:PORT`, `dtrack://LISTEN:PORT`, `ndi-tcp://HOST:PORT`,
//! `ndi-serial:///dev/ttyUSB0?baud=115200`. The URL's kind must be the system's; the tracker's
//! bodies are named by the system file's tools (NDI passive tools by their tool-definition files,
//! relative to the system file's folder).
//!
//! Without a URL on the command line the system file's (`robot.url`, `tracker.url`:
//! `udp://`, `tcp://` or `serial://` addresses) is used, in this syntax for its kind
//! ([`robot_url`], [`tracker_url`]).
//!
//! Adding a device is a driver and one arm here (docs/adding-a-device.md).

use otodrill_drivers::dtrack::{DtrackConfig, DtrackTracker};
use otodrill_drivers::melfa::{MelfaConfig, MelfaDriver};
use otodrill_drivers::ndi::{NdiConfig, NdiTracker, RomTool};
use otodrill_drivers::rsi::{RsiConfig, RsiServer};
use otodrill_drivers::url::{DeviceUrl, UrlError};
use otodrill_formats::system::{CorrectionMode, RobotKind, SystemConfig, TrackerId, TrackerKind};
use otodrill_protocols::rsi::CorrectionMode as RsiMode;

use crate::realtime::{RealtimeRobot, RealtimeTracker};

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

/// A system file's device address (`udp://HOST:PORT`, `tcp://HOST:PORT`, `serial:///dev/...`)
/// in the factory's syntax for the device's kind; one already in that syntax is kept.
fn system_url(device: &'static str, url: &str, scheme: &str) -> Result<String, ConnectError> {
    let rest = match url.split_once("://") {
        Some(("udp" | "tcp" | "serial", rest)) => rest,
        Some((s, _)) if s == scheme => return Ok(url.to_string()),
        _ => {
            return Err(ConnectError::Kind {
                device,
                url: url.to_string(),
                kind: format!("{scheme} (the system file's url)"),
            });
        }
    };
    Ok(format!("{scheme}://{rest}"))
}

/// The robot's URL: `flag` (`--robot`) if given, else the system file's `robot.url`.
pub fn robot_url(flag: Option<&str>, cfg: &SystemConfig) -> Result<String, ConnectError> {
    if let Some(f) = flag {
        return Ok(f.to_string());
    }
    let scheme = match cfg.robot.kind {
        RobotKind::KukaRsi => "kuka-rsi",
        RobotKind::MelfaMxt => "melfa",
    };
    system_url("robot", &cfg.robot.url, scheme)
}

/// The tracker's URL: `flag` (`--tracker`) if given, else the system file's `tracker.url`.
pub fn tracker_url(flag: Option<&str>, cfg: &SystemConfig) -> Result<String, ConnectError> {
    if let Some(f) = flag {
        return Ok(f.to_string());
    }
    let url = &cfg.tracker.url;
    let scheme = match (cfg.tracker.kind, url.split_once("://").map(|(s, _)| s)) {
        (TrackerKind::Dtrack, _) => "dtrack",
        (TrackerKind::Ndi, Some("serial" | "ndi-serial")) => "ndi-serial",
        (TrackerKind::Ndi, _) => "ndi-tcp",
    };
    system_url("tracker", url, scheme)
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
pub fn tracker(url: &str, cfg: &SystemConfig) -> Result<RealtimeTracker, ConnectError> {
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

#[cfg(test)]
mod tests {
    use super::*;

    fn system(name: &str) -> SystemConfig {
        SystemConfig::from_embedded(name)
            .and_then(Result::ok)
            .expect("an embedded system")
    }

    #[test]
    fn the_system_files_addresses_are_the_default_urls_and_a_flag_overrides_them() {
        let h = system("hannover");
        assert_eq!(robot_url(None, &h).unwrap(), "kuka-rsi://0.0.0.0:49152");
        assert_eq!(tracker_url(None, &h).unwrap(), "dtrack://0.0.0.0:5000");
        let v = system("vanderbilt");
        assert_eq!(robot_url(None, &v).unwrap(), "melfa://192.168.0.20:10000");
        assert_eq!(
            tracker_url(None, &v).unwrap(),
            "ndi-serial:///dev/ttyUSB0?baud=115200"
        );
        let flag = "ndi-tcp://127.0.0.1:8765";
        assert_eq!(tracker_url(Some(flag), &v).unwrap(), flag);
        for url in [robot_url(None, &h), tracker_url(None, &v)] {
            DeviceUrl::parse(&url.unwrap()).expect("the factory's syntax");
        }
    }

    #[test]
    fn a_system_url_of_another_kind_is_refused_naming_it() {
        let mut h = system("hannover");
        h.robot.url = "melfa://10.0.0.1:10000".into();
        let e = robot_url(None, &h).unwrap_err().to_string();
        assert!(e.contains("melfa://10.0.0.1:10000"), "{e}");
    }
}
