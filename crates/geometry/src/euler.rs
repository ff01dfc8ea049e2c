//! Euler conventions, one place each. Every device names its angles differently; getting one
//! wrong turns the drill about the wrong axis, so each is tested against its protocol document.
//!
//! | who | angles | matrix | unit | source |
//! |---|---|---|---|---|
//! | KUKA (RSI `RIst`, `RKorr`) | A, B, C | Rz(A)·Ry(B)·Rx(C) | degrees | KUKA's XYZ-ABC convention as Roboception's rc_visard documentation restates it ("KUKA XYZ-ABC format") |
//! | ART DTrack `6d` | η, θ, φ | Rx(η)·Ry(θ)·Rz(φ); `b0..b8` column-wise | degrees | ART DTrackSDK (`DTrackDataTypes.hpp`: "rotation matrix (column-wise)"), checked on a public `6d` sample |
//! | Mitsubishi MELFA (MXT `POSE`) | A, B, C | Rz(C)·Ry(B)·Rx(A) | radians on MXT | see [`melfa_abc_rad_to_rotation`] |
//! | Kalman filter of sec. 5.3 | yaw, pitch, roll | Rz·Ry·Rx (Z-Y-X) | radians | our assumption: the paper names none |

use nalgebra::{Matrix3, Rotation3, UnitQuaternion};

/// Rotation about x by `a` radians.
pub fn rx(a: f64) -> Rotation3<f64> {
    let (s, c) = a.sin_cos();
    Rotation3::from_matrix_unchecked(Matrix3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c))
}

/// Rotation about y by `a` radians.
pub fn ry(a: f64) -> Rotation3<f64> {
    let (s, c) = a.sin_cos();
    Rotation3::from_matrix_unchecked(Matrix3::new(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c))
}

/// Rotation about z by `a` radians.
pub fn rz(a: f64) -> Rotation3<f64> {
    let (s, c) = a.sin_cos();
    Rotation3::from_matrix_unchecked(Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0))
}

/// Below this |cos(middle angle)| the first and last axes align (gimbal lock); the last angle is
/// then set to 0 and the first takes the whole rotation.
const GIMBAL_COS: f64 = 1e-9;

/// R = Rz(z)·Ry(y)·Rx(x), angles in radians.
pub fn zyx_to_rotation([z, y, x]: [f64; 3]) -> Rotation3<f64> {
    rz(z) * ry(y) * rx(x)
}

/// `[z, y, x]` with R = Rz(z)·Ry(y)·Rx(x), y in [-pi/2, pi/2], z and x in (-pi, pi].
pub fn rotation_to_zyx(r: &Rotation3<f64>) -> [f64; 3] {
    let m = r.matrix();
    let y = (-m[(2, 0)]).clamp(-1.0, 1.0).asin();
    if y.cos() > GIMBAL_COS {
        [m[(1, 0)].atan2(m[(0, 0)]), y, m[(2, 1)].atan2(m[(2, 2)])]
    } else {
        [(-m[(0, 1)]).atan2(m[(1, 1)]), y, 0.0]
    }
}

/// R = Rx(x)·Ry(y)·Rz(z), angles in radians.
pub fn xyz_to_rotation([x, y, z]: [f64; 3]) -> Rotation3<f64> {
    rx(x) * ry(y) * rz(z)
}

/// `[x, y, z]` with R = Rx(x)·Ry(y)·Rz(z), y in [-pi/2, pi/2].
pub fn rotation_to_xyz(r: &Rotation3<f64>) -> [f64; 3] {
    let m = r.matrix();
    let y = m[(0, 2)].clamp(-1.0, 1.0).asin();
    if y.cos() > GIMBAL_COS {
        [
            (-m[(1, 2)]).atan2(m[(2, 2)]),
            y,
            (-m[(0, 1)]).atan2(m[(0, 0)]),
        ]
    } else {
        [m[(2, 1)].atan2(m[(1, 1)]), y, 0.0]
    }
}

fn deg3(v: [f64; 3]) -> [f64; 3] {
    v.map(f64::to_degrees)
}

fn rad3(v: [f64; 3]) -> [f64; 3] {
    v.map(f64::to_radians)
}

/// KUKA A, B, C in degrees: R = Rz(A)·Ry(B)·Rx(C) (intrinsic z-y'-x'': A about Z, B about the
/// new Y, C about the newest X).
pub fn kuka_abc_deg_to_rotation(abc_deg: [f64; 3]) -> Rotation3<f64> {
    zyx_to_rotation(rad3(abc_deg))
}

