//! `otodrill run --system FILE --plan FILE [--registration FILE] [--calibration FILE...]
//! --robot URL --tracker URL`: the loop in real time against real devices (issue 5, item 8),
//! recorded to MCAP, optionally streamed to 3D Slicer over OpenIGTLink. See docs/run.md.
//!
//! Setup, in order: the devices connect, the robot's first message arrives (the robot holds),
//! the pointer's steps make what the files do not give (the registration, `tool_T_tcp`;
//! [`super::run_guided`]), the robot base is calibrated by turning the TCP through a few poses unless the calibration
//! files give `rob_T_base`, the tracker is recorded still for `--static-s` (the fusion's R, and
//! the drill's roll about its axis), then the loop runs from time zero until the procedure is
//! done or faulted, or `--duration-s`, or the operator quits; the robot is then told to stop.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use nalgebra::{Isometry3, UnitQuaternion, Vector3};
use otodrill_algorithms::calibration::{self as cal, HandEyeOptions, pair_by_time};
use otodrill_algorithms::kalman::Components;
use otodrill_algorithms::trajectory::Channel;
use otodrill_devices::{MarkerId, RobotCommand, TimeUs, Tracker, TrackerFrame};
use otodrill_drivers::dtrack::{DtrackConfig, DtrackTracker};
use otodrill_drivers::igtl::IgtlServer;
use otodrill_drivers::melfa::{MelfaConfig, MelfaDriver};
use otodrill_drivers::ndi::{NdiConfig, NdiTracker, RomTool};
use otodrill_drivers::rsi::{RsiConfig, RsiServer};
use otodrill_drivers::url::DeviceUrl;
use otodrill_experiments::procedures::HAND_EYE_TURNS_RAD;
use otodrill_formats::markups::{Trajectory, read_plan};
use otodrill_formats::system::{
    CorrectionMode, RobotKind, SystemConfig, ToolRole, TrackerId, TrackerKind,
};
use otodrill_geometry::Transform;
use otodrill_geometry::frames::{Base, Cam, Ee, Img, Pat, Rob, Tcp, Tool};
use otodrill_protocols::rsi::CorrectionMode as RsiMode;
use otodrill_runtime::cycle::{ControlLoop, Setup};
use otodrill_runtime::hmi::{HmiInput, KeyboardConfig, Operator};
use otodrill_runtime::link::{Link, Tap};
use otodrill_runtime::procedure::{Event, Procedure, QualityGates};
use otodrill_runtime::realtime::{AtRest, Realtime, RealtimeRobot, Spindle, StepLimits};
use otodrill_runtime::record::Recorder;
use otodrill_runtime::terminal::TerminalOperator;
use otodrill_runtime::virtual_time::{
    RunSummary, fusion_from_static, loop_config, run as run_loop, steady_operator,
};
use serde_json::{Value, json};

use super::run_guided::{self, GuidedArgs, GuidedPlan};
use super::run_stream::{Stream, Watched, bind_igtl};
use crate::output;

/// The robot base's calibration turns the TCP through the first this many of the experiments'
/// hand-eye orientations ([`HAND_EYE_TURNS_RAD`]: the start and turns about x, y, z and two
/// oblique axes)...
const BASE_POSES: usize = 6;
/// ...scaled to turns of 5 to 7 degrees, which the solver resolves well above the tracker's
/// noise: 45 degrees of motion in all, about 12 s with the rests at Hannover's step limit
/// (4.2 degrees/s).
const BASE_TURN_SCALE: f64 = 0.6;
/// Tracker frames kept at each pose of the base's calibration.
const BASE_FRAMES_PER_POSE: usize = 4;
/// How long the robot may take to come to rest, and the tracker to deliver those frames.
const BASE_REST_TIMEOUT: Duration = Duration::from_secs(3);

#[derive(clap::Args)]
#[command(after_help = "\
--registration: the JSON `otodrill register --fixed IMAGE_POINTS --moving PATIENT_POINTS \
--target PATIENT_TARGETS` prints (its matrix is img_T_pat; the gates need fre_rms_mm and \
predicted_tre_rms_mm). --calibration: the JSON of `otodrill calibrate two-bit` or `detent` \
(tool_T_tcp) and of `otodrill calibrate hand-eye --base-marker ...` (rob_T_base), as two \
--calibration files, or one file holding one object with both outputs' keys or an array of \
the two outputs. Without rob_T_base, run calibrates the robot base itself once the robot answers: \
it turns the drill about its tip through 6 orientations (up to 7 degrees, at the system's step \
limits; about 12 s on Hannover), records the robot's poses and the drill and base markers at \
rest, solves hand-eye and gates the residual (2 mm); the summary's rob_T_base says so. Keep the \
drill clear of the patient and both markers in view. Without --registration (give --fiducials) \
or without tool_T_tcp (two-bit: give --bit-lengths-mm; detent where the system has a detent \
marker), run prompts on stderr for the pointer's steps once the robot answers and takes them \
from the tracker stream: the pointer pivoted in a divot, each fiducial touched and held still \
for a second, the two bits' balls touched or the detent pivoted on the drill's tip and shaft \
(docs/run.md).

