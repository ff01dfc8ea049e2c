//! Oblique slices of a [`Volume`] (the paper's Fig. 12: a planned and a drilled channel in one
//! CT slice).
//!
//! A [`SlicePlane`] is a point and two orthonormal directions `u`, `v` in LPS mm; a point `p`
//! of the plane has 2-D coordinates `((p - origin)·u, (p - origin)·v)` mm, and any 3-D point
//! projects to the plane that way ([`SlicePlane::project`]). A [`SliceGrid`] is a square-pixel
//! raster in those 2-D coordinates: pixel (column `c`, row `r`) is centred at
//! `origin_mm + (c, r) · pixel_mm`. [`resample`] samples the volume at every pixel centre with
//! trilinear interpolation.

use nalgebra::{Point3, Vector3};

use crate::volume::Volume;

/// A plane in LPS mm with an orthonormal 2-D frame.
#[derive(Debug, Clone, PartialEq)]
pub struct SlicePlane {
    /// The point at 2-D coordinates (0, 0).
    pub origin_lps_mm: Point3<f64>,
    /// Unit direction of the first 2-D axis.
    pub u: Vector3<f64>,
    /// Unit direction of the second 2-D axis, perpendicular to `u`.
    pub v: Vector3<f64>,
}

impl SlicePlane {
    /// The plane through `origin` spanned by `u` and `v`, orthonormalised (`u` normalised,
    /// `v` made perpendicular to it); `None` when they are (nearly) parallel or not finite.
    pub fn new(origin: Point3<f64>, u: Vector3<f64>, v: Vector3<f64>) -> Option<Self> {
        let u = u.try_normalize(1e-12)?;
        let v = (v - u * v.dot(&u)).try_normalize(1e-9 * v.norm())?;
        (origin.coords.iter().all(|c| c.is_finite())).then_some(Self {
            origin_lps_mm: origin,
            u,
            v,
        })
    }

    /// The plane containing the line `entry` -> `target` and the direction `second`: the 2-D
    /// origin at `entry`, `u` toward `target`, so the line runs from (0, 0) to (length, 0).
    pub fn through_line(
        entry: &Point3<f64>,
        target: &Point3<f64>,
        second: &Vector3<f64>,
    ) -> Option<Self> {
        Self::new(*entry, target - entry, *second)
    }

    /// The plane's normal, `u × v`.
    pub fn normal(&self) -> Vector3<f64> {
        self.u.cross(&self.v)
    }

    /// The 2-D coordinates (mm) of `p`'s orthogonal projection onto the plane.
    pub fn project(&self, p: &Point3<f64>) -> [f64; 2] {
        let d = p - self.origin_lps_mm;
        [d.dot(&self.u), d.dot(&self.v)]
    }

    /// The 3-D point at 2-D coordinates `q` (mm).
    pub fn lift(&self, q: [f64; 2]) -> Point3<f64> {
        self.origin_lps_mm + self.u * q[0] + self.v * q[1]
    }
}

/// A raster of square pixels in a plane's 2-D coordinates.
#[derive(Debug, Clone, PartialEq)]
pub struct SliceGrid {
    /// 2-D coordinates (mm) of the centre of pixel (0, 0).
    pub origin_mm: [f64; 2],
    pub pixel_mm: f64,
    /// Columns (along `u`) and rows (along `v`).
    pub size: [usize; 2],
}

impl SliceGrid {
    /// The smallest grid of `pixel_mm` pixels whose centres cover the bounding box of `points`
    /// (2-D mm) grown by `margin_mm` on every side; `None` without points or for a pixel size
    /// that is not positive and finite.
    pub fn around(points: &[[f64; 2]], margin_mm: f64, pixel_mm: f64) -> Option<Self> {
        if points.is_empty() || !(pixel_mm > 0.0 && pixel_mm.is_finite()) {
            return None;
        }
        let lo = [0, 1].map(|d| points.iter().map(|p| p[d]).fold(f64::INFINITY, f64::min));
        let hi = [0, 1].map(|d| {
            points
                .iter()
                .map(|p| p[d])
                .fold(f64::NEG_INFINITY, f64::max)
        });
        let origin_mm = [lo[0] - margin_mm, lo[1] - margin_mm];
        let size = [0, 1].map(|d| {
            ((hi[d] - lo[d] + 2.0 * margin_mm) / pixel_mm)
                .ceil()
                .max(0.0) as usize
                + 1
        });
        origin_mm.iter().all(|o| o.is_finite()).then_some(Self {
            origin_mm,
            pixel_mm,
            size,
        })
    }

