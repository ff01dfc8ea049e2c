//! System files (`systems/*.toml`): which robot, tracker and tools a site has, and the filter
//! and controller parameters of the paper (sec. 3 and 5).
//!
//! Every number carries its unit in its key (`cycle_ms`, `rate_hz`, `noise_rms_mm`, ...).
//! Unknown keys are refused (`deny_unknown_fields`), so a typo is an error naming the key and
//! line, and [`SystemConfig::validate`] checks ranges and consistency, naming the key.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{FormatError, NO_FILE, read_text};

/// The whole system file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SystemConfig {
    pub name: String,
    #[serde(default)]
    pub description: String,
    pub robot: RobotConfig,
    pub tracker: TrackerConfig,
    #[serde(default)]
    pub tools: Vec<ToolConfig>,
    pub patient_filter: PatientFilterConfig,
    pub kalman: KalmanConfig,
    pub control: ControlConfig,
    #[serde(default)]
    pub igtl: Option<IgtlConfig>,
    /// How the simulator models this system (ignored when driving real devices).
    #[serde(default)]
    pub sim: crate::sim::SimConfig,
    /// The folder the file's relative paths (NDI tool definitions) resolve against: the system
    /// file's own; `None` for a built-in system, whose tool definitions are compiled in.
    #[serde(skip)]
    pub dir: Option<std::path::PathBuf>,
}

/// Robot interfaces otodrill speaks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RobotKind {
    /// KUKA RSI over Ethernet (XML over UDP); the controller sends, we reply
    /// (`docs/devices/kuka-rsi.md`).
    KukaRsi,
    /// Mitsubishi MELFA real-time external control `Mxt` (UDP, we send)
    /// (`docs/devices/melfa-mxt.md`).
    MelfaMxt,
}

/// RSI correction semantics, set in KRL by `RSI_ON(#ABSOLUTE)` or `RSI_ON(#RELATIVE)`:
/// `absolute` = total offset since `RSI_ON`, `relative` = an increment per cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CorrectionMode {
    Relative,
    Absolute,
}

/// The frame in which Cartesian corrections are expressed. Only the robot's BASE frame
/// (otodrill's `base`) is supported.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CorrectionFrame {
    Base,
}

/// Which frame the controller's TOOL frame is set to, i.e. what the corrections move:
/// `tcp` (the drill tip) or `ee` (the wrist / flange frame of paper sec. 4.3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CorrectionTool {
    Tcp,
    Ee,
}

/// `[robot]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotConfig {
    pub kind: RobotKind,
    /// Free text, e.g. "KUKA KR 3".
    #[serde(default)]
    pub model: String,
    /// `udp://ip:port`: for RSI the address we bind (the controller sends to it), for MELFA the
    /// controller's address we send to.
    pub url: String,
    /// RSI only: the controller's IP address. The server answers datagrams from it alone (any
    /// source port); without it, the first sender of a good datagram is kept.
    #[serde(default)]
    pub controller_ip: Option<std::net::IpAddr>,
    /// Period of the correction loop: one correction per cycle.
    pub cycle_ms: f64,
    /// Period of the link itself where it differs (MELFA: the MXT link runs faster than the
    /// 40 ms target period of the paper).
    #[serde(default)]
    pub link_cycle_ms: Option<f64>,
    /// RSI only.
    #[serde(default)]
    pub correction_mode: Option<CorrectionMode>,
    pub correction_frame: CorrectionFrame,
    pub correction_tool: CorrectionTool,
    /// Largest translation commanded in one cycle.
    pub max_step_mm: f64,
    /// Largest rotation commanded in one cycle.
    pub max_step_deg: f64,
    pub repeatability_mm: f64,
}

/// Tracker interfaces otodrill speaks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TrackerKind {
    /// ART DTrack2 UDP ASCII output (`docs/devices/art-dtrack.md`).
    Dtrack,
    /// NDI Combined API over serial or TCP (`docs/devices/ndi-polaris.md`).
    Ndi,
}

/// `[tracker]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrackerConfig {
    pub kind: TrackerKind,
    #[serde(default)]
    pub model: String,
    /// DTrack: `udp://ip:port` we bind. NDI: `serial:///dev/ttyUSB0?baud=115200` or
    /// `tcp://host:8765`.
    pub url: String,
    /// DTrack only: the IP address of the tracker's computer. The receiver takes datagrams
    /// from it alone; without it, the first sender of a good frame is kept.
    #[serde(default)]
    pub sender_ip: Option<std::net::IpAddr>,
    pub rate_hz: f64,
    /// How old a frame is when it arrives: the instant it describes to its arrival, ms.
    pub latency_ms: f64,
    /// RMS 3-D error of one marker.
    pub noise_rms_mm: f64,
}

