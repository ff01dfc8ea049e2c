//! Each structure's distance field: the Euclidean distance from every voxel centre to the
//! nearest voxel of the structure, exact on the grid (Felzenszwalb and Huttenlocher 2012,
//! "Distance transforms of sampled functions", Theory of Computing 8:415: the lower envelope
//! of parabolas, one axis at a time, with each axis's spacing).
//!
//! A field is computed only in the structure's bounding box grown by the cap: outside it the
//! true distance is at least the cap, and a clearance beyond the cap never limits a plan.
//! The structure's surface lies half a voxel beyond its outermost voxel centres; distances to
//! the surface are the centres' less half the mean spacing (an error below half a voxel).

use nalgebra::{Matrix4, Point3, Vector3};
use otodrill_imaging::Volume;

use crate::error::PlanError;
use crate::labels::label_of;
use crate::structures::Structure;

/// Squared distance standing for "no structure on this line yet" (finite: no inf - inf).
const FAR: f64 = 1e20;

/// One structure's capped distance field on a box of the label map's grid.
#[derive(Debug, Clone, PartialEq)]
pub struct DistanceField {
    pub structure: Structure,
    /// The structure's voxels.
    pub voxels: usize,
    lo: [usize; 3],
    dims: [usize; 3],
    /// Distance from each voxel centre of the box to the nearest structure voxel centre, mm,
    /// at most `cap_mm`; first index fastest.
    values: Vec<f32>,
    index_from_lps: Matrix4<f64>,
    spacing: [f64; 3],
    cap_mm: f64,
    half_voxel_mm: f64,
}

/// Each label value's voxel count and bounding box in the grid, one pass over the map.
pub fn label_boxes(
    labels: &Volume,
) -> std::collections::BTreeMap<u32, (usize, [usize; 3], [usize; 3])> {
    let [nx, ny, _] = labels.dims();
    let mut boxes = std::collections::BTreeMap::new();
    for (n, v) in labels.voxels().iter().enumerate() {
        let l = label_of(*v);
        if l == 0 {
            continue;
        }
        let ijk = [n % nx, (n / nx) % ny, n / (nx * ny)];
        let e = boxes.entry(l).or_insert((0, ijk, ijk));
        e.0 += 1;
        for (a, i) in ijk.iter().enumerate() {
            e.1[a] = e.1[a].min(*i);
            e.2[a] = e.2[a].max(*i);
        }
    }
    boxes
}

/// The grid's axes must be orthogonal for the transform to run one axis at a time.
pub fn check_orthogonal(labels: &Volume) -> Result<(), PlanError> {
    let a = labels.axes();
    for (i, j) in [(0, 1), (0, 2), (1, 2)] {
        let (u, v) = (a.column(i), a.column(j));
        if u.dot(&v).abs() > 1e-6 * u.norm() * v.norm() {
            return Err(PlanError::Input(
                "the label map's axes are not orthogonal (a sheared grid): resample it".into(),
            ));
        }
    }
    Ok(())
}

impl DistanceField {
    /// The field of label `value` (voxel count and box from [`label_boxes`]) up to `cap_mm`.
    pub fn new(
        labels: &Volume,
        structure: Structure,
        value: u32,
        (count, bmin, bmax): (usize, [usize; 3], [usize; 3]),
        cap_mm: f64,
    ) -> Self {
        let spacing = labels.spacing_mm();
        let full = labels.dims();
        let mut lo = [0; 3];
        let mut dims = [0; 3];
        for a in 0..3 {
            let pad = (cap_mm / spacing[a]).ceil() as usize + 1;
            lo[a] = bmin[a].saturating_sub(pad);
            dims[a] = (bmax[a] + pad).min(full[a] - 1) - lo[a] + 1;
        }
        let n = dims[0] * dims[1] * dims[2];
        let mut sq = vec![FAR; n];
        for k in 0..dims[2] {
            for j in 0..dims[1] {
                for i in 0..dims[0] {
                    let l = labels.linear_index(lo[0] + i, lo[1] + j, lo[2] + k);
                    if label_of(labels.voxels()[l]) == value {
                        sq[i + dims[0] * (j + dims[1] * k)] = 0.0;
                    }
                }
            }
        }
        transform(&mut sq, dims, spacing);
        let values = sq.iter().map(|d| d.sqrt().min(cap_mm) as f32).collect();
        let mean_spacing = (spacing[0] * spacing[1] * spacing[2]).cbrt();
        Self {
            structure,
            voxels: count,
            lo,
            dims,
            values,
            index_from_lps: labels
                .lps_from_index()
                .try_inverse()
                .unwrap_or(Matrix4::zeros()),
            spacing,
            cap_mm,
            half_voxel_mm: 0.5 * mean_spacing,
        }
    }

