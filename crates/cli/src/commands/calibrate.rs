//! `otodrill calibrate pivot|hand-eye|two-bit|detent`.
//!
//! Pose files: a JSON array of 4x4 matrices (or of `{"t_s", "matrix"}` objects), or CSV with 16
//! (row-major 4x4) or 7 (`x, y, z, q0, qx, qy, qz`) numbers a row, optionally after a `t_s`
//! column. Two lists are paired by their timestamps when both have them (nearest sample within
//! `--max-dt-ms`), and by row otherwise (then the i-th rows were recorded together).

use std::path::PathBuf;

use anyhow::Context;
use otodrill_algorithms::calibration::{self as cal, BitLengths, HandEyeMethod, HandEyeOptions};
use otodrill_formats::setup::SCHEMA_VERSION;
use otodrill_geometry::frames::{Base, Cam, Detent, Ee, Pointer, Rob, Tool};
use otodrill_geometry::{Transform, Vector3};

use super::calibrate_inputs::{Timed, pair, read, read_pair, read_timed, typed};
use serde_json::json;

use crate::output::{self, matrix_json};

#[derive(clap::Subcommand)]
pub enum Command {
    /// Pivot calibration of a tracked tool tip (algebraic least squares, Yaniv 2015).
    Pivot(PivotArgs),
    /// ee_T_tool (and cam_T_base) from robot poses and tracked tool poses (AX = YB).
    HandEye(HandEyeArgs),
    /// tool_T_tcp by the Hannover method: two calibration bits with balls, touched with a pointer.
    TwoBit(TwoBitArgs),
    /// tool_T_tcp by the Vanderbilt method: a detent marker pivoted about the tip, then a shaft point.
    Detent(DetentArgs),
}

#[derive(clap::Args)]
pub struct PivotArgs {
    /// cam_T_tool poses recorded while pivoting the tip in a fixed divot.
    #[arg(long)]
    poses: PathBuf,
}

#[derive(clap::Args)]
#[command(
    after_help = "Methods: park-martin (Park & Martin 1994, default), tsai-lenz (Tsai & Lenz \
1989); each closed form is followed by a joint least-squares refinement of ee_T_tool and cam_T_base \
unless --no-refine. Residuals are RMS over the samples of (cam_T_base base_T_ee ee_T_tool)^-1 cam_T_tool."
)]
pub struct HandEyeArgs {
    /// base_T_ee poses as the robot controller reports them.
    #[arg(long)]
    robot: PathBuf,
    /// cam_T_tool poses of the drill's marker, recorded with the robot poses.
    #[arg(long)]
    tracker: PathBuf,
    /// cam_T_rob poses of the marker on the robot base; adds rob_T_base to the output.
    #[arg(long)]
    base_marker: Option<PathBuf>,
    /// Closed-form solver: park-martin or tsai-lenz.
    #[arg(long, default_value = "park-martin")]
    method: String,
    /// Skip the joint least-squares refinement (report the closed form alone).
    #[arg(long)]
    no_refine: bool,
    /// Largest time difference when pairing timestamped samples, ms.
    #[arg(long, default_value_t = 10.0)]
    max_dt_ms: f64,
}

#[derive(clap::Args)]
pub struct TwoBitArgs {
    /// The pointer's tip (detent centre) in the pointer frame, mm: X,Y,Z (e.g. from `calibrate pivot`).
    #[arg(long, value_parser = parse_mm3, allow_hyphen_values = true)]
    pointer_tip_mm: [f64; 3],
    /// cam_T_tool while the pointer touches the short bit's ball.
    #[arg(long)]
    short_tool: PathBuf,
    /// cam_T_pointer while touching the short bit's ball.
    #[arg(long)]
    short_pointer: PathBuf,
    /// cam_T_tool while the pointer touches the long bit's ball.
    #[arg(long)]
    long_tool: PathBuf,
    /// cam_T_pointer while touching the long bit's ball.
    #[arg(long)]
    long_pointer: PathBuf,
    /// Short bit: holder reference to ball centre, mm.
    #[arg(long)]
    short_length_mm: f64,
    /// Long bit: holder reference to ball centre, mm.
    #[arg(long)]
    long_length_mm: f64,
    /// Surgical drill: holder reference to its tip, mm.
    #[arg(long)]
    drill_length_mm: f64,
    /// Largest time difference when pairing timestamped samples, ms.
    #[arg(long, default_value_t = 10.0)]
    max_dt_ms: f64,
}

