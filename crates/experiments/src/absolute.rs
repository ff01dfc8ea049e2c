//! The absolute accuracy experiment (sec. 6.3-6.4): a CT scan of the acrylic block, automatic
//! localisation of its three spheres, six trajectories planned in image space, registration by
//! the pointer, drilling, a post-drill CT in another pose, the two scans registered by their
//! spheres, and for each trajectory the target error and the axis error at the target.

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion};
use otodrill_formats::markups::Trajectory;
use otodrill_formats::system::SystemConfig;
use otodrill_geometry::Transform;
use otodrill_geometry::frames::Img;
use otodrill_imaging::channel::ChannelSearch;
use otodrill_imaging::evaluate::{evaluate, mean_sd};
use otodrill_imaging::localise::{LocaliseParams, find_fiducials};
use otodrill_imaging::volume::Volume;
use otodrill_runtime::procedure::State;
use otodrill_world::ct::{CtParams, scan};
use otodrill_world::phantom::absolute_block_from;
use otodrill_world::seam::SharedWorld;
use otodrill_world::world::World;

use otodrill_session::prediction::{TargetPrediction, predict_targets};

use crate::lateral::{ExperimentError, Preparation, RunOptions, open_link};
use crate::setup::{drill_channel, prepare};

/// One trajectory's errors (sec. 6.4).
#[derive(Debug, Clone, PartialEq)]
pub struct TrajectoryError {
    pub name: String,
    pub target_error_mm: f64,
    pub axis_error_mm: f64,
}

/// The outcome of the absolute experiment, and the scans for the figures.
#[derive(Debug, Clone)]
pub struct AbsoluteResult {
    pub preparation: Preparation,
    pub trajectories: Vec<TrajectoryError>,
    /// Mean and sample SD over the trajectories.
    pub target_error_mm: (f64, f64),
    pub axis_error_mm: (f64, f64),
    pub failed: Vec<(String, String)>,
    /// Per planned trajectory, the target error predicted before drilling.
    pub predicted: Vec<TargetPrediction>,
    pub pre: Volume,
    pub post: Volume,
    pub plan: Vec<Trajectory>,
    /// Maps pre-drill image coordinates (the plan's) into the post-drill scan, from the
    /// registration of the two scans by their spheres.
    pub post_t_pre: Transform<Img, Img>,
}

/// Why the scans could not be evaluated.
#[derive(Debug, thiserror::Error)]
pub enum AbsoluteError {
    #[error(transparent)]
    Experiment(#[from] ExperimentError),
    #[error("imaging: {0}")]
    Imaging(#[from] otodrill_imaging::ImagingError),
    #[error("the pre-drill scan shows {0} spheres, 3 are needed")]
    Spheres(usize),
}

/// The block on the scanner's table: tilted and turned a little (and differently after
/// drilling, so the two scans must be registered).
fn placement(turn_deg: f64) -> Isometry3<f64> {
    let r = UnitQuaternion::from_euler_angles(0.12, -0.08, turn_deg.to_radians());
    Isometry3::from_parts(Translation3::new(-40.0, -30.0, 20.0), r)
}

/// Runs the absolute experiment on `cfg`'s system.
pub fn run_absolute(
    cfg: &SystemConfig,
    seed: u64,
    opts: &RunOptions,
    ct: &CtParams,
) -> Result<AbsoluteResult, AbsoluteError> {
    let shared = SharedWorld::new(World::from_system(cfg, seed).map_err(ExperimentError::from)?);
    let block = absolute_block_from(&cfg.sim.phantoms.absolute);
    shared.lock().mount(block.clone());
    let pre_pose = placement(20.0);
    let pre = scan(&block, &Default::default(), &pre_pose, ct, seed);
    let found = find_fiducials(&pre, &LocaliseParams::new(block.sphere_diameter_mm))?;
    if found.len() < 3 {
        return Err(AbsoluteError::Spheres(found.len()));
    }
    // The spheres in the order the localisation found them: the session tells them apart by
    // their geometry when they are touched.
    let img: Vec<Point3<f64>> = found
        .iter()
        .take(block.spheres.len())
        .map(|f| f.position_lps_mm)
        .collect();
    // Six trajectories planned in image space (our reconstruction of the plan of sec. 6.3).
    let plan: Vec<Trajectory> = block
        .channels
        .iter()
        .map(|c| Trajectory {
            label: c.name.to_string(),
            entry_lps_mm: pre_pose * c.entry,
            target_lps_mm: pre_pose * c.target,
        })
        .collect();
    let targets: Vec<Point3<f64>> = plan.iter().map(|t| t.target_lps_mm).collect();
    let mut link = open_link(cfg, &shared, opts.wire)?;
    let p = prepare(link.as_mut(), cfg, opts, (&img, &pre_pose), &targets, seed)?;
    let lines: Vec<_> = plan
        .iter()
        .map(|t| (t.entry_lps_mm, t.target_lps_mm))
        .collect();
    let predicted =
        predict_targets(&p.measured(cfg), &img, &lines).map_err(ExperimentError::from)?;
    let mut failed = Vec::new();
    for (t, _) in plan.iter().zip(&block.channels) {
        let s = drill_channel(link.as_mut(), cfg, &p, t.entry_lps_mm, t.target_lps_mm)?;
        if s.final_state != State::Done {
            failed.push((
                t.label.clone(),
                s.stopped_by.unwrap_or("timeout").to_string(),
            ));
        }
    }
    drop(link);
    let cuts = shared
        .lock()
        .phantom()
        .map(|m| m.cuts.clone())
        .unwrap_or_default();
    let post = scan(&block, &cuts, &placement(-35.0), ct, seed + 1);
    // Only the channels the loop finished are evaluated; the others are reported as failed.
    let drilled: Vec<Trajectory> = plan
        .iter()
        .filter(|t| !failed.iter().any(|(n, _)| n == &t.label))
        .cloned()
        .collect();
    let e = evaluate(
        &pre,
        &post,
        &drilled,
        block.sphere_diameter_mm,
        &ChannelSearch::default(),
    )?;
    let trajectories: Vec<TrajectoryError> = e
        .trajectories
        .iter()
        .map(|t| TrajectoryError {
            name: t.name.clone(),
            target_error_mm: t.target_error_mm,
            axis_error_mm: t.axis_error_mm,
        })
        .collect();
    let te: Vec<f64> = trajectories.iter().map(|t| t.target_error_mm).collect();
    let ae: Vec<f64> = trajectories.iter().map(|t| t.axis_error_mm).collect();
    Ok(AbsoluteResult {
        preparation: p.prep,
        target_error_mm: mean_sd(&te),
        axis_error_mm: mean_sd(&ae),
        trajectories,
        failed,
        predicted,
        pre,
        post,
        plan,
        post_t_pre: e.pre_t_post.inverse(),
    })
}
