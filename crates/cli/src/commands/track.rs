//! `otodrill track --tracker URL [--igtl-port 18944] [--names FILE]`: connects to a tracker and
//! serves every tool's pose over OpenIGTLink as TRANSFORM `<Tool>ToTracker` (PLUS naming).
//!
//! - `<Tool>` is `Tool0A` for NDI port handle 0A and `Body3` for DTrack body 3, unless the names
//!   file maps it, or `--rom PATH=NAME` names an NDI passive tool.
//! - A tool that is not valid (missing, out of volume, stale) gets no TRANSFORM, never a NaN
//!   matrix; a STATUS message with the same device name says when it goes missing (code 16
//!   "not present", error name `MISSING`/`OUT_OF_VOLUME`/`STALE`) and when it comes back (code 1,
//!   `OK`). A tracker that goes silent gets a STATUS with device name `Tracker`, code 7
//!   (connection lost), and code 1 when frames come again.
//! - stdout: one JSON line when ready (`{"igtl": ADDRESS, "tracker": URL}`), and a JSON summary
//!   at the end. stderr: the live table (every `--table-interval-s`) and logged faults.
//! - The server listens on loopback (`--igtl-host 127.0.0.1`) unless told otherwise.
//!
//! Names file: JSON (`{"Tool0A": "Stylus", "Body3": "Reference"}`) or, with a `.toml`
//! extension, TOML (`Tool0A = "Stylus"`): tracker name -> PLUS frame name. `--system FILE`
//! names the tools from a system file instead (`robot-base` -> `RobotBaseToTracker`).

use std::collections::BTreeMap;
use std::io::Write;

use anyhow::Context;
use std::path::PathBuf;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use otodrill_devices::{DeviceError, Status, TimeUs};
use otodrill_drivers::igtl::{IgtlServer, ServerConfig, status_message};
use otodrill_drivers::ndi::RomTool;
use otodrill_drivers::url::DeviceUrl;
use otodrill_protocols::igtl::{Body, Message, StatusCode, Timestamp, TransformBody};
use otodrill_runtime::connect;

use super::track_tools::{Recording, from_system, read_names, rom_tool, status_name};

#[derive(clap::Args)]
pub struct Args {
    /// The tracker: ndi-tcp://HOST:PORT, ndi-serial:///dev/ttyUSB0?baud=115200 or
    /// dtrack://LISTEN_ADDR:PORT.
    #[arg(long)]
    tracker: String,
    /// OpenIGTLink server port (0 picks a free one; the ready line says which).
    #[arg(long, default_value_t = 18944)]
    igtl_port: u16,
    /// OpenIGTLink server address to listen on.
    #[arg(long, default_value = "127.0.0.1")]
    igtl_host: String,
    /// Names file (JSON, or TOML by extension): tracker name -> PLUS frame name.
    #[arg(long)]
    names: Option<PathBuf>,
    /// NDI passive tool ROM file to upload, `PATH` or `PATH=NAME` (repeatable).
    #[arg(long)]
    rom: Vec<String>,
    /// A system file (systems/*.toml) or built-in system name: its `[[tools]]` name the bodies
    /// (DTrack ids, NDI handles) and list the NDI ROM files (paths relative to the file), its
    /// `[tracker]` gives `rate_hz` and `latency_ms`. `--names`, `--rom`, `--rate-hz` add to or
    /// override it.
    #[arg(long)]
    system: Option<PathBuf>,
    /// The tracker's frame rate [Hz] (default NDI 60, DTrack 25): three periods without a
    /// frame and the tracker is lost.
    #[arg(long)]
    rate_hz: Option<f64>,
    /// Stop after this many seconds (default: run until interrupted).
    #[arg(long)]
    duration_s: Option<f64>,
    /// Seconds between live-table updates on stderr (0: no table).
    #[arg(long, default_value_t = 0.5)]
    table_interval_s: f64,
    /// Also record every valid pose into DIR, one `<Tool>.csv` per tool (`t_s, x, y, z, q0, qx,
    /// qy, qz`, time since the start), written as it comes and complete after Ctrl-C: the pose
    /// lists `calibrate` reads.
    #[arg(long)]
    record: Option<PathBuf>,
}

