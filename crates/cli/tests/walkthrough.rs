//! The walk-through a new user takes from the demo's CT to a drilled channel, in real time, on
//! both built-in systems: `demo --write-ct` scans the absolute experiment's acrylic block,
//! `fiducials` finds its spheres in the pre-drill scan (in the order it prints them, not the
//! order anyone touches them), and `run` drives the simulated system of `sim world --phantom
//! absolute --assistant` through its protocols (RSI and DTrack in Hannover; MXT and the NDI
//! Combined API with the repository's tool-definition files in Vanderbilt): the assistant's
//! hands pivot the pointer, touch the spheres and calibrate the drill, the session registers,
//! calibrates the robot base and drills the plan's first trajectory. `sim world`, stopped with
//! Ctrl-C, reports where the drill truly went.

use std::io::Read;
use std::path::Path;
use std::process::{Child, Command};
use std::time::Duration;

use serde_json::Value;

mod common;
use common::{free_udp_port, ok, ok_json, s, spawn};

fn free_tcp_port() -> u16 {
    let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    l.local_addr().unwrap().port()
}

/// The pre-drill scan and the plan of the demo's absolute experiment on `system`, and the
/// spheres `fiducials` finds in the scan, in `dir`.
fn scan_and_fiducials(system: &str, dir: &Path) -> (String, Value) {
    ok(&[
        "demo",
        "--system",
        system,
        "--holes",
        "2",
        "--write-ct",
        "--no-planning",
        "--out",
        s(dir),
    ]);
    let fids = dir.join("spheres.mrk.json");
    let found = ok_json(&[
        "fiducials",
        "--ct",
        s(&dir.join("ct-pre.nii.gz")),
        "--diameter-mm",
        "5",
        "--count",
        "3",
        "--out",
        s(&fids),
    ]);
    (fids.display().to_string(), found)
}

/// Sends SIGINT to `child` and returns its stdout and stderr once it has ended.
fn interrupt(mut child: Child) -> (String, String) {
    let kill = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
    let (mut out, mut err) = (String::new(), String::new());
    let _ = child.stdout.take().unwrap().read_to_string(&mut out);
    let _ = child.stderr.take().unwrap().read_to_string(&mut err);
    let _ = child.wait();
    (out, err)
}

