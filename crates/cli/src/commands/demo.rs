//! `otodrill demo [--system FILE] [--seed N] [--out DIR] [--pipeline paper|improved]`: the
//! paper's experiments on the simulated systems through the workstation's own pipeline: the
//! lateral experiment (sec. 6.1-6.2) on Hannover and Vanderbilt and the absolute one (sec.
//! 6.3-6.4) on Vanderbilt (`--system` runs both on one system), with Table 1 and the absolute
//! errors printed beside the paper's and a report with figures, CT scans and the plan in DIR.

use std::fmt::Write as _;
use std::fs;
use std::path::{Path, PathBuf};

use anyhow::Context;
use otodrill_algorithms::stats::{
    DeviationStats, PAPER_TABLE_1, deviation_stats, ellipse_factor, paper_factor,
};
use otodrill_experiments::absolute::{AbsoluteResult, run_absolute};
use otodrill_experiments::figures::fig12;
use otodrill_experiments::fusion_figure::{FILE_STEM, write_fusion_figure};
use otodrill_experiments::lateral::{LateralResult, Pipeline, RunOptions, Wire, run_lateral};
use otodrill_formats::system::SystemConfig;
use otodrill_report::{DeviationPlot, Ellipse, save};
use otodrill_world::ct::CtParams;
use serde_json::{Value, json};

use super::stats::stats_json;

#[derive(clap::Args)]
pub struct Args {
    /// Run one system (a system file, or `hannover` / `vanderbilt`); default: both built-in ones.
    #[arg(long)]
    pub(super) system: Option<PathBuf>,
    /// Seed of the whole simulation; the same seed gives the same report.json.
    #[arg(long, default_value_t = 2010)]
    pub(super) seed: u64,
    /// Folder for report.json, report.md and the figures.
    #[arg(long, default_value = "out")]
    pub(super) out: PathBuf,
    /// The paper's filters, or ours with every improvement.
    #[arg(long, value_enum, default_value = "improved")]
    pub(super) pipeline: PipelineArg,
    /// Drill only the first N holes of the 24 (a quick look).
    #[arg(long)]
    pub(super) holes: Option<usize>,
    /// Also write the absolute experiment's CT scans (NIfTI, about 100 MB each).
    #[arg(long)]
    pub(super) write_ct: bool,
    /// Pace the simulated devices on the wall clock (a demonstration; results as without).
    #[arg(long)]
    pub(super) realtime: bool,
    /// Also run the other pipeline on the same seed (report-paper.json, report-improved.json)
    /// and each fusion improvement alone, with a comparison table.
    #[arg(long)]
    pub(super) compare: bool,
    /// Also run the error budget: the lateral experiment with each error source switched off.
    #[arg(long)]
    pub(super) budget: bool,
}

#[derive(Clone, Copy, clap::ValueEnum)]
pub(super) enum PipelineArg {
    Paper,
    Improved,
}

const CONFIDENCE: f64 = 0.999;

pub(super) fn systems(arg: &Option<PathBuf>) -> anyhow::Result<Vec<SystemConfig>> {
    match arg {
        Some(p) => Ok(vec![SystemConfig::load(&p.to_string_lossy())?]),
        None => Ok(vec![
            SystemConfig::load("hannover")?,
            SystemConfig::load("vanderbilt")?,
        ]),
    }
}

fn figure(title: &str, d: &[[f64; 2]], st: &DeviationStats, stem: &Path) -> anyhow::Result<()> {
    let angle = st.major_axis_deg.to_radians();
    let [a, b] = st.std_principal_mm;
    let (kp, k2) = (paper_factor(CONFIDENCE)?, ellipse_factor(CONFIDENCE)?);
    let plot = DeviationPlot::new(title, d.to_vec())
        .with_mean(st.mean_mm)
        .with_ellipse(Ellipse::new(
            st.mean_mm,
            [kp * a, kp * b],
            angle,
            format!("99.9% paper ({kp:.2} sigma)"),
        ))
        .with_ellipse(Ellipse::new(
            st.mean_mm,
            [k2 * a, k2 * b],
            angle,
            format!("99.9% 2-D ({k2:.2} sigma)"),
        ));
    save(&plot, stem).with_context(|| format!("writing {}", stem.display()))?;
    Ok(())
}

