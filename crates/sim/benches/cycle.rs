//! Wall time of one control cycle (filters, fusion, control law, supervisor):
//! `cargo bench -p otodrill-sim --bench cycle`. The inputs are recorded from a simulated
//! drilling first, so the benchmark times the loop alone. Goal: median under 10 µs, p99.9
//! under 50 µs, a small share of the shortest robot cycle (RSI's 4 ms).

use std::time::Instant;

use otodrill_devices::{RobotState, Sample, TimeUs, TrackerFrame};
use otodrill_runtime::cycle::{ControlLoop, Inputs};
use otodrill_runtime::hmi::HmiInput;
use otodrill_sim::link::robot_sample;

#[path = "../tests/common/mod.rs"]
mod common;

fn main() {
    let common::Ready {
        mut world,
        setup,
        config,
        ..
    } = common::ready("hannover", 1);
    // Record 20 000 cycles of inputs (4 minutes of 12 ms cycles) from the world.
    let mut recorded: Vec<(TimeUs, Option<TrackerFrame>, Sample<RobotState>)> = Vec::new();
    let mut lp = ControlLoop::new(config.clone(), setup.clone(), common::prepared()).expect("loop");
    let mut t = world.now();
    for _ in 0..20_000 {
        t = TimeUs(t.0 + config.cycle_us);
        world.advance_to(t);
        let frame = world.tracker_mut().poll(t);
        let robot = robot_sample(&world);
        let out = lp.cycle(&Inputs {
            now: t,
            frame: frame.as_ref(),
            robot: Some(&robot),
            malformed: 0,
            hmi: HmiInput::default(),
            spindle_at_speed: false,
        });
        if let otodrill_devices::RobotCommand::Step {
            translation_mm: a,
            rotation_rad: r,
        } = out.command
        {
            world
                .robot_mut()
                .correct(&nalgebra::Vector6::new(a.x, a.y, a.z, r.x, r.y, r.z));
        }
        recorded.push((t, frame, robot));
    }
    // Replay them into a fresh loop, timing each cycle.
    let mut lp = ControlLoop::new(config, setup, common::prepared()).expect("loop");
    let mut ns: Vec<u128> = recorded
        .iter()
        .map(|(t, f, r)| {
            let inputs = Inputs {
                now: *t,
                frame: f.as_ref(),
                robot: Some(r),
                malformed: 0,
                hmi: HmiInput::default(),
                spindle_at_speed: false,
            };
            let start = Instant::now();
            std::hint::black_box(lp.cycle(&inputs));
            start.elapsed().as_nanos()
        })
        .collect();
    ns.sort_unstable();
    let q = |p: f64| ns[((ns.len() - 1) as f64 * p) as usize] as f64 / 1000.0;
    println!(
        "control cycle over {} cycles: median {:.2} µs, p99 {:.2} µs, p99.9 {:.2} µs, max {:.2} µs",
        ns.len(),
        q(0.5),
        q(0.99),
        q(0.999),
        q(1.0)
    );
}