#[derive(clap::Args)]
pub struct DetentArgs {
    /// cam_T_tool while the detent marker pivots about the drill tip.
    #[arg(long)]
    tip_tool: PathBuf,
    /// cam_T_detent (the detent marker) during the tip pivot.
    #[arg(long)]
    tip_marker: PathBuf,
    /// cam_T_tool while the detent pivots about a point further back on the shaft.
    #[arg(long)]
    shaft_tool: PathBuf,
    /// cam_T_detent during the shaft pivot.
    #[arg(long)]
    shaft_marker: PathBuf,
    /// Largest time difference when pairing timestamped samples, ms.
    #[arg(long, default_value_t = 10.0)]
    max_dt_ms: f64,
}

/// `X,Y,Z` in mm, e.g. `0,0,-120`.
fn parse_mm3(text: &str) -> Result<[f64; 3], String> {
    let v: Vec<f64> = text
        .split(',')
        .map(|f| f.trim().parse::<f64>().map_err(|e| format!("{f:?}: {e}")))
        .collect::<Result<_, _>>()?;
    match v[..] {
        [x, y, z] if v.iter().all(|c| c.is_finite()) => Ok([x, y, z]),
        _ => Err(format!("expected three finite numbers X,Y,Z, got {text:?}")),
    }
}

pub fn run(command: Command) -> anyhow::Result<()> {
    match command {
        Command::Pivot(a) => pivot(a),
        Command::HandEye(a) => hand_eye(a),
        Command::TwoBit(a) => two_bit(a),
        Command::Detent(a) => detent(a),
    }
}

fn v3(v: &Vector3<f64>) -> [f64; 3] {
    [v.x, v.y, v.z]
}

fn pivot(a: PivotArgs) -> anyhow::Result<()> {
    let poses: Vec<Transform<Cam, Tool>> = typed(&read(&a.poses)?);
    let r = cal::pivot(&poses).context("pivot calibration")?;
    output::print(&json!({
        "schema_version": SCHEMA_VERSION,
        "tip_in_tool_mm": v3(&r.tip_in_tool_mm),
        "pivot_in_tracker_mm": v3(&r.pivot_in_tracker_mm),
        "rms_mm": r.rms_mm,
        "max_mm": r.max_mm,
        "condition": r.condition,
        "n": poses.len(),
    }))
}

fn hand_eye(a: HandEyeArgs) -> anyhow::Result<()> {
    let method = HandEyeMethod::from_name(&a.method)?;
    let robot_tracker: Timed<(Transform<Base, Ee>, Transform<Cam, Tool>)> = pair(
        (&a.robot, read_timed(&a.robot)?),
        (&a.tracker, read_timed(&a.tracker)?),
        a.max_dt_ms,
    )?;
    // The base marker is paired to the robot's samples by the same rule.
    let (robot, tracker, base_marker) = match &a.base_marker {
        Some(p) => {
            let all = pair(
                (&a.robot, robot_tracker),
                (p, read_timed::<Cam, Rob>(p)?),
                a.max_dt_ms,
            )?;
            let ((robot, tracker), rob): ((Vec<_>, Vec<_>), Vec<_>) =
                all.into_iter().map(|(_, (rt, b))| (rt, b)).unzip();
            (robot, tracker, Some(rob))
        }
        None => {
            let (robot, tracker) = robot_tracker.into_iter().map(|(_, rt)| rt).unzip();
            (robot, tracker, None)
        }
    };
    let options = HandEyeOptions {
        method,
        refine: !a.no_refine,
        ..HandEyeOptions::default()
    };
    let r = cal::hand_eye(&robot, &tracker, base_marker.as_deref(), &options)
        .context("hand-eye calibration")?;
    let mut out = json!({
        "schema_version": SCHEMA_VERSION,
        "ee_T_tool": matrix_json(&r.ee_t_tool),
        "cam_T_base": matrix_json(&r.cam_t_base),
        "rotation_residual_deg": r.rotation_residual_deg,
        "translation_residual_mm": r.translation_residual_mm,
        "method": r.method.name(),
        "refined": options.refine,
        "n": robot.len(),
    });
    if let Some(rob_t_base) = &r.rob_t_base {
        out["rob_T_base"] = matrix_json(rob_t_base);
    }
    output::print(&out)
}