    pub fn cap_mm(&self) -> f64 {
        self.cap_mm
    }

    /// Distance from `p` (LPS mm) to the nearest structure voxel centre, trilinear between
    /// the box's voxels; the cap outside the box.
    pub fn centre_distance_mm(&self, p: &Point3<f64>) -> f64 {
        let q = self.index_from_lps.transform_point(p);
        let mut base = [0usize; 3];
        let mut frac = [0.0; 3];
        for a in 0..3 {
            let top = (self.dims[a] - 1) as f64;
            let x = q[a] - self.lo[a] as f64;
            if !(x >= -1e-9 && x <= top + 1e-9) {
                return self.cap_mm;
            }
            let x = x.clamp(0.0, top);
            let b = (x.floor() as usize).min(self.dims[a].saturating_sub(2));
            base[a] = b;
            frac[a] = x - b as f64;
        }
        let [nx, ny, _] = self.dims;
        let at = |i: usize, j: usize, k: usize| {
            let (i, j, k) = (
                (base[0] + i).min(self.dims[0] - 1),
                (base[1] + j).min(self.dims[1] - 1),
                (base[2] + k).min(self.dims[2] - 1),
            );
            self.values[i + nx * (j + ny * k)] as f64
        };
        let lerp = |a: f64, b: f64, t: f64| a + (b - a) * t;
        let c = |j, k| lerp(at(0, j, k), at(1, j, k), frac[0]);
        let y0 = lerp(c(0, 0), c(1, 0), frac[1]);
        let y1 = lerp(c(0, 1), c(1, 1), frac[1]);
        lerp(y0, y1, frac[2])
    }

    /// Whether `p` lies at the cap or beyond (its distance is only a lower bound there).
    pub fn beyond_cap(&self, p: &Point3<f64>) -> bool {
        self.centre_distance_mm(p) >= self.cap_mm - 1e-9
    }

    /// Distance from `p` to the structure's surface, mm (0 inside it).
    pub fn surface_distance_mm(&self, p: &Point3<f64>) -> f64 {
        (self.centre_distance_mm(p) - self.half_voxel_mm).max(0.0)
    }

    /// The unit direction from the structure toward `p` (the field's gradient by central
    /// differences of one voxel); `None` where the field is flat (inside, or beyond the cap).
    pub fn away_from(&self, p: &Point3<f64>) -> Option<Vector3<f64>> {
        let h = self.spacing.iter().cloned().fold(f64::INFINITY, f64::min);
        let g = Vector3::from_fn(|a, _| {
            let mut e = Vector3::zeros();
            e[a] = h;
            (self.centre_distance_mm(&(p + e)) - self.centre_distance_mm(&(p - e))) / (2.0 * h)
        });
        g.try_normalize(1e-9)
    }
}

/// The squared distance transform of `sq` (0 on the structure, [`FAR`] elsewhere) in place,
/// one axis at a time.
fn transform(sq: &mut [f64], dims: [usize; 3], spacing: [f64; 3]) {
    let longest = dims.iter().copied().max().unwrap_or(0);
    let mut line = vec![0.0; longest];
    let mut out = vec![0.0; longest];
    let mut v = vec![0usize; longest];
    let mut z = vec![0.0; longest + 1];
    let [nx, ny, nz] = dims;
    let strides = [1, nx, nx * ny];
    for axis in 0..3 {
        let n = dims[axis];
        let (others_a, others_b) = match axis {
            0 => ((ny, strides[1]), (nz, strides[2])),
            1 => ((nx, strides[0]), (nz, strides[2])),
            _ => ((nx, strides[0]), (ny, strides[1])),
        };
        for b in 0..others_b.0 {
            for a in 0..others_a.0 {
                let start = a * others_a.1 + b * others_b.1;
                let stride = strides[axis];
                for q in 0..n {
                    line[q] = sq[start + q * stride];
                }
                if line[..n].iter().all(|d| *d >= FAR) {
                    continue;
                }
                envelope(&line[..n], spacing[axis], &mut out[..n], &mut v, &mut z);
                for q in 0..n {
                    sq[start + q * stride] = out[q];
                }
            }
        }
    }
}