struct Row {
    device: String,
    status: Option<Status>,
    last: Option<[f64; 3]>,
    quality: Option<f64>,
    transforms: u64,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let url = DeviceUrl::parse(&args.tracker)?;
    let system = match &args.system {
        Some(p) => Some(from_system(p, &url)?),
        None => None,
    };
    let mut names = system.as_ref().map(|s| s.names.clone()).unwrap_or_default();
    if let Some(p) = &args.names {
        names.extend(read_names(p)?);
    }
    let rate_hz = args.rate_hz.or(system.as_ref().and_then(|s| s.rate_hz));
    let latency_us = system.as_ref().map_or(0, |s| s.latency_us);
    let mut roms: Vec<RomTool> = system.map(|s| s.roms).unwrap_or_default();
    roms.extend(args.rom.iter().map(|s| rom_tool(s)));
    if let Some(r) = args.rate_hz {
        anyhow::ensure!(r.is_finite() && r > 0.0, "--rate-hz must be > 0");
    }
    // Bodies keep the driver's names (`Tool0A`, `Body3`); the names map renames them here.
    let spec = connect::TrackerSpec {
        rate_hz,
        latency_us,
        numbered: Vec::new(),
        roms,
    };
    if let Some(w) = connect::unpinned_warning(&args.tracker) {
        eprintln!("track: warning: {w}");
    }
    let mut recording = args.record.as_deref().map(Recording::create).transpose()?;
    // Ctrl-C or SIGTERM ends tracking as the duration would: the files are finished, the
    // summary printed.
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, stop.clone()).context("installing the signal handlers")?;
    }
    let mut tracker = connect::tracker_driver(&args.tracker, spec)?;
    let listen = format!("{}:{}", args.igtl_host, args.igtl_port);
    let mut server = IgtlServer::bind(&listen, ServerConfig::default())?;
    let addr = server.local_addr()?;
    {
        let mut out = std::io::stdout().lock();
        writeln!(
            out,
            "{}",
            serde_json::json!({"igtl": addr.to_string(), "tracker": url.to_string()})
        )?;
        out.flush()?;
    }
    let unix_start = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64());
    let start = Instant::now();
    let until = args
        .duration_s
        .filter(|d| d.is_finite() && *d >= 0.0)
        .map(Duration::from_secs_f64);
    let mut rows: BTreeMap<String, Row> = BTreeMap::new();
    let mut frames = 0u64;
    let mut lost = false;
    let mut last_table = Instant::now();
    let mut last_error: Option<String> = None;
    let stopped = || stop.load(std::sync::atomic::Ordering::Relaxed);
    while until.is_none_or(|d| start.elapsed() < d) && !stopped() {
        let now = TimeUs(start.elapsed().as_micros() as i64);
        let stamp = |t: TimeUs| Timestamp::from_secs_f64(unix_start + t.as_secs_f64());
        for e in server.poll() {
            eprintln!("igtl: {e:?}");
        }
        match tracker.tracker().poll(now) {
            Ok(Some(frame)) => {
                frames += 1;
                if lost {
                    lost = false;
                    let m = status_message("Tracker", stamp(now), StatusCode::OK, "OK", "tracking");
                    let _ = server.broadcast(&m);
                }
                for m in &frame.markers {
                    let tool = names
                        .get(&m.id.0)
                        .cloned()
                        .unwrap_or_else(|| m.id.0.clone());
                    let device = format!("{tool}ToTracker");
                    let row = rows.entry(m.id.0.clone()).or_insert(Row {
                        device: device.clone(),
                        status: None,
                        last: None,
                        quality: None,
                        transforms: 0,
                    });
                    let status = m.pose.status();
                    let ts = stamp(m.pose.measured_at());
                    if let Some(pose) = m.pose.value() {
                        if let Some(r) = recording.as_mut() {
                            r.add(&tool, m.pose.measured_at(), pose.isometry())?;
                        }
                        let msg = Message::new(
                            &device,
                            ts,
                            Body::Transform(TransformBody::from_isometry(pose.isometry())),
                        );
                        if server.broadcast(&msg).is_ok() {
                            row.transforms += 1;
                        }
                        let t = pose.translation_mm();
                        row.last = Some([t.x, t.y, t.z]);
                        row.quality = m.quality;
                    }
                    if row.status != Some(status) {
                        // The first report of a valid tool is not news; every change is.
                        if row.status.is_some() || status != Status::Valid {
                            let (code, text) = if status == Status::Valid {
                                (StatusCode::OK, format!("{tool} is tracked again"))
                            } else {
                                server.forget("TRANSFORM", &device);
                                (
                                    StatusCode(16),
                                    format!("{tool} is {}", status_name(status).to_lowercase()),
                                )
                            };
                            let msg = status_message(&device, ts, code, status_name(status), &text);
                            let _ = server.broadcast(&msg);
                        }
                        row.status = Some(status);
                    }
                }
            }
            Ok(None) => {}
            Err(e) => {
                if matches!(e, DeviceError::Lost { .. } | DeviceError::NotConnected) && !lost {
                    lost = true;
                    let m = status_message(
                        "Tracker",
                        stamp(now),
                        StatusCode(7),
                        "CONNECTION_LOST",
                        &e.to_string(),
                    );
                    let _ = server.broadcast(&m);
                }
                last_error = Some(e.to_string());
            }
        }
        if let Some(r) = recording.as_mut() {
            r.flush()?;
        }
        for line in tracker.faults_mut().drain_recent() {
            eprintln!("tracker fault: {line}");
        }
        for line in server.faults_mut().drain_recent() {
            eprintln!("igtl fault: {line}");
        }
        if args.table_interval_s > 0.0
            && last_table.elapsed().as_secs_f64() >= args.table_interval_s
        {
            last_table = Instant::now();
            let mut err = std::io::stderr().lock();
            let _ = writeln!(
                err,
                "t={:8.3}s frames={frames} clients={} {}",
                start.elapsed().as_secs_f64(),
                server.clients(),
                if lost { "TRACKER LOST" } else { "" }
            );
            for r in rows.values() {
                let pos = r.last.map_or("-".to_string(), |p| {
                    format!("{:9.2} {:9.2} {:9.2}", p[0], p[1], p[2])
                });
                let _ = writeln!(
                    err,
                    "  {:<20} {:<13} {pos} q={} sent={}",
                    r.device,
                    r.status.map_or("-", status_name),
                    r.quality.map_or("-".to_string(), |q| format!("{q:.3}")),
                    r.transforms
                );
            }
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    if let connect::TrackerDriver::Ndi(t) = &mut tracker {
        let _ = t.stop();
    }
    let faults: BTreeMap<&str, u64> = tracker.faults_mut().counts().into_iter().collect();
    let recorded = recording.map(Recording::finish).transpose()?;
    let tools: Vec<_> = rows
        .iter()
        .map(|(id, r)| {
            serde_json::json!({
                "tracker_name": id,
                "device_name": r.device,
                "status": r.status.map(status_name),
                "transforms_sent": r.transforms,
            })
        })
        .collect();
    println!(
        "{}",
        serde_json::json!({
            "frames": frames,
            "tools": tools,
            "tracker_faults": faults,
            "igtl_messages_sent": server.sent(),
            "last_error": last_error,
            "recorded_poses": recorded,
        })
    );
    Ok(())
}