--operator script:SPEED_MM_S holds the hold-to-run control from the start at that speed; \
--operator keyboard reads the terminal (j/down advance, k/up back, held keys repeat; +/- speed; \
q, Ctrl-C or Ctrl-D stop the robot and end the run).")]
pub struct Args {
    /// A system file, or `hannover` / `vanderbilt`.
    #[arg(long)]
    system: String,
    /// The plan: a 3D Slicer markups file (.mrk.json), one Line per trajectory (point 0 the
    /// entry, point 1 the target, in image coordinates).
    #[arg(long)]
    plan: PathBuf,
    /// The trajectory to drill, by its label (default: the first).
    #[arg(long)]
    trajectory: Option<String>,
    /// The output of `otodrill register`.
    #[arg(long)]
    registration: Option<PathBuf>,
    /// The output of `otodrill calibrate ...` (repeatable; see below).
    #[arg(long)]
    calibration: Vec<PathBuf>,
    /// The robot: kuka-rsi://LISTEN_ADDR:PORT (we are the RSI server) or melfa://ROBOT:PORT.
    #[arg(long)]
    robot: String,
    /// The tracker: dtrack://LISTEN_ADDR:PORT, ndi-tcp://HOST:PORT or
    /// ndi-serial:///dev/ttyUSB0?baud=115200.
    #[arg(long)]
    tracker: String,
    /// script:SPEED_MM_S or keyboard.
    #[arg(long, default_value = "keyboard")]
    operator: String,
    /// Stop after this many seconds of the loop (default: until done, faulted or quit).
    #[arg(long)]
    duration_s: Option<f64>,
    /// The loop's MCAP recording (default: OUT/run.mcap).
    #[arg(long)]
    record: Option<PathBuf>,
    /// The folder of the default recording.
    #[arg(long, default_value = ".")]
    out: PathBuf,
    /// Stream the poses and the plan over OpenIGTLink on this port (0: a free one).
    #[arg(long)]
    igtl_port: Option<u16>,
    /// The OpenIGTLink server's address.
    #[arg(long, default_value = "127.0.0.1")]
    igtl_host: String,
    /// Wait this long for the robot's first message, s.
    #[arg(long, default_value_t = 30.0)]
    connect_timeout_s: f64,
    /// The static recording before the loop (the robot holding), s.
    #[arg(long, default_value_t = 2.0)]
    static_s: f64,
    /// Time from switching the spindle on to its set speed, s (no speed is measured).
    #[arg(long, default_value_t = 2.0)]
    spin_up_s: f64,
    /// The fusion: `paper` (sec. 5.3) or `improved` (every improvement).
    #[arg(long, default_value = "improved")]
    filter: String,
    #[command(flatten)]
    guided: GuidedArgs,
}

/// A number of seconds from the command line as a duration.
fn seconds(what: &str, s: f64) -> anyhow::Result<Duration> {
    anyhow::ensure!(
        s.is_finite() && s >= 0.0,
        "--{what} must be a number of seconds >= 0, got {s}"
    );
    Ok(Duration::from_secs_f64(s))
}

/// The operator's source, before the devices connect.
enum OperatorSpec {
    Script(f64),
    Keyboard,
}

fn parse_operator(s: &str) -> anyhow::Result<OperatorSpec> {
    if s == "keyboard" {
        use std::io::IsTerminal;
        anyhow::ensure!(
            std::io::stdin().is_terminal(),
            "--operator keyboard needs a terminal on standard input (or use script:SPEED_MM_S)"
        );
        return Ok(OperatorSpec::Keyboard);
    }
    let speed = s
        .strip_prefix("script:")
        .and_then(|v| v.parse::<f64>().ok())
        .filter(|v| v.is_finite() && *v >= 0.0);
    match speed {
        Some(v) => Ok(OperatorSpec::Script(v)),
        None => bail!("--operator {s:?}: expected script:SPEED_MM_S (a speed >= 0) or keyboard"),
    }
}

/// The trajectory called `name`, or the plan's first.
fn pick_trajectory(plan: &Path, name: Option<&str>) -> anyhow::Result<Trajectory> {
    let all = read_plan(plan).with_context(|| format!("reading the plan {}", plan.display()))?;
    let found = match name {
        Some(n) => all.iter().find(|t| t.label == n),
        None => all.first(),
    };
    let labels: Vec<&str> = all.iter().map(|t| t.label.as_str()).collect();
    found.cloned().with_context(|| match name {
        Some(n) => format!(
            "{} has no trajectory {n:?} (it has {labels:?})",
            plan.display()
        ),
        None => format!("{} has no trajectory", plan.display()),
    })
}

fn read_json(path: &Path) -> anyhow::Result<Value> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("{}: not JSON", path.display()))
}

fn number(v: &Value, key: &str, path: &Path) -> anyhow::Result<f64> {
    v.get(key)
        .and_then(Value::as_f64)
        .with_context(|| format!("{}: no number {key:?}", path.display()))
}