/// What a tracked rigid body is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ToolRole {
    /// The drill's marker (`tool` frame).
    Tool,
    /// The patient's reference (`pat`).
    Patient,
    /// The marker on the robot base (`rob`).
    RobotBase,
    /// The tracked pointer used to touch fiducials.
    Pointer,
    /// Vanderbilt's calibration marker with a detent (paper sec. 4.3).
    Detent,
}

/// How the tracker names a body: a DTrack body id (0-based, an integer), or for NDI a port
/// handle (integer) or the path of the tool's ROM file (a string).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum TrackerId {
    Number(u32),
    Name(String),
}

/// `[[tools]]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ToolConfig {
    pub name: String,
    pub role: ToolRole,
    pub tracker_id: TrackerId,
    /// Marker centres in the body frame.
    #[serde(default)]
    pub markers_mm: Vec<[f64; 3]>,
    /// Pointer tip, or a detent marker's detent centre, in the body frame.
    #[serde(default)]
    pub tip_mm: Option<[f64; 3]>,
}

/// `[patient_filter]`: the adaptive low-pass filter of paper sec. 5.2.
///
/// The paper uses alpha in opposite senses: in eq. 7 (position) alpha weights the *previous*
/// value (0.9 = heavy), in eq. 9 (SLERP) it weights the *new* measurement (0.05 = heavy). The
/// keys keep both as written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PatientFilterConfig {
    /// Eq. 7, patient at rest (heavy filtering).
    pub static_alpha: f64,
    /// Eq. 7, patient moving (light filtering).
    pub moving_alpha: f64,
    /// Eq. 9, patient at rest (heavy filtering, so small).
    pub slerp_static_alpha: f64,
    /// Eq. 9, patient moving (light filtering, so large).
    pub slerp_moving_alpha: f64,
    /// Moving when the measurement is further than this from the last filtered pose.
    pub threshold_mm: f64,
    pub threshold_deg: f64,
}

/// `[kalman]`: the fusion filter of paper sec. 5.3.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct KalmanConfig {
    pub sample_time_s: f64,
    pub measurement_noise_mm: f64,
    pub process_noise_mm: f64,
    pub measurement_noise_deg: f64,
    pub process_noise_deg: f64,
}

/// `[control]`: the PI controllers of paper sec. 5.1 (correction = kp·e + ki·∫e dt).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControlConfig {
    /// Dimensionless.
    pub kp_position: f64,
    pub ki_position_per_s: f64,
    /// Dimensionless, on the vector part of the error quaternion.
    pub kp_orientation: f64,
    pub ki_orientation_per_s: f64,
}

/// `[igtl]`: the OpenIGTLink server for 3D Slicer.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IgtlConfig {
    #[serde(default = "default_igtl_port")]
    pub port: u16,
}

/// OpenIGTLink's customary port (3D Slicer's and PLUS's default).
pub const DEFAULT_IGTL_PORT: u16 = 18944;

fn default_igtl_port() -> u16 {
    DEFAULT_IGTL_PORT
}

/// A parsed `url` key.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Endpoint {
    Udp {
        host: String,
        port: u16,
    },
    Tcp {
        host: String,
        port: u16,
    },
    /// `baud` is the rate after the `COMM` switch; NDI devices start at 9600.
    Serial {
        device: String,
        baud: Option<u32>,
    },
}

/// Baud rates the NDI `COMM` command can select (ndicapi's `ndiCOMMHelper` codes 0-7 and A).
pub const NDI_BAUD_RATES: [u32; 9] = [
    9600, 14400, 19200, 38400, 57600, 115200, 230400, 921600, 1228739,
];

