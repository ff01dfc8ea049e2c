//! The planner against a recess whose answer is known in closed form.
//!
//! Three straight tubes (a facial nerve, a chorda tympani leaving it at 23.6°, and an ossicle
//! buttress closing the triangle) lie in the plane z = 15 mm of a bone block whose surface is
//! z = 30 mm. Each structure requires its radius plus its clinical minimum beyond the drill's
//! surface, so the excess of a line crossing the plane upright at X is the in-plane distance
//! from X to each side's line, offset inward by that requirement, less the drill's radius.
//! The point that keeps the most of it from all three is the incentre of the offset triangle,
//! and its inradius is the best excess: any other line through the target crosses the plane
//! elsewhere, nearer one side (a line's distance to a tube is at most that of any of its
//! points). The target sits right below that incentre.

use nalgebra::{Matrix3, Point2, Point3, Vector2, Vector3};
use otodrill_imaging::synth::{Shape, label};
use otodrill_imaging::{Volume, affine};
use otodrill_planning::margin::FixedMargin;
use otodrill_planning::{LabelMap, Request, SearchOptions, Target, plan};

const PLANE_Z: f64 = 15.0;
const SURFACE_Z: f64 = 30.0;
const DRILL_MM: f64 = 1.8;

struct Side {
    name: &'static str,
    a: Point2<f64>,
    b: Point2<f64>,
    radius: f64,
    minimum: f64,
}

/// The incentre and inradius of the triangle whose sides are `sides`' lines moved inward by
/// each side's radius plus minimum.
fn offset_incircle(sides: &[Side; 3], inside: Point2<f64>) -> (Point2<f64>, f64) {
    // Each line as n·x = c with n its unit normal toward the inside.
    let lines: Vec<(Vector2<f64>, f64)> = sides
        .iter()
        .map(|s| {
            let d = (s.b - s.a).normalize();
            let mut n = Vector2::new(-d.y, d.x);
            if n.dot(&(inside - s.a)) < 0.0 {
                n = -n;
            }
            (n, n.dot(&s.a.coords) + s.radius + s.minimum)
        })
        .collect();
    let meet = |i: usize, j: usize| {
        let m = nalgebra::Matrix2::new(lines[i].0.x, lines[i].0.y, lines[j].0.x, lines[j].0.y);
        Point2::from(m.try_inverse().unwrap() * Vector2::new(lines[i].1, lines[j].1))
    };
    // Vertex k is opposite side k.
    let v = [meet(1, 2), meet(0, 2), meet(0, 1)];
    let len = |i: usize, j: usize| (v[i] - v[j]).norm();
    let (a, b, c) = (len(1, 2), len(0, 2), len(0, 1));
    let centre = Point2::from((v[0].coords * a + v[1].coords * b + v[2].coords * c) / (a + b + c));
    let s = 0.5 * (a + b + c);
    let area = (s * (s - a) * (s - b) * (s - c)).sqrt();
    (centre, area / s)
}

