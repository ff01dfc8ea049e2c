//! `otodrill run` in real time against the device simulators as separate processes
//! (`otodrill sim world`: the KUKA RSI and DTrack simulators on one simulated world), on
//! loopback: the loop starts, the robot and the tracker deliver, the robot is commanded, the
//! recording replays bit for bit, OpenIGTLink streams, and a killed simulator stops the run.
//!
//! The registration and calibration files are made honestly but not by measurement: the test
//! builds the same world as the simulator (`World::from_system`, system and seed alike) and
//! reads its truth. The image space is the patient marker's frame moved by a fixed transform
//! (as a CT's origin lies anywhere); `otodrill register` computes the registration from five
//! fiducials given in both frames, with a predicted TRE at the plan's target. The calibration
//! JSON holds the world's true `tool_T_tcp` and `rob_T_base` with zero residuals, in the
//! shapes `calibrate two-bit` and `calibrate hand-eye` print; without the latter, `run`
//! calibrates the robot base itself (turning the simulated robot) and is checked against the
//! truth. The plan's standoff lies 1 mm ahead of the drill's true tip along its axis, so the
//! loop has a short move to align.

mod common;
use common::*;

use std::io::Read;
use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::process::{Child, Command};
use std::time::{Duration, Instant};

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use otodrill_devices::MarkerId;
use otodrill_drivers::igtl::IgtlClient;
use otodrill_formats::markups::{Fiducial, Trajectory, write_fiducials, write_plan};
use otodrill_formats::system::SystemConfig;
use otodrill_geometry::Transform;
use otodrill_geometry::frames::{Base, Img, Pat, Rob, Tcp, Tool};
use otodrill_protocols::igtl::{Body, DecoderConfig};
use otodrill_world::phantom::lateral_block_from;
use otodrill_world::world::World;
use serde_json::{Value, json};

/// The real-time sessions run one at a time: two at once (each a simulated world and a loop)
/// on a 2-core machine starve each other's simulators into missed handshakes.
static REALTIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn one_at_a_time() -> std::sync::MutexGuard<'static, ()> {
    REALTIME
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

fn free_tcp_port() -> u16 {
    let s = TcpListener::bind("127.0.0.1:0").unwrap();
    s.local_addr().unwrap().port()
}

/// Waits for `child` and returns its stdout as JSON, failing with its stderr.
fn summary_of(child: Child) -> Value {
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "otodrill run failed: {stderr}");
    serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|e| panic!("stdout is not JSON ({e}): {stderr}"))
}

fn rows(iso: &Isometry3<f64>) -> Value {
    json!(Transform::<Rob, Base>::from_isometry(*iso).to_rows())
}

fn points_json(ps: &[Point3<f64>]) -> String {
    json!(ps.iter().map(|p| [p.x, p.y, p.z]).collect::<Vec<_>>()).to_string()
}

/// The plan, registration and calibration files for the simulated Hannover world, seed 1.
struct Files {
    _dir: tempfile::TempDir,
    dir: PathBuf,
    plan: PathBuf,
    registration: PathBuf,
    calibration: PathBuf,
    /// The drill's calibration alone (no `rob_T_base`: `run` calibrates the base itself).
    drill_calibration: PathBuf,
    /// `rob_T_base` alone (no `tool_T_tcp`: `run` calibrates the drill with the pointer).
    base_calibration: PathBuf,
    /// The lateral block's spheres in image coordinates (a markups file, S1..S5), for a
    /// registration made by touching them (`sim world --phantom lateral --assistant`).
    fiducials: PathBuf,
    /// The truth: `img_T_pat` and `tool_T_tcp`.
    img_t_pat: Isometry3<f64>,
    tool_t_tcp: Isometry3<f64>,
}