    /// 2-D coordinates (mm) of the centre of pixel (`column`, `row`).
    pub fn centre_mm(&self, column: usize, row: usize) -> [f64; 2] {
        [
            self.origin_mm[0] + column as f64 * self.pixel_mm,
            self.origin_mm[1] + row as f64 * self.pixel_mm,
        ]
    }
}

/// A resampled slice: values at the grid's pixel centres, row by row (row 0 first).
#[derive(Debug, Clone, PartialEq)]
pub struct Slice {
    pub plane: SlicePlane,
    pub grid: SliceGrid,
    /// `grid.size[0] * grid.size[1]` values, `pixels[column + size[0] * row]`.
    pub pixels: Vec<f32>,
}

impl Slice {
    /// The value of pixel (`column`, `row`), `None` outside the grid.
    pub fn get(&self, column: usize, row: usize) -> Option<f32> {
        let [w, h] = self.grid.size;
        (column < w && row < h).then(|| self.pixels[column + w * row])
    }

    /// The pixels as rows (row 0 first), each `grid.size[0]` long.
    pub fn rows(&self) -> Vec<Vec<f32>> {
        self.pixels
            .chunks(self.grid.size[0].max(1))
            .map(<[f32]>::to_vec)
            .collect()
    }

    /// 2-D coordinates (mm) of `p`'s projection onto the slice's plane.
    pub fn project(&self, p: &Point3<f64>) -> [f64; 2] {
        self.plane.project(p)
    }
}

/// Trilinear interpolation of `volume` at the continuous voxel index `index`; `None` outside
/// the box spanned by the voxel centres (an axis with one voxel accepts only index 0).
pub fn trilinear(volume: &Volume, index: &Point3<f64>) -> Option<f32> {
    let dims = volume.dims();
    let mut lo = [0usize; 3];
    let mut hi = [0usize; 3];
    let mut frac = [0.0f64; 3];
    for d in 0..3 {
        let q = index[d];
        let top = (dims[d] - 1) as f64;
        if !(q >= -1e-9 && q <= top + 1e-9) {
            return None;
        }
        let base = q.floor().clamp(0.0, (top - 1.0).max(0.0));
        lo[d] = base as usize;
        hi[d] = (lo[d] + 1).min(dims[d] - 1);
        frac[d] = (q - base).clamp(0.0, 1.0);
    }
    let mut sum = 0.0f64;
    for corner in 0..8 {
        let pick = |d: usize| corner >> d & 1 == 1;
        let weight: f64 = (0..3)
            .map(|d| if pick(d) { frac[d] } else { 1.0 - frac[d] })
            .product();
        if weight == 0.0 {
            continue;
        }
        let [i, j, k] = [0, 1, 2].map(|d| if pick(d) { hi[d] } else { lo[d] });
        sum += weight * f64::from(volume.get(i, j, k)?);
    }
    Some(sum as f32)
}

