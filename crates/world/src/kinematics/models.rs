//! Nominal kinematics of the paper's two robots, from public robot descriptions (each model's
//! source is in its doc comment).

use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};

use super::{Chain, Joint};

fn joint(
    origin: Isometry3<f64>,
    axis: Vector3<f64>,
    limits_deg: [f64; 2],
    speed_deg_s: f64,
) -> Joint {
    Joint {
        origin,
        axis: Unit::new_normalize(axis),
        limits_rad: limits_deg.map(f64::to_radians),
        max_speed_rad_s: speed_deg_s.to_radians(),
    }
}

fn at(x: f64, y: f64, z: f64) -> Isometry3<f64> {
    Isometry3::from_parts(Translation3::new(x, y, z), UnitQuaternion::identity())
}

/// The original KUKA KR 3 (KR C3, reach about 635 mm), from the URDF of ros-industrial
/// kuka_experimental `kuka_kr3_support/urdf/kr3_macro.xacro` (contributed as "KR3 (original,
/// 2005 version)", measured from KUKA's drawings; not checked against them here). Zero pose:
/// arm straight up ("candle").
///
/// The flange frame here has z out of the flange, along the A6 axis (link 6's z; ROS's
/// `tool0` convention). The URDF's `tool0` is link 6 turned 90° about y, which in this
/// candle-zero model points z sideways, perpendicular to A6 (the rpy of the horizontal-zero
/// KUKA models, copied); we do not follow it, so that a tool along the flange axis is along z.
pub fn kr3() -> Chain {
    let (z, y) = (Vector3::z(), Vector3::y());
    Chain {
        name: "KUKA KR 3".into(),
        joints: [
            joint(at(0.0, 0.0, 175.0), -z, [-180.0, 180.0], 240.0),
            joint(at(100.0, 100.0, 175.0), y, [-45.0, 135.0], 210.0),
            joint(at(0.0, 0.0, 265.0), y, [-135.0, 135.0], 240.0),
            joint(at(0.0, -100.0, 45.0), -z, [-180.0, 180.0], 375.0),
            joint(at(0.0, 0.0, 225.0), y, [-135.0, 135.0], 300.0),
            joint(at(0.0, 0.0, 75.0), -z, [-350.0, 350.0], 375.0),
        ],
        flange: Isometry3::identity(),
    }
}

/// Standard DH link transform Tz(d)·Tx(a)·Rx(α) (after the joint's Rz(θ)).
fn dh_link(d: f64, a: f64, alpha_deg: f64) -> Isometry3<f64> {
    at(0.0, 0.0, d)
        * at(a, 0.0, 0.0)
        * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), alpha_deg.to_radians())
}

/// The Mitsubishi RV-3S (RV-3SB/SD family, reach about 642 mm), from the standard DH table of
/// 4rtur1t0/ARTE `robots/MITSUBISHI/rv-3sb/parameters.m` (the ARTE robotics toolbox),
/// θ = [q1, q2 - 90°, q3, q4, q5, q6]. At q = 0 the upper arm is vertical and the forearm
/// horizontal.
pub fn rv3s() -> Chain {
    // (d, a, alpha) per link, theta offset, limits, max speed.
    let dh = [
        (350.0, 95.0, -90.0, 0.0, [-170.0, 170.0], 250.0),
        (0.0, 245.0, 0.0, -90.0, [-90.0, 135.0], 187.0),
        (0.0, 135.0, -90.0, 0.0, [-20.0, 171.0], 250.0),
        (270.0, 0.0, 90.0, 0.0, [-160.0, 160.0], 412.0),
        (0.0, 0.0, -90.0, 0.0, [-120.0, 120.0], 412.0),
        (85.0, 0.0, 0.0, 0.0, [-360.0, 360.0], 660.0),
    ];
    let mut previous = Isometry3::identity();
    let joints = dh.map(|(d, a, alpha, offset_deg, limits, speed)| {
        let theta0 =
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), f64::to_radians(offset_deg));
        let j = joint(previous * theta0, Vector3::z(), limits, speed);
        previous = dh_link(d, a, alpha);
        j
    });
    Chain {
        name: "Mitsubishi RV-3S".into(),
        joints,
        flange: previous,
    }
}
