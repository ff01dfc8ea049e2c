//! `otodrill register --fixed FIXED --moving MOVING [--target POINTS] [--fle-mm X]`.

use std::path::{Path, PathBuf};

use anyhow::Context;
use otodrill_algorithms::registration::{TrePredictor, fle_from_fre, register};
use otodrill_formats::setup::SCHEMA_VERSION;
use otodrill_geometry::frames::Marker;
use serde_json::json;

use crate::output;

/// Point sets are a JSON array of `[x, y, z]` (mm) or a 3D Slicer markups file (`.mrk.json`,
/// converted to LPS by its `coordinateSystem`). Corresponding points are in the same order.
#[derive(clap::Args)]
pub struct Args {
    /// Points in the fixed frame (e.g. CT fiducials in image coordinates).
    #[arg(long)]
    fixed: PathBuf,
    /// The same points, same order, in the moving frame (e.g. touched in the patient frame).
    #[arg(long)]
    moving: PathBuf,
    /// Targets in the moving frame at which to predict the TRE (Fitzpatrick 1998, eq. 46).
    #[arg(long)]
    target: Option<PathBuf>,
    /// Fiducial localisation error, 3-D RMS in mm; default: estimated from the FRE.
    #[arg(long, allow_hyphen_values = true)]
    fle_mm: Option<f64>,
}

fn read(path: &Path, what: &str) -> anyhow::Result<Vec<nalgebra::Point3<f64>>> {
    otodrill_formats::points::read_points(path)
        .with_context(|| format!("reading the {what} points from {}", path.display()))
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let fixed = read(&args.fixed, "fixed")?;
    let moving = read(&args.moving, "moving")?;
    let reg = register::<Marker, Marker>(&fixed, &moving, None).context("registration")?;
    let fle_estimate = fle_from_fre(reg.fre_rms_mm, fixed.len())?;
    let fle = match args.fle_mm {
        Some(f) if !(f.is_finite() && f >= 0.0) => anyhow::bail!("--fle-mm must be >= 0, got {f}"),
        Some(f) => f,
        None => fle_estimate,
    };
    let targets = match &args.target {
        Some(p) => read(p, "target")?,
        None => Vec::new(),
    };
    let predictor = TrePredictor::new(&moving, fle)?;
    let tre: Vec<f64> = targets
        .iter()
        .map(|t| predictor.at(t))
        .collect::<Result<_, _>>()?;
    output::print(&json!({
        "schema_version": SCHEMA_VERSION,
        "matrix": output::matrix_json(&reg.fixed_t_moving),
        "fre_rms_mm": reg.fre_rms_mm,
        "residuals_mm": reg.residuals_mm,
        "fle_estimate_mm": fle_estimate,
        "fle_used_mm": fle,
        "predicted_tre_rms_mm": tre,
        "n": fixed.len(),
    }))
}
