//! The real-time link against the simulated controllers on loopback, on the wall clock: the
//! robot's thread answers every controller message, the loop gets a state every cycle.

use std::net::UdpSocket;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use nalgebra::Isometry3;
use otodrill_devices::{DeviceError, RobotCommand, TimeUs, Tracker, TrackerFrame};
use otodrill_drivers::melfa::{MelfaConfig, MelfaDriver};
use otodrill_drivers::rsi::{RsiConfig, RsiServer};
use otodrill_runtime::link::Link;
use otodrill_runtime::realtime::{Realtime, RealtimeRobot, RealtimeStats, Spindle};
use otodrill_sim::latency::LatencySummary;
use otodrill_sim::melfa::{MelfaSim, MelfaSimConfig};
use otodrill_sim::pose::PoseIntegrator;
use otodrill_sim::rsi::{RsiSim, RsiSimConfig};
use otodrill_sim::serve::{Controller, spawn_controller};

/// A tracker that sees nothing (this test is about the robot's link).
struct Blind;

impl Tracker for Blind {
    fn poll(&mut self, _now: TimeUs) -> Result<Option<TrackerFrame>, DeviceError> {
        Ok(None)
    }
    fn rate_hz(&self) -> f64 {
        60.0
    }
}

fn free_udp_port() -> u16 {
    UdpSocket::bind("127.0.0.1:0")
        .and_then(|s| s.local_addr())
        .map(|a| a.port())
        .expect("a free port")
}

fn truth() -> PoseIntegrator {
    PoseIntegrator::new(Isometry3::translation(500.0, 0.0, 400.0), [0.0; 6])
}

/// Holds the robot over `robot` for 3 s of loop cycles against `controller`; asserts that
/// the loop got a state every cycle and the controller an answer to each message, and that the
/// controller ended as `ends` says (the workstation's stop).
fn hold(what: &str, robot: Box<dyn RealtimeRobot>, controller: impl Controller, ends: &str) {
    let stop = Arc::new(AtomicBool::new(false));
    let controller = spawn_controller(controller, stop.clone(), Some(Duration::from_secs(20)));
    let cycle_us = robot.cycle_us();
    let mut link = Realtime::new(robot, Box::new(Blind), Spindle::new(0));
    link.handshake(Duration::from_secs(5))
        .expect("the controller sends");
    link.begin();
    let cycles = 3_000_000 / cycle_us;
    for n in 1..=cycles {
        let t = TimeUs(n * cycle_us);
        let _ = link.exchange(t);
        link.send(t, &RobotCommand::Hold, false);
    }
    let stats = link.stats();
    link.finish();
    stop.store(true, Ordering::Relaxed);
    let end = controller.join().unwrap();
    assert!(end.state.contains(ends), "{what}: {end:?}");
    assert_answered(what, stats, end.latency, cycles);
}

fn assert_answered(what: &str, stats: RealtimeStats, latency: LatencySummary, cycles: i64) {
    assert_eq!(stats.missed_handshakes, 0, "{what}: {stats:?}");
    assert!(
        latency.replies as i64 >= cycles - 5,
        "{what}: {latency:?} over {cycles} cycles"
    );
    // Loopback, a thread that waits on the socket: well inside one cycle even on a loaded
    // machine (the controller's own limit is the cycle).
    assert!(
        latency.median_us.is_some_and(|m| m < 2_000),
        "{what}: {latency:?}"
    );
}

#[test]
fn the_robots_thread_answers_every_kuka_message_while_the_loop_holds() {
    let port = free_udp_port();
    let server = RsiServer::bind(format!("127.0.0.1:{port}"), RsiConfig::default()).unwrap();
    let sim = RsiSim::new(
        "127.0.0.1:0".parse().unwrap(),
        format!("127.0.0.1:{port}").parse().unwrap(),
        RsiSimConfig::default(),
        truth(),
    )
    .unwrap();
    hold("RSI", Box::new(server), sim, "StopRequested");
}

#[test]
fn the_robots_thread_answers_every_melfa_message_while_the_loop_holds() {
    let config = MelfaSimConfig::default();
    let sim = MelfaSim::bind("127.0.0.1:0".parse().unwrap(), config, truth()).unwrap();
    let at = sim.local_addr().unwrap();
    let driver =
        MelfaDriver::connect("127.0.0.1:0", at.to_string(), MelfaConfig::default()).unwrap();
    hold("MXT", Box::new(driver), sim, "End");
}

#[test]
fn the_factorys_robot_never_sends_a_step_beyond_the_systems_limits() {
    let cfg = otodrill_formats::system::SystemConfig::from_embedded("hannover")
        .and_then(Result::ok)
        .unwrap();
    let port = free_udp_port();
    let mut robot =
        otodrill_runtime::connect::robot(&format!("kuka-rsi://127.0.0.1:{port}"), &cfg).unwrap();
    let mut sim = RsiSim::new(
        "127.0.0.1:0".parse().unwrap(),
        format!("127.0.0.1:{port}").parse().unwrap(),
        RsiSimConfig::default(),
        truth(),
    )
    .unwrap();
    sim.step(TimeUs(0));
    let big = RobotCommand::Step {
        translation_mm: nalgebra::Vector3::new(5.0, 0.0, 0.0),
        rotation_rad: nalgebra::Vector3::zeros(),
    };
    robot.servo(TimeUs(0), big).unwrap();
    assert!(robot.wait_readable(Duration::from_secs(2)).unwrap());
    robot
        .poll(TimeUs(100))
        .unwrap()
        .expect("the controller's state");
    std::thread::sleep(Duration::from_millis(20));
    sim.step(TimeUs(12_000));
    let sent = sim
        .last_correction()
        .expect("a correction reached the controller");
    let norm = nalgebra::Vector3::from(sent.xyz_mm).norm();
    assert!(
        norm > 0.0 && norm <= cfg.robot.max_step_mm + 1e-6,
        "{sent:?}"
    );
}
