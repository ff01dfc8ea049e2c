//! The plan in pictures: the CT with the structures coloured over it, in two planes along
//! the channel (at right angles to each other) and one across it where the structures come
//! closest, the channel drawn at the drill's diameter.

use std::path::{Path, PathBuf};

use nalgebra::{Point3, Vector3};
use otodrill_imaging::Volume;
use otodrill_imaging::slice::{SliceGrid, SlicePlane, resample};
use otodrill_report::{CtSlicePlot, SliceLine, SliceRow, save};

use crate::error::{PlanError, file_err};
use crate::labels::{LabelMap, label_of};
use crate::structures::Structure;

/// Each structure's colour (Slicer's GenericAnatomyColors where it has one).
fn colour(s: Structure) -> [u8; 3] {
    match s {
        Structure::FacialNerve => [244, 214, 49],
        Structure::ChordaTympani => [30, 200, 30],
        Structure::Ossicles => [230, 220, 200],
        Structure::ExternalAuditoryCanal => [90, 160, 255],
        Structure::SigmoidSinus => [0, 80, 200],
        Structure::Dura => [200, 120, 255],
        Structure::Cochlea => [255, 120, 160],
        Structure::RoundWindow => [255, 60, 60],
    }
}

/// The figure's pixel: finer than a CT's 0.3 mm voxels, coarse enough to draw quickly.
const PIXEL_MM: f64 = 0.15;
const MARGIN_MM: f64 = 8.0;

/// The label's structure colour at each pixel of `grid` in `plane`, nearest voxel.
fn overlay(labels: &LabelMap, plane: &SlicePlane, grid: &SliceGrid) -> Vec<Vec<Option<[u8; 3]>>> {
    let by_value = labels.structures();
    let colours: Vec<(u32, [u8; 3])> = by_value.iter().map(|(s, v)| (*v, colour(*s))).collect();
    (0..grid.size[1])
        .map(|r| {
            (0..grid.size[0])
                .map(|c| {
                    let p = plane.lift(grid.centre_mm(c, r));
                    let q = labels.volume.lps_to_index(&p);
                    let (i, j, k) = (q.x.round(), q.y.round(), q.z.round());
                    if i < 0.0 || j < 0.0 || k < 0.0 {
                        return None;
                    }
                    let l = label_of(labels.volume.get(i as usize, j as usize, k as usize)?);
                    colours.iter().find(|(v, _)| *v == l).map(|(_, c)| *c)
                })
                .collect()
        })
        .collect()
}

/// One panel: the CT in `plane` around `points`, the structures over it, the channel's
/// edges (`entry`, `target` and the drill's radius) as lines.
fn panel(
    title: &str,
    ct: &Volume,
    labels: &LabelMap,
    plane: &SlicePlane,
    points: &[Point3<f64>],
    edges: &[(Point3<f64>, Point3<f64>)],
    legend: bool,
) -> Option<CtSlicePlot> {
    let flat: Vec<[f64; 2]> = points.iter().map(|p| plane.project(p)).collect();
    let grid = SliceGrid::around(&flat, MARGIN_MM, PIXEL_MM)?;
    let slice = resample(ct, plane, &grid, -1000.0);
    let named: Vec<(String, [u8; 3])> = match legend {
        true => labels
            .structures()
            .keys()
            .map(|s| (s.name().replace('_', " "), colour(*s)))
            .collect(),
        false => Vec::new(),
    };
    let mut plot = CtSlicePlot::new(title, slice.rows(), PIXEL_MM)
        .with_origin(grid.centre_mm(0, 0))
        .with_window(400.0, 3000.0)
        .with_overlay(overlay(labels, plane, &grid), named)
        .with_axis_labels("along the channel (mm)", "across (mm)")
        .with_width(640);
    for (k, (a, b)) in edges.iter().enumerate() {
        let label = match k == 0 {
            true => "planned channel (drill's diameter)",
            false => "",
        };
        let line = SliceLine::planned(plane.project(a), plane.project(b), label).without_marker();
        plot = plot.with_line(line);
    }
    Some(plot)
}

/// Writes `<stem>.png` and `<stem>.svg`: two planes along the channel and one across it at
/// `across_at` (distance from the entry, mm).
pub fn write(
    stem: &Path,
    ct: &Volume,
    labels: &LabelMap,
    entry: &Point3<f64>,
    target: &Point3<f64>,
    drill_diameter_mm: f64,
    across_at_mm: f64,
) -> Result<[PathBuf; 2], PlanError> {
    let axis = (target - entry).normalize();
    let side = axis
        .cross(&Vector3::z())
        .try_normalize(1e-6)
        .unwrap_or_else(|| axis.cross(&Vector3::x()).normalize());
    let up = axis.cross(&side);
    let r = 0.5 * drill_diameter_mm;
    let mut panels = Vec::new();
    for (name, normal_side) in [
        ("along the channel, plane 1", side),
        ("along the channel, plane 2", up),
    ] {
        let plane = SlicePlane::new(*entry, axis, normal_side)
            .ok_or_else(|| PlanError::Input("a degenerate channel".into()))?;
        let edges = [-r, r].map(|o| (entry + normal_side * o, target + normal_side * o));
        panels.extend(panel(
            name,
            ct,
            labels,
            &plane,
            &[*entry, *target],
            &edges,
            false,
        ));
    }
    let centre = entry + axis * across_at_mm;
    let plane = SlicePlane::new(centre, side, up)
        .ok_or_else(|| PlanError::Input("a degenerate channel".into()))?;
    let ring: Vec<Point3<f64>> = (0..=48)
        .map(|k| {
            let a = std::f64::consts::TAU * k as f64 / 48.0;
            centre + (side * a.cos() + up * a.sin()) * r
        })
        .collect();
    let edges: Vec<(Point3<f64>, Point3<f64>)> = ring.windows(2).map(|w| (w[0], w[1])).collect();
    let title = format!("across the channel, {across_at_mm:.1} mm deep");
    let corners = [
        centre - side * 3.0 - up * 3.0,
        centre + side * 3.0 + up * 3.0,
    ];
    panels.extend(
        panel(&title, ct, labels, &plane, &corners, &edges, true)
            .map(|p| p.with_axis_labels("across (mm)", "across (mm)")),
    );
    save(&SliceRow { panels }, stem).map_err(|e| file_err(stem, e.to_string()))
}