fn matrix<A: otodrill_geometry::Frame, B: otodrill_geometry::Frame>(
    v: &Value,
    key: &str,
    path: &Path,
) -> anyhow::Result<Transform<A, B>> {
    let rows: [[f64; 4]; 4] = serde_json::from_value(v[key].clone())
        .with_context(|| format!("{}: {key:?} is not a 4x4 matrix", path.display()))?;
    Transform::from_rows(&rows).with_context(|| format!("{}: {key:?}", path.display()))
}

/// What the registration established, from a file or made here.
pub(super) struct Registration {
    pub pat_t_img: Transform<Pat, Img>,
    pub fre_mm: f64,
    pub predicted_tre_mm: f64,
    /// The summary's account of it.
    pub summary: Value,
}

fn read_registration(path: &Path) -> anyhow::Result<Registration> {
    let v = read_json(path)?;
    let img_t_pat: Transform<Img, Pat> = matrix(&v, "matrix", path)?;
    let tre: Vec<f64> = serde_json::from_value(v["predicted_tre_rms_mm"].clone())
        .with_context(|| format!("{}: predicted_tre_rms_mm", path.display()))?;
    let Some(predicted_tre_mm) = tre.iter().copied().reduce(f64::max) else {
        bail!(
            "{}: no predicted TRE: run `otodrill register` with --target (the plan's targets \
             in the patient frame)",
            path.display()
        );
    };
    Ok(Registration {
        pat_t_img: img_t_pat.inverse(),
        fre_mm: number(&v, "fre_rms_mm", path)?,
        predicted_tre_mm,
        summary: json!({
            "matrix": img_t_pat.to_rows(),
            "fre_rms_mm": number(&v, "fre_rms_mm", path)?,
            "predicted_tre_rms_mm": tre,
            "made_here": false,
            "file": path.display().to_string(),
        }),
    })
}

/// The drill's calibration, from a file or made here.
pub(super) struct Drill {
    pub tool_t_tcp: Transform<Tool, Tcp>,
    /// The gated residual: two-bit `|length_check_mm|`, detent `tip_rms_mm`.
    pub rms_mm: f64,
    /// The summary's account of it.
    pub summary: Value,
}

/// What the calibration files established (`None`: `run` makes it).
struct Calibration {
    drill: Option<Drill>,
    base: Option<BaseCalibration>,
}

/// The robot base's calibration, from a file or made here.
#[derive(Debug, Clone)]
struct BaseCalibration {
    rob_t_base: Transform<Rob, Base>,
    /// The hand-eye loop's RMS translation residual, mm (the gated number).
    residual_mm: f64,
    /// How `run` measured it, when it did.
    measured: Option<Measured>,
}

/// How `run` calibrated the robot base.
#[derive(Debug, Clone, Copy)]
struct Measured {
    rotation_residual_deg: f64,
    poses: usize,
    samples: usize,
    seconds: f64,
}

/// The calibration outputs in `v`: one object, or an array of them.
fn calibration_objects(v: Value) -> Vec<Value> {
    match v {
        Value::Array(a) => a,
        other => vec![other],
    }
}

/// The drill's calibration in `v`, if it has one: `tool_T_tcp` with its residual (two-bit:
/// the length check, as the experiments gate it; detent: the tip pivot's RMS).
fn drill_calibration(v: &Value, path: &Path) -> anyhow::Result<Option<Drill>> {
    if v.get("tool_T_tcp").is_none() {
        return Ok(None);
    }
    let rms_mm = match (v.get("length_check_mm"), v.get("tip_rms_mm")) {
        (Some(_), _) => number(v, "length_check_mm", path)?.abs(),
        (None, Some(_)) => number(v, "tip_rms_mm", path)?,
        (None, None) => bail!(
            "{}: tool_T_tcp without length_check_mm (two-bit) or tip_rms_mm (detent)",
            path.display()
        ),
    };
    let tool_t_tcp: Transform<Tool, Tcp> = matrix(v, "tool_T_tcp", path)?;
    Ok(Some(Drill {
        tool_t_tcp,
        rms_mm,
        summary: json!({
            "tool_T_tcp": tool_t_tcp.to_rows(),
            "residual_mm": rms_mm,
            "made_here": false,
            "file": path.display().to_string(),
        }),
    }))
}

/// The base marker's calibration in `v`, if it has one.
fn base_calibration(v: &Value, path: &Path) -> anyhow::Result<Option<BaseCalibration>> {
    if v.get("rob_T_base").is_none() {
        return Ok(None);
    }
    Ok(Some(BaseCalibration {
        rob_t_base: matrix(v, "rob_T_base", path)?,
        residual_mm: number(v, "translation_residual_mm", path)?,
        measured: None,
    }))
}

