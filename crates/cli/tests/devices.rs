//! The device commands as separate processes on loopback: `sim robot` with `jog`, and
//! `sim tracker dtrack` with `track` serving OpenIGTLink.

mod common;
use common::*;

use std::io::{BufRead, BufReader, Read};
use std::net::TcpStream;
use std::process::Child;
use std::time::{Duration, Instant};

use otodrill_protocols::igtl::{Body, DecoderConfig, StreamDecoder};
use serde_json::Value;

/// The process's first line on stdout (its ready line).
fn ready_line(child: &mut Child) -> String {
    let mut line = String::new();
    BufReader::new(child.stdout.as_mut().unwrap())
        .read_line(&mut line)
        .unwrap();
    line.trim().to_string()
}

#[test]
fn jog_moves_the_simulated_kuka_in_the_system_files_correction_mode() {
    let port = free_udp_port();
    let target = format!("127.0.0.1:{port}");
    // The Hannover system file says RSI_ON(#ABSOLUTE): both sides take it from there.
    let mut sim = spawn(&[
        "sim",
        "robot",
        "kuka-rsi",
        "--target",
        &target,
        "--system",
        "hannover",
        "--duration-s",
        "20",
    ]);
    assert!(
        !ready_line(&mut sim).is_empty(),
        "the simulator prints its address when ready"
    );
    let url = format!("kuka-rsi://{target}");
    let out = ok_json(&[
        "jog", "--robot", &url, "--dx", "1", "--dy", "-0.5", "--system", "hannover",
    ]);
    assert_eq!(out["correction"], "absolute");
    let m = &out["measured_offset_mm"];
    assert!(
        (m[0].as_f64().unwrap() - 1.0).abs() < 0.05 && (m[1].as_f64().unwrap() + 0.5).abs() < 0.05,
        "{m}"
    );
    assert_eq!(out["stop_sent"], true);
    let _ = sim.kill();

    // The other mode than the controller's does not arrive, and jog says so (its summary still
    // goes to stdout, for the diagnosis).
    let port = free_udp_port();
    let target = format!("127.0.0.1:{port}");
    let mut sim = spawn(&[
        "sim",
        "robot",
        "kuka-rsi",
        "--target",
        &target,
        "--correction",
        "absolute",
        "--duration-s",
        "20",
    ]);
    ready_line(&mut sim);
    let url = format!("kuka-rsi://{target}");
    let out = otodrill(&[
        "jog",
        "--robot",
        &url,
        "--dx",
        "1",
        "--correction",
        "relative",
    ]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("correction mode"));
    let _ = sim.kill();
}

#[test]
fn track_serves_dtrack_bodies_to_openigtlink() {
    let udp = free_udp_port();
    let igtl = {
        let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        l.local_addr().unwrap().port()
    };
    let mut track = spawn(&[
        "track",
        "--tracker",
        &format!("dtrack://127.0.0.1:{udp}"),
        "--igtl-port",
        &igtl.to_string(),
        "--duration-s",
        "8",
    ]);
    ready_line(&mut track);
    let mut sim = spawn(&[
        "sim",
        "tracker",
        "dtrack",
        "--target",
        &format!("127.0.0.1:{udp}"),
        "--duration-s",
        "8",
    ]);
    ready_line(&mut sim);
    let mut stream = {
        let start = Instant::now();
        loop {
            match TcpStream::connect(("127.0.0.1", igtl)) {
                Ok(s) => break s,
                Err(_) if start.elapsed() < Duration::from_secs(5) => {
                    std::thread::sleep(Duration::from_millis(50))
                }
                Err(e) => panic!("no OpenIGTLink server: {e}"),
            }
        }
    };
    stream
        .set_read_timeout(Some(Duration::from_secs(5)))
        .unwrap();
    let mut decoder = StreamDecoder::new(DecoderConfig::default());
    let mut names = Vec::new();
    let mut buf = [0u8; 4096];
    let start = Instant::now();
    while names.len() < 5 && start.elapsed() < Duration::from_secs(6) {
        let Ok(n) = stream.read(&mut buf) else { break };
        decoder.push(&buf[..n]);
        while let Some(Ok(m)) = decoder.next_message() {
            if let Body::Transform(t) = &m.body {
                assert!(
                    t.to_isometry().is_ok_and(|i| i
                        .translation
                        .vector
                        .iter()
                        .all(|v| v.is_finite())),
                    "never a NaN matrix"
                );
                names.push(m.device_name.to_string());
            }
        }
    }
    let _ = (sim.kill(), track.kill());
    assert!(
        names
            .iter()
            .any(|n| n.starts_with("Body") && n.ends_with("ToTracker")),
        "{names:?}"
    );
}

