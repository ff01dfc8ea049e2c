//! What the real protocols cost the loop in lockstep: one robot cycle of device exchange
//! (world advance, robot and tracker messages encoded, sent on loopback, received, decoded)
//! over the loopback link against the direct one. `cargo bench -p otodrill-sim --bench
//! lockstep`.

use divan::Bencher;
use otodrill_devices::{RobotCommand, TimeUs};
use otodrill_formats::system::SystemConfig;
use otodrill_runtime::link::Link;
use otodrill_sim::link::Direct;
use otodrill_sim::lockstep::Loopback;
use otodrill_world::seam::SharedWorld;
use otodrill_world::world::World;

fn main() {
    divan::main();
}

fn world(system: &str) -> (SystemConfig, SharedWorld) {
    let cfg = SystemConfig::from_embedded(system)
        .and_then(Result::ok)
        .expect("embedded system");
    let w = SharedWorld::new(World::from_system(&cfg, 1).expect("world"));
    (cfg, w)
}

/// One cycle: exchange, then hold.
fn cycle(link: &mut dyn Link, t: &mut TimeUs, cycle_us: i64) {
    *t = TimeUs(t.0 + cycle_us);
    divan::black_box(link.exchange(*t));
    link.send(*t, &RobotCommand::Hold, false);
}

#[divan::bench(args = ["hannover", "vanderbilt"])]
fn loopback(b: Bencher, system: &str) {
    let (cfg, w) = world(system);
    let cycle_us = (cfg.robot.cycle_ms * 1e3) as i64;
    let mut t = w.lock().now();
    let mut link = Loopback::start(&cfg, w).expect("devices on loopback");
    b.bench_local(|| cycle(&mut link, &mut t, cycle_us));
}

#[divan::bench(args = ["hannover", "vanderbilt"])]
fn direct(b: Bencher, system: &str) {
    let (cfg, w) = world(system);
    let cycle_us = (cfg.robot.cycle_ms * 1e3) as i64;
    let mut t = w.lock().now();
    let mut link = Direct::new(w);
    b.bench_local(|| cycle(&mut link, &mut t, cycle_us));
}
