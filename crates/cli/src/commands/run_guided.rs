//! `otodrill run`'s guided set-up (docs/run.md): without `--registration`, or without a
//! `tool_T_tcp` among the `--calibration` files, `run` prompts for the pointer's steps once the
//! robot answers and takes them from the tracker stream while the robot holds
//! (`otodrill_runtime::capture`): the pointer's pivot, the fiducials touched in order, the
//! registration, and the drill's calibration by two bits or the detent.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use nalgebra::Point3;
use otodrill_algorithms::calibration::BitLengths;
use otodrill_devices::MarkerId;
use otodrill_formats::markups::{Fiducial, fiducials_of, parse_markups};
use otodrill_formats::points::parse_points;
use otodrill_formats::system::{SystemConfig, ToolRole};
use otodrill_runtime::capture::{
    self, Bodies, CaptureConfig, Hold, PointerTip, TouchedRegistration,
};
use serde_json::{Value, json};

use super::run::{Drill, Registration};

#[derive(clap::Args)]
pub struct GuidedArgs {
    /// The fiducials in image coordinates, for a registration made here (no --registration):
    /// a 3D Slicer markups file (its labels name the prompts) or a JSON array of [x, y, z]
    /// (LPS mm), in the order they are to be touched.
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

/// How the drill is calibrated here.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Method {
    TwoBit(BitLengths),
    Detent,
}

/// What the guided set-up will do, checked before any device is touched.
pub(super) struct GuidedPlan {
    bodies: Bodies,
    /// The fiducials to touch, if the registration is made here.
    fiducials: Option<Vec<Fiducial>>,
    /// The drill's calibration, if it is made here.
    method: Option<Method>,
    cfg: CaptureConfig,
}

impl GuidedPlan {
    /// Whether anything is to be done here.
    pub(super) fn needed(&self) -> bool {
        self.fiducials.is_some() || self.method.is_some()
    }

    /// Whether a step needs the pointer (so its pivot comes first).
    fn needs_pointer(&self) -> bool {
        self.fiducials.is_some() || matches!(self.method, Some(Method::TwoBit(_)))
    }
}

fn marker(cfg: &SystemConfig, role: ToolRole) -> Option<MarkerId> {
    cfg.tool(role).map(|t| MarkerId(t.name.clone()))
}