/// Samples `volume` at every pixel centre of `grid` in `plane` (trilinear); pixels outside the
/// volume get `outside`.
pub fn resample(volume: &Volume, plane: &SlicePlane, grid: &SliceGrid, outside: f32) -> Slice {
    // The voxel index is affine in the pixel's (column, row): one step per pixel each way.
    let at = |q: [f64; 2]| volume.lps_to_index(&plane.lift(q));
    let start = at(grid.centre_mm(0, 0));
    let step_c = at(grid.centre_mm(1, 0)) - start;
    let step_r = at(grid.centre_mm(0, 1)) - start;
    let [w, h] = grid.size;
    let mut pixels = Vec::with_capacity(w * h);
    for r in 0..h {
        for c in 0..w {
            let index = start + step_c * c as f64 + step_r * r as f64;
            pixels.push(trilinear(volume, &index).unwrap_or(outside));
        }
    }
    Slice {
        plane: plane.clone(),
        grid: grid.clone(),
        pixels,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::{Shape, paint};
    use crate::volume::affine;
    use nalgebra::{Matrix3, Rotation3};

    /// A volume whose voxel (i, j, k) holds `f(i, j, k)`.
    fn volume_of(
        dims: [usize; 3],
        axes: Matrix3<f64>,
        origin: Vector3<f64>,
        f: impl Fn(usize, usize, usize) -> f32,
    ) -> Volume {
        let mut v = Volume::filled(dims, 0.0, affine(&axes, &origin)).unwrap();
        for k in 0..dims[2] {
            for j in 0..dims[1] {
                for i in 0..dims[0] {
                    let n = v.linear_index(i, j, k);
                    v.voxels_mut()[n] = f(i, j, k);
                }
            }
        }
        v
    }

    /// Anisotropic, rotated axes: index axes are not LPS axes.
    fn oblique_axes() -> Matrix3<f64> {
        let r = Rotation3::from_euler_angles(0.3, -0.2, 0.7).into_inner();
        r * Matrix3::from_diagonal(&Vector3::new(0.5, 0.7, 1.1))
    }

    #[test]
    fn a_slice_along_index_axes_equals_the_voxels() {
        let axes = oblique_axes();
        let origin = Vector3::new(4.0, -3.0, 2.0);
        let v = volume_of([7, 5, 4], axes, origin, |i, j, k| {
            (i * 100 + j * 10 + k) as f32 * 1.5
        });
        let k = 2;
        // The plane through voxel (0, 0, k) along index axes i and j: a row of 0.5 mm pixels
        // steps one voxel along i.
        let o = v.index_to_lps(&Point3::new(0.0, 0.0, k as f64));
        let plane = SlicePlane::new(o, axes.column(0).into(), axes.column(1).into()).unwrap();
        let grid = SliceGrid {
            origin_mm: [0.0, 0.0],
            pixel_mm: 0.5,
            size: [7, 1],
        };
        let s = resample(&v, &plane, &grid, f32::NAN);
        for i in 0..7 {
            let (got, want) = (s.get(i, 0).unwrap(), v.get(i, 0, k).unwrap());
            assert!((got - want).abs() < 1e-3, "i = {i}: {got} vs {want}");
        }
        // With an isotropic volume a whole axial slice is the voxel data.
        let iso = volume_of([6, 5, 3], Matrix3::identity() * 0.8, origin, |i, j, k| {
            (i + 7 * j + 31 * k) as f32
        });
        let o = iso.index_to_lps(&Point3::new(0.0, 0.0, 1.0));
        let plane = SlicePlane::new(o, Vector3::x(), Vector3::y()).unwrap();
        let grid = SliceGrid {
            origin_mm: [0.0, 0.0],
            pixel_mm: 0.8,
            size: [6, 5],
        };
        let s = resample(&iso, &plane, &grid, f32::NAN);
        let want: Vec<f32> = (0..5)
            .flat_map(|j| (0..6).map(move |i| (i, j)))
            .map(|(i, j)| iso.get(i, j, 1).unwrap())
            .collect();
        for (a, b) in s.pixels.iter().zip(&want) {
            assert!((a - b).abs() < 1e-4, "{a} vs {b}");
        }
        let rows = s.rows();
        assert_eq!((rows.len(), rows[2].len()), (5, 6));
        assert_eq!(rows[2][..], s.pixels[12..18]);
    }

    #[test]
    fn trilinear_is_exact_for_a_linear_field_on_an_oblique_slice() {
        let axes = oblique_axes();
        let origin = Vector3::new(-2.0, 1.0, 0.5);
        let v = volume_of([12, 10, 9], axes, origin, |i, j, k| {
            2.0 * i as f32 - 3.0 * j as f32 + 0.5 * k as f32 + 7.0
        });
        let field = |p: &Point3<f64>| {
            let q = v.lps_to_index(p);
            2.0 * q.x - 3.0 * q.y + 0.5 * q.z + 7.0
        };
        let centre = v.index_to_lps(&Point3::new(5.5, 4.5, 4.0));
        let plane = SlicePlane::new(
            centre,
            Vector3::new(1.0, 0.4, -0.3),
            Vector3::new(0.2, 1.0, 0.6),
        )
        .unwrap();
        let grid = SliceGrid::around(&[[0.0, 0.0]], 1.5, 0.25).unwrap();
        let s = resample(&v, &plane, &grid, f32::NAN);
        assert_eq!(grid.size, [13, 13]);
        for r in 0..13 {
            for c in 0..13 {
                let want = field(&plane.lift(grid.centre_mm(c, r)));
                let got = f64::from(s.get(c, r).unwrap());
                assert!((got - want).abs() < 1e-3, "({c}, {r}): {got} vs {want}");
            }
        }
        // Far outside, the fill value.
        let far = SliceGrid {
            origin_mm: [100.0, 0.0],
            pixel_mm: 1.0,
            size: [1, 1],
        };
        assert_eq!(resample(&v, &plane, &far, -1000.0).pixels, vec![-1000.0]);
    }

    #[test]
    fn a_bright_rod_lies_along_the_slice_through_its_axis() {
        let a = affine(
            &(Matrix3::identity() * 0.5),
            &Vector3::new(-12.0, -12.0, -12.0),
        );
        let mut v = Volume::filled([49, 49, 49], 0.0, a).unwrap();
        let dir = Vector3::new(1.0, 0.6, -0.4).normalize();
        let c = Point3::new(0.3, -0.7, 0.2);
        let (start, end) = (c - dir * 8.0, c + dir * 8.0);
        paint(
            &mut v,
            &Shape::Cylinder {
                start_lps_mm: start,
                end_lps_mm: end,
                radius_mm: 0.8,
            },
            1000.0,
            4,
        );
        let plane = SlicePlane::through_line(&start, &end, &Vector3::new(0.0, 0.0, 1.0)).unwrap();
        assert!(plane.normal().dot(&dir).abs() < 1e-12);
        let [ea, eb] = [plane.project(&start), plane.project(&end)];
        assert!(ea[0].abs() < 1e-12 && ea[1].abs() < 1e-12);
        assert!((eb[0] - 16.0).abs() < 1e-12 && eb[1].abs() < 1e-12);
        let grid = SliceGrid::around(&[ea, eb], 3.0, 0.25).unwrap();
        let s = resample(&v, &plane, &grid, 0.0);
        // Across the rod's middle part, every column peaks on the axis (row of v = 0) ...
        for c in 0..grid.size[0] {
            let u = grid.centre_mm(c, 0)[0];
            if !(1.0..15.0).contains(&u) {
                continue;
            }
            let column: Vec<f32> = (0..grid.size[1]).map(|r| s.get(c, r).unwrap()).collect();
            let peak = column.iter().copied().fold(f32::MIN, f32::max);
            let on_axis: Vec<f64> = (0..grid.size[1])
                .filter(|&r| column[r] > 0.99 * peak)
                .map(|r| grid.centre_mm(c, r)[1])
                .collect();
            assert!(peak > 990.0, "column {c}: {peak}");
            let mid = on_axis.iter().sum::<f64>() / on_axis.len() as f64;
            assert!(mid.abs() < 0.3, "column {c}: peak at v = {mid}");
        }
        // ... and beyond the ends, and 2 mm beside it, there is nothing.
        let beyond = ((eb[0] + 2.0 - grid.origin_mm[0]) / 0.25).round() as usize;
        let beside = ((2.0 - grid.origin_mm[1]) / 0.25).round() as usize;
        let zero_row = ((0.0 - grid.origin_mm[1]) / 0.25).round() as usize;
        assert!(s.get(beyond, zero_row).unwrap() < 1.0);
        assert!(s.get(30, beside).unwrap() < 1.0);
    }

    #[test]
    fn planes_orthonormalise_and_refuse_parallel_directions() {
        let p = SlicePlane::new(
            Point3::new(1.0, 2.0, 3.0),
            Vector3::new(0.0, 3.0, 0.0),
            Vector3::new(1.0, 1.0, 0.0),
        )
        .unwrap();
        assert_eq!((p.u, p.v), (Vector3::y(), Vector3::x()));
        let q = [2.5, -1.25];
        let back = p.project(&p.lift(q));
        assert!((back[0] - q[0]).abs() < 1e-12 && (back[1] - q[1]).abs() < 1e-12);
        // Off-plane points project along the normal.
        let off = p.lift(q) + p.normal() * 4.0;
        assert!((p.project(&off)[0] - q[0]).abs() < 1e-12);
        assert!(SlicePlane::new(Point3::origin(), Vector3::x(), Vector3::x() * 2.0).is_none());
        assert!(SliceGrid::around(&[], 1.0, 0.5).is_none());
        assert!(SliceGrid::around(&[[0.0, 0.0]], 1.0, 0.0).is_none());
    }
}
