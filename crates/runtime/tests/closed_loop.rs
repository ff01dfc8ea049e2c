//! The control loop against the world simulator in virtual time: alignment, drilling along the
//! planned line, retraction, and the hole the CMM then measures.

use nalgebra::{Point2, Vector3};
use otodrill_algorithms::trajectory::Channel;
use otodrill_devices::{MarkerId, TimeUs};
use otodrill_formats::system::SystemConfig;
use otodrill_geometry::Transform;
use otodrill_runtime::cycle::{ControlLoop, Setup};
use otodrill_runtime::link::{Direct, WireFaults};
use otodrill_runtime::procedure::{Event, Procedure, QualityGates, State};
use otodrill_runtime::virtual_time::{loop_config, measure_fusion_noise, run, steady_operator};
use otodrill_world::cmm::measure_hole;
use otodrill_world::phantom::lateral_block;
use otodrill_world::seam::SharedWorld;
use otodrill_world::world::World;
use rand::SeedableRng;

fn gates() -> QualityGates {
    QualityGates {
        max_fre_mm: 1.0,
        max_predicted_tre_mm: 1.0,
        max_calibration_rms_mm: 1.0,
        max_hand_eye_residual_mm: 2.0,
    }
}

/// A loop with the scene's true calibration and registration (the experiments compute them).
fn true_setup(
    world: &World,
    channel_index: usize,
) -> (Setup, (nalgebra::Point3<f64>, nalgebra::Point3<f64>)) {
    let scene = world.scene();
    let m = world.phantom().unwrap();
    let c = m.block.channels[channel_index].clone();
    let channel = Channel::new(c.entry, c.target).unwrap();
    // Keep the roll about the drill axis where it is (the marker stays facing the camera).
    let tcp_in_block = world.cam_t_block().unwrap().inverse() * world.true_tcp();
    let img_r_tcp = channel.facing_rotation(&Vector3::x(), &(tcp_in_block.rotation * Vector3::x()));
    let setup = Setup {
        tool_t_tcp: Transform::from_isometry(scene.tool_t_tcp),
        rob_t_base: Transform::from_isometry(scene.rob_t_base),
        pat_t_img: Transform::from_isometry(m.pat_t_block),
        markers: ["drill", "robot-base", "patient"].map(|n| MarkerId(n.into())),
        channel,
        img_r_tcp,
    };
    (setup, (c.entry, c.target))
}

fn prepared() -> Procedure {
    let mut p = Procedure::new(gates());
    p.handle(
        TimeUs(0),
        Event::Registration {
            fre_mm: 0.1,
            predicted_tre_mm: 0.2,
        },
    )
    .unwrap();
    p.handle(
        TimeUs(0),
        Event::Calibration {
            rms_mm: 0.1,
            hand_eye_residual_mm: 0.1,
        },
    )
    .unwrap();
    p
}

fn drill_one(
    system: &str,
    seed: u64,
) -> (
    otodrill_runtime::virtual_time::RunSummary,
    World,
    (nalgebra::Point3<f64>, nalgebra::Point3<f64>),
) {
    let cfg = SystemConfig::from_embedded(system).unwrap().unwrap();
    let mut world = World::from_system(&cfg, seed).unwrap();
    world.mount(lateral_block());
    let (setup, line) = true_setup(&world, 9);
    let fusion = measure_fusion_noise(
        &mut world,
        &setup.markers,
        &setup.tool_t_tcp,
        2_000_000,
        &cfg,
    )
    .unwrap();
    let mut lp = ControlLoop::new(loop_config(&cfg, fusion), setup, prepared()).unwrap();
    let mut operator = steady_operator(TimeUs(0), 1.0);
    let until = TimeUs(world.now().0 + 200_000_000);
    let shared = SharedWorld::new(world);
    let summary = run(
        &mut Direct::new(shared.clone()),
        &mut lp,
        &mut operator,
        line,
        until,
        None,
        |_, _| WireFaults::default(),
    );
    (summary, shared.lock().clone(), line)
}

#[test]
fn the_loop_drills_along_the_planned_line() {
    for system in ["hannover", "vanderbilt"] {
        let (s, world, (entry, target)) = drill_one(system, 3);
        assert_eq!(s.final_state, State::Done, "{system}: {s:?}");
        assert_eq!(s.stopped_by, None);
        assert!(
            s.max_lateral_deviation_mm < 0.5,
            "{system}: true lateral deviation {} mm",
            s.max_lateral_deviation_mm
        );
        assert!(
            s.max_depth_beyond_target_mm < 0.5,
            "{system}: {} mm beyond the target",
            s.max_depth_beyond_target_mm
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