/// One real-time session at a time: two on two cores miss their handshakes.
static REALTIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn walk_through(system: &str) {
    let _one = REALTIME
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    let d = tempfile::tempdir().unwrap();
    let (fiducials, found) = scan_and_fiducials(system, d.path());
    assert_eq!(found["fiducials"].as_array().unwrap().len(), 3, "{found:#}");
    let plan = d.path().join("plan.mrk.json");
    let record = d.path().join("run.mcap");
    // The loop holds the robot at the first cycle without its state. On this 2-core machine,
    // not a real-time one, a scheduling stall can cost one (the controller's reply latency in
    // sim world's stderr shows it): a run lost to the robot link is tried again, and said.
    let attempt = || {
        let (robot, tracker) = match system {
            "hannover" => (free_udp_port(), free_udp_port()),
            _ => (free_udp_port(), free_tcp_port()),
        };
        let at = |p: u16| format!("127.0.0.1:{p}");
        let world_args = |p: &str| {
            vec![
                "sim".to_string(),
                "world".into(),
                "--system".into(),
                system.into(),
                "--robot".into(),
                at(robot),
                "--tracker".into(),
                at(tracker),
                "--phantom".into(),
                "absolute".into(),
                "--assistant".into(),
                "--assistant-start-s".into(),
                p.into(),
                "--duration-s".into(),
                "240".into(),
            ]
        };
        let (robot_url, tracker_url) = match system {
            "hannover" => (
                format!("kuka-rsi://{}", at(robot)),
                format!("dtrack://{}", at(tracker)),
            ),
            _ => (
                format!("melfa://{}", at(robot)),
                format!("ndi-tcp://{}", at(tracker)),
            ),
        };
        let mut run_args: Vec<String> = [
            "run",
            "--system",
            system,
            "--plan",
            s(&plan),
            "--trajectory",
            "T1",
            "--robot",
            &robot_url,
            "--tracker",
            &tracker_url,
            "--fiducials",
            &fiducials,
            "--operator",
            "script:1",
            "--duration-s",
            "120",
            "--record",
            s(&record),
            "--static-s",
            "1",
            "--spin-up-s",
            "0.2",
            "--connect-timeout-s",
            "15",
            "--capture-timeout-s",
            "60",
        ]
        .iter()
        .map(|a| a.to_string())
        .collect();
        if system == "hannover" {
            run_args.extend(["--bit-lengths-mm".into(), "40,55,60".into()]);
        }
        // Hannover's workstation is the RSI server and the DTrack receiver: it binds first. In
        // Vanderbilt the MELFA controller and the NDI tracker listen: the world starts first.
        let (run, world) = match system {
            "hannover" => {
                let run = spawn(&run_args);
                std::thread::sleep(Duration::from_millis(300));
                (run, spawn(&world_args("0.5")))
            }
            _ => {
                let world = spawn(&world_args("1.0"));
                std::thread::sleep(Duration::from_millis(500));
                (spawn(&run_args), world)
            }
        };
        let out = run.wait_with_output().unwrap();
        let (world_out, world_err) = interrupt(world);
        let stderr = String::from_utf8_lossy(&out.stderr).to_string();
        assert!(
            out.status.success(),
            "{system}: run failed: {stderr}\n{world_err}"
        );
        let summary: Value = serde_json::from_slice(&out.stdout).unwrap();
        (summary, stderr, world_out, world_err)
    };
    // Up to two more tries: on this machine the simulated controller has been seen silent for
    // about 116 ms, under the load of the whole test suite, in one Hannover run of two.
    let mut result = attempt();
    for _ in 0..2 {
        let (first, err, _, world_err) = &result;
        if first["stopped_by"] != "robot-link" {
            break;
        }
        eprintln!(
            "{system}: the robot link was lost ({}), once more; run: {err}\nsim world: {world_err}",
            first["last_device_error"]
        );
        result = attempt();
    }
    let (summary, stderr, world_out, world_err) = result;
    eprintln!("{system}: {stderr}");
    assert_eq!(
        summary["final_state"], "done",
        "{system}: {summary:#}\n{stderr}\nsim world: {world_err}"
    );
    assert_eq!(summary["link"]["missed_handshakes"], 0, "{summary:#}");
    let reg = &summary["registration"];
    assert_eq!(reg["made_here"], true);
    assert_eq!(
        reg["fiducials"],
        serde_json::json!(["F-1", "F-2", "F-3"]),
        "{reg:#}"
    );
    let drill = &summary["drill_calibration"];
    let method = if system == "hannover" {
        "two-bit"
    } else {
        "detent"
    };
    assert_eq!(
        (&drill["made_here"], &drill["method"]),
        (&Value::Bool(true), &method.into())
    );
    assert_eq!(summary["rob_T_base"]["calibrated_here"], true);
    // What the drill did, from the world's truth.
    let json_at = world_out
        .find('{')
        .unwrap_or_else(|| panic!("no report: {world_out}"));
    let truth: Value = serde_json::from_str(&world_out[json_at..]).unwrap();
    let channels = truth["channels"].as_array().unwrap();
    let t1 = channels
        .iter()
        .find(|c| c["trajectory"] == "T1")
        .unwrap_or_else(|| panic!("{system}: T1 was not drilled: {truth:#}"));
    eprintln!("{system}: {t1}");
    let error = t1["target_error_mm"].as_f64().unwrap();
    // Within the paper's absolute result (0.62 ± 0.25 mm, sec. 6.4) plus three of its SDs.
    assert!(error < 1.4, "{system}: {error} mm from the target: {t1}");
    // The supervisor stops the estimated tip within 0.5 mm of the target; the true tip is
    // off by the registration's and calibration's error along the axis besides.
    let beyond = t1["max_depth_beyond_target_mm"].as_f64().unwrap();
    assert!(
        beyond < 1.4,
        "{system}: {beyond} mm beyond the target: {t1}"
    );
    assert_eq!(channels.len(), 1, "only T1 was drilled: {truth:#}");
}

#[test]
fn hannover_from_the_demos_ct_to_a_drilled_channel_in_real_time() {
    walk_through("hannover");
}

#[test]
fn vanderbilt_from_the_demos_ct_to_a_drilled_channel_in_real_time() {
    walk_through("vanderbilt");
}
