//! `otodrill run`'s inputs, read and checked before any device is touched: the plan, the
//! set-up files (`register` and `calibrate` outputs), and what the set-up makes without them
//! (the fiducials to touch, the drill's calibration method and bits).

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use otodrill_algorithms::calibration::BitLengths;
use otodrill_algorithms::kalman::Components;
use otodrill_algorithms::trajectory::Channel;
use otodrill_formats::markups::{Fiducial, Trajectory, fiducials_of, parse_markups, read_plan};
use otodrill_formats::points::parse_points;
use otodrill_formats::setup::{read_calibrations, read_registration};
use otodrill_formats::system::{SystemConfig, ToolRole};
use otodrill_session::setup::{DrillCalibration, Given, SetupPlan};

#[derive(clap::Args)]
pub struct GuidedArgs {
    /// The fiducials in image coordinates, for a registration made here (no --registration):
    /// a 3D Slicer markups file (its labels name them) or a JSON array of [x, y, z] (LPS mm),
    /// touched in any order (their geometry tells them apart).
    #[arg(long)]
    fiducials: Option<PathBuf>,
    /// The drill's calibration made here (no tool_T_tcp given): `two-bit` or `detent`
    /// (default: detent if the system file has a tool with role "detent", else two-bit).
    #[arg(long)]
    drill_calibration: Option<String>,
    /// For a two-bit calibration made here: the short bit's and the long bit's ball centres
    /// and the drill's tip, from the holder's reference face, mm: SHORT,LONG,DRILL.
    #[arg(long)]
    bit_lengths_mm: Option<String>,
    /// Each guided step's time limit, s.
    #[arg(long, default_value_t = 300.0)]
    capture_timeout_s: f64,
}

/// The trajectory called `name`, or the plan's first.
pub(super) fn pick_trajectory(plan: &Path, name: Option<&str>) -> anyhow::Result<Trajectory> {
    let all = read_plan(plan).with_context(|| format!("reading the plan {}", plan.display()))?;
    let found = match name {
        Some(n) => all.iter().find(|t| t.label == n),
        None => all.first(),
    };
    let labels: Vec<&str> = all.iter().map(|t| t.label.as_str()).collect();
    found.cloned().with_context(|| match name {
        Some(n) => format!(
            "{} has no trajectory {n:?} (it has {labels:?})",
            plan.display()
        ),
        None => format!("{} has no trajectory", plan.display()),
    })
}

/// The fiducials of `path`, named by their labels (a markups file) or F1, F2, ...
pub(super) fn read_image_fiducials(path: &Path) -> anyhow::Result<Vec<Fiducial>> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let fids = if text.trim_start().starts_with('{') {
        fiducials_of(&parse_markups(&text, path)?, path)?
    } else {
        parse_points(&text, path)?
            .into_iter()
            .enumerate()
            .map(|(k, p)| Fiducial {
                label: format!("F{}", k + 1),
                position_lps_mm: p,
            })
            .collect()
    };
    if fids.len() < 3 {
        bail!(
            "{}: {} fiducials; a registration needs 3 or more",
            path.display(),
            fids.len()
        );
    }
    Ok(fids)
}

fn bit_lengths(text: Option<&str>) -> anyhow::Result<BitLengths> {
    let Some(text) = text else {
        bail!(
            "no tool_T_tcp: pass the output of `otodrill calibrate two-bit` (or `detent`) with \
             --calibration, or give --bit-lengths-mm SHORT,LONG,DRILL (the bits' ball centres \
             and the drill's tip from the holder's reference face) to calibrate it here"
        );
    };
    let v: Vec<f64> = text
        .split(',')
        .map(|s| s.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .with_context(|| format!("--bit-lengths-mm {text:?}: three numbers, mm"))?;
    let [short_bit_mm, long_bit_mm, drill_mm] = v[..] else {
        bail!("--bit-lengths-mm {text:?}: three numbers SHORT,LONG,DRILL");
    };
    Ok(BitLengths {
        short_bit_mm,
        long_bit_mm,
        drill_mm,
    })
}

/// The drill's calibration method made here: the flag's, else the site's.
fn method(a: &GuidedArgs, has_detent: bool) -> anyhow::Result<DrillCalibration> {
    match a.drill_calibration.as_deref() {
        Some("detent") if !has_detent => {
            bail!("--drill-calibration detent: the system file has no tool with role \"detent\"")
        }
        Some("detent") => Ok(DrillCalibration::Detent),
        None if has_detent => Ok(DrillCalibration::Detent),
        Some("two-bit") | None => Ok(DrillCalibration::TwoBit(bit_lengths(
            a.bit_lengths_mm.as_deref(),
        )?)),
        Some(other) => bail!("--drill-calibration {other:?}: two-bit or detent"),
    }
}

/// The set-up's plan and the results the files give. The gates of what the files give are
/// checked here, before any device is touched.
pub(super) fn setup(
    a: &GuidedArgs,
    cfg: &SystemConfig,
    registration: Option<&Path>,
    calibrations: &[PathBuf],
    target_img: &Channel,
) -> anyhow::Result<(SetupPlan, Given)> {
    let registration = registration.map(read_registration).transpose()?;
    let cal = read_calibrations(calibrations)?;
    let given = Given {
        registration,
        drill: cal.drill,
        hand_eye: cal.hand_eye,
    };
    let fiducials = match (&given.registration, &a.fiducials) {
        (Some(_), _) => Vec::new(),
        (None, Some(p)) => read_image_fiducials(p)?,
        (None, None) => bail!(
            "no --registration: pass the output of `otodrill register`, or --fiducials \
             IMAGE_POINTS to register here by touching them with the pointer"
        ),
    };
    let has_detent = cfg.tool(ToolRole::Detent).is_some();
    // With the drill's calibration given, the method only names the file's kind.
    let drill = match &given.drill {
        None => method(a, has_detent)?,
        Some(_) if has_detent => DrillCalibration::Detent,
        Some(d) => DrillCalibration::TwoBit(BitLengths {
            short_bit_mm: 0.0,
            long_bit_mm: d.ball_separation_mm.unwrap_or(0.0),
            drill_mm: 0.0,
        }),
    };
    let mut plan = SetupPlan::for_site(cfg, fiducials, vec![target_img.target], drill)?;
    if !(a.capture_timeout_s.is_finite() && a.capture_timeout_s > 0.0) {
        bail!(
            "--capture-timeout-s must be > 0, got {}",
            a.capture_timeout_s
        );
    }
    plan.capture.timeout_s = a.capture_timeout_s;
    let needs_pointer = given.registration.is_none()
        || (given.drill.is_none() && matches!(plan.drill, DrillCalibration::TwoBit(_)));
    if needs_pointer && plan.roles.pointer.is_none() {
        bail!("the guided set-up needs a tool with role \"pointer\" in the system file");
    }
    if let Some(r) = &given.registration {
        otodrill_session::gates::check_registration(r)
            .context("the registration does not pass its gate")?;
    }
    if let Some(d) = &given.drill {
        otodrill_session::gates::check_drill(d)
            .context("the calibration does not pass its gate")?;
    }
    if let Some(h) = &given.hand_eye {
        otodrill_session::gates::check_hand_eye(h)
            .context("the hand-eye calibration does not pass its gate")?;
    }
    Ok((plan, given))
}

/// The fusion's components: `paper` (sec. 5.3) or `improved`.
pub(super) fn fusion_components(filter: &str) -> anyhow::Result<Components> {
    match filter {
        "paper" => Ok(Components::PAPER),
        "improved" => Ok(Components::ALL),
        other => bail!("--filter {other:?}: expected paper or improved"),
    }
}