fn files() -> Files {
    let cfg = SystemConfig::load("hannover").unwrap();
    let mut world = World::from_system(&cfg, 1).unwrap();
    let block = lateral_block_from(&cfg.sim.phantoms.lateral);
    world.mount(block.clone());
    let cam_t_pat = world.truth(&MarkerId("patient".into())).unwrap();
    let img_t_pat = Isometry3::from_parts(
        Translation3::new(40.0, -25.0, 60.0),
        UnitQuaternion::from_euler_angles(0.1, -0.2, 0.3),
    );
    let img_t_tcp = img_t_pat * cam_t_pat.inverse() * world.true_tcp();
    let axis = img_t_tcp.rotation * Vector3::z();
    let tip = Point3::from(img_t_tcp.translation.vector);
    let entry = tip + axis * 6.0;
    let target = entry + axis * 20.0;
    let d = tempfile::tempdir().unwrap();
    let dir = d.path().to_path_buf();
    let plan = dir.join("plan.mrk.json");
    let line = |label: &str, e: Point3<f64>| Trajectory {
        label: label.into(),
        entry_lps_mm: e,
        target_lps_mm: e + axis * 20.0,
    };
    write_plan(
        &plan,
        &[line("T0", entry + Vector3::x() * 30.0), line("T1", entry)],
    )
    .unwrap();
    let fiducials: Vec<Point3<f64>> = [
        [0.0, 0.0, 0.0],
        [60.0, 5.0, 10.0],
        [55.0, 70.0, -5.0],
        [-5.0, 65.0, 20.0],
        [30.0, 35.0, -40.0],
    ]
    .iter()
    .map(|p| tip + Vector3::from(*p))
    .collect();
    let in_pat = |ps: &[Point3<f64>]| -> Vec<Point3<f64>> {
        ps.iter().map(|p| img_t_pat.inverse() * p).collect()
    };
    let fixed = write(&dir, "fixed.json", &points_json(&fiducials));
    let moving = write(&dir, "moving.json", &points_json(&in_pat(&fiducials)));
    let targets = write(&dir, "targets.json", &points_json(&in_pat(&[target])));
    let reg = ok_json(&[
        "register",
        "--fixed",
        s(&fixed),
        "--moving",
        s(&moving),
        "--target",
        s(&targets),
        "--fle-mm",
        "0.2",
    ]);
    let registration = write(&dir, "registration.json", &reg.to_string());
    let scene = world.scene();
    let drill = json!({
        "tool_T_tcp": json!(Transform::<Tool, Tcp>::from_isometry(scene.tool_t_tcp).to_rows()),
        "length_check_mm": 0.0,
    });
    let cal = json!([
        drill,
        { "rob_T_base": rows(&scene.rob_t_base), "translation_residual_mm": 0.0 },
    ]);
    let calibration = write(&dir, "calibration.json", &cal.to_string());
    let drill_calibration = write(&dir, "drill.json", &drill.to_string());
    let base_calibration = write(&dir, "base.json", &cal[1].to_string());
    let pat_t_block = world.phantom().unwrap().pat_t_block;
    let spheres: Vec<Fiducial> = block
        .spheres
        .iter()
        .enumerate()
        .map(|(k, p)| Fiducial {
            label: format!("S{}", k + 1),
            position_lps_mm: img_t_pat * pat_t_block * p,
        })
        .collect();
    let fiducials = dir.join("spheres.mrk.json");
    write_fiducials(&fiducials, "spheres", &spheres).unwrap();
    Files {
        _dir: d,
        dir,
        plan,
        registration,
        calibration,
        drill_calibration,
        base_calibration,
        fiducials,
        img_t_pat,
        tool_t_tcp: scene.tool_t_tcp,
    }
}

impl Files {
    /// The set-up flags of `--registration` and `calibration`.
    fn setup_files<'a>(&'a self, calibration: &'a Path) -> [&'a str; 4] {
        [
            "--registration",
            s(&self.registration),
            "--calibration",
            s(calibration),
        ]
    }
}

/// The ports of one session: the RSI server's, the DTrack receiver's, OpenIGTLink's.
struct Ports {
    robot: u16,
    tracker: u16,
    igtl: u16,
}

fn ports() -> Ports {
    Ports {
        robot: free_udp_port(),
        tracker: free_udp_port(),
        igtl: free_tcp_port(),
    }
}