/// One system's lateral result, as Table 1's two rows and their figures, and its absolute
/// result where that experiment ran.
pub(super) struct SystemRows {
    pub(super) name: String,
    pub(super) result: LateralResult,
    pub(super) faces: Vec<(&'static str, DeviationStats)>,
    pub(super) absolute: Option<AbsoluteResult>,
}

/// The paper's absolute results (sec. 6.4): target error and axis error at the target, mm.
const PAPER_ABSOLUTE: [(f64, f64); 2] = [(0.62, 0.25), (0.56, 0.27)];

/// "hannover" as a title: "Hannover".
pub(super) fn title(name: &str) -> String {
    let mut c = name.chars();
    c.next()
        .map_or(String::new(), |f| f.to_uppercase().chain(c).collect())
}

/// Table 1's statistics of both faces; with `out`, their figures too.
pub(super) fn analyse(
    name: &str,
    result: LateralResult,
    out: Option<&Path>,
) -> anyhow::Result<SystemRows> {
    let mut faces = Vec::new();
    for (face, d) in [("top", &result.top), ("bottom", &result.bottom)] {
        let st = deviation_stats(d, CONFIDENCE).with_context(|| format!("{name}, {face} side"))?;
        if let Some(out) = out {
            figure(
                &format!("{}, {face} side (simulated)", title(name)),
                d,
                &st,
                &out.join(format!("lateral-{name}-{face}")),
            )?;
        }
        faces.push((face, st));
    }
    Ok(SystemRows {
        name: name.to_string(),
        result,
        faces,
        absolute: None,
    })
}

fn paper_row(system: &str, face: &str) -> Option<&'static otodrill_algorithms::stats::PaperRow> {
    let label = format!(
        "{}{}, {face} side",
        system[..1].to_uppercase(),
        &system[1..]
    );
    PAPER_TABLE_1.iter().find(|r| r.experiment == label)
}

fn table(rows: &[SystemRows]) -> String {
    let mut md = String::from(
        "| experiment | | mean x | mean y | sd x | sd y | sd major | sd minor | 99.9% radius | mean + radius |\n|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        for (face, st) in &r.faces {
            if let Some(p) = paper_row(&r.name, face) {
                let _ = writeln!(
                    md,
                    "| {} | paper | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} |",
                    p.experiment,
                    p.mean_mm[0],
                    p.mean_mm[1],
                    p.std_mm[0],
                    p.std_mm[1],
                    p.std_principal_mm[0],
                    p.std_principal_mm[1],
                    p.radius_mm,
                    p.mean_plus_radius_mm
                );
            }
            let _ = writeln!(
                md,
                "| {}, {face} side | otodrill (n = {}) | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} |",
                title(&r.name),
                st.n,
                st.mean_mm[0],
                st.mean_mm[1],
                st.std_mm[0],
                st.std_mm[1],
                st.std_principal_mm[0],
                st.std_principal_mm[1],
                st.radius_paper_mm,
                st.mean_plus_radius_paper_mm
            );
        }
    }
    md
}

pub(super) fn system_json(r: &SystemRows) -> Value {
    let face = |name: &str| {
        r.faces
            .iter()
            .find(|(f, _)| *f == name)
            .map(|(_, s)| stats_json(s))
    };
    let p = &r.result.preparation;
    let mut v = json!({
        "system": r.name,
        "lateral": {"top": face("top"), "bottom": face("bottom")},
        "preparation": {
            "registration_fre_mm": p.fre_mm,
            "predicted_tre_max_mm": p.predicted_tre_mm,
            "tool_calibration_residual_mm": p.tool_calibration_rms_mm,
            "hand_eye_residual_mm": p.hand_eye_residual_mm,
            "tcp_calibration_error_mm": p.tcp_error_mm,
        },
        "failed_holes": r.result.failed.iter().map(|(h, why)| json!({"hole": h, "stopped_by": why})).collect::<Vec<_>>(),
        "prediction": super::demo_studies::prediction_json(r),
    });
    if let Some(a) = &r.absolute {
        v["absolute"] = json!({
            "n": a.trajectories.len(),
            "target_error_mm": {"mean": a.target_error_mm.0, "sd": a.target_error_mm.1},
            "axis_error_mm": {"mean": a.axis_error_mm.0, "sd": a.axis_error_mm.1},
            "trajectories": a.trajectories.iter().map(|t| json!({"name": t.name, "target_error_mm": t.target_error_mm, "axis_error_mm": t.axis_error_mm})).collect::<Vec<_>>(),
            "failed": a.failed.iter().map(|(h, why)| json!({"trajectory": h, "stopped_by": why})).collect::<Vec<_>>(),
        });
    }
    v
}