impl Endpoint {
    /// Parses `udp://host:port`, `tcp://host:port` (IPv6 hosts in brackets) or
    /// `serial:///dev/ttyX[?baud=N]`.
    pub fn parse(url: &str) -> Result<Self, String> {
        let (scheme, rest) = url.split_once("://").ok_or_else(|| {
            format!("{url:?} has no scheme; expected udp://, tcp:// or serial://")
        })?;
        match scheme {
            "udp" | "tcp" => {
                let (host, port) = rest
                    .rsplit_once(':')
                    .ok_or_else(|| format!("{url:?} has no port (host:port)"))?;
                let host = host.trim_start_matches('[').trim_end_matches(']');
                if host.is_empty() {
                    return Err(format!("{url:?} has no host"));
                }
                let port: u16 = port
                    .parse()
                    .ok()
                    .filter(|p| *p != 0)
                    .ok_or_else(|| format!("{url:?}: port {port:?} is not 1..=65535"))?;
                let host = host.to_string();
                Ok(if scheme == "udp" {
                    Self::Udp { host, port }
                } else {
                    Self::Tcp { host, port }
                })
            }
            "serial" => {
                let (device, query) = match rest.split_once('?') {
                    Some((d, q)) => (d, Some(q)),
                    None => (rest, None),
                };
                if !device.starts_with('/') {
                    return Err(format!(
                        "{url:?}: serial device must be an absolute path, e.g. serial:///dev/ttyUSB0"
                    ));
                }
                let baud = match query {
                    None => None,
                    Some(q) => {
                        let b = q
                            .strip_prefix("baud=")
                            .ok_or_else(|| format!("{url:?}: the only serial option is ?baud=N"))?;
                        Some(
                            b.parse::<u32>()
                                .map_err(|_| format!("{url:?}: baud {b:?} is not a number"))?,
                        )
                    }
                };
                Ok(Self::Serial {
                    device: device.to_string(),
                    baud,
                })
            }
            other => Err(format!(
                "{url:?}: unknown scheme {other:?}; expected udp, tcp or serial"
            )),
        }
    }
}

/// A validation failure: the dotted key and what is wrong with it.
#[derive(Debug, Clone, PartialEq)]
pub struct ConfigIssue {
    pub key: String,
    pub message: String,
}

pub(crate) fn issue(key: impl Into<String>, message: impl Into<String>) -> ConfigIssue {
    ConfigIssue {
        key: key.into(),
        message: message.into(),
    }
}

pub(crate) fn positive(key: &str, v: f64, max: f64, unit: &str) -> Result<(), ConfigIssue> {
    if v.is_finite() && v > 0.0 && v <= max {
        Ok(())
    } else {
        Err(issue(
            key,
            format!("{v} {unit} is out of range: must be > 0 and <= {max}"),
        ))
    }
}

pub(crate) fn non_negative(key: &str, v: f64, max: f64, unit: &str) -> Result<(), ConfigIssue> {
    if v.is_finite() && (0.0..=max).contains(&v) {
        Ok(())
    } else {
        Err(issue(
            key,
            format!("{v} {unit} is out of range: must be in [0, {max}]"),
        ))
    }
}

fn unit_interval(key: &str, v: f64) -> Result<(), ConfigIssue> {
    if v.is_finite() && (0.0..=1.0).contains(&v) {
        Ok(())
    } else {
        Err(issue(
            key,
            format!("{v} is out of range: a filter weight alpha must be in [0, 1]"),
        ))
    }
}

impl SystemConfig {
    /// Parses and validates TOML text; `origin` names it in errors.
    pub fn parse(text: &str, origin: &Path) -> Result<Self, FormatError> {
        let cfg: Self = toml::from_str(text).map_err(|e| FormatError::Toml {
            path: origin.to_path_buf(),
            message: e.to_string(),
        })?;
        cfg.validate().map_err(|i| FormatError::Config {
            path: origin.to_path_buf(),
            key: i.key,
            message: i.message,
        })?;
        Ok(cfg)
    }

    /// Parses and validates TOML text that came from no file.
    #[allow(clippy::should_implement_trait)] // also returns our error type, not FromStr's
    pub fn from_str(text: &str) -> Result<Self, FormatError> {
        Self::parse(text, Path::new(NO_FILE))
    }

    /// Reads and validates a system file; its relative paths resolve against its folder.
    pub fn from_path(path: &Path) -> Result<Self, FormatError> {
        let mut cfg = Self::parse(&read_text(path)?, path)?;
        cfg.dir = Some(
            path.parent()
                .map_or_else(|| std::path::PathBuf::from("."), Path::to_path_buf),
        );
        Ok(cfg)
    }