/// KUKA `[A, B, C]` in degrees of a rotation.
pub fn rotation_to_kuka_abc_deg(r: &Rotation3<f64>) -> [f64; 3] {
    deg3(rotation_to_zyx(r))
}

/// DTrack `6d` matrix `b0..b8`, stored column-wise: R = [[b0 b3 b6], [b1 b4 b7], [b2 b5 b8]].
pub fn dtrack_columnwise_to_rotation(b: [f64; 9]) -> Matrix3<f64> {
    Matrix3::from_column_slice(&b)
}

/// The nine numbers `b0..b8` DTrack sends for a rotation (column-wise).
pub fn rotation_to_dtrack_columnwise(r: &Rotation3<f64>) -> [f64; 9] {
    let mut b = [0.0; 9];
    b.copy_from_slice(r.matrix().as_slice()); // nalgebra stores column-major
    b
}

/// DTrack's optional Euler triple η, θ, φ in degrees: R = Rx(η)·Ry(θ)·Rz(φ).
pub fn dtrack_euler_deg_to_rotation(eta_theta_phi_deg: [f64; 3]) -> Rotation3<f64> {
    xyz_to_rotation(rad3(eta_theta_phi_deg))
}

pub fn rotation_to_dtrack_euler_deg(r: &Rotation3<f64>) -> [f64; 3] {
    deg3(rotation_to_xyz(r))
}

/// Mitsubishi MELFA A, B, C in radians (MXT `POSE`): R = Rz(C)·Ry(B)·Rx(A), i.e. roll A about
/// the fixed x axis, then pitch B about fixed y, then yaw C about fixed z. Sources: MELFA's
/// roll-pitch-yaw description of `A, B, C` (rotations about X, Y, Z of the base) as restated in
/// Roboception's "Mitsubishi XYZ-ABC format" (doc.rc-visard-ng.com, pose_format_mitsubishi),
/// which gives r_z(C) r_y(B) r_x(A) and its quaternion formulas; the unit is radians, as in the
/// `POSE` union of the `MXTCMD` headers (`tork-a/melfa_robot` `strdef.h`, Mitsubishi's
/// `rt_exc_def.hpp`). The KUKA convention is the same matrix with A and C
/// swapped.
pub fn melfa_abc_rad_to_rotation([a, b, c]: [f64; 3]) -> Rotation3<f64> {
    zyx_to_rotation([c, b, a])
}

/// MELFA `[A, B, C]` in radians of a rotation.
pub fn rotation_to_melfa_abc_rad(r: &Rotation3<f64>) -> [f64; 3] {
    let [c, b, a] = rotation_to_zyx(r);
    [a, b, c]
}

/// Euler angles for the rotational Kalman filter of sec. 5.3: `[yaw z, pitch y, roll x]`,
/// R = Rz·Ry·Rx. The paper names no convention; Z-Y-X is **our assumption**. It is singular at
/// pitch = ±90°; the improved filter works on quaternions instead.
pub fn kalman_euler_from_quaternion(q: &UnitQuaternion<f64>) -> [f64; 3] {
    rotation_to_zyx(&q.to_rotation_matrix())
}

