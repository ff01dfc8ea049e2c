//! The paper's Fig. 12: a planned trajectory and the channel drilled for it, in one slice of
//! the post-drill CT.
//!
//! The plan lives in the pre-drill scan; the absolute experiment registers the post-drill scan
//! to it by the spheres ([`AbsoluteResult::post_t_pre`]), which carries the planned entry and
//! target into the post-drill scan. There the drilled channel is measured
//! ([`find_channel`]) and the scan is resampled in the plane that holds the planned line and
//! the end of the drilled channel, so the target error lies in the slice. 2-D coordinates:
//! along the planned line from its entry (u), and across it toward the drilled end (v).

use std::path::{Path, PathBuf};

use nalgebra::{Point3, Vector3};
use otodrill_imaging::ImagingError;
use otodrill_imaging::channel::{Channel, ChannelSearch, find_channel};
use otodrill_imaging::slice::{SliceGrid, SlicePlane, resample};
use otodrill_imaging::volume::Volume;
use otodrill_report::{CtSlicePlot, PlotError, SliceLine, save};

use crate::absolute::AbsoluteResult;

/// Why a figure could not be made.
#[derive(Debug, thiserror::Error)]
pub enum FigureError {
    #[error("trajectory {index} is not in the plan ({count} trajectories)")]
    NoTrajectory { index: usize, count: usize },
    #[error("no slice through trajectory {0}: its entry and target coincide")]
    Degenerate(String),
    #[error("imaging: {0}")]
    Imaging(#[from] ImagingError),
    #[error(transparent)]
    Plot(#[from] PlotError),
}

/// The CT window: air (-1000 HU) nearly black, acrylic (120 HU) light grey; titanium white.
const WINDOW_LEVEL_HU: f32 = -400.0;
const WINDOW_WIDTH_HU: f32 = 1400.0;
/// Room around the planned and drilled lines, mm.
const MARGIN_MM: f64 = 5.0;
/// Below this distance of the drilled end from the planned line, mm, the slice's second
/// direction is a fixed one (there is no target error to show).
const MIN_OFFSET_MM: f64 = 0.05;

/// Fig. 12 for trajectory `trajectory` of the plan (index into `result.plan`), written as
/// `<stem>.png` and `<stem>.svg`; returns the two paths, PNG first.
pub fn fig12(
    result: &AbsoluteResult,
    trajectory: usize,
    stem: &Path,
) -> Result<[PathBuf; 2], FigureError> {
    Ok(save(&fig12_plot(result, trajectory)?, stem)?)
}

/// The figure of [`fig12`] without writing it.
pub fn fig12_plot(result: &AbsoluteResult, trajectory: usize) -> Result<CtSlicePlot, FigureError> {
    let t = result
        .plan
        .get(trajectory)
        .ok_or(FigureError::NoTrajectory {
            index: trajectory,
            count: result.plan.len(),
        })?;
    let entry = result.post_t_pre.transform_point(&t.entry_lps_mm);
    let target = result.post_t_pre.transform_point(&t.target_lps_mm);
    planned_and_drilled(&result.post, &entry, &target, &t.label)
}

/// The slice of `post` through the planned line `entry` -> `target` (post-drill LPS mm) and
/// the drilled channel found along it, with both drawn over it.
pub fn planned_and_drilled(
    post: &Volume,
    entry: &Point3<f64>,
    target: &Point3<f64>,
    label: &str,
) -> Result<CtSlicePlot, FigureError> {
    let channel = find_channel(post, entry, target, &ChannelSearch::default(), label)?;
    let plane = plane_for(post, entry, target, &channel)
        .ok_or_else(|| FigureError::Degenerate(label.to_string()))?;
    let start = channel.end_lps_mm - channel.direction * channel.length_mm;
    let planned = [plane.project(entry), plane.project(target)];
    let drilled = [plane.project(&start), plane.project(&channel.end_lps_mm)];
    let pixel_mm = post
        .spacing_mm()
        .iter()
        .copied()
        .fold(f64::INFINITY, f64::min)
        / 2.0;
    let points = [planned[0], planned[1], drilled[0], drilled[1]];
    let grid = SliceGrid::around(&points, MARGIN_MM, pixel_mm)
        .ok_or_else(|| FigureError::Degenerate(label.to_string()))?;
    let slice = resample(post, &plane, &grid, -1000.0);
    let target_error = (channel.end_lps_mm - target).norm();
    Ok(CtSlicePlot::new(
        format!("{label}: planned and drilled, post-drill CT"),
        slice.rows(),
        pixel_mm,
    )
    .with_origin(grid.origin_mm)
    .with_window(WINDOW_LEVEL_HU, WINDOW_WIDTH_HU)
    .with_axis_labels("along the planned trajectory (mm)", "across (mm)")
    .with_line(SliceLine::planned(planned[0], planned[1], "planned"))
    .with_line(SliceLine::drilled(
        drilled[0],
        drilled[1],
        format!("drilled (end {target_error:.2} mm from the target)"),
    )))
}

/// The plane through the planned line that holds the drilled channel's end; when that end is
/// on the line, the plane that holds the volume's index axis most across the line.
fn plane_for(
    post: &Volume,
    entry: &Point3<f64>,
    target: &Point3<f64>,
    channel: &Channel,
) -> Option<SlicePlane> {
    let u = (target - entry).try_normalize(1e-12)?;
    let off = channel.end_lps_mm - target;
    let across = off - u * off.dot(&u);
    let second = if across.norm() > MIN_OFFSET_MM {
        across
    } else {
        let axes = post.axes();
        let axis = |d: usize| -> Vector3<f64> { axes.column(d).normalize() };
        (0..3)
            .map(axis)
            .min_by(|a, b| a.dot(&u).abs().total_cmp(&b.dot(&u).abs()))?
    };
    SlicePlane::through_line(entry, target, &second)
}
