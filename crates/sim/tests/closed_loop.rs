//! The control loop against the world simulator in virtual time: alignment, drilling along the
//! planned line, retraction, and the hole the CMM then measures.

use nalgebra::Point2;
use otodrill_devices::TimeUs;
use otodrill_runtime::cycle::ControlLoop;
use otodrill_runtime::procedure::State;
use otodrill_runtime::virtual_time::{run, steady_operator};
use otodrill_sim::link::Direct;
use otodrill_sim::truth::Truth;
use otodrill_world::cmm::measure_hole;
use otodrill_world::seam::SharedWorld;
use otodrill_world::world::World;
use rand::SeedableRng;

mod common;
use common::{Ready, prepared, ready};

fn drill_one(
    system: &str,
    seed: u64,
) -> (
    otodrill_runtime::virtual_time::RunSummary,
    Truth,
    World,
    (nalgebra::Point3<f64>, nalgebra::Point3<f64>),
) {
    let Ready {
        world,
        setup,
        line,
        config,
    } = ready(system, seed);
    let mut lp = ControlLoop::new(config, setup, prepared()).unwrap();
    let mut operator = steady_operator(TimeUs(0), 1.0);
    let until = TimeUs(world.now().0 + 200_000_000);
    let shared = SharedWorld::new(world);
    let mut truth = Truth::new(shared.clone(), line);
    let summary = run(
        &mut Direct::new(shared.clone()),
        &mut lp,
        &mut operator,
        until,
        None,
        &mut truth,
    );
    (summary, truth, shared.lock().clone(), line)
}

#[test]
fn the_loop_drills_along_the_planned_line() {
    for system in ["hannover", "vanderbilt"] {
        let (s, truth, world, (entry, target)) = drill_one(system, 3);
        assert_eq!(s.final_state, State::Done, "{system}: {s:?}");
        assert_eq!(s.stopped_by, None);
        assert!(
            truth.max_lateral_deviation_mm < 0.5,
            "{system}: true lateral deviation {} mm",
            truth.max_lateral_deviation_mm
        );
        assert!(
            truth.max_depth_beyond_target_mm < 0.5,
            "{system}: {} mm beyond the target",
            truth.max_depth_beyond_target_mm
        );
        // The CMM sees a hole near the plan at the top and at the bottom face.
        let m = world.phantom().unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        for z in [0.0, -35.0] {
            let planned = Point2::new(entry.x, entry.y);
            let h = measure_hole(&m.cuts, z, planned, 5.0, 0.001, &mut rng).expect("a hole");
            let dev = (h.centre - planned).norm();
            eprintln!("{system}: hole deviation at z = {z}: {dev:.3} mm");
            assert!(dev < 0.5, "{system}: {dev} mm at z = {z}");
        }
        let _ = target;
    }
}

#[test]
fn a_loop_whose_cycle_or_fusion_step_is_zero_is_refused_rather_than_never_advancing() {
    let r = common::ready("hannover", 1);
    let mut zero_step = r.config.clone();
    zero_step.fusion.step_us = 0;
    let refused = ControlLoop::new(zero_step, r.setup.clone(), common::prepared()).err();
    assert_eq!(
        refused.map(|e| e.0),
        Some("fusion.step_us"),
        "a zero fusion step"
    );
    let mut zero_cycle = r.config.clone();
    zero_cycle.cycle_us = 0;
    let refused = ControlLoop::new(zero_cycle, r.setup, common::prepared()).err();
    assert_eq!(refused.map(|e| e.0), Some("cycle_us"));
}
