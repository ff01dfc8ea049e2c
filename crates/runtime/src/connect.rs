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

use otodrill_devices::{Robot, Tracker};
use otodrill_drivers::dtrack::{DtrackConfig, DtrackTracker};
use otodrill_drivers::melfa::{MelfaConfig, MelfaDriver};
use otodrill_drivers::ndi::{FaultLog, NdiConfig, NdiTracker, RomTool};
use otodrill_drivers::rsi::{Limited, RsiConfig, RsiServer};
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

/// `url` with `?peer=IP` when the system file names the one address to take datagrams from.
fn with_peer(url: String, peer: Option<std::net::IpAddr>) -> String {
    match peer {
        Some(ip) if !url.contains('?') => format!("{url}?peer={ip}"),
        _ => url,
    }
}

/// The robot's URL: `flag` (`--robot`) if given, else the system file's `robot.url` with its
/// `controller_ip` (a flag names its own `?peer=`: it replaces the address and its peer).
pub fn robot_url(flag: Option<&str>, cfg: &SystemConfig) -> Result<String, ConnectError> {
    if let Some(f) = flag {
        return Ok(f.to_string());
    }
    let scheme = match cfg.robot.kind {
        RobotKind::KukaRsi => "kuka-rsi",
        RobotKind::MelfaMxt => "melfa",
    };
    let url = system_url("robot", &cfg.robot.url, scheme)?;
    Ok(with_peer(url, cfg.robot.controller_ip))
}

/// The warning for a listening device URL that names no peer (`kuka-rsi://`, `dtrack://`
/// without `?peer=IP`): its driver keeps the first sender of a good datagram and ignores the
/// rest, so a stranger heard first would be the one answered.
pub fn unpinned_warning(url: &str) -> Option<String> {
    let key = match DeviceUrl::parse(url).ok()? {
        DeviceUrl::KukaRsi { peer: None, .. } => "[robot] controller_ip",
        DeviceUrl::Dtrack { peer: None, .. } => "[tracker] sender_ip",
        _ => return None,
    };
    Some(format!(
        "{url} names no peer: the first sender of a good datagram is kept and every other \
         address ignored; name the device with ?peer=IP or the system file's {key}"
    ))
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
    let url = system_url("tracker", url, scheme)?;
    Ok(with_peer(url, cfg.tracker.sender_ip))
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

/// What a robot driver is made with besides its URL.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotSpec {
    /// The controller's link cycle: RSI's cycle (12 or 4 ms), MXT's (7.1 or 3.5 ms).
    pub link_cycle_us: i64,
    /// KUKA only: the controller's `RSI_ON` mode.
    pub rsi_mode: RsiMode,
}

impl RobotSpec {
    /// The robot of a system file.
    pub fn of(cfg: &SystemConfig) -> Self {
        Self {
            link_cycle_us: link_cycle_us(cfg),
            rsi_mode: match cfg.robot.correction_mode {
                Some(CorrectionMode::Absolute) => RsiMode::Absolute,
                _ => RsiMode::Relative,
            },
        }
    }
}

/// A robot driver as made, for a command that needs its protocol's own counters (`jog`).
pub enum RobotDriver {
    Rsi(Box<RsiServer>),
    Melfa(Box<MelfaDriver>),
}

impl RobotDriver {
    /// The KUKA RSI server, if that is what was made.
    pub fn rsi(self) -> Option<Box<RsiServer>> {
        match self {
            Self::Rsi(d) => Some(d),
            Self::Melfa(_) => None,
        }
    }

    /// The MELFA MXT client, if that is what was made.
    pub fn melfa(self) -> Option<Box<MelfaDriver>> {
        match self {
            Self::Melfa(d) => Some(d),
            Self::Rsi(_) => None,
        }
    }

    /// The driver as the real-time link takes it.
    pub fn boxed(self) -> Box<dyn RealtimeRobot> {
        match self {
            Self::Rsi(d) => d,
            Self::Melfa(d) => d,
        }
    }
}

