//! The phantoms of the paper's experiments (sec. 6.1 and 6.3), in their own frames (mm).
//!
//! The paper's figures are not in the text we have, so the geometry is our reconstruction:
//! holes in a 6 x 4 grid at 20 mm and 16 mm pitch centred on the 125 x 75 face,
//! drilled through the 35 mm; five sphere mounts outside the hole grid, not coplanar; an acrylic
//! block of 80 x 60 x 50 mm with three spheres and six trajectories 30 to 40 mm deep, inclined
//! up to 30°.
//!
//! Block frame: origin at a corner of the entry (top) face, x along the longest edge, y along
//! the second, z out of the entry face; the material occupies z in [-depth, 0].

use nalgebra::{Point3, Vector3};
use otodrill_formats::sim::{AbsoluteBlockConfig, LateralBlockConfig};

/// A planned straight channel: entry on the top face, target inside or below the block.
#[derive(Debug, Clone, PartialEq)]
pub struct PlannedChannel {
    pub name: String,
    pub entry: Point3<f64>,
    pub target: Point3<f64>,
}

/// A rectangular block with embedded or mounted fiducial spheres and its planned channels.
#[derive(Debug, Clone, PartialEq)]
pub struct Block {
    pub name: &'static str,
    /// x, y, z extents, mm.
    pub size_mm: [f64; 3],
    /// Sphere centres (true positions), block frame.
    pub spheres: Vec<Point3<f64>>,
    pub sphere_diameter_mm: f64,
    /// Bore holes (lateral block only): centre line top to bottom, diameter.
    pub holes: Vec<PlannedChannel>,
    pub hole_diameter_mm: f64,
    /// The trajectories of the experiment.
    pub channels: Vec<PlannedChannel>,
}

/// The aluminium block of sec. 6.1 (125 x 75 x 35 mm, 24 holes of 10 mm, 5 spheres of 5 mm on
/// posts, by default): its holes in a grid centred on the entry face, each trajectory from the
/// hole's top centre to its bottom centre plus `target_beyond_mm`.
pub fn lateral_block_from(c: &LateralBlockConfig) -> Block {
    let [lx, ly, lz] = c.size_mm;
    let [nx, ny] = c.hole_grid;
    let mut holes = Vec::new();
    for i in 0..nx {
        for j in 0..ny {
            let x = lx / 2.0 + (i as f64 - (nx as f64 - 1.0) / 2.0) * c.hole_pitch_mm[0];
            let y = ly / 2.0 + (j as f64 - (ny as f64 - 1.0) / 2.0) * c.hole_pitch_mm[1];
            let name = format!("H{}{}", i + 1, j + 1);
            holes.push(PlannedChannel {
                name,
                entry: Point3::new(x, y, 0.0),
                target: Point3::new(x, y, -lz),
            });
        }
    }
    let channels = holes
        .iter()
        .map(|h| PlannedChannel {
            target: h.target - Vector3::z() * c.target_beyond_mm,
            ..h.clone()
        })
        .collect();
    let spheres = c.spheres_mm.iter().map(|p| Point3::from(*p)).collect();
    Block {
        name: "aluminium block (sec. 6.1)",
        size_mm: c.size_mm,
        spheres,
        sphere_diameter_mm: c.sphere_diameter_mm,
        holes,
        hole_diameter_mm: c.hole_diameter_mm,
        channels,
    }
}

/// The default aluminium block (the system files' `[sim.phantoms.lateral]` defaults).
pub fn lateral_block() -> Block {
    lateral_block_from(&LateralBlockConfig::default())
}

/// The acrylic block of sec. 6.3 (about 80 x 60 x 50 mm, three 5 mm spheres with distinct
/// inter-sphere distances, six trajectories 30 to 40 mm deep inclined up to 30°, by default).
/// Each trajectory's entry is where the line from its target back along the tilt meets the top
/// face.
pub fn absolute_block_from(c: &AbsoluteBlockConfig) -> Block {
    let channels = c
        .trajectories
        .iter()
        .map(|t| {
            let target = Point3::new(t.target_xy_mm[0], t.target_xy_mm[1], -t.depth_mm);
            let (i, a) = (t.inclination_deg.to_radians(), t.azimuth_deg.to_radians());
            let up = Vector3::new(i.sin() * a.cos(), i.sin() * a.sin(), i.cos());
            PlannedChannel {
                name: t.name.clone(),
                entry: target + up * (t.depth_mm / up.z),
                target,
            }
        })
        .collect();
    let spheres = c.spheres_mm.iter().map(|p| Point3::from(*p)).collect();
    Block {
        name: "acrylic block (sec. 6.3)",
        size_mm: c.size_mm,
        spheres,
        sphere_diameter_mm: c.sphere_diameter_mm,
        holes: Vec::new(),
        hole_diameter_mm: 0.0,
        channels,
    }
}