fn markdown(rows: &[SystemRows], seed: u64, pipeline: &str) -> String {
    let mut md = format!(
        "# otodrill demo: the lateral accuracy experiment (Baron et al. 2010, sec. 6.1-6.2)\n\nSeed {seed}, pipeline `{pipeline}`, simulated systems. Deviations are the CMM's hole centres minus the planned line at each face, in the block's frame (mm). Paper values as printed in its Table 1.\n\n"
    );
    md.push_str(&table(rows));
    md.push_str("\nThe \"99.9% radius\" is the paper's convention (3.29 x the major-axis sd); report.json also gives the true 2-D ellipse (3.717 sd).\n\n");
    md.push_str("Why ours differ from the paper's: the simulated error sources come from data sheets (tracker accuracy as a smooth bias field plus jitter, robot build errors and repeatability, pointer seating), not from the paper's results, and the phantoms' hole-to-hole effects (plaster and filler, drill bending) are not modelled; so the spread is smaller and the mean is the tracker's bias at the block, carried through registration and calibration. `--budget` attributes the error to its sources.\n\n");
    for r in rows {
        if let Some(a) = &r.absolute {
            let _ = writeln!(
                md,
                "## Absolute accuracy (sec. 6.3-6.4), {}\n\n| | target error (mm) | axis error at the target (mm) |\n|---|---|---|",
                title(&r.name)
            );
            let _ = writeln!(
                md,
                "| paper (n = 6) | {:.2} ± {:.2} | {:.2} ± {:.2} |",
                PAPER_ABSOLUTE[0].0, PAPER_ABSOLUTE[0].1, PAPER_ABSOLUTE[1].0, PAPER_ABSOLUTE[1].1
            );
            let _ = writeln!(
                md,
                "| otodrill (n = {}) | {:.2} ± {:.2} | {:.2} ± {:.2} |\n",
                a.trajectories.len(),
                a.target_error_mm.0,
                a.target_error_mm.1,
                a.axis_error_mm.0,
                a.axis_error_mm.1
            );
            md.push_str("The plan is written beside this report as `plan.mrk.json` for 3D Slicer; `--write-ct` adds the pre- and post-drill scans (`ct-pre.nii.gz`, `ct-post.nii.gz`).\n\n");
            for t in a
                .plan
                .iter()
                .filter(|t| !a.failed.iter().any(|(n, _)| n == &t.label))
            {
                let _ = writeln!(
                    md,
                    "![Fig. 12 {0}: planned (green) and drilled (red) in the post-drill CT](fig12-{0}.png)\n",
                    t.label
                );
            }
        }
    }
    for r in rows {
        let p = &r.result.preparation;
        let _ = writeln!(
            md,
            "**{}**: registration FRE {:.3} mm, predicted TRE (worst target) {:.3} mm, drill tip calibrated {:.3} mm from the truth, hand-eye residual {:.3} mm; {} holes not finished.\n",
            r.name,
            p.fre_mm,
            p.predicted_tre_mm,
            p.tcp_error_mm,
            p.hand_eye_residual_mm,
            r.result.failed.len()
        );
        for (face, _) in &r.faces {
            let _ = writeln!(md, "![{} {face}](lateral-{}-{face}.png)\n", r.name, r.name);
        }
    }
    md
}

/// The absolute experiment; with `out`, its plan, Fig. 12 per trajectory (and with `write_ct`
/// its scans) for 3D Slicer.
fn absolute(
    cfg: &SystemConfig,
    seed: u64,
    opts: &RunOptions,
    out: Option<&Path>,
    write_ct: bool,
) -> anyhow::Result<AbsoluteResult> {
    let spinner = indicatif::ProgressBar::new_spinner()
        .with_message(format!("{}: CT, six channels, CT", cfg.name));
    spinner.enable_steady_tick(std::time::Duration::from_millis(200));
    let a = run_absolute(cfg, seed, opts, &CtParams::default())
        .with_context(|| format!("the absolute experiment on {}", cfg.name))?;
    spinner.finish_and_clear();
    let Some(out) = out else { return Ok(a) };
    if write_ct {
        otodrill_imaging::io::write_volume(&out.join("ct-pre.nii.gz"), &a.pre)?;
        otodrill_imaging::io::write_volume(&out.join("ct-post.nii.gz"), &a.post)?;
    }
    otodrill_formats::markups::write_plan(&out.join("plan.mrk.json"), &a.plan)?;
    for (k, t) in a.plan.iter().enumerate() {
        if a.failed.iter().any(|(n, _)| n == &t.label) {
            continue;
        }
        fig12(&a, k, &out.join(format!("fig12-{}", t.label)))
            .with_context(|| format!("Fig. 12 of {}", t.label))?;
    }
    Ok(a)
}