/// Sets `slot` once; a second value is an error.
fn once<T>(slot: &mut Option<T>, value: Option<T>, what: &str) -> anyhow::Result<()> {
    match (slot.is_some(), value) {
        (true, Some(_)) => bail!("two --calibration outputs give {what}"),
        (false, Some(v)) => *slot = Some(v),
        (_, None) => {}
    }
    Ok(())
}

fn read_calibration(paths: &[PathBuf]) -> anyhow::Result<Calibration> {
    let (mut drill, mut base) = (None, None);
    for path in paths {
        for v in calibration_objects(read_json(path)?) {
            once(&mut drill, drill_calibration(&v, path)?, "tool_T_tcp")?;
            once(&mut base, base_calibration(&v, path)?, "rob_T_base")?;
        }
    }
    Ok(Calibration { drill, base })
}

/// The tracker's names of the drill's, the robot base's and the patient's markers.
fn role_markers(cfg: &SystemConfig) -> anyhow::Result<[MarkerId; 3]> {
    let find = |role: ToolRole, what: &str| {
        cfg.tools
            .iter()
            .find(|t| t.role == role)
            .map(|t| MarkerId(t.name.clone()))
            .with_context(|| format!("the system file has no [[tools]] with role = \"{what}\""))
    };
    Ok([
        find(ToolRole::Tool, "tool")?,
        find(ToolRole::RobotBase, "robot-base")?,
        find(ToolRole::Patient, "patient")?,
    ])
}

/// The robot driver for `url`, which must be the system's kind of robot.
fn connect_robot(url: &str, cfg: &SystemConfig) -> anyhow::Result<Box<dyn RealtimeRobot>> {
    let link_us = (cfg.robot.link_cycle_ms.unwrap_or(cfg.robot.cycle_ms) * 1e3).round() as i64;
    match (DeviceUrl::parse(url)?, cfg.robot.kind) {
        (DeviceUrl::KukaRsi { listen }, RobotKind::KukaRsi) => {
            let mode = match cfg.robot.correction_mode {
                Some(CorrectionMode::Absolute) => RsiMode::Absolute,
                _ => RsiMode::Relative,
            };
            let config = RsiConfig {
                cycle_us: link_us,
                mode,
                ..RsiConfig::default()
            };
            let server = RsiServer::bind(listen.as_str(), config)
                .map_err(|e| anyhow::anyhow!("RSI server on {listen}: {e}"))?;
            Ok(Box::new(server))
        }
        (DeviceUrl::Melfa { robot }, RobotKind::MelfaMxt) => {
            let bind = if robot.starts_with("127.") || robot.starts_with("localhost") {
                "127.0.0.1:0"
            } else {
                "0.0.0.0:0"
            };
            let config = MelfaConfig {
                link_cycle_us: link_us,
                ..MelfaConfig::default()
            };
            let driver = MelfaDriver::connect(bind, robot.as_str(), config)
                .map_err(|e| anyhow::anyhow!("MELFA at {robot}: {e}"))?;
            Ok(Box::new(driver))
        }
        (u, kind) => bail!("--robot {u}: the system's robot is {kind:?}"),
    }
}

/// The folder that a system file's relative paths (NDI ROM files) are relative to.
fn system_dir(system: &str) -> PathBuf {
    match SystemConfig::from_embedded(system) {
        Some(_) => PathBuf::from("."),
        None => Path::new(system)
            .parent()
            .map_or_else(|| PathBuf::from("."), Path::to_path_buf),
    }
}

/// The tracker driver for `url`, naming the bodies by the system file's tools.
fn connect_tracker(url: &str, cfg: &SystemConfig, dir: &Path) -> anyhow::Result<Box<dyn Tracker>> {
    let rate_hz = cfg.tracker.rate_hz;
    let latency_us = (cfg.tracker.latency_ms * 1e3).round() as i64;
    let ids = || {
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
                names: ids().collect(),
            };
            let rx = DtrackTracker::bind(listen.as_str(), config)
                .map_err(|e| anyhow::anyhow!("DTrack receiver on {listen}: {e}"))?;
            Ok(Box::new(rx))
        }
        (u @ (DeviceUrl::NdiTcp { .. } | DeviceUrl::NdiSerial { .. }), TrackerKind::Ndi) => {
            let roms = cfg
                .tools
                .iter()
                .filter_map(|t| match &t.tracker_id {
                    TrackerId::Name(rom) => Some(RomTool {
                        path: dir.join(rom),
                        name: Some(t.name.clone()),
                    }),
                    TrackerId::Number(_) => None,
                })
                .collect();
            let names = ids()
                .map(|(h, n)| u8::try_from(h).map(|h| (h, n)))
                .collect::<Result<_, _>>()
                .context("an NDI port handle must be below 256")?;
            let config = NdiConfig {
                rate_hz,
                latency_us,
                roms,
                names,
                ..NdiConfig::default()
            };
            let host = NdiTracker::connect(&u, config).with_context(|| format!("{u}"))?;
            Ok(Box::new(host))
        }
        (u, kind) => bail!("--tracker {u}: the system's tracker is {kind:?}"),
    }
}

