//! Fig. 12 on a synthetic post-drill scan (an acrylic block with a channel drilled a little off
//! its plan, so where the lines must lie is known in closed form) and after a real absolute run.

use std::path::PathBuf;

use nalgebra::{Matrix3, Point3, Rotation3, Vector3};
use otodrill_experiments::absolute::run_absolute;
use otodrill_experiments::figures::{FigureError, fig12, fig12_plot, planned_and_drilled};
use otodrill_experiments::lateral::{Pipeline, RunOptions, Wire};
use otodrill_formats::system::SystemConfig;
use otodrill_imaging::synth::{Shape, add_gaussian_noise, paint};
use otodrill_imaging::volume::{Volume, affine};
use otodrill_report::{CtSlicePlot, save};
use otodrill_world::ct::CtParams;

const PLANNED: (Point3<f64>, Point3<f64>) =
    (Point3::new(1.0, 0.5, 10.0), Point3::new(1.0, 0.5, -2.0));
/// The burr went in from above the surface (z = 10) to this end, tilted off the plan.
const DRILLED: (Point3<f64>, Point3<f64>) =
    (Point3::new(1.3, 0.5, 12.0), Point3::new(1.4, 0.6, -1.5));

/// A 0.4 mm scan of a 30 x 20 x 20 mm acrylic block (120 HU) in air, the channel drilled.
fn post_scan() -> Volume {
    let a = affine(
        &(Matrix3::identity() * 0.4),
        &Vector3::new(-18.0, -13.0, -13.0),
    );
    let mut v = Volume::filled([91, 66, 66], -1000.0, a).unwrap();
    let block = Shape::Cuboid {
        centre_lps_mm: Point3::origin(),
        half_extent_mm: Vector3::new(15.0, 10.0, 10.0),
        rotation: Rotation3::identity(),
    };
    paint(&mut v, &block, 120.0, 3);
    let channel = Shape::Cylinder {
        start_lps_mm: DRILLED.0,
        end_lps_mm: DRILLED.1,
        radius_mm: 1.8,
    };
    paint(&mut v, &channel, -1000.0, 3);
    add_gaussian_noise(&mut v, 30.0, 7);
    v
}

/// The value of the image pixel nearest to the 2-D point `q` (mm).
fn at(plot: &CtSlicePlot, q: [f64; 2]) -> f32 {
    let c = ((q[0] - plot.origin_mm[0]) / plot.pixel_mm).round() as usize;
    let r = ((q[1] - plot.origin_mm[1]) / plot.pixel_mm).round() as usize;
    plot.rows[r][c]
}

#[test]
fn planned_and_drilled_lines_lie_where_the_geometry_puts_them() {
    let post = post_scan();
    let plot = planned_and_drilled(&post, &PLANNED.0, &PLANNED.1, "T1").unwrap();
    let [planned, drilled] = [&plot.lines[0], &plot.lines[1]];
    // The planned line runs from the 2-D origin along u.
    let close = |a: [f64; 2], b: [f64; 2], tol: f64| (a[0] - b[0]).hypot(a[1] - b[1]) < tol;
    assert!(
        close(planned.from_mm, [0.0, 0.0], 1e-9),
        "{:?}",
        planned.from_mm
    );
    assert!(
        close(planned.to_mm, [12.0, 0.0], 1e-9),
        "{:?}",
        planned.to_mm
    );
    // v points toward the drilled end: 11.5 mm deep, (0.4, 0.1) mm = 0.412 mm across.
    let across = 0.4f64.hypot(0.1);
    assert!(
        close(drilled.to_mm, [11.5, across], 0.2),
        "{:?}",
        drilled.to_mm
    );
    // The drilled axis enters at the surface (u = 0) about 0.31 mm across.
    let t = 2.0 / 13.5;
    let at_surface = DRILLED.0 + (DRILLED.1 - DRILLED.0) * t - PLANNED.0;
    let v0 = (at_surface.x * 0.4 + at_surface.y * 0.1) / across;
    assert!(
        close(drilled.from_mm, [0.0, v0], 0.3),
        "{:?} vs v {v0}",
        drilled.from_mm
    );
    assert!(
        drilled.label.contains("mm from the target"),
        "{}",
        drilled.label
    );

    // The slice shows air in the channel, acrylic beside it and air above the block.
    let mid = [5.75, (v0 + across) / 2.0];
    assert!(at(&plot, mid) < -700.0, "{}", at(&plot, mid));
    assert!((at(&plot, [5.75, 4.0]) - 120.0).abs() < 150.0);
    assert!(at(&plot, [-3.0, 0.0]) < -700.0);
    // Half-voxel pixels, 5 mm around the lines.
    assert!((plot.pixel_mm - 0.2).abs() < 1e-12);
    assert!(plot.origin_mm[0] < -4.9 && plot.origin_mm[1] < -4.9);

    let stem = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("otodrill-experiments/fig12");
    let [png, svg] = save(&plot, &stem).unwrap();
    assert!(png.exists() && svg.exists());
}

#[test]
fn a_scan_without_the_channel_is_an_error_naming_the_trajectory() {
    let a = affine(
        &(Matrix3::identity() * 0.5),
        &Vector3::new(-10.0, -10.0, -10.0),
    );
    let empty = Volume::filled([41, 41, 41], 120.0, a).unwrap();
    let e = Point3::new(0.0, 0.0, 5.0);
    let err = planned_and_drilled(&empty, &e, &Point3::origin(), "T4").unwrap_err();
    assert!(err.to_string().contains("T4"), "{err}");
}

#[test]
fn fig12_of_an_absolute_run_maps_the_plan_onto_its_channel() {
    let cfg = SystemConfig::from_embedded("vanderbilt").unwrap().unwrap();
    let ct = CtParams {
        voxel_mm: 0.4,
        ..CtParams::default()
    };
    let r = run_absolute(
        &cfg,
        3,
        &RunOptions {
            wire: Wire::Direct,
            ..RunOptions::new(Pipeline::IMPROVED)
        },
        &ct,
    )
    .unwrap();
    let plot = fig12_plot(&r, 0).unwrap();
    let [planned, drilled] = [&plot.lines[0], &plot.lines[1]];
    // Carried into the post-drill scan, the plan meets the channel within the paper's errors.
    let gap = |a: [f64; 2], b: [f64; 2]| (a[0] - b[0]).hypot(a[1] - b[1]);
    assert!(
        gap(planned.to_mm, drilled.to_mm) < 1.5,
        "{planned:?} {drilled:?}"
    );
    assert!(drilled.from_mm[1].abs() < 1.5, "{drilled:?}");
    let stem = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("otodrill-experiments/fig12.run");
    let [png, _] = fig12(&r, 0, &stem).unwrap();
    assert!(png.exists());
    let err = fig12_plot(&r, r.plan.len()).unwrap_err();
    assert!(
        matches!(err, FigureError::NoTrajectory { index: 6, count: 6 }),
        "{err}"
    );
}