    /// The bytes of the tool-definition file `path` names (an NDI passive tool's
    /// `tracker_id`): relative to the system file's folder, or a built-in system's own.
    pub fn tool_definition(&self, path: &str) -> Result<Vec<u8>, FormatError> {
        match &self.dir {
            Some(d) => {
                // NDI tool definitions are at most 64 KiB (the driver refuses larger ones).
                crate::error::read_bounded(&d.join(path), 1 << 16)
            }
            None => embedded_tool_definition(path)
                .map(<[u8]>::to_vec)
                .ok_or_else(|| FormatError::Config {
                    path: format!("<embedded {}>", self.name).into(),
                    key: "tools.tracker_id".into(),
                    message: format!("{path:?} is not a tool definition of the built-in systems"),
                }),
        }
    }

    /// One of the system files compiled into the binary (see [`embedded`]), parsed.
    pub fn from_embedded(name: &str) -> Option<Result<Self, FormatError>> {
        let text = embedded(name)?;
        Some(Self::parse(
            text,
            Path::new(&format!("<embedded {name}.toml>")),
        ))
    }

    /// A built-in system by name (`hannover`, `vanderbilt`), else the system file at that path:
    /// what every command's `--system` takes.
    pub fn load(name_or_path: &str) -> Result<Self, FormatError> {
        match Self::from_embedded(name_or_path) {
            Some(c) => c,
            None => Self::from_path(Path::new(name_or_path)),
        }
    }

    /// The robot's `url`, parsed (validation has checked it).
    pub fn robot_endpoint(&self) -> Result<Endpoint, String> {
        Endpoint::parse(&self.robot.url)
    }

    /// The tracker's `url`, parsed (validation has checked it).
    pub fn tracker_endpoint(&self) -> Result<Endpoint, String> {
        Endpoint::parse(&self.tracker.url)
    }

    /// The first tool with `role`, if any.
    pub fn tool(&self, role: ToolRole) -> Option<&ToolConfig> {
        self.tools.iter().find(|t| t.role == role)
    }

    /// Checks ranges and consistency; the error names the first offending key.
    pub fn validate(&self) -> Result<(), ConfigIssue> {
        if self.name.trim().is_empty() {
            return Err(issue("name", "must not be empty"));
        }
        self.validate_robot()?;
        self.validate_tracker()?;
        self.validate_tools()?;
        self.validate_filters()?;
        self.sim.validate()?;
        let st = &self.sim.tracker;
        if st.jitter_rms_mm.hypot(st.drift_rms_mm) > self.tracker.noise_rms_mm + 1e-9 {
            return Err(issue(
                "sim.tracker.drift_rms_mm",
                format!(
                    "the jitter ({} mm) and the drift ({} mm) add in power to more than the tracker's accuracy, tracker.noise_rms_mm = {} mm",
                    st.jitter_rms_mm, st.drift_rms_mm, self.tracker.noise_rms_mm
                ),
            ));
        }
        if let Some(igtl) = &self.igtl
            && igtl.port == 0
        {
            return Err(issue(
                "igtl.port",
                "0 is not a port (OpenIGTLink uses 18944)",
            ));
        }
        Ok(())
    }

    fn validate_robot(&self) -> Result<(), ConfigIssue> {
        let r = &self.robot;
        positive("robot.cycle_ms", r.cycle_ms, 1000.0, "ms")?;
        let endpoint = Endpoint::parse(&r.url).map_err(|m| issue("robot.url", m))?;
        if !matches!(endpoint, Endpoint::Udp { .. }) {
            return Err(issue(
                "robot.url",
                format!("{:?}: both robot links are UDP (udp://ip:port)", r.url),
            ));
        }
        match r.kind {
            RobotKind::KukaRsi => {
                if r.cycle_ms != 4.0 && r.cycle_ms != 12.0 {
                    return Err(issue(
                        "robot.cycle_ms",
                        format!(
                            "{} ms: RSI runs at 4 ms (#IPO_FAST) or 12 ms (#IPO), docs/devices/kuka-rsi.md",
                            r.cycle_ms
                        ),
                    ));
                }
                if r.correction_mode.is_none() {
                    return Err(issue(
                        "robot.correction_mode",
                        "required for kind = \"kuka-rsi\": \"absolute\" (RSI_ON(#ABSOLUTE)) or \"relative\"",
                    ));
                }
                if r.link_cycle_ms.is_some() {
                    return Err(issue(
                        "robot.link_cycle_ms",
                        "RSI corrects every link cycle: give cycle_ms only",
                    ));
                }
            }
            RobotKind::MelfaMxt => {
                if r.controller_ip.is_some() {
                    return Err(issue(
                        "robot.controller_ip",
                        "applies to kind = \"kuka-rsi\" only: the MELFA driver sends to robot.url and takes replies from that address alone",
                    ));
                }
                if r.correction_mode.is_some() {
                    return Err(issue(
                        "robot.correction_mode",
                        "applies to kind = \"kuka-rsi\" only: MXT commands whole target poses (docs/devices/melfa-mxt.md)",
                    ));
                }
            }
        }
        if let Some(link) = r.link_cycle_ms {
            positive(
                "robot.link_cycle_ms",
                link,
                r.cycle_ms,
                "ms (at most cycle_ms)",
            )?;
        }
        positive("robot.max_step_mm", r.max_step_mm, 10.0, "mm per cycle")?;
        positive(
            "robot.max_step_deg",
            r.max_step_deg,
            5.0,
            "degrees per cycle",
        )?;
        positive("robot.repeatability_mm", r.repeatability_mm, 5.0, "mm")?;
        Ok(())
    }