/// The TCP's orientation along the channel that keeps the drill's roll as it is now: from
/// the newest static frame that sees the drill and the patient, the TCP's x axis in image
/// coordinates (as the experiments choose it).
fn facing(
    frames: &[TrackerFrame],
    markers: &[MarkerId; 3],
    reg: &Registration,
    tool_t_tcp: &Transform<Tool, Tcp>,
    channel: &Channel,
) -> anyhow::Result<UnitQuaternion<f64>> {
    let img_t_tcp = frames
        .iter()
        .rev()
        .find_map(|f| {
            let tool = marker_pose(f, &markers[0])?;
            let pat = marker_pose(f, &markers[2])?;
            Some(reg.pat_t_img.inverse().isometry() * pat.inverse() * tool * tool_t_tcp.isometry())
        })
        .context("no frame of the static recording saw the drill and the patient together")?;
    let roll_hint = img_t_tcp.rotation * Vector3::x();
    Ok(channel.facing_rotation(&Vector3::x(), &roll_hint))
}

/// The valid pose of `id` in `frame`, `cam_T_marker`.
fn marker_pose(frame: &TrackerFrame, id: &MarkerId) -> Option<Isometry3<f64>> {
    frame.pose::<Cam>(id).map(|p| *p.isometry())
}

/// The system file's step limits, per loop cycle.
fn step_limits(cfg: &SystemConfig) -> StepLimits {
    StepLimits {
        max_step_mm: cfg.robot.max_step_mm,
        max_step_rad: cfg.robot.max_step_deg.to_radians(),
        cycle: Duration::from_secs_f64(cfg.robot.cycle_ms * 1e-3),
    }
}

/// The hand-eye samples of the base's calibration: the robot's `base_T_ee` with the drill's
/// and the base's markers seen at the same time.
#[derive(Default)]
struct HandEyeSamples {
    robot: Vec<Transform<Base, Ee>>,
    tool: Vec<Transform<Cam, Tool>>,
    base: Vec<Transform<Cam, Rob>>,
}

impl HandEyeSamples {
    /// Adds the frames of `rest` that saw both markers, each paired with the robot state
    /// nearest in time (within `max_dt_s`); how many.
    fn add(&mut self, rest: &AtRest, markers: &[MarkerId; 3], max_dt_s: f64) -> usize {
        let seen: Vec<(f64, [Isometry3<f64>; 2])> = rest
            .frames
            .iter()
            .filter_map(|f| {
                let both = [marker_pose(f, &markers[0])?, marker_pose(f, &markers[1])?];
                Some((f.measured_at.as_secs_f64(), both))
            })
            .collect();
        let robot: Vec<(f64, Transform<Base, Ee>)> = rest
            .robot
            .iter()
            .filter_map(|s| Some((s.measured_at().as_secs_f64(), s.value()?.measured_cp)))
            .collect();
        let pairs = pair_by_time(&seen, &robot, max_dt_s);
        for ([tool, base], ee) in &pairs {
            self.robot.push(*ee);
            self.tool.push(Transform::from_isometry(*tool));
            self.base.push(Transform::from_isometry(*base));
        }
        pairs.len()
    }
}

/// Turns the TCP from the rotation `at` (from its start, BASE) to `goal`.
fn turn_to(
    link: &mut Realtime,
    at: &mut UnitQuaternion<f64>,
    goal: UnitQuaternion<f64>,
    limits: &StepLimits,
) -> anyhow::Result<()> {
    let w = (goal * at.inverse()).scaled_axis();
    link.move_by(&Vector3::zeros(), &w, limits)?;
    *at = goal;
    Ok(())
}

/// Calibrates `rob_T_base` (hand-eye, sec. 4.3: "known rotations of its EE frame"): turns the
/// TCP about itself through [`BASE_POSES`] orientations, records the robot's pose and both
/// markers at rest at each, turns back to the start and solves (Park-Martin and
/// Levenberg-Marquardt). The gate is the procedure's.
fn calibrate_base(
    link: &mut Realtime,
    cfg: &SystemConfig,
    markers: &[MarkerId; 3],
) -> anyhow::Result<BaseCalibration> {
    let started = Instant::now();
    let limits = step_limits(cfg);
    let max_dt_s = cfg.robot.link_cycle_ms.unwrap_or(cfg.robot.cycle_ms) * 1e-3;
    let mut samples = HandEyeSamples::default();
    let mut at = UnitQuaternion::identity();
    for (k, turn) in HAND_EYE_TURNS_RAD.iter().take(BASE_POSES).enumerate() {
        let goal = UnitQuaternion::from_scaled_axis(Vector3::from(*turn) * BASE_TURN_SCALE);
        turn_to(link, &mut at, goal, &limits)
            .with_context(|| format!("turning the robot to pose {k} of its base's calibration"))?;
        let rest = link
            .record_at_rest(BASE_FRAMES_PER_POSE, BASE_REST_TIMEOUT)
            .with_context(|| format!("at pose {k} of the robot base's calibration"))?;
        if samples.add(&rest, markers, max_dt_s) == 0 {
            bail!(
                "at pose {k} of the robot base's calibration the tracker saw the drill ({}) and \
                 the robot base ({}) together in none of {} frames",
                markers[0].0,
                markers[1].0,
                rest.frames.len()
            );
        }
    }
    turn_to(link, &mut at, UnitQuaternion::identity(), &limits)
        .context("turning the robot back after its base's calibration")?;
    let r = cal::hand_eye(
        &samples.robot,
        &samples.tool,
        Some(&samples.base),
        &HandEyeOptions::default(),
    )
    .context("the robot base's hand-eye calibration")?;
    Ok(BaseCalibration {
        rob_t_base: r
            .rob_t_base
            .context("the hand-eye solver gave no rob_T_base")?,
        residual_mm: r.translation_residual_mm,
        measured: Some(Measured {
            rotation_residual_deg: r.rotation_residual_deg,
            poses: BASE_POSES,
            samples: samples.robot.len(),
            seconds: started.elapsed().as_secs_f64(),
        }),
    })
}