/// The lateral experiment of one system, with a progress bar.
pub(super) fn lateral(
    cfg: &SystemConfig,
    seed: u64,
    opts: &RunOptions,
    holes: Option<usize>,
    what: &str,
) -> anyhow::Result<LateralResult> {
    let bar = indicatif::ProgressBar::new(holes.unwrap_or(24) as u64)
        .with_message(format!("{}: {what}", cfg.name));
    bar.set_style(
        indicatif::ProgressStyle::with_template("{msg} [{bar:30}] {pos}/{len} holes")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let result = run_lateral(cfg, seed, opts, holes, |done, _| {
        bar.set_position(done as u64)
    })
    .with_context(|| format!("the lateral experiment on {}", cfg.name))?;
    bar.finish_and_clear();
    Ok(result)
}

/// The paper's experiments on `systems` with `opts`: the lateral one on each, the absolute one
/// on Vanderbilt (or on the only system). With `out`, the figures and the plan are written.
pub(super) fn run_systems(
    systems: &[SystemConfig],
    args: &Args,
    opts: &RunOptions,
    out: Option<&Path>,
) -> anyhow::Result<Vec<SystemRows>> {
    let mut rows = Vec::new();
    for cfg in systems {
        let result = lateral(cfg, args.seed, opts, args.holes, "drilling")?;
        let mut row = analyse(&cfg.name, result, out)?;
        // The paper ran the absolute experiment on Vanderbilt; one system alone runs both.
        if systems.len() == 1 || cfg.name == "vanderbilt" {
            row.absolute = Some(absolute(cfg, args.seed, opts, out, args.write_ct)?);
        }
        rows.push(row);
    }
    Ok(rows)
}

/// `report.json`'s object (its keys are listed in README.md).
pub(super) fn report_json(rows: &[SystemRows], seed: u64, pipeline: &str) -> Value {
    let systems: serde_json::Map<String, Value> = rows
        .iter()
        .map(|r| (r.name.clone(), system_json(r)))
        .collect();
    let first = rows.first().map(system_json).unwrap_or(Value::Null);
    let mut report = json!({"seed": seed, "pipeline": pipeline, "systems": systems, "system": first["system"], "lateral": first["lateral"]});
    if !first["absolute"].is_null() {
        report["absolute"] = first["absolute"].clone();
    }
    report
}

pub(super) fn write_json(path: &Path, v: &Value) -> anyhow::Result<()> {
    fs::write(path, serde_json::to_string_pretty(v)? + "\n")
        .with_context(|| format!("writing {}", path.display()))
}

pub(super) fn label(p: Pipeline) -> &'static str {
    match p {
        Pipeline::PAPER => "paper",
        Pipeline::IMPROVED => "improved",
        _ => "components",
    }
}

/// Fig. 7 of each system, in a folder of its own; the markdown that shows them.
fn fusion_figures(systems: &[SystemConfig], seed: u64, out: &Path) -> anyhow::Result<String> {
    let mut md = String::from("## Fusion during motion (Fig. 7)\n\n");
    for cfg in systems {
        let dir = out.join(format!("fig7-{}", cfg.name));
        fs::create_dir_all(&dir)?;
        let w = write_fusion_figure(cfg, seed, &dir)
            .with_context(|| format!("Fig. 7 of {}", cfg.name))?;
        let _ = writeln!(
            md,
            "| {} | lag (ms) | noise (mm RMS) |\n|---|---|---|",
            title(&cfg.name)
        );
        for sig in &w.figure.signals {
            let _ = writeln!(
                md,
                "| {} | {:.0} | {:.3} |",
                sig.kind.label(),
                sig.score.lag_ms,
                sig.score.noise_rms_mm
            );
        }
        let _ = writeln!(
            md,
            "\n![Fig. 7 {}](fig7-{}/{}.png)\n",
            cfg.name, cfg.name, FILE_STEM
        );
    }
    Ok(md)
}

pub fn run(args: Args) -> anyhow::Result<()> {
    fs::create_dir_all(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    let pipeline = match args.pipeline {
        PipelineArg::Paper => Pipeline::PAPER,
        PipelineArg::Improved => Pipeline::IMPROVED,
    };
    let opts = RunOptions {
        wire: if args.realtime {
            Wire::LoopbackRealtime
        } else {
            Wire::Loopback
        },
        ..RunOptions::new(pipeline)
    };
    let systems = systems(&args.system)?;
    let rows = run_systems(&systems, &args, &opts, Some(&args.out))?;
    let report = report_json(&rows, args.seed, label(pipeline));
    write_json(&args.out.join("report.json"), &report)?;
    let mut md = markdown(&rows, args.seed, label(pipeline));
    md.push_str(&super::demo_studies::prediction_markdown(&rows));
    md.push_str(&fusion_figures(&systems, args.seed, &args.out)?);
    if args.compare {
        md.push_str(&super::demo_studies::compare(
            &systems, &args, &opts, &rows,
        )?);
    }
    if args.budget {
        md.push_str(&super::demo_studies::budget(&systems, &args, &opts, &rows)?);
    }
    fs::write(args.out.join("report.md"), &md)?;
    print!("{}", table(&rows));
    eprintln!("wrote {}", args.out.join("report.md").display());
    Ok(())
}
