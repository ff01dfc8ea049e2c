//! What the loop's tests and benchmarks set up alike: a loop that starts from the scene's true
//! calibration and registration, its procedure past both quality gates.

#![allow(dead_code)] // each test binary uses its own part

use nalgebra::{Point3, Vector3};
use otodrill_algorithms::trajectory::Channel;
use otodrill_devices::{MarkerId, TimeUs};
use otodrill_geometry::Transform;
use otodrill_runtime::cycle::Setup;
use otodrill_runtime::procedure::{Event, Procedure, QualityGates};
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
        markers: ["drill", "robot-base", "patient"].map(|n| MarkerId(n.into())),
        channel,
        img_r_tcp,
    };
    (setup, (c.entry, c.target))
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