/// Starts `otodrill run` with the set-up flags `setup` (it binds and waits for the robot),
/// then the simulated world with the flags `world` (it runs until the test stops it).
fn start(
    f: &Files,
    setup: &[&str],
    p: &Ports,
    (duration_s, record): (&str, &Path),
    world: &[&str],
) -> (Child, Child) {
    let mut args: Vec<String> = [
        "run",
        "--system",
        "hannover",
        "--plan",
        s(&f.plan),
        "--trajectory",
        "T1",
        "--robot",
        &format!("kuka-rsi://127.0.0.1:{}", p.robot),
        "--tracker",
        &format!("dtrack://127.0.0.1:{}", p.tracker),
        "--operator",
        "script:1",
        "--duration-s",
        duration_s,
        "--record",
        s(record),
        "--igtl-port",
        &p.igtl.to_string(),
        "--static-s",
        "1",
        "--spin-up-s",
        "0.2",
        "--connect-timeout-s",
        "10",
    ]
    .iter()
    .map(|a| a.to_string())
    .collect();
    args.extend(setup.iter().map(|a| a.to_string()));
    let run = spawn(&args);
    std::thread::sleep(Duration::from_millis(300));
    let mut sim: Vec<String> = [
        "sim",
        "world",
        "--system",
        "hannover",
        "--robot",
        &format!("127.0.0.1:{}", p.robot),
        "--tracker",
        &format!("127.0.0.1:{}", p.tracker),
        "--duration-s",
        "90",
    ]
    .iter()
    .map(|a| a.to_string())
    .collect();
    sim.extend(world.iter().map(|a| a.to_string()));
    (run, spawn(&sim))
}