/// The procedure past its gates: the registration's, the drill's (`tool_rms_mm`) and the
/// robot base's (`hand_eye_residual_mm`). A step still to be made here (None) passes for now
/// and is gated once it is measured.
fn procedure(
    reg: Option<&Registration>,
    tool_rms_mm: Option<f64>,
    hand_eye_residual_mm: Option<f64>,
) -> anyhow::Result<Procedure> {
    let mut p = Procedure::new(QualityGates::DEFAULT);
    p.handle(
        TimeUs(0),
        Event::Registration {
            fre_mm: reg.map_or(0.0, |r| r.fre_mm),
            predicted_tre_mm: reg.map_or(0.0, |r| r.predicted_tre_mm),
        },
    )
    .context("the registration does not pass its gate")?;
    p.handle(
        TimeUs(0),
        Event::Calibration {
            rms_mm: tool_rms_mm.unwrap_or(0.0),
            hand_eye_residual_mm: hand_eye_residual_mm.unwrap_or(0.0),
        },
    )
    .context("the calibration does not pass its gate")?;
    Ok(p)
}

/// The real-time link as the loop drives it, with the stream.
struct Session {
    link: Realtime,
    stream: Option<Stream>,
}

impl Link for Session {
    fn loop_start(&self) -> TimeUs {
        self.link.loop_start()
    }

    fn exchange(&mut self, t: TimeUs) -> Tap {
        let tap = self.link.exchange(t);
        if let Some(s) = &mut self.stream {
            s.cycle(t, tap.frame.as_ref());
        }
        tap
    }

    fn send(&mut self, t: TimeUs, command: &RobotCommand, spindle_on: bool) {
        self.link.send(t, command, spindle_on);
    }

    fn spindle_at_speed(&mut self) -> bool {
        self.link.spindle_at_speed()
    }
}

/// SIGINT (Ctrl-C) or SIGTERM from the loop's start: the loop ends as if the operator had
/// quit (it holds, the robot is told to stop, the recording is finished). A second one while
/// the flag is set ends the process at once.
fn catch_interrupts() -> anyhow::Result<Arc<AtomicBool>> {
    use signal_hook::consts::{SIGINT, SIGTERM};
    let flag = Arc::new(AtomicBool::new(false));
    for sig in [SIGINT, SIGTERM] {
        signal_hook::flag::register_conditional_shutdown(sig, 1, flag.clone())
            .and_then(|_| signal_hook::flag::register(sig, flag.clone()))
            .context("installing the SIGINT and SIGTERM handlers")?;
    }
    Ok(flag)
}

/// An operator that also stops when an interrupt arrived.
struct Interruptible<'a> {
    op: &'a mut dyn Operator,
    interrupted: Arc<AtomicBool>,
}

impl Operator for Interruptible<'_> {
    fn input(&mut self, now: TimeUs, dt_s: f64) -> HmiInput {
        self.op.input(now, dt_s)
    }

    fn wants_to_stop(&self) -> bool {
        self.op.wants_to_stop() || self.interrupted.load(Ordering::Relaxed)
    }
}

/// The terminal's keyboard: q or Ctrl-C ends the session (the loop holds and stops).
struct Keyboard(TerminalOperator);

impl Operator for Keyboard {
    fn input(&mut self, now: TimeUs, dt_s: f64) -> HmiInput {
        self.0.input(now, dt_s)
    }

    fn wants_to_stop(&self) -> bool {
        self.0.wants_to_quit()
    }
}

fn operator(spec: &OperatorSpec) -> anyhow::Result<Box<dyn Operator>> {
    Ok(match spec {
        OperatorSpec::Script(v) => Box::new(steady_operator(TimeUs(0), *v)),
        OperatorSpec::Keyboard => Box::new(Keyboard(
            TerminalOperator::stdin(KeyboardConfig::default())
                .context("--operator keyboard needs a terminal on standard input")?,
        )),
    })
}