/// The default acrylic block.
pub fn absolute_block() -> Block {
    absolute_block_from(&AbsoluteBlockConfig::default())
}

impl Block {
    /// Whether a point lies in the material.
    pub fn contains(&self, p: &Point3<f64>) -> bool {
        let [lx, ly, lz] = self.size_mm;
        (0.0..=lx).contains(&p.x) && (0.0..=ly).contains(&p.y) && (-lz..=0.0).contains(&p.z)
    }

    /// The sphere positions as measured by calliper, each coordinate off by a Gaussian error of
    /// sd `error_mm` and read at `resolution_mm` (0.01 mm in sec. 6.1): the image-space
    /// coordinates of the lateral experiment.
    pub fn measured_spheres(
        &self,
        resolution_mm: f64,
        error_mm: f64,
        rng: &mut rand_chacha::ChaCha8Rng,
    ) -> Vec<Point3<f64>> {
        self.spheres
            .iter()
            .map(|p| {
                (p + crate::streams::gauss3(rng, error_mm))
                    .map(|v| (v / resolution_mm).round() * resolution_mm)
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use otodrill_geometry::frames::Img;

    #[test]
    fn the_lateral_block_has_24_holes_in_a_centred_grid() {
        let b = lateral_block();
        assert_eq!(b.holes.len(), 24);
        let c = b.holes.iter().map(|h| h.entry.coords).sum::<Vector3<f64>>() / 24.0;
        assert!((c - Vector3::new(62.5, 37.5, 0.0)).norm() < 1e-12);
        // Holes of 10 mm at 16 mm pitch leave 6 mm walls, and all lie inside the face.
        assert!(
            b.holes
                .iter()
                .all(|h| b.contains(&h.entry) && b.contains(&h.target))
        );
        assert!(b.channels.iter().all(|c| (c.target.z + 37.0).abs() < 1e-12));
    }

    #[test]
    fn the_spheres_can_register_each_block() {
        for b in [lateral_block(), absolute_block()] {
            // Not collinear (and for five, not coplanar): registration accepts them.
            let r = otodrill_algorithms::registration::register::<Img, Img>(
                &b.spheres, &b.spheres, None,
            );
            assert!(r.is_ok(), "{}", b.name);
            // Outside every hole (5 mm spheres, 10 mm holes).
            for s in &b.spheres {
                for h in &b.holes {
                    assert!(
                        ((s.x - h.entry.x).powi(2) + (s.y - h.entry.y).powi(2)).sqrt() > 7.5,
                        "{s} near {}",
                        h.name
                    );
                }
            }
        }
        let l = lateral_block();
        let centred: Vec<_> = l
            .spheres
            .iter()
            .map(|p| p.coords - l.spheres[0].coords)
            .collect();
        let volume = centred[1].cross(&centred[2]).dot(&centred[4]);
        assert!(volume.abs() > 1000.0, "the five spheres are not coplanar");
    }

    #[test]
    fn absolute_trajectories_are_30_to_40_deep_and_at_most_30_degrees_inclined() {
        let b = absolute_block();
        assert_eq!(b.channels.len(), 6);
        for c in &b.channels {
            let d = c.entry - c.target;
            assert!((30.0..=40.0).contains(&-c.target.z), "{}", c.name);
            assert!(
                d.z.atan2(d.xy().norm()).to_degrees() >= 60.0 - 1e-9,
                "{}",
                c.name
            );
            assert!(b.contains(&c.entry) && b.contains(&c.target), "{}", c.name);
        }
    }

    #[test]
    fn calliper_rounds_to_its_resolution() {
        let mut rng = rand::SeedableRng::seed_from_u64(1);
        let b = lateral_block();
        let m = b.measured_spheres(0.01, 0.015, &mut rng);
        assert!(m.iter().all(|p| {
            p.iter()
                .all(|v| ((v * 100.0) - (v * 100.0).round()).abs() < 1e-9)
        }));
        // Off by the calliper's error, not more than a few of its sds.
        let off: Vec<f64> = m
            .iter()
            .zip(&b.spheres)
            .map(|(m, t)| (m - t).norm())
            .collect();
        assert!(
            off.iter().any(|d| *d > 0.005) && off.iter().all(|d| *d < 0.1),
            "{off:?}"
        );
    }
}
