//! What the loop's tests and benchmarks set up alike: a loop that starts from the scene's true
//! calibration and registration, its procedure past both quality gates.

#![allow(dead_code)] // each test binary uses its own part

use nalgebra::{Point3, Vector3};
use otodrill_algorithms::trajectory::Channel;
use otodrill_devices::{MarkerId, TimeUs};
use otodrill_formats::system::SystemConfig;
use otodrill_geometry::Transform;
use otodrill_runtime::cycle::{LoopConfig, LoopMarkers, Setup};
use otodrill_runtime::procedure::{Event, Procedure, QualityGates};
use otodrill_runtime::virtual_time::loop_config;
use otodrill_sim::link::measure_fusion_noise;
use otodrill_world::phantom::lateral_block;
use otodrill_world::world::World;

/// The loop's setup for channel `channel_index` of the mounted block, with the scene's true
/// calibration and registration (the experiments compute them), and that channel's entry and
/// target in the block's frame.
pub fn true_setup(world: &World, channel_index: usize) -> (Setup, (Point3<f64>, Point3<f64>)) {
    let scene = world.scene();
    let m = world.phantom().expect("a mounted phantom");
    let c = &m.block.channels[channel_index];
    let channel = Channel::new(c.entry, c.target).expect("a channel");
    // Keep the roll about the drill axis where it is (the marker stays facing the camera).
    let tcp_in_block = world.cam_t_block().expect("a phantom").inverse() * world.true_tcp();
    let img_r_tcp = channel.facing_rotation(&Vector3::x(), &(tcp_in_block.rotation * Vector3::x()));
    let setup = Setup {
        tool_t_tcp: Transform::from_isometry(scene.tool_t_tcp),
        rob_t_base: Transform::from_isometry(scene.rob_t_base),
        pat_t_img: Transform::from_isometry(m.pat_t_block),
        markers: LoopMarkers {
            drill: MarkerId("drill".into()),
            robot_base: MarkerId("robot-base".into()),
            patient: MarkerId("patient".into()),
        },
        channel,
        img_r_tcp,
    };
    (setup, (c.entry, c.target))
}

/// A world ready for the loop: the lateral block mounted, the true setup for its channel 9
/// and that channel's entry and target ([`true_setup`]), and the loop's configuration with
/// the fusion's noise measured from 2 s of the world at rest.
pub struct Ready {
    pub world: World,
    pub setup: Setup,
    pub line: (Point3<f64>, Point3<f64>),
    pub config: LoopConfig,
}

/// [`Ready`] for the embedded system `system` and world seed `seed`.
pub fn ready(system: &str, seed: u64) -> Ready {
    let cfg = SystemConfig::from_embedded(system)
        .expect("a valid system")
        .expect("an embedded system");
    let mut world = World::from_system(&cfg, seed).expect("a world");
    world.mount(lateral_block());
    let (setup, line) = true_setup(&world, 9);
    let fusion = measure_fusion_noise(
        &mut world,
        &setup.markers,
        &setup.tool_t_tcp,
        2_000_000,
        &cfg,
    )
    .expect("the fusion's noise");
    Ready {
        world,
        setup,
        line,
        config: loop_config(&cfg, fusion),
    }
}

/// A procedure past registration and calibration (FRE 0.1 mm, residuals 0.1 mm).
pub fn prepared() -> Procedure {
    let mut p = Procedure::new(QualityGates::DEFAULT);
    let registration = Event::Registration {
        fre_mm: 0.1,
        predicted_tre_mm: 0.2,
    };
    let calibration = Event::Calibration {
        rms_mm: 0.1,
        hand_eye_residual_mm: 0.1,
    };
    p.handle(TimeUs(0), registration)
        .expect("registration passes");
    p.handle(TimeUs(0), calibration)
        .expect("calibration passes");
    p
}