/// The TRANSFORM device names an OpenIGTLink client on `port` receives while `run` runs (for
/// `limit` at most).
fn igtl_devices(port: u16, run: &mut Child, limit: Duration) -> std::collections::BTreeSet<String> {
    let addr = format!("127.0.0.1:{port}");
    let start = Instant::now();
    let mut client = loop {
        match IgtlClient::connect(&addr, Duration::from_millis(200), DecoderConfig::default()) {
            Ok(c) => break c,
            Err(e) if start.elapsed() < Duration::from_secs(10) => {
                let _ = e;
                std::thread::sleep(Duration::from_millis(50));
            }
            Err(e) => panic!("no OpenIGTLink server at {addr}: {e}"),
        }
    };
    let mut names = std::collections::BTreeSet::new();
    while run.try_wait().unwrap().is_none() && start.elapsed() < limit {
        for m in client.poll().unwrap_or_default() {
            if matches!(m.body, Body::Transform(_)) {
                names.insert(m.device_name.clone());
            }
            if matches!(m.body, Body::Point(_)) {
                names.insert(format!("POINT {}", m.device_name));
            }
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    names
}

/// How many cycles of the recording commanded a step.
fn step_commands(record: &Path) -> usize {
    let bytes = std::fs::read(record).unwrap();
    let file = otodrill_formats::mcap::read(&bytes).unwrap();
    let outputs = file.channel("/loop/outputs").unwrap().id;
    file.messages
        .iter()
        .filter(|m| m.channel_id == outputs)
        .filter(|m| {
            let v: Value = serde_json::from_slice(&m.data).unwrap();
            v["command"].get("Step").is_some()
        })
        .count()
}

fn stop(mut child: Child) -> String {
    let _ = child.kill();
    let mut err = String::new();
    let _ = child.stderr.take().unwrap().read_to_string(&mut err);
    let _ = child.wait();
    err
}

#[test]
fn run_drives_the_simulated_kuka_in_real_time_records_and_streams() {
    let _one = one_at_a_time();
    let f = files();
    let p = ports();
    let record = f.dir.join("run.mcap");
    let (mut run, sim) = start(&f, &f.setup_files(&f.calibration), &p, ("4", &record), &[]);
    let devices = igtl_devices(p.igtl, &mut run, Duration::from_secs(20));
    let out = summary_of(run);
    let sim_err = stop(sim);
    assert!(out["cycles"].as_u64().unwrap() > 200, "{out:#}\n{sim_err}");
    assert!(out["stopped_by"].is_null(), "{out:#}\n{sim_err}");
    assert_ne!(out["final_state"], "fault", "{out:#}");
    assert!((out["stop_time_s"].is_null()), "{out:#}");
    assert_eq!(
        out["plan_checked"], false,
        "a plan without a clearance record: {out:#}"
    );
    assert_eq!(out["recording"], s(&record));
    assert!(
        step_commands(&record) > 10,
        "the robot was commanded: {out:#}"
    );
    for d in [
        "DrillToTracker",
        "TcpToTracker",
        "PatientToTracker",
        "POINT Plan",
    ] {
        assert!(devices.contains(d), "{d} not among {devices:?}");
    }
    let replay = ok_json(&["replay", s(&record)]);
    assert_eq!(replay["identical"], true, "{replay:#}");
    assert_eq!(replay["cycles"], out["cycles"]);
}

#[test]
fn without_rob_t_base_run_calibrates_the_robot_base_itself_then_drills() {
    let _one = one_at_a_time();
    let f = files();
    let p = ports();
    let record = f.dir.join("calibrated.mcap");
    let t0 = Instant::now();
    let setup = f.setup_files(&f.drill_calibration);
    // A scheduling stall on this 2-core machine has cost the robot link (the simulated
    // controller silent for about 115 ms): such a run is tried up to twice more, and said.
    let attempt = || {
        let (run, sim) = start(&f, &setup, &p, ("4", &record), &[]);
        let out = summary_of(run);
        (out, stop(sim))
    };
    let (mut out, mut sim_err) = attempt();
    for _ in 0..2 {
        if out["stopped_by"] != "robot-link" {
            break;
        }
        eprintln!(
            "the robot link was lost ({}), once more",
            out["last_device_error"]
        );
        (out, sim_err) = attempt();
    }
    let took = t0.elapsed();
    let base = &out["rob_T_base"];
    eprintln!("rob_T_base: {base:#}; the run took {took:?}");
    assert_eq!(base["calibrated_here"], true, "{out:#}");
    assert_eq!(base["poses"], 6, "{out:#}");
    // The loop residual of poses recorded at rest is the tracked drill pose's noise (about
    // 0.07 mm here); 0.3 mm, about one marker's 3-D noise (0.26 mm RMS), would mean samples
    // that disagree beyond it (recorded while moving, or mispaired), and lies well inside the
    // gate (2 mm).
    let residual = base["translation_residual_mm"].as_f64().unwrap();
    assert!(residual < 0.3, "hand-eye residual {residual} mm: {out:#}");
    let rows: [[f64; 4]; 4] = serde_json::from_value(base["matrix"].clone()).unwrap();
    let found = Transform::<Rob, Base>::from_rows(&rows).unwrap();
    let world = World::from_system(&SystemConfig::load("hannover").unwrap(), 1).unwrap();
    let truth = Transform::<Rob, Base>::from_isometry(world.scene().rob_t_base);
    // Against the truth: the loop turns its corrections into the robot's base by rob_T_base's
    // rotation, which turns from 5-degree rotations to within 2 degrees (3 % of a step);
    // its translation (a few mm off: the nominal kinematics' error over small turns) only
    // shifts the fusion's encoder offset, which the filter estimates.
    let error = truth.inverse() * found;
    let error_deg = error.rotation().angle().to_degrees();
    eprintln!(
        "rob_T_base error: {error_deg:.3} deg, {:.3} mm",
        error.translation_mm().norm()
    );
    assert!(
        error_deg < 2.0,
        "rob_T_base {error_deg} degrees off: {out:#}"
    );
    assert!(out["stopped_by"].is_null(), "{out:#}\n{sim_err}");
    assert_eq!(out["link"]["missed_handshakes"], 0, "{out:#}");
    let drilling = out["transitions"]
        .as_array()
        .unwrap()
        .iter()
        .find(|t| t["to"] == "drilling")
        .unwrap_or_else(|| panic!("it never drilled: {out:#}"));
    assert!(
        drilling["at_s"].as_f64().unwrap() < 2.0,
        "two seconds of drilling: {out:#}"
    );
    assert!(step_commands(&record) > 10, "{out:#}");
    let replay = ok_json(&["replay", s(&record)]);
    assert_eq!(replay["identical"], true, "{replay:#}");
    assert_eq!(replay["cycles"], out["cycles"]);
}

/// The transitions' time of the first entry into `state`, s.
fn entered(out: &Value, state: &str) -> Option<f64> {
    out["transitions"]
        .as_array()?
        .iter()
        .find(|t| t["to"] == state)?["at_s"]
        .as_f64()
}

/// Without a registration or a drill calibration, `run` prompts for the pointer's steps and
/// takes them from the tracker stream while the simulated assistant of `sim world` does them
/// (pivot, the five spheres, the two bits: about 32 s), registers, calibrates, then aligns and
/// drills. The registration and `tool_T_tcp` it made are compared with the world's truth.
#[test]
fn without_setup_files_run_guides_the_pointer_steps_then_drills() {
    let _one = one_at_a_time();
    let f = files();
    let p = ports();
    let record = f.dir.join("guided.mcap");
    let setup = [
        "--fiducials",
        s(&f.fiducials),
        "--bit-lengths-mm",
        "40,55,60",
        "--calibration",
        s(&f.base_calibration),
        "--capture-timeout-s",
        "30",
    ];
    let world = [
        "--phantom",
        "lateral",
        "--assistant",
        "--assistant-start-s",
        "0.5",
    ];
    let (mut run, sim) = start(&f, &setup, &p, ("3", &record), &world);
    // 3D Slicer sees the pointer while it registers (and the drill's tip once the loop runs).
    let devices = igtl_devices(p.igtl, &mut run, Duration::from_secs(90));
    let out = summary_of(run);
    let sim_err = stop(sim);
    for d in ["PointerToTracker", "DrillToTracker", "TcpToRAS"] {
        assert!(devices.contains(d), "{d} not among {devices:?}");
    }
    let reg = &out["registration"];
    assert_eq!(reg["made_here"], true, "{out:#}");
    assert_eq!(
        reg["fiducials"],
        json!(["S1", "S2", "S3", "S4", "S5"]),
        "{out:#}"
    );
    assert!(reg["fre_rms_mm"].as_f64().unwrap() < 0.6, "{reg:#}");
    let rows: [[f64; 4]; 4] = serde_json::from_value(reg["matrix"].clone()).unwrap();
    let img_t_pat = Transform::<Img, Pat>::from_rows(&rows).unwrap();
    // At the plan's target (20 mm below the drill's tip): the registration's error there.
    let plan = otodrill_formats::markups::read_plan(&f.plan).unwrap();
    let target = plan.iter().find(|t| t.label == "T1").unwrap().target_lps_mm;
    let at = f.img_t_pat.inverse() * target;
    let tre = (img_t_pat.transform_point(&at) - target).norm();
    // The bounds of the virtual-time tests of the same steps (crates/experiments/tests/
    // guided.rs: the tracker's bias through the pointer puts the registration up to 1.35 mm
    // and the two-bit tip up to 1.1 mm off over 24 seeds); a wrong capture is millimetres off.
    assert!(
        tre < 1.6,
        "the registration is {tre} mm off at the target: {reg:#}"
    );
    let drill = &out["drill_calibration"];
    assert_eq!(
        (&drill["made_here"], &drill["method"]),
        (&json!(true), &json!("two-bit")),
        "{out:#}"
    );
    let rows: [[f64; 4]; 4] = serde_json::from_value(drill["tool_T_tcp"].clone()).unwrap();
    let tool_t_tcp = Transform::<Tool, Tcp>::from_rows(&rows).unwrap();
    let tip = (tool_t_tcp.translation_mm() - f.tool_t_tcp.translation.vector).norm();
    assert!(tip < 1.5, "the drill's tip is {tip} mm off: {drill:#}");
    eprintln!("guided set-up: TRE {tre:.3} mm, drill tip {tip:.3} mm; {reg:#} {drill:#}");
    assert!(out["stopped_by"].is_null(), "{out:#}\n{sim_err}");
    assert_eq!(out["link"]["missed_handshakes"], 0, "{out:#}");
    assert!(
        entered(&out, "drilling").is_some(),
        "it never drilled: {out:#}"
    );
    let replay = ok_json(&["replay", s(&record)]);
    assert_eq!(replay["identical"], true, "{replay:#}");
}

/// A robot that falls silent while the operator works with the pointer ends the set-up at
/// once, with an error saying so (the robot held meanwhile: nothing moved).
#[test]
fn a_silent_robot_ends_the_guided_set_up() {
    let _one = one_at_a_time();
    let f = files();
    let p = ports();
    let record = f.dir.join("never.mcap");
    let setup = [
        "--fiducials",
        s(&f.fiducials),
        "--bit-lengths-mm",
        "40,55,60",
    ];
    let world = ["--phantom", "lateral", "--assistant"];
    let (run, sim) = start(&f, &setup, &p, ("3", &record), &world);
    std::thread::sleep(Duration::from_millis(2_500));
    let _ = stop(sim);
    let t0 = Instant::now();
    let out = run.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{stderr}");
    assert!(
        t0.elapsed() < Duration::from_secs(2),
        "it ended soon: {stderr}"
    );
    assert!(stderr.contains("pivot the pointer"), "{stderr}");
    assert!(stderr.contains("the robot has sent nothing"), "{stderr}");
    assert!(!record.exists(), "no loop, no recording");
}

/// Ctrl-C (SIGINT) during the loop with the scripted operator: the loop holds and ends as
/// the operator's quit, the robot is told to stop, and the recording is finished (it replays).
#[test]
fn an_interrupt_ends_the_loop_as_a_quit_and_finishes_the_recording() {
    let _one = one_at_a_time();
    let f = files();
    let p = ports();
    let record = f.dir.join("interrupted.mcap");
    let setup = f.setup_files(&f.calibration);
    let (run, sim) = start(&f, &setup, &p, ("10", &record), &[]);
    // The handshake, the 1 s static recording, and a second of the loop.
    std::thread::sleep(Duration::from_millis(2_500));
    let kill = Command::new("kill")
        .args(["-INT", &run.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
    let t0 = Instant::now();
    let out = summary_of(run);
    let _ = stop(sim);
    assert!(t0.elapsed() < Duration::from_secs(2), "the run ended soon");
    assert_eq!(out["stopped_by"], "operator", "{out:#}");
    assert_eq!(out["operator_quit"], true, "{out:#}");
    assert!(out["stop_time_s"].as_f64().unwrap() < 3.0, "{out:#}");
    assert!(out["record_error"].is_null(), "{out:#}");
    let replay = ok_json(&["replay", s(&record)]);
    assert_eq!(replay["identical"], true, "{replay:#}");
}

#[test]
fn killing_the_simulators_stops_the_run_on_the_robot_link() {
    let _one = one_at_a_time();
    let f = files();
    let p = ports();
    let record = f.dir.join("killed.mcap");
    let (run, sim) = start(&f, &f.setup_files(&f.calibration), &p, ("10", &record), &[]);
    // The handshake, the 1 s static recording, and a second of the loop.
    std::thread::sleep(Duration::from_millis(2_500));
    let _ = stop(sim);
    let t0 = Instant::now();
    let out = summary_of(run);
    assert!(t0.elapsed() < Duration::from_secs(3), "the run ended soon");
    assert_eq!(out["final_state"], "fault", "{out:#}");
    assert_eq!(out["stopped_by"], "robot-link", "{out:#}");
    assert!(out["stop_time_s"].as_f64().unwrap() < 3.0, "{out:#}");
    let replay = ok_json(&["replay", s(&record)]);
    assert_eq!(replay["identical"], true, "{replay:#}");
}

#[test]
fn missing_setup_files_name_the_command_that_makes_them() {
    let f = files();
    let common = [
        "run",
        "--system",
        "hannover",
        "--plan",
        s(&f.plan),
        "--robot",
        "kuka-rsi://127.0.0.1:1",
        "--tracker",
        "dtrack://127.0.0.1:1",
    ];
    fails_with(&common, "otodrill register");
    let mut guided = common.to_vec();
    guided.extend(["--fiducials", s(&f.plan)]);
    fails_with(&guided, "no \"Fiducial\" markup");
    let mut args = common.to_vec();
    args.extend(["--registration", s(&f.registration)]);
    fails_with(&args, "otodrill calibrate two-bit");
    fails_with(&args, "--bit-lengths-mm SHORT,LONG,DRILL");
    let mut detent = args.clone();
    detent.extend(["--drill-calibration", "detent"]);
    fails_with(&detent, "no tool with role \"detent\"");
    let mut lengths = args.clone();
    lengths.extend(["--bit-lengths-mm", "40,55"]);
    fails_with(&lengths, "three numbers");
    let mut bad = args.clone();
    bad.extend(["--trajectory", "T9"]);
    fails_with(&bad, "no trajectory \"T9\"");
    args.extend(["--calibration", s(&f.calibration)]);
    let mut twice = args.clone();
    twice.extend(["--calibration", s(&f.calibration)]);
    fails_with(&twice, "two calibration files give tool_T_tcp");
    args.extend(["--operator", "keyboard"]);
    fails_with(&args, "needs a terminal");
}