pub fn kalman_euler_to_quaternion(zyx: [f64; 3]) -> UnitQuaternion<f64> {
    UnitQuaternion::from_rotation_matrix(&zyx_to_rotation(zyx))
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use nalgebra::Vector3;

    /// A public DTrack2 `6d` sample (found in GitHub code) and what DTrackSDK printed for it.
    const SAMPLE_EULER_DEG: [f64; 3] = [99.1970, 6.7130, 9.6575];
    const SAMPLE_B: [f64; 9] = [
        0.979069, 0.086946, 0.184021, -0.166608, -0.176923, 0.970021, 0.116897, -0.980377,
        -0.158734,
    ];

    #[test]
    fn dtrack_public_sample_matrix_matches_its_euler_angles() {
        let from_b = dtrack_columnwise_to_rotation(SAMPLE_B);
        let from_euler = dtrack_euler_deg_to_rotation(SAMPLE_EULER_DEG);
        assert_relative_eq!(from_b, *from_euler.matrix(), epsilon = 2e-5);
        let back = rotation_to_dtrack_euler_deg(&from_euler);
        assert_relative_eq!(back[0], SAMPLE_EULER_DEG[0], epsilon = 1e-9);
        // Row-wise storage would be the transpose, which is a different rotation here.
        assert!((from_b.transpose() - from_euler.matrix()).abs().max() > 0.3);
    }

    #[test]
    fn dtrack_public_sample_quaternion_matches_dtrack_sdk() {
        // DTrackSDK example_listening printed w=0.641 xyz=(0.761, -0.026, 0.099).
        let r = crate::pose::nearest_rotation(&dtrack_columnwise_to_rotation(SAMPLE_B));
        let [w, x, y, z] = crate::pose::quat_to_wxyz(&r);
        let q = if w < 0.0 {
            [-w, -x, -y, -z]
        } else {
            [w, x, y, z]
        };
        for (got, want) in q.iter().zip([0.641, 0.761, -0.026, 0.099]) {
            assert!((got - want).abs() < 6e-4, "{q:?}");
        }
        let cols = rotation_to_dtrack_columnwise(&dtrack_euler_deg_to_rotation(SAMPLE_EULER_DEG));
        assert_relative_eq!(cols[1], SAMPLE_B[1], epsilon = 2e-5);
    }

    #[test]
    fn kuka_abc_single_axes() {
        // A turns about z: x goes to y.
        let r = kuka_abc_deg_to_rotation([90.0, 0.0, 0.0]);
        assert_relative_eq!(r * Vector3::x(), Vector3::y(), epsilon = 1e-12);
        // C turns about x: y goes to z.
        let r = kuka_abc_deg_to_rotation([0.0, 0.0, 90.0]);
        assert_relative_eq!(r * Vector3::y(), Vector3::z(), epsilon = 1e-12);
        // Order: the intrinsic z-y'-x'' of nalgebra's (roll, pitch, yaw) = (C, B, A).
        let abc = [30.0, -20.0, 75.0];
        let peer = Rotation3::from_euler_angles(
            75f64.to_radians(),
            (-20f64).to_radians(),
            30f64.to_radians(),
        );
        assert_relative_eq!(kuka_abc_deg_to_rotation(abc), peer, epsilon = 1e-12);
        let back = rotation_to_kuka_abc_deg(&peer);
        for (b, a) in back.iter().zip(abc) {
            assert_relative_eq!(*b, a, epsilon = 1e-9);
        }
    }

    #[test]
    fn melfa_abc_is_kuka_with_a_and_c_swapped() {
        let abc = [0.3, -0.4, 1.2];
        assert_relative_eq!(
            melfa_abc_rad_to_rotation(abc),
            kuka_abc_deg_to_rotation([
                1.2f64.to_degrees(),
                -0.4f64.to_degrees(),
                0.3f64.to_degrees()
            ]),
            epsilon = 1e-12
        );
        // A alone rotates about x.
        let r = melfa_abc_rad_to_rotation([std::f64::consts::FRAC_PI_2, 0.0, 0.0]);
        assert_relative_eq!(r * Vector3::y(), Vector3::z(), epsilon = 1e-12);
        let back = rotation_to_melfa_abc_rad(&melfa_abc_rad_to_rotation(abc));
        assert_relative_eq!(back[0], abc[0], epsilon = 1e-12);
        assert_relative_eq!(back[2], abc[2], epsilon = 1e-12);
    }

    #[test]
    fn melfa_matches_the_published_quaternion_formula() {
        // Roboception's formulas for Mitsubishi ABC -> quaternion, evaluated independently.
        let [a, b, c]: [f64; 3] = [0.7, 0.2, -1.3];
        let (sa, ca) = (a / 2.0).sin_cos();
        let (sb, cb) = (b / 2.0).sin_cos();
        let (sc, cc) = (c / 2.0).sin_cos();
        let x = cc * cb * sa - sc * sb * ca;
        let y = cc * sb * ca + sc * cb * sa;
        let z = sc * cb * ca - cc * sb * sa;
        let w = cc * cb * ca + sc * sb * sa;
        let q = UnitQuaternion::from_rotation_matrix(&melfa_abc_rad_to_rotation([a, b, c]));
        let s = q.w.signum();
        for (got, want) in [q.w, q.i, q.j, q.k].iter().zip([w, x, y, z]) {
            assert_relative_eq!(got * s, want, epsilon = 1e-12);
        }
    }

    #[test]
    fn gimbal_lock_still_round_trips_the_rotation() {
        for pitch in [std::f64::consts::FRAC_PI_2, -std::f64::consts::FRAC_PI_2] {
            let r = zyx_to_rotation([0.4, pitch, 0.9]);
            assert_relative_eq!(zyx_to_rotation(rotation_to_zyx(&r)), r, epsilon = 1e-9);
            let r = xyz_to_rotation([0.4, pitch, 0.9]);
            assert_relative_eq!(xyz_to_rotation(rotation_to_xyz(&r)), r, epsilon = 1e-9);
        }
    }
}