/// The robot driver for `url` (`kuka-rsi://` or `melfa://`) made with `spec`.
pub fn robot_driver(url: &str, spec: &RobotSpec) -> Result<RobotDriver, ConnectError> {
    match DeviceUrl::parse(url)? {
        DeviceUrl::KukaRsi { listen, peer } => {
            let config = RsiConfig {
                cycle_us: spec.link_cycle_us,
                mode: spec.rsi_mode,
                controller: peer,
                ..RsiConfig::default()
            };
            let server = RsiServer::bind(listen.as_str(), config).map_err(|e| open(url, e))?;
            Ok(RobotDriver::Rsi(Box::new(server)))
        }
        DeviceUrl::Melfa { robot } => {
            let bind = if robot.starts_with("127.") || robot.starts_with("localhost") {
                "127.0.0.1:0"
            } else {
                "0.0.0.0:0"
            };
            let config = MelfaConfig {
                link_cycle_us: spec.link_cycle_us,
                ..MelfaConfig::default()
            };
            let driver =
                MelfaDriver::connect(bind, robot.as_str(), config).map_err(|e| open(url, e))?;
            Ok(RobotDriver::Melfa(Box::new(driver)))
        }
        _ => Err(ConnectError::Kind {
            device: "robot",
            url: url.to_string(),
            kind: "a robot (kuka-rsi:// or melfa://)".into(),
        }),
    }
}

/// The robot driver for `url`, which must name the system's kind of robot, behind the system's
/// step limits (`robot.max_step_mm`, `robot.max_step_deg` per link cycle): whatever commands
/// it, set-up moves and the loop alike, no step beyond them reaches the controller.
pub fn robot(url: &str, cfg: &SystemConfig) -> Result<Box<dyn RealtimeRobot>, ConnectError> {
    let matches = matches!(
        (DeviceUrl::parse(url)?, cfg.robot.kind),
        (DeviceUrl::KukaRsi { .. }, RobotKind::KukaRsi)
            | (DeviceUrl::Melfa { .. }, RobotKind::MelfaMxt)
    );
    if !matches {
        return Err(ConnectError::Kind {
            device: "robot",
            url: url.to_string(),
            kind: format!("{:?}", cfg.robot.kind),
        });
    }
    Ok(match robot_driver(url, &RobotSpec::of(cfg))? {
        RobotDriver::Rsi(d) => Box::new(limited(cfg, *d)),
        RobotDriver::Melfa(d) => Box::new(limited(cfg, *d)),
    })
}

/// `robot` behind the system's step limits per link cycle.
pub fn limited<R: Robot>(cfg: &SystemConfig, robot: R) -> Limited<R> {
    Limited::new(
        robot,
        cfg.robot.max_step_mm,
        cfg.robot.max_step_deg.to_radians(),
    )
}

/// What a tracker driver is made with besides its URL.
#[derive(Debug, Clone, Default)]
pub struct TrackerSpec {
    /// The frame rate; default NDI 60 Hz, DTrack 25 Hz. Three periods without a frame and the
    /// tracker is lost.
    pub rate_hz: Option<f64>,
    /// How old a frame is when it arrives, µs.
    pub latency_us: i64,
    /// Names of numbered bodies: DTrack ids, NDI port handles (others keep the driver's names,
    /// `Body3`, `Tool0A`).
    pub numbered: Vec<(u32, String)>,
    /// NDI passive tools: their definition files, uploaded at the start.
    pub roms: Vec<RomTool>,
}

impl TrackerSpec {
    /// The tracker and tools of a system file.
    pub fn of(cfg: &SystemConfig) -> Result<Self, ConnectError> {
        let numbered = cfg
            .tools
            .iter()
            .filter_map(|t| match t.tracker_id {
                TrackerId::Number(n) => Some((n, t.name.clone())),
                TrackerId::Name(_) => None,
            })
            .collect();
        let roms = match cfg.tracker.kind {
            TrackerKind::Ndi => rom_tools(cfg).map_err(|e| open(&cfg.tracker.url, e))?,
            TrackerKind::Dtrack => Vec::new(),
        };
        Ok(Self {
            rate_hz: Some(cfg.tracker.rate_hz),
            latency_us: (cfg.tracker.latency_ms * 1e3).round() as i64,
            numbered,
            roms,
        })
    }
}

/// A tracker driver as made, for a command that needs its fault log (`track`).
pub enum TrackerDriver {
    Ndi(Box<NdiTracker>),
    Dtrack(Box<DtrackTracker>),
}

impl TrackerDriver {
    /// The NDI host, if that is what was made.
    pub fn ndi(self) -> Option<Box<NdiTracker>> {
        match self {
            Self::Ndi(d) => Some(d),
            Self::Dtrack(_) => None,
        }
    }

    /// The DTrack receiver, if that is what was made.
    pub fn dtrack(self) -> Option<Box<DtrackTracker>> {
        match self {
            Self::Dtrack(d) => Some(d),
            Self::Ndi(_) => None,
        }
    }