/// The fiducials of `path`, named by their labels (a markups file) or F1, F2, ...
fn read_image_fiducials(path: &Path) -> anyhow::Result<Vec<Fiducial>> {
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

fn method(a: &GuidedArgs, cfg: &SystemConfig) -> anyhow::Result<Method> {
    let has_detent = cfg.tool(ToolRole::Detent).is_some();
    match a.drill_calibration.as_deref() {
        Some("detent") if !has_detent => {
            bail!("--drill-calibration detent: the system file has no tool with role \"detent\"")
        }
        Some("detent") => Ok(Method::Detent),
        None if has_detent => Ok(Method::Detent),
        Some("two-bit") | None => Ok(Method::TwoBit(bit_lengths(a.bit_lengths_mm.as_deref())?)),
        Some(other) => bail!("--drill-calibration {other:?}: two-bit or detent"),
    }
}

/// Checks what the guided set-up needs: the fiducials for a registration, the pointer, the
/// bit lengths or the detent for the drill. `markers`: the drill's, the robot base's and the
/// patient's (`run`'s role markers).
pub(super) fn plan(
    a: &GuidedArgs,
    cfg: &SystemConfig,
    markers: &[MarkerId; 3],
    (registration_given, drill_given): (bool, bool),
) -> anyhow::Result<GuidedPlan> {
    let fiducials = match (registration_given, &a.fiducials) {
        (true, _) => None,
        (false, Some(p)) => Some(read_image_fiducials(p)?),
        (false, None) => bail!(
            "no --registration: pass the output of `otodrill register`, or --fiducials \
             IMAGE_POINTS to register here by touching them with the pointer"
        ),
    };
    let method = if drill_given {
        None
    } else {
        Some(method(a, cfg)?)
    };
    let timeout_s = a.capture_timeout_s;
    if !(timeout_s.is_finite() && timeout_s > 0.0) {
        bail!("--capture-timeout-s must be > 0, got {timeout_s}");
    }
    let pointer = marker(cfg, ToolRole::Pointer);
    let g = GuidedPlan {
        bodies: Bodies {
            pointer: pointer.clone().unwrap_or_else(|| MarkerId(String::new())),
            patient: markers[2].clone(),
            tool: markers[0].clone(),
            detent: marker(cfg, ToolRole::Detent),
        },
        fiducials,
        method,
        cfg: CaptureConfig {
            timeout_s,
            ..CaptureConfig::default()
        },
    };
    if g.needs_pointer() && pointer.is_none() {
        bail!("the guided set-up needs a tool with role \"pointer\" in the system file");
    }
    Ok(g)
}

fn say(line: &str) {
    eprintln!("run: {line}");
}

fn pointer_json(t: &PointerTip) -> Value {
    json!({
        "tip_mm": [t.tip_mm.x, t.tip_mm.y, t.tip_mm.z],
        "rms_mm": t.rms_mm,
        "condition": t.condition,
        "poses": t.poses,
        "tilt_deg": t.tilt_deg,
    })
}

/// The registration made here, in the shape `otodrill register` prints (so the summary's
/// `registration` can be passed as `--registration` next time).
fn registration(r: &TouchedRegistration, fids: &[Fiducial], tip: &PointerTip) -> Registration {
    let reg = &r.registration;
    let summary = json!({
        "matrix": reg.fixed_t_moving.to_rows(),
        "fre_rms_mm": reg.fre_rms_mm,
        "residuals_mm": reg.residuals_mm,
        "fle_estimate_mm": r.fle_mm,
        "fle_used_mm": r.fle_mm,
        "predicted_tre_rms_mm": r.predicted_tre_mm,
        "n": fids.len(),
        "made_here": true,
        "fiducials": fids.iter().map(|f| f.label.clone()).collect::<Vec<_>>(),
        "pointer": pointer_json(tip),
    });
    Registration {
        pat_t_img: reg.fixed_t_moving.inverse(),
        fre_mm: reg.fre_rms_mm,
        predicted_tre_mm: r.predicted_tre_mm.iter().copied().fold(0.0, f64::max),
        summary,
    }
}

/// The drill's calibration made here by `m`, in the shape `otodrill calibrate` prints.
fn drill(
    h: &mut dyn Hold,
    g: &GuidedPlan,
    m: Method,
    pointer: Option<(&PointerTip, Point3<f64>)>,
) -> anyhow::Result<Drill> {
    let (b, cfg, out) = (&g.bodies, &g.cfg, &mut say);
    Ok(match (m, pointer) {
        (Method::TwoBit(lengths), Some((tip, leave))) => {
            let r = capture::two_bit(h, b, (tip, leave), &lengths, cfg, out)?;
            Drill {
                tool_t_tcp: r.tool_t_tcp,
                rms_mm: r.length_check_mm.abs(),
                summary: json!({
                    "tool_T_tcp": r.tool_t_tcp.to_rows(),
                    "length_check_mm": r.length_check_mm,
                    "ball_separation_mm": r.ball_separation_mm,
                    "method": "two-bit",
                    "made_here": true,
                    "pointer": pointer_json(tip),
                }),
            }
        }
        (Method::TwoBit(_), None) => bail!("the two-bit calibration needs the pointer's tip"),
        (Method::Detent, _) => {
            let r = capture::detent(h, b, cfg, out)?;
            Drill {
                tool_t_tcp: r.tool_t_tcp,
                rms_mm: r.tip_rms_mm,
                summary: json!({
                    "tool_T_tcp": r.tool_t_tcp.to_rows(),
                    "tip_rms_mm": r.tip_rms_mm,
                    "shaft_rms_mm": r.shaft_rms_mm,
                    "detent_mismatch_mm": r.detent_mismatch_mm,
                    "method": "detent",
                    "made_here": true,
                }),
            }
        }
    })
}

/// Runs the guided steps `g` plans: the pointer's pivot if a step needs the pointer, the
/// fiducials and the registration (TRE predicted at `target_img`), the drill's calibration.
pub(super) fn run(
    h: &mut dyn Hold,
    g: &GuidedPlan,
    target_img: &Point3<f64>,
) -> anyhow::Result<(Option<Registration>, Option<Drill>)> {
    let tip = match g.needs_pointer() {
        true => Some(capture::pivot_pointer(h, &g.bodies, &g.cfg, &mut say)?),
        false => None,
    };
    // Where the pointer was captured last: a step must see it leave first.
    let mut last = tip.as_ref().map(|t| t.divot_cam);
    let reg = match (&g.fiducials, &tip) {
        (Some(fids), Some(tip)) => {
            let touched = capture::touch_fiducials(h, &g.bodies, tip, fids, &g.cfg, &mut say)?;
            last = touched.last().map(|r| r.at_cam).or(last);
            let r = capture::register_touched(fids, &touched, &[*target_img])?;
            say(&format!(
                "registered: FRE {:.2} mm, predicted TRE at the target {:.2} mm",
                r.registration.fre_rms_mm, r.predicted_tre_mm[0]
            ));
            Some(registration(&r, fids, tip))
        }
        _ => None,
    };
    let drill = match g.method {
        Some(m) => Some(drill(h, g, m, tip.as_ref().zip(last))?),
        None => None,
    };
    Ok((reg, drill))
}
