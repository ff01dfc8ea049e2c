//! Which touched point is which fiducial, from the geometry alone, so that the fiducials may be
//! touched in any order. Every ordered triple of image fiducials is tried for the first three
//! touches; the rigid fit of that triple places the other touches, each of which takes the
//! nearest image fiducial not yet taken; the assignment's FRE over all points scores it. The
//! best assignment is accepted only when the second best's FRE is at least
//! [`AMBIGUITY_RATIO`] times larger: a symmetric set of fiducials cannot be told apart, and
//! the error says so rather than registering the patient mirrored or rotated.
//!
//! Cost: O(n³) triples, each O(n²) for the greedy assignment plus one SVD fit, for n
//! fiducials (n = 10: 720 triples).

use nalgebra::Point3;
use otodrill_algorithms::registration::{RegistrationError, register};
use otodrill_geometry::frames::{Img, Pat};

/// The second-best assignment's FRE must be this many times the best's.
pub const AMBIGUITY_RATIO: f64 = 2.0;

/// Why the touched points could not be assigned.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum IdentifyError {
    #[error("{touched} points touched for {fiducials} fiducials")]
    Count { touched: usize, fiducials: usize },
    #[error("registration needs at least three fiducials, got {0}")]
    TooFew(usize),
    #[error(
        "the fiducials cannot be told apart by their geometry: the best assignment's FRE is \
         {best_mm:.2} mm and the next one's {second_mm:.2} mm (less than {AMBIGUITY_RATIO} times \
         more): register from points paired by hand (`otodrill register`) or add a fiducial \
         that breaks the symmetry"
    )]
    Ambiguous { best_mm: f64, second_mm: f64 },
    #[error("registration")]
    Registration(#[from] RegistrationError),
}

/// The image fiducial of each touched point, with the FRE of that assignment and of the next
/// best (infinite when only one assignment exists).
#[derive(Debug, Clone, PartialEq)]
pub struct Assignment {
    /// `image_index[k]` is the image fiducial touched `k`-th.
    pub image_index: Vec<usize>,
    pub fre_mm: f64,
    pub second_fre_mm: f64,
}

/// Each of the remaining touches to the nearest free image fiducial, given the first three's.
fn complete(
    img: &[Point3<f64>],
    touched: &[Point3<f64>],
    first: [usize; 3],
) -> Result<Option<Vec<usize>>, RegistrationError> {
    let seed_img: Vec<_> = first.iter().map(|&i| img[i]).collect();
    let fit = register::<Img, Pat>(&seed_img, &touched[..3], None)?;
    let mut taken = vec![false; img.len()];
    for &i in &first {
        taken[i] = true;
    }
    let mut out = first.to_vec();
    for p in &touched[3..] {
        let at = fit.fixed_t_moving.transform_point(p);
        let nearest = (0..img.len())
            .filter(|&i| !taken[i])
            .min_by(|&a, &b| (img[a] - at).norm().total_cmp(&(img[b] - at).norm()));
        let Some(i) = nearest else { return Ok(None) };
        taken[i] = true;
        out.push(i);
    }
    Ok(Some(out))
}

/// Assigns `touched` (patient frame, in the order touched) to `img` (image coordinates).
pub fn identify(img: &[Point3<f64>], touched: &[Point3<f64>]) -> Result<Assignment, IdentifyError> {
    let n = img.len();
    if touched.len() != n {
        return Err(IdentifyError::Count {
            touched: touched.len(),
            fiducials: n,
        });
    }
    if n < 3 {
        return Err(IdentifyError::TooFew(n));
    }
    let mut scored: Vec<(f64, Vec<usize>)> = Vec::new();
    for a in 0..n {
        for b in (0..n).filter(|&b| b != a) {
            for c in (0..n).filter(|&c| c != a && c != b) {
                // A collinear triple has no unique fit; other triples decide.
                let Ok(Some(order)) = complete(img, touched, [a, b, c]) else {
                    continue;
                };
                if scored.iter().any(|(_, o)| *o == order) {
                    continue;
                }
                let ordered: Vec<_> = order.iter().map(|&i| img[i]).collect();
                let fre = register::<Img, Pat>(&ordered, touched, None)?.fre_rms_mm;
                scored.push((fre, order));
            }
        }
    }
    scored.sort_by(|x, y| x.0.total_cmp(&y.0));
    let Some((best_mm, order)) = scored.first().cloned() else {
        return Err(IdentifyError::TooFew(n));
    };
    let second_mm = scored.get(1).map_or(f64::INFINITY, |s| s.0);
    if second_mm < AMBIGUITY_RATIO * best_mm {
        return Err(IdentifyError::Ambiguous { best_mm, second_mm });
    }
    Ok(Assignment {
        image_index: order,
        fre_mm: best_mm,
        second_fre_mm: second_mm,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Isometry3, Vector3};

    fn block() -> Vec<Point3<f64>> {
        [
            [4.0, 4.0, 6.0],
            [121.0, 4.0, 9.0],
            [121.0, 71.0, 6.0],
            [4.0, 71.0, 12.0],
            [62.5, 81.0, -17.5],
        ]
        .iter()
        .map(|p| Point3::from(*p))
        .collect()
    }

    fn moved(points: &[Point3<f64>], order: &[usize]) -> Vec<Point3<f64>> {
        let pose = Isometry3::new(
            Vector3::new(300.0, -40.0, 1200.0),
            Vector3::new(0.3, -1.1, 2.0),
        );
        // A small touch error on each, different per point.
        order
            .iter()
            .enumerate()
            .map(|(k, &i)| pose * (points[i] + Vector3::new(0.1, -0.05, 0.08) * (k as f64 - 2.0)))
            .collect()
    }

    #[test]
    fn touches_in_any_order_are_identified() {
        let img = block();
        let order = [3, 0, 4, 2, 1];
        let a = identify(&img, &moved(&img, &order)).unwrap();
        assert_eq!(a.image_index, order);
        assert!(a.second_fre_mm > 10.0 * a.fre_mm, "{a:?}");
    }

    #[test]
    fn a_symmetric_set_is_refused() {
        // A rectangle and its centre: a half turn maps it onto itself.
        let img: Vec<Point3<f64>> = [
            [0.0, 0.0, 0.0],
            [100.0, 0.0, 0.0],
            [100.0, 50.0, 0.0],
            [0.0, 50.0, 0.0],
            [50.0, 25.0, 10.0],
        ]
        .iter()
        .map(|p| Point3::from(*p))
        .collect();
        let e = identify(&img, &moved(&img, &[0, 1, 2, 3, 4])).unwrap_err();
        assert!(matches!(e, IdentifyError::Ambiguous { .. }), "{e}");
    }

    #[test]
    fn a_wrong_count_is_refused() {
        let img = block();
        let e = identify(&img, &moved(&img, &[0, 1, 2, 3])).unwrap_err();
        assert_eq!(
            e,
            IdentifyError::Count {
                touched: 4,
                fiducials: 5
            }
        );
    }
}