    /// The driver as the real-time link takes it.
    pub fn boxed(self) -> RealtimeTracker {
        match self {
            Self::Ndi(d) => d,
            Self::Dtrack(d) => d,
        }
    }

    pub fn tracker(&mut self) -> &mut dyn Tracker {
        match self {
            Self::Ndi(d) => d.as_mut(),
            Self::Dtrack(d) => d.as_mut(),
        }
    }

    /// The protocol faults the driver logged.
    pub fn faults_mut(&mut self) -> &mut FaultLog {
        match self {
            Self::Ndi(d) => d.faults_mut(),
            Self::Dtrack(d) => d.faults_mut(),
        }
    }
}

/// The tracker driver for `url` (`dtrack://`, `ndi-tcp://`, `ndi-serial://`) made with `spec`.
pub fn tracker_driver(url: &str, spec: TrackerSpec) -> Result<TrackerDriver, ConnectError> {
    match DeviceUrl::parse(url)? {
        DeviceUrl::Dtrack { listen, peer } => {
            if !spec.roms.is_empty() {
                return Err(open(url, "tool-definition files are for NDI trackers"));
            }
            let config = DtrackConfig {
                rate_hz: spec.rate_hz.unwrap_or(25.0),
                latency_us: spec.latency_us,
                names: spec.numbered,
                sender: peer,
            };
            let rx = DtrackTracker::bind(listen.as_str(), config).map_err(|e| open(url, e))?;
            Ok(TrackerDriver::Dtrack(Box::new(rx)))
        }
        u @ (DeviceUrl::NdiTcp { .. } | DeviceUrl::NdiSerial { .. }) => {
            let names = spec
                .numbered
                .into_iter()
                .map(|(h, n)| u8::try_from(h).map(|h| (h, n.clone())).map_err(|_| n))
                .collect::<Result<_, _>>()
                .map_err(ConnectError::Handle)?;
            let config = NdiConfig {
                rate_hz: spec.rate_hz.unwrap_or(60.0),
                latency_us: spec.latency_us,
                roms: spec.roms,
                names,
                ..NdiConfig::default()
            };
            let host = NdiTracker::connect(&u, config).map_err(|e| open(url, e))?;
            Ok(TrackerDriver::Ndi(Box::new(host)))
        }
        _ => Err(ConnectError::Kind {
            device: "tracker",
            url: url.to_string(),
            kind: "a tracker (dtrack://, ndi-tcp:// or ndi-serial://)".into(),
        }),
    }
}

/// The tracker driver for `url`, which must name the system's kind of tracker; its bodies named
/// by the system file's tools (NDI passive tools by their definition files).
pub fn tracker(url: &str, cfg: &SystemConfig) -> Result<RealtimeTracker, ConnectError> {
    let matches = matches!(
        (DeviceUrl::parse(url)?, cfg.tracker.kind),
        (DeviceUrl::Dtrack { .. }, TrackerKind::Dtrack)
            | (
                DeviceUrl::NdiTcp { .. } | DeviceUrl::NdiSerial { .. },
                TrackerKind::Ndi
            )
    );
    if !matches {
        return Err(ConnectError::Kind {
            device: "tracker",
            url: url.to_string(),
            kind: format!("{:?}", cfg.tracker.kind),
        });
    }
    tracker_driver(url, TrackerSpec::of(cfg)?).map(TrackerDriver::boxed)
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
        assert_eq!(
            robot_url(None, &h).unwrap(),
            "kuka-rsi://192.168.1.10:49152?peer=192.168.1.2"
        );
        assert_eq!(
            tracker_url(None, &h).unwrap(),
            "dtrack://192.168.2.10:5000?peer=192.168.2.2"
        );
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
        let flag = "kuka-rsi://127.0.0.1:0";
        assert_eq!(
            robot_url(Some(flag), &h).unwrap(),
            flag,
            "the flag's own peer"
        );
    }

    #[test]
    fn a_listening_url_without_a_peer_is_warned_of_once_named() {
        for url in ["kuka-rsi://127.0.0.1:0", "dtrack://127.0.0.1:5000"] {
            let w = unpinned_warning(url).expect("a warning");
            assert!(w.contains(url) && w.contains("?peer=IP"), "{w}");
        }
        for url in [
            "kuka-rsi://127.0.0.1:0?peer=127.0.0.1",
            "dtrack://127.0.0.1:5000?peer=127.0.0.1",
            "melfa://127.0.0.1:10000",
            "ndi-tcp://127.0.0.1:8765",
        ] {
            assert_eq!(unpinned_warning(url), None, "{url}");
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