/// One line's squared distances: d(p) = min over q of ((p - q) s)² + f(q), by the lower
/// envelope of the parabolas rooted at each q (Felzenszwalb and Huttenlocher 2012, Alg. 1).
fn envelope(f: &[f64], s: f64, d: &mut [f64], v: &mut [usize], z: &mut [f64]) {
    let n = f.len();
    let x = |q: usize| q as f64 * s;
    let mut k = 0;
    v[0] = 0;
    z[0] = f64::NEG_INFINITY;
    z[1] = f64::INFINITY;
    let cross =
        |q: usize, p: usize| ((f[q] + x(q) * x(q)) - (f[p] + x(p) * x(p))) / (2.0 * (x(q) - x(p)));
    for q in 1..n {
        // z[0] is -inf, so k never falls below 0.
        let mut c = cross(q, v[k]);
        while c <= z[k] {
            k -= 1;
            c = cross(q, v[k]);
        }
        k += 1;
        v[k] = q;
        z[k] = c;
        z[k + 1] = f64::INFINITY;
    }
    let mut k = 0;
    for (q, out) in d.iter_mut().enumerate().take(n) {
        while z[k + 1] < x(q) {
            k += 1;
        }
        let dx = x(q) - x(v[k]);
        *out = dx * dx + f[v[k]];
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix3, Vector3};
    use otodrill_imaging::affine;

    fn grid(dims: [usize; 3], spacing: [f64; 3]) -> Volume {
        let axes = Matrix3::from_diagonal(&Vector3::from(spacing));
        Volume::filled(dims, 0.0, affine(&axes, &Vector3::new(-3.0, 2.0, 1.0))).unwrap()
    }

    /// Brute force over every pair, the reference.
    fn brute(labels: &Volume, value: u32, p: &Point3<f64>) -> f64 {
        let [nx, ny, nz] = labels.dims();
        let mut best = f64::INFINITY;
        for k in 0..nz {
            for j in 0..ny {
                for i in 0..nx {
                    if label_of(labels.get(i, j, k).unwrap()) == value {
                        let q = labels.index_to_lps(&Point3::new(i as f64, j as f64, k as f64));
                        best = best.min((q - p).norm());
                    }
                }
            }
        }
        best
    }

    #[test]
    fn the_transform_equals_brute_force_on_an_anisotropic_grid() {
        let mut v = grid([17, 13, 11], [0.3, 0.5, 0.7]);
        for (i, j, k) in [(3, 4, 5), (12, 2, 9), (8, 10, 1), (9, 9, 9)] {
            let l = v.linear_index(i, j, k);
            v.voxels_mut()[l] = 2.0;
        }
        let boxes = label_boxes(&v);
        let f = DistanceField::new(&v, Structure::Dura, 2, boxes[&2], 100.0);
        for (i, j, k) in [(0, 0, 0), (16, 12, 10), (5, 6, 7), (3, 4, 5)] {
            let p = v.index_to_lps(&Point3::new(i as f64, j as f64, k as f64));
            let d = f.centre_distance_mm(&p);
            assert!((d - brute(&v, 2, &p)).abs() < 1e-5, "{i} {j} {k}: {d}");
        }
    }

    #[test]
    fn beyond_the_cap_and_outside_the_box_the_field_is_the_cap() {
        let mut v = grid([40, 40, 40], [0.5; 3]);
        let l = v.linear_index(20, 20, 20);
        v.voxels_mut()[l] = 1.0;
        let f = DistanceField::new(&v, Structure::Dura, 1, label_boxes(&v)[&1], 3.0);
        let centre = v.index_to_lps(&Point3::new(20.0, 20.0, 20.0));
        assert!((f.centre_distance_mm(&(centre + Vector3::new(2.0, 0.0, 0.0))) - 2.0).abs() < 1e-6);
        assert_eq!(
            f.centre_distance_mm(&(centre + Vector3::new(0.0, 8.0, 0.0))),
            3.0
        );
        assert_eq!(f.centre_distance_mm(&Point3::new(1e3, 0.0, 0.0)), 3.0);
        let away = f
            .away_from(&(centre + Vector3::new(0.0, 0.0, 1.2)))
            .unwrap();
        assert!(away.z > 0.99, "{away:?}");
    }
}