#[test]
fn the_plan_through_a_recess_between_tubes_is_its_closed_form() {
    let half = 11.8f64.to_radians(); // half of the nerve-chorda angle, 23.6° (Ear Nose Throat J)
    let length = 12.0;
    let v1 = Point2::new(length * half.cos(), -length * half.sin());
    let v2 = Point2::new(length * half.cos(), length * half.sin());
    let sides = [
        Side {
            name: "facial nerve",
            a: Point2::origin(),
            b: v1,
            radius: 0.5,
            minimum: 0.4,
        },
        Side {
            name: "chorda tympani",
            a: Point2::origin(),
            b: v2,
            radius: 0.3,
            minimum: 0.3,
        },
        Side {
            name: "ossicles",
            a: v1,
            b: v2,
            radius: 0.5,
            minimum: 0.3,
        },
    ];
    let (centre, inradius) = offset_incircle(&sides, Point2::new(8.0, 0.0));
    let expected_excess = inradius - DRILL_MM / 2.0;
    assert!(
        expected_excess > 0.2,
        "the recess leaves room: {expected_excess}"
    );

    // 0.1 mm voxels over x [-1.5, 13.5], y [-4.5, 4.5], z [-1, 32].
    let spacing = 0.1;
    let origin = Vector3::new(-1.5, -4.5, -1.0);
    let dims = [151, 91, 331];
    let lps = affine(&Matrix3::from_diagonal_element(spacing), &origin);
    let mut labels = Volume::filled(dims, 0.0, lps).unwrap();
    for (k, s) in sides.iter().enumerate() {
        let along = (s.b - s.a).normalize() * 1.0; // past the corners, so they close
        let end = |p: Point2<f64>| Point3::new(p.x, p.y, PLANE_Z);
        label(
            &mut labels,
            &Shape::Cylinder {
                start_lps_mm: end(s.a - along),
                end_lps_mm: end(s.b + along),
                radius_mm: s.radius,
            },
            (k + 1) as f32,
        );
    }
    // The entry region: a disc of 3 mm on the surface above the target.
    label(
        &mut labels,
        &Shape::Cylinder {
            start_lps_mm: Point3::new(centre.x, centre.y, SURFACE_Z - 0.3),
            end_lps_mm: Point3::new(centre.x, centre.y, SURFACE_Z + 0.3),
            radius_mm: 3.0,
        },
        9.0,
    );
    let mut ct = Volume::filled(dims, 1500.0, lps).unwrap();
    for (n, v) in ct.voxels_mut().iter_mut().enumerate() {
        let k = n / (dims[0] * dims[1]);
        if origin.z + spacing * k as f64 > SURFACE_Z {
            *v = -1000.0;
        }
    }
    let mut names: std::collections::BTreeMap<u32, String> = sides
        .iter()
        .enumerate()
        .map(|(k, s)| ((k + 1) as u32, s.name.to_string()))
        .collect();
    names.insert(9, "entry".into());
    let map = LabelMap {
        volume: labels,
        names,
    };
    let target = Point3::new(centre.x, centre.y, 0.0);
    let request = Request {
        ct: &ct,
        labels: &map,
        target: Target::Point(target),
        entry_region: Some("entry".into()),
        options: SearchOptions {
            drill_diameter_mm: DRILL_MM,
            ..SearchOptions::default()
        },
        error: &FixedMargin { radius_999_mm: 0.0 },
    };
    let p = plan(&request, &|_, _| {}).unwrap();
    let r = &p.record;
    let axis = (Point3::from(r.entry_lps_mm) - target).normalize();
    let angle = axis.angle(&Vector3::z()).to_degrees();
    eprintln!(
        "closed form: excess {expected_excess:.4} mm; planner {:.4} mm, {angle:.3}° off, \
         {} directions",
        r.excess_mm, p.directions
    );
    assert!(angle < 0.5, "the best line is upright, off by {angle:.3}°");
    assert!(
        (r.excess_mm - expected_excess).abs() < 0.05,
        "excess {:.4} mm, closed form {expected_excess:.4} mm",
        r.excess_mm
    );
    // At the optimum every side limits equally: each clearance is the excess plus its minimum.
    let clearance = expected_excess + 0.3;
    assert!(
        (r.min_clearance_mm - clearance).abs() < 0.05,
        "min clearance {:.4} mm, closed form {clearance:.4} mm",
        r.min_clearance_mm
    );
    assert!(r.margin_ok && r.shortfall_mm == 0.0);
    assert!(
        (r.entry_lps_mm[2] - SURFACE_Z).abs() < 0.1,
        "{:?}",
        r.entry_lps_mm
    );
    let width = r
        .facial_recess_width_mm
        .expect("the nerve and the chorda are on either side");
    assert!(width > 2.0 * expected_excess, "{width}");
}