    fn validate_tracker(&self) -> Result<(), ConfigIssue> {
        let t = &self.tracker;
        positive("tracker.rate_hz", t.rate_hz, 1000.0, "Hz")?;
        non_negative("tracker.latency_ms", t.latency_ms, 1000.0, "ms")?;
        non_negative("tracker.noise_rms_mm", t.noise_rms_mm, 10.0, "mm")?;
        let endpoint = Endpoint::parse(&t.url).map_err(|m| issue("tracker.url", m))?;
        match (t.kind, &endpoint) {
            (TrackerKind::Dtrack, Endpoint::Udp { .. }) => {}
            (TrackerKind::Ndi, _) if t.sender_ip.is_some() => {
                return Err(issue(
                    "tracker.sender_ip",
                    "applies to kind = \"dtrack\" only: NDI trackers are a serial line or a TCP connection we open",
                ));
            }
            (TrackerKind::Dtrack, _) => {
                return Err(issue(
                    "tracker.url",
                    "DTrack sends UDP: use udp://ADDRESS:5000 (this computer's address on the tracker's network, the port set in DTrack)",
                ));
            }
            (TrackerKind::Ndi, Endpoint::Serial { baud, .. }) => {
                if let Some(b) = baud.filter(|b| !NDI_BAUD_RATES.contains(b)) {
                    return Err(issue(
                        "tracker.url",
                        format!("baud {b} is not one NDI's COMM selects: {NDI_BAUD_RATES:?}"),
                    ));
                }
            }
            (TrackerKind::Ndi, Endpoint::Tcp { .. }) => {}
            (TrackerKind::Ndi, Endpoint::Udp { .. }) => {
                return Err(issue(
                    "tracker.url",
                    "NDI speaks over serial:///dev/... or tcp://host:8765, not UDP",
                ));
            }
        }
        Ok(())
    }

    fn validate_tools(&self) -> Result<(), ConfigIssue> {
        for (i, tool) in self.tools.iter().enumerate() {
            let key = |k: &str| format!("tools[{i}].{k}");
            if tool.name.trim().is_empty() {
                return Err(issue(key("name"), "must not be empty"));
            }
            if self.tools[..i].iter().any(|t| t.name == tool.name) {
                return Err(issue(
                    key("name"),
                    format!("{:?} is used by an earlier tool", tool.name),
                ));
            }
            if self.tools[..i]
                .iter()
                .any(|t| t.tracker_id == tool.tracker_id)
            {
                return Err(issue(
                    key("tracker_id"),
                    format!("{:?} is used by an earlier tool", tool.tracker_id),
                ));
            }
            match (&tool.tracker_id, self.tracker.kind) {
                (TrackerId::Name(_), TrackerKind::Dtrack) => {
                    return Err(issue(
                        key("tracker_id"),
                        "a DTrack body id is a number (0-based)",
                    ));
                }
                (TrackerId::Name(n), TrackerKind::Ndi) if n.trim().is_empty() => {
                    return Err(issue(
                        key("tracker_id"),
                        "give the ROM file path or the port handle",
                    ));
                }
                (TrackerId::Number(n), TrackerKind::Ndi) if *n == 0 || *n > 255 => {
                    return Err(issue(
                        key("tracker_id"),
                        format!("NDI port handle {n} is not 1..=255"),
                    ));
                }
                _ => {}
            }
            if !tool.markers_mm.is_empty() && tool.markers_mm.len() < 3 {
                return Err(issue(
                    key("markers_mm"),
                    "a rigid body needs at least 3 markers",
                ));
            }
            if tool.markers_mm.iter().flatten().any(|v| !v.is_finite()) {
                return Err(issue(key("markers_mm"), "non-finite coordinate"));
            }
            if let Some(tip) = tool.tip_mm {
                if !matches!(tool.role, ToolRole::Pointer | ToolRole::Detent) {
                    return Err(issue(
                        key("tip_mm"),
                        "only a pointer (its tip) or a detent marker (its detent) has one",
                    ));
                }
                if tip.iter().any(|v| !v.is_finite()) {
                    return Err(issue(key("tip_mm"), "non-finite coordinate"));
                }
            }
        }
        Ok(())
    }

