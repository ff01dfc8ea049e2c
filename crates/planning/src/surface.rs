//! Where a straight line from the target leaves the skull: the outermost point along it where
//! the CT is bone. Marched from outside in (so the mastoid's air cells, inside, do not count)
//! and refined by bisection to a hundredth of a voxel.

use nalgebra::{Point3, Unit, Vector3};
use otodrill_imaging::Volume;
use otodrill_imaging::slice::trilinear;

/// The CT value taken as the bone's surface, HU (assumption: halfway between soft tissue and
/// the cortical bone of the mastoid, which exceeds 1000 HU).
pub const BONE_THRESHOLD_HU: f32 = 400.0;

/// The CT value at `p`, air outside the volume.
fn value_at(ct: &Volume, p: &Point3<f64>) -> f32 {
    trilinear(ct, &ct.lps_to_index(p)).unwrap_or(-1000.0)
}

/// Whether `p` lies inside the scanned volume.
fn scanned(ct: &Volume, p: &Point3<f64>) -> bool {
    trilinear(ct, &ct.lps_to_index(p)).is_some()
}

/// The distance from `target` along `outward` to the skull's outer surface, mm: `None` when
/// the line is still in bone at `max_depth_mm` (the skull does not end within reach), or
/// leaves the scan in bone (the skull goes on beyond it).
pub fn skull_exit(
    ct: &Volume,
    target: &Point3<f64>,
    outward: &Unit<Vector3<f64>>,
    max_depth_mm: f64,
    threshold_hu: f32,
) -> Option<f64> {
    let step = ct
        .spacing_mm()
        .iter()
        .cloned()
        .fold(f64::INFINITY, f64::min);
    let at = |t: f64| value_at(ct, &(target + outward.as_ref() * t));
    if at(max_depth_mm) >= threshold_hu {
        return None;
    }
    let mut t = max_depth_mm;
    while t > 0.0 {
        let inner = (t - step).max(0.0);
        if at(inner) >= threshold_hu {
            let (mut bone, mut air) = (inner, t);
            while air - bone > 0.01 * step {
                let mid = 0.5 * (bone + air);
                match at(mid) >= threshold_hu {
                    true => bone = mid,
                    false => air = mid,
                }
            }
            let exit = 0.5 * (bone + air);
            let outside = target + outward.as_ref() * (exit + step);
            return scanned(ct, &outside).then_some(exit);
        }
        t = inner;
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Matrix3;
    use otodrill_imaging::affine;

    #[test]
    fn the_exit_is_the_outer_face_of_a_slab_with_a_hole_inside() {
        // Bone for z in [0, 20] mm with an air cell at z in [8, 12]; the target at z = 2.
        let axes = Matrix3::from_diagonal(&Vector3::repeat(0.5));
        let mut ct =
            Volume::filled([20, 20, 60], -1000.0, affine(&axes, &Vector3::zeros())).unwrap();
        for k in 0..60 {
            let z = k as f64 * 0.5;
            let v = match z {
                z if (8.0..=12.0).contains(&z) => -1000.0,
                z if z <= 20.0 => 1500.0,
                _ => -1000.0,
            };
            for j in 0..20 {
                for i in 0..20 {
                    let l = ct.linear_index(i, j, k);
                    ct.voxels_mut()[l] = v;
                }
            }
        }
        let target = Point3::new(5.0, 5.0, 2.0);
        let up = Vector3::z_axis();
        let t = skull_exit(&ct, &target, &up, 25.0, BONE_THRESHOLD_HU).unwrap();
        // The surface at 400 HU lies between the voxel centres at 20 and 20.5 mm.
        assert!((target.z + t - 20.2).abs() < 0.1, "{t}");
        // Still in bone at the reach: no exit.
        assert_eq!(skull_exit(&ct, &target, &up, 15.0, BONE_THRESHOLD_HU), None);
    }
}
