//! The loopback link in lockstep: a differential command sent through the workstation's robot
//! driver moves the simulated robot by that much, over each system's real protocol, and the
//! tracker's frames arrive through its driver.

use nalgebra::Vector3;
use otodrill_devices::{RobotCommand, TimeUs};
use otodrill_formats::system::SystemConfig;
use otodrill_runtime::link::Link;
use otodrill_sim::lockstep::Loopback;
use otodrill_world::seam::SharedWorld;
use otodrill_world::world::World;

/// Commands `step_mm` along base x for `n` cycles, then holds for 25; returns how far the
/// robot's reported (encoder) TCP moved, in base.
fn moved(system: &str, step_mm: f64, n: i64) -> (Vector3<f64>, u32) {
    let (d, _, f) = moved_and_turned(system, Vector3::new(step_mm, 0.0, 0.0), Vector3::zeros(), n);
    (d, f)
}

/// Commands `d` mm and `w` rad (rotation vector) per cycle in base for `n` cycles, then holds
/// for 25; returns the reported TCP's translation, its rotation vector, and the frames seen.
fn moved_and_turned(
    system: &str,
    d: Vector3<f64>,
    w: Vector3<f64>,
    n: i64,
) -> (Vector3<f64>, Vector3<f64>, u32) {
    let cfg = SystemConfig::from_embedded(system).unwrap().unwrap();
    let world = SharedWorld::new(World::from_system(&cfg, 1).unwrap());
    let mut link = Loopback::start(&cfg, world.clone()).unwrap();
    let cycle_us = (cfg.robot.cycle_ms * 1e3) as i64;
    let start = world.lock().robot().measured_cp();
    let mut t = world.lock().now();
    let mut frames = 0;
    for k in 0..n + 25 {
        t = TimeUs(t.0 + cycle_us);
        let tap = link.exchange(t);
        let reported = tap
            .robot
            .as_ref()
            .and_then(|r| r.value())
            .map(|s| *s.measured_cp.isometry());
        let reported =
            reported.unwrap_or_else(|| panic!("{system}: cycle {k} without the robot's state"));
        let truth = world.lock().robot().measured_cp();
        // What the driver decoded is what the controller measured (at its last link cycle).
        assert!(
            (reported.translation.vector - truth.translation.vector).norm() < 0.05
                && (reported.rotation * truth.rotation.inverse()).angle() < 1e-4,
            "{system}: cycle {k}: reported {reported:?}, measured {truth:?}"
        );
        frames += u32::from(tap.frame.is_some());
        let cmd = if k < n {
            RobotCommand::Step {
                translation_mm: d,
                rotation_rad: w,
            }
        } else {
            RobotCommand::Hold
        };
        link.send(t, &cmd, false);
    }
    let end = world.lock().robot().measured_cp();
    (
        end.translation.vector - start.translation.vector,
        (end.rotation * start.rotation.inverse()).scaled_axis(),
        frames,
    )
}

#[test]
fn commands_move_the_robot_by_what_they_say() {
    for (system, step) in [("hannover", 0.05), ("vanderbilt", 0.2)] {
        let (d, frames) = moved(system, step, 50);
        let want = Vector3::new(50.0 * step, 0.0, 0.0);
        assert!(
            (d - want).norm() < 0.05 * want.norm(),
            "{system}: moved {d}, want {want}"
        );
        assert!(frames > 20, "{system}: {frames} tracker frames");
    }
}

#[test]
fn turning_commands_turn_the_robot_by_what_they_say() {
    for system in ["hannover", "vanderbilt"] {
        let w = Vector3::new(0.0003, -0.0002, 0.0004);
        let (d, r, _) = moved_and_turned(system, Vector3::new(0.01, 0.02, -0.03), w, 50);
        assert!(
            (r - 50.0 * w).norm() < 0.05 * (50.0 * w).norm(),
            "{system}: turned {r}"
        );
        let want = Vector3::new(0.5, 1.0, -1.5);
        assert!(
            (d - want).norm() < 0.05 * want.norm(),
            "{system}: moved {d}"
        );
    }
}

/// Paced, the loopback link keeps the wall clock with virtual time (`demo --realtime`).
#[test]
fn a_paced_link_takes_the_cycles_real_time() {
    let cfg = SystemConfig::from_embedded("hannover").unwrap().unwrap();
    let world = SharedWorld::new(World::from_system(&cfg, 1).unwrap());
    let mut link = Loopback::start(&cfg, world.clone()).unwrap().paced();
    let cycle_us = (cfg.robot.cycle_ms * 1e3) as i64;
    let mut t = world.lock().now();
    let start = std::time::Instant::now();
    for _ in 0..25 {
        t = TimeUs(t.0 + cycle_us);
        assert!(link.exchange(t).robot.is_some());
        link.send(t, &RobotCommand::Hold, false);
    }
    let wall = start.elapsed().as_secs_f64();
    // 25 cycles of 12 ms: 0.3 s, never faster.
    assert!((0.29..2.0).contains(&wall), "{wall} s");
}