#[test]
fn sim_world_hosts_the_robot_and_tracker_on_one_world() {
    let robot_port = free_udp_port();
    let tracker_port = free_udp_port();
    let robot = format!("127.0.0.1:{robot_port}");
    let tracker = format!("127.0.0.1:{tracker_port}");
    let mut world = spawn(&[
        "sim",
        "world",
        "--system",
        "hannover",
        "--robot",
        &robot,
        "--tracker",
        &tracker,
        "--duration-s",
        "20",
    ]);
    assert!(ready_line(&mut world).starts_with("robot "));
    // The world's KR 3, behind its RSI simulator, moves as the workstation commands.
    let out = ok_json(&[
        "jog",
        "--robot",
        &format!("kuka-rsi://{robot}"),
        "--dx",
        "2",
        "--system",
        "hannover",
        "--settle-cycles",
        "60",
    ]);
    let m = &out["measured_offset_mm"];
    assert!((m[0].as_f64().unwrap() - 2.0).abs() < 0.05, "{m}");
    let _ = world.kill();
}

/// `track --record DIR` keeps every valid pose of each tool as the pose list `calibrate` reads,
/// written as it comes: stopped with Ctrl-C (its only stop without `--duration-s`) the files are
/// whole and the summary printed.
#[test]
fn track_records_each_tool_as_a_pose_list_and_ctrl_c_finishes_it() {
    let udp = free_udp_port();
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("rec");
    let mut track = spawn(&[
        "track",
        "--tracker",
        &format!("dtrack://127.0.0.1:{udp}"),
        "--igtl-port",
        "0",
        "--system",
        "hannover",
        "--table-interval-s",
        "0",
        "--record",
        rec.to_str().unwrap(),
    ]);
    ready_line(&mut track);
    let mut sim = spawn(&[
        "sim",
        "tracker",
        "dtrack",
        "--system",
        "hannover",
        "--target",
        &format!("127.0.0.1:{udp}"),
        "--duration-s",
        "6",
    ]);
    ready_line(&mut sim);
    std::thread::sleep(Duration::from_secs(3));
    let kill = std::process::Command::new("kill")
        .args(["-INT", &track.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
    let out = track.wait_with_output().unwrap();
    let _ = sim.kill();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    let summary: Value = text
        .lines()
        .last()
        .and_then(|l| serde_json::from_str(l).ok())
        .expect("a JSON summary");
    let counts = summary["recorded_poses"]
        .as_object()
        .expect("recorded poses");
    assert!(counts.contains_key("Drill"), "{summary}");
    let poses = otodrill_formats::poses::read_poses(&rec.join("Drill.csv")).unwrap();
    assert_eq!(poses.len() as u64, counts["Drill"].as_u64().unwrap());
    // 25 Hz for about two seconds, timed, in time order.
    assert!(poses.len() > 30, "{} poses", poses.len());
    assert!(poses.windows(2).all(|w| w[0].t_s < w[1].t_s));
}

#[test]
fn track_refuses_an_unwritable_record_folder_before_it_starts() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("a-file");
    std::fs::write(&file, b"").unwrap();
    let rec = file.join("rec");
    let out = otodrill(&[
        "track",
        "--tracker",
        &format!("dtrack://127.0.0.1:{}", free_udp_port()),
        "--igtl-port",
        "0",
        "--record",
        rec.to_str().unwrap(),
    ]);
    assert!(!out.status.success());
    assert!(out.stdout.is_empty(), "refused before the ready line");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains(rec.to_str().unwrap()), "{err}");
}
