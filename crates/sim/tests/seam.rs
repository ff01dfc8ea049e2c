//! One world behind the device simulators, in lockstep over the real protocols on loopback: the
//! RSI controller simulator moves the world's robot, and the DTrack simulator reports the drill
//! marker that robot carries.

use std::net::SocketAddr;
use std::time::{Duration, Instant};

use nalgebra::Vector3;
use otodrill_devices::{MarkerId, Robot, RobotCommand, TimeUs, Tracker, TrackerFrame};
use otodrill_drivers::dtrack::DtrackTracker;
use otodrill_drivers::rsi::{RsiConfig, RsiServer};
use otodrill_formats::system::SystemConfig;
use otodrill_protocols::rsi::CorrectionMode;
use otodrill_sim::dtrack::{DtrackSim, DtrackSimConfig};
use otodrill_sim::rsi::{RsiSim, RsiSimConfig};
use otodrill_world::seam::SharedWorld;
use otodrill_world::world::World;

fn lo() -> SocketAddr {
    "127.0.0.1:0".parse().unwrap()
}

/// Loopback delivery is immediate in practice; retries only absorb a loaded machine.
fn settled<T>(mut f: impl FnMut() -> Option<T>) -> Option<T> {
    let start = Instant::now();
    loop {
        if let Some(v) = f() {
            return Some(v);
        }
        if start.elapsed() > Duration::from_secs(2) {
            return None;
        }
        std::thread::sleep(Duration::from_millis(1));
    }
}

#[test]
fn the_tracker_sees_the_robot_that_the_robot_simulator_moves() {
    let cfg = SystemConfig::from_embedded("hannover").unwrap().unwrap();
    let world = SharedWorld::new(World::from_system(&cfg, 1).unwrap());
    let mode = CorrectionMode::Relative;
    let mut server = RsiServer::bind(
        lo(),
        RsiConfig {
            mode,
            ..RsiConfig::default()
        },
    )
    .unwrap();
    let mut robot_sim = RsiSim::new(
        lo(),
        server.local_addr().unwrap(),
        RsiSimConfig {
            mode,
            ..RsiSimConfig::default()
        },
        world.clone(),
    )
    .unwrap();
    let mut tracker = DtrackTracker::bind("127.0.0.1:0", Default::default()).unwrap();
    let bodies: Vec<MarkerId> = cfg.tools.iter().map(|t| MarkerId(t.name.clone())).collect();
    let target = tracker.local_addr().unwrap().to_string();
    let mut tracker_sim = DtrackSim::new(
        &target,
        DtrackSimConfig::new(bodies, 25.0),
        Box::new(world.clone()),
    )
    .unwrap();

    let drill_in_frame = |f: &TrackerFrame| {
        f.markers
            .iter()
            .find(|m| m.id.0 == "Body0")
            .and_then(|m| m.pose.value().map(|p| p.translation_mm()))
    };
    let mut first: Option<Vector3<f64>> = None;
    let mut last: Option<Vector3<f64>> = None;
    // 2 s of 12 ms cycles: +0.05 mm along base x each cycle for the first 100 cycles (5 mm).
    for k in 1..=166i64 {
        let now = TimeUs(k * 12_000);
        robot_sim.step(now);
        let state = settled(|| {
            server.service(now);
            server.poll(now).ok().flatten()
        });
        assert!(state.is_some(), "cycle {k}: no <Rob> from the simulator");
        let cmd = if k <= 100 {
            RobotCommand::Step {
                translation_mm: Vector3::new(0.05, 0.0, 0.0),
                rotation_rad: Vector3::zeros(),
            }
        } else {
            RobotCommand::Hold
        };
        server.servo(now, cmd).unwrap();
        if now.0 % 40_000 < 12_000 {
            let _ = tracker_sim.step(now);
            if let Some(f) = settled(|| tracker.poll(now).ok().flatten()) {
                let p = drill_in_frame(&f);
                if first.is_none() {
                    first = p;
                }
                last = p.or(last);
            }
        }
    }
    let (first, last) = (
        first.expect("a first drill pose"),
        last.expect("a last drill pose"),
    );
    let moved_cam = last - first;
    let moved_base = world
        .lock()
        .cam_t_base()
        .inverse_transform_vector(&moved_cam);
    // The robot simulator applied 100 corrections of 0.05 mm; the tracker saw them, through DTrack.
    assert!(
        (moved_base - Vector3::new(5.0, 0.0, 0.0)).norm() < 0.6,
        "{moved_base}"
    );
}