fn two_bit(a: TwoBitArgs) -> anyhow::Result<()> {
    let tip = Vector3::from(a.pointer_tip_mm);
    let short: Vec<(Transform<Cam, Tool>, Transform<Cam, Pointer>)> =
        read_pair(&a.short_tool, &a.short_pointer, a.max_dt_ms)?;
    let long: Vec<(Transform<Cam, Tool>, Transform<Cam, Pointer>)> =
        read_pair(&a.long_tool, &a.long_pointer, a.max_dt_ms)?;
    let s = cal::point_in_tool(&short, &tip).context("short-bit ball")?;
    let l = cal::point_in_tool(&long, &tip).context("long-bit ball")?;
    let lengths = BitLengths {
        short_bit_mm: a.short_length_mm,
        long_bit_mm: a.long_length_mm,
        drill_mm: a.drill_length_mm,
    };
    let r = cal::two_bit(&s.point_in_tool_mm, &l.point_in_tool_mm, &lengths)
        .context("two-bit calibration")?;
    output::print(&json!({
        "schema_version": SCHEMA_VERSION,
        "tool_T_tcp": matrix_json(&r.tool_t_tcp),
        "tcp_in_tool_mm": v3(&r.tip_in_tool_mm),
        "axis_in_tool": v3(&r.axis_in_tool),
        "ball_short_in_tool_mm": v3(&s.point_in_tool_mm),
        "ball_long_in_tool_mm": v3(&l.point_in_tool_mm),
        "ball_scatter_rms_mm": [s.scatter_rms_mm, l.scatter_rms_mm],
        "ball_separation_mm": r.ball_separation_mm,
        "length_check_mm": r.length_check_mm,
        "pairs_used": [s.samples, l.samples],
    }))
}

fn detent(a: DetentArgs) -> anyhow::Result<()> {
    let tip: Vec<(Transform<Cam, Tool>, Transform<Cam, Detent>)> =
        read_pair(&a.tip_tool, &a.tip_marker, a.max_dt_ms)?;
    let shaft: Vec<(Transform<Cam, Tool>, Transform<Cam, Detent>)> =
        read_pair(&a.shaft_tool, &a.shaft_marker, a.max_dt_ms)?;
    let r = cal::detent(&tip, &shaft).context("detent calibration")?;
    output::print(&json!({
        "schema_version": SCHEMA_VERSION,
        "tool_T_tcp": matrix_json(&r.tool_t_tcp),
        "tip_in_tool_mm": v3(&r.tip_in_tool_mm),
        "shaft_point_in_tool_mm": v3(&r.shaft_point_in_tool_mm),
        "detent_in_marker_mm": v3(&r.detent_in_marker_mm),
        "detent_mismatch_mm": r.detent_mismatch_mm,
        "tip_rms_mm": r.tip_rms_mm,
        "shaft_rms_mm": r.shaft_rms_mm,
        "pairs_used": [tip.len(), shaft.len()],
    }))
}