    fn validate_filters(&self) -> Result<(), ConfigIssue> {
        let p = &self.patient_filter;
        unit_interval("patient_filter.static_alpha", p.static_alpha)?;
        unit_interval("patient_filter.moving_alpha", p.moving_alpha)?;
        unit_interval("patient_filter.slerp_static_alpha", p.slerp_static_alpha)?;
        unit_interval("patient_filter.slerp_moving_alpha", p.slerp_moving_alpha)?;
        if p.static_alpha < p.moving_alpha {
            return Err(issue(
                "patient_filter.static_alpha",
                format!(
                    "{} is below moving_alpha {}: in eq. 7 alpha weights the previous value, so the static (heavy) filter needs the larger alpha",
                    p.static_alpha, p.moving_alpha
                ),
            ));
        }
        if p.slerp_static_alpha > p.slerp_moving_alpha {
            return Err(issue(
                "patient_filter.slerp_static_alpha",
                format!(
                    "{} is above slerp_moving_alpha {}: in eq. 9 alpha weights the new measurement, so the static (heavy) filter needs the smaller alpha",
                    p.slerp_static_alpha, p.slerp_moving_alpha
                ),
            ));
        }
        positive("patient_filter.threshold_mm", p.threshold_mm, 100.0, "mm")?;
        positive(
            "patient_filter.threshold_deg",
            p.threshold_deg,
            90.0,
            "degrees",
        )?;

        let k = &self.kalman;
        positive("kalman.sample_time_s", k.sample_time_s, 1.0, "s")?;
        positive(
            "kalman.measurement_noise_mm",
            k.measurement_noise_mm,
            10.0,
            "mm",
        )?;
        positive("kalman.process_noise_mm", k.process_noise_mm, 10.0, "mm")?;
        positive(
            "kalman.measurement_noise_deg",
            k.measurement_noise_deg,
            10.0,
            "degrees",
        )?;
        positive(
            "kalman.process_noise_deg",
            k.process_noise_deg,
            10.0,
            "degrees",
        )?;

        let c = &self.control;
        non_negative("control.kp_position", c.kp_position, 1.0, "")?;
        non_negative(
            "control.ki_position_per_s",
            c.ki_position_per_s,
            100.0,
            "1/s",
        )?;
        non_negative("control.kp_orientation", c.kp_orientation, 1.0, "")?;
        non_negative(
            "control.ki_orientation_per_s",
            c.ki_orientation_per_s,
            100.0,
            "1/s",
        )?;
        Ok(())
    }
}

/// Names of the system files compiled into the binary.
pub const EMBEDDED_SYSTEMS: [&str; 2] = ["hannover", "vanderbilt"];

/// The tool definitions (NDI `.rom` images) of the built-in systems' passive tools, by the
/// path their `tracker_id` gives (`systems/rom/`, written by `otodrill sim tool-definitions`).
pub fn embedded_tool_definition(path: &str) -> Option<&'static [u8]> {
    match path {
        "rom/8700339.rom" => Some(include_bytes!("../../../systems/rom/8700339.rom")),
        "rom/patient.rom" => Some(include_bytes!("../../../systems/rom/patient.rom")),
        "rom/robot-base.rom" => Some(include_bytes!("../../../systems/rom/robot-base.rom")),
        "rom/pointer.rom" => Some(include_bytes!("../../../systems/rom/pointer.rom")),
        "rom/detent.rom" => Some(include_bytes!("../../../systems/rom/detent.rom")),
        _ => None,
    }
}

/// The text of a system file compiled into the binary (`"hannover"`, `"vanderbilt"`), the
/// defaults when no `--system` file is given.
pub fn embedded(name: &str) -> Option<&'static str> {
    match name {
        "hannover" => Some(include_str!("../../../systems/hannover.toml")),
        "vanderbilt" => Some(include_str!("../../../systems/vanderbilt.toml")),
        _ => None,
    }
}