fn fusion_components(filter: &str) -> anyhow::Result<Components> {
    match filter {
        "paper" => Ok(Components::PAPER),
        "improved" => Ok(Components::ALL),
        other => bail!("--filter {other:?}: expected paper or improved"),
    }
}

/// The summary's account of `rob_T_base`: the matrix, its residual, and whether (and how)
/// `run` calibrated it.
fn base_json(b: &BaseCalibration) -> Value {
    let mut v = json!({
        "matrix": b.rob_t_base.to_rows(),
        "translation_residual_mm": b.residual_mm,
        "calibrated_here": b.measured.is_some(),
    });
    if let Some(m) = &b.measured {
        v["rotation_residual_deg"] = json!(m.rotation_residual_deg);
        v["poses"] = json!(m.poses);
        v["samples"] = json!(m.samples);
        v["duration_s"] = json!(m.seconds);
    }
    v
}

/// The run's JSON summary.
fn summary(
    s: &RunSummary,
    lp: &ControlLoop,
    session: &Session,
    setup: &Established,
    recording: &Path,
) -> Value {
    let transitions: Vec<Value> = lp
        .procedure()
        .log()
        .iter()
        .map(|t| {
            json!({
                "at_s": t.at.as_secs_f64(),
                "from": t.from.name(),
                "to": t.to.name(),
                "reason": t.reason,
            })
        })
        .collect();
    json!({
        "final_state": s.final_state.name(),
        "stopped_by": s.stopped_by,
        "stop_time_s": s.stop_time.map(TimeUs::as_secs_f64),
        "cycles": s.cycles,
        "recording": recording.display().to_string(),
        "record_error": s.record_error,
        "operator_quit": s.stopped_by == Some("operator"),
        "transitions": transitions,
        "registration": setup.reg.summary,
        "drill_calibration": setup.drill.summary,
        "rob_T_base": base_json(&setup.base),
        "link": session.link.stats(),
        "last_device_error": session.link.last_error(),
        "igtl_messages_sent": session.stream.as_ref().map(|s| s.server.sent()),
    })
}

/// Everything read from the files and flags before any device is touched.
struct Plan {
    cfg: SystemConfig,
    trajectory: Trajectory,
    channel: Channel,
    /// From the files; what they leave out is made here ([`Self::guided`]).
    reg: Option<Registration>,
    cal: Calibration,
    guided: GuidedPlan,
    markers: [MarkerId; 3],
    operator: OperatorSpec,
    components: Components,
    until: TimeUs,
    recording: PathBuf,
}

/// Reads and checks the inputs: the plan, the setup files and their gates, what the guided
/// set-up needs, the flags.
fn read_inputs(a: &Args) -> anyhow::Result<Plan> {
    let cfg = SystemConfig::load(&a.system)?;
    let trajectory = pick_trajectory(&a.plan, a.trajectory.as_deref())?;
    let channel = Channel::new(trajectory.entry_lps_mm, trajectory.target_lps_mm)
        .map_err(|e| anyhow::anyhow!("trajectory {:?}: {e}", trajectory.label))?;
    let reg = a
        .registration
        .as_deref()
        .map(read_registration)
        .transpose()?;
    let cal = read_calibration(&a.calibration)?;
    let markers = role_markers(&cfg)?;
    let given = (reg.is_some(), cal.drill.is_some());
    let guided = run_guided::plan(&a.guided, &cfg, &markers, given)?;
    let until = match a.duration_s {
        Some(d) => TimeUs(seconds("duration-s", d)?.as_micros() as i64),
        None => TimeUs(i64::MAX / 2),
    };
    let recording = match &a.record {
        Some(p) => p.clone(),
        None => {
            std::fs::create_dir_all(&a.out)
                .with_context(|| format!("creating {}", a.out.display()))?;
            a.out.join("run.mcap")
        }
    };
    procedure(
        reg.as_ref(),
        cal.drill.as_ref().map(|d| d.rms_mm),
        cal.base.as_ref().map(|b| b.residual_mm),
    )?;
    Ok(Plan {
        markers,
        operator: parse_operator(&a.operator)?,
        components: fusion_components(&a.filter)?,
        cfg,
        trajectory,
        channel,
        reg,
        cal,
        guided,
        until,
        recording,
    })
}

/// The set-up the loop runs with, every part from a file or made here.
struct Established {
    reg: Registration,
    drill: Drill,
    base: BaseCalibration,
}

/// The devices connected and the setup measured.
struct Connected {
    link: Realtime,
    igtl: Option<IgtlServer>,
    setup: Established,
    /// The static recording.
    frames: Vec<TrackerFrame>,
}

/// The registration and the drill's calibration: the files', else made here (guided), gated.
fn registration_and_drill(
    link: &mut Realtime,
    igtl: Option<&mut IgtlServer>,
    p: &mut Plan,
) -> anyhow::Result<(Registration, Drill)> {
    let (mut reg, mut drill) = (p.reg.take(), p.cal.drill.take());
    if p.guided.needed() {
        eprintln!("run: the robot answers and holds; the set-up with the pointer begins");
        let mut watched = Watched::new(link, igtl, &p.cfg);
        let (r, d) = run_guided::run(&mut watched, &p.guided, &p.trajectory.target_lps_mm)?;
        reg = reg.or(r);
        drill = drill.or(d);
    }
    let (Some(reg), Some(drill)) = (reg, drill) else {
        bail!("the guided set-up left the registration or the drill's calibration unmade");
    };
    procedure(Some(&reg), Some(drill.rms_mm), None)?;
    Ok((reg, drill))
}

/// Connects the devices (and binds the OpenIGTLink server), waits for the robot, makes what
/// the files did not give (the pointer's steps, the robot base's calibration), and records
/// the tracker still.
fn connect(a: &Args, p: &mut Plan) -> anyhow::Result<Connected> {
    let spindle = Spindle::new(seconds("spin-up-s", a.spin_up_s)?.as_micros() as i64);
    let robot = connect_robot(&a.robot, &p.cfg)?;
    let tracker = connect_tracker(&a.tracker, &p.cfg, &system_dir(&a.system))?;
    let mut igtl = match a.igtl_port {
        Some(port) => Some(bind_igtl(&format!("{}:{port}", a.igtl_host))?),
        None => None,
    };
    let mut link = Realtime::new(robot, tracker, spindle);
    link.handshake(seconds("connect-timeout-s", a.connect_timeout_s)?)
        .with_context(|| format!("waiting for the robot at {}", a.robot))?;
    let (reg, drill) = registration_and_drill(&mut link, igtl.as_mut(), p)?;
    let base = match p.cal.base.take() {
        Some(b) => b,
        None => {
            eprintln!("run: no rob_T_base given: calibrating the robot base");
            let b = calibrate_base(&mut link, &p.cfg, &p.markers)?;
            eprintln!(
                "run: rob_T_base calibrated, residual {:.3} mm",
                b.residual_mm
            );
            b
        }
    };
    eprintln!("run: recording the tracker with the robot still");
    let frames = link.record_static(seconds("static-s", a.static_s)?);
    Ok(Connected {
        link,
        igtl,
        setup: Established { reg, drill, base },
        frames,
    })
}

/// The loop for the plan and the set-up (the base's gate checked), with the fusion's noise
/// and the drill's roll from `frames`.
fn control_loop(
    p: &Plan,
    setup: &Established,
    frames: &[TrackerFrame],
) -> anyhow::Result<ControlLoop> {
    let m = &p.markers;
    let tool_t_tcp = setup.drill.tool_t_tcp;
    let fusion = fusion_from_static(frames, m, &tool_t_tcp, &p.cfg).with_context(|| {
        format!(
            "the tracker saw the drill ({}) and the robot base ({}) together in fewer than two of \
             {} frames of the static recording",
            m[0].0,
            m[1].0,
            frames.len()
        )
    })?;
    let reg = &setup.reg;
    let loop_setup = Setup {
        tool_t_tcp,
        rob_t_base: setup.base.rob_t_base,
        pat_t_img: reg.pat_t_img,
        markers: m.clone(),
        channel: p.channel,
        img_r_tcp: facing(frames, m, reg, &tool_t_tcp, &p.channel)?,
    };
    let config = loop_config(&p.cfg, fusion.with(p.components));
    let procedure = procedure(
        Some(reg),
        Some(setup.drill.rms_mm),
        Some(setup.base.residual_mm),
    )?;
    Ok(ControlLoop::new(config, loop_setup, procedure)?)
}

pub fn run(a: Args) -> anyhow::Result<()> {
    let mut plan = read_inputs(&a)?;
    let Connected {
        link,
        igtl,
        setup,
        frames,
    } = connect(&a, &mut plan)?;
    let mut keys_or_script = operator(&plan.operator)?;
    let (until, recording) = (plan.until, plan.recording.clone());
    let mut lp = control_loop(&plan, &setup, &frames)?;
    let mut recorder = Recorder::create(&recording, lp.config(), lp.setup(), lp.procedure())?;
    let stream = igtl.map(|server| {
        Stream::new(
            server,
            &plan.markers,
            &setup.reg,
            &setup.drill,
            &plan.trajectory,
        )
    });
    let mut session = Session { link, stream };
    eprintln!("run: {} frames recorded; the loop runs", frames.len());
    session.link.begin();
    if let Some(s) = &mut session.stream {
        s.begin();
    }
    let mut op = Interruptible {
        op: keys_or_script.as_mut(),
        interrupted: catch_interrupts()?,
    };
    let s = run_loop(
        &mut session,
        &mut lp,
        &mut op,
        until,
        Some(&mut recorder),
        &mut (),
    );
    // The terminal is restored before the robot is told to stop.
    drop(keys_or_script);
    session.link.finish();
    let finished = recorder.finish();
    output::print(&summary(&s, &lp, &session, &setup, &recording))?;
    finished.context("finishing the recording")?;
    if let Some(e) = &s.record_error {
        bail!("the recording stopped early: {e}");
    }
    Ok(())
}
