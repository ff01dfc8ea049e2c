//! The demo's experiments run with progress bars, and their figures: Table 1's statistics
//! and deviation plots per system, the absolute experiment's plan, scans and Fig. 12, and
//! Fig. 7 of the fusion.

use std::fmt::Write as _;
use std::fs;
use std::path::{Path, PathBuf};

use anyhow::Context;
use otodrill_algorithms::stats::{DeviationStats, deviation_stats, ellipse_factor, paper_factor};
use otodrill_experiments::absolute::{AbsoluteResult, run_absolute};
use otodrill_experiments::figures::fig12;
use otodrill_experiments::fusion_figure::{FILE_STEM, write_fusion_figure};
use otodrill_experiments::lateral::{LateralResult, Pipeline, RunOptions, run_lateral};
use otodrill_experiments::planning::{PlanningResult, run_planning};
use otodrill_formats::system::SystemConfig;
use otodrill_report::{DeviationPlot, Ellipse, save};
use otodrill_world::ct::CtParams;

/// The confidence of Table 1's radius and the plots' ellipses.
pub(super) const CONFIDENCE: f64 = 0.999;

/// What the experiments run with: the seed, the holes drilled, whether the CT scans are
/// written, and the report's folder.
pub(super) struct Runs {
    pub(super) seed: u64,
    pub(super) holes: Option<usize>,
    pub(super) write_ct: bool,
    /// Run the planning experiment beside the absolute one.
    pub(super) planning: bool,
    pub(super) out: PathBuf,
}

/// One system's lateral result, as Table 1's two rows and their figures, and its absolute
/// result where that experiment ran.
pub(super) struct SystemRows {
    pub(super) name: String,
    pub(super) result: LateralResult,
    pub(super) faces: Vec<(&'static str, DeviationStats)>,
    pub(super) absolute: Option<AbsoluteResult>,
    pub(super) planning: Option<PlanningResult>,
}

pub(super) use otodrill_experiments::study::summary::title;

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
        planning: None,
    })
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

/// The planning experiment; its plan, record and figure in `out/planning`.
fn planning(
    cfg: &SystemConfig,
    seed: u64,
    opts: &RunOptions,
    out: &Path,
) -> anyhow::Result<PlanningResult> {
    let spinner = indicatif::ProgressBar::new_spinner().with_message(format!(
        "{}: planning in the temporal-bone phantom, drilling, CT",
        cfg.name
    ));
    spinner.enable_steady_tick(std::time::Duration::from_millis(200));
    let r = run_planning(cfg, seed, opts, &CtParams::default())
        .with_context(|| format!("the planning experiment on {}", cfg.name))?;
    spinner.finish_and_clear();
    let dir = out.join("planning");
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    r.plan
        .write(&dir.join("plan.mrk.json"), &r.pre, &r.labels)?;
    Ok(r)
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
    runs: &Runs,
    opts: &RunOptions,
    out: Option<&Path>,
) -> anyhow::Result<Vec<SystemRows>> {
    let mut rows = Vec::new();
    for cfg in systems {
        let result = lateral(cfg, runs.seed, opts, runs.holes, "drilling")?;
        let mut row = analyse(&cfg.name, result, out)?;
        // The paper ran the absolute experiment on Vanderbilt; one system alone runs both.
        if systems.len() == 1 || cfg.name == "vanderbilt" {
            row.absolute = Some(absolute(cfg, runs.seed, opts, out, runs.write_ct)?);
            // Beyond the paper: a plan in the temporal-bone phantom, drilled (the main run).
            if let Some(out) = out.filter(|_| runs.planning) {
                row.planning = Some(planning(cfg, runs.seed, opts, out)?);
            }
        }
        rows.push(row);
    }
    Ok(rows)
}

pub(super) fn label(p: Pipeline) -> &'static str {
    match p {
        Pipeline::PAPER => "paper",
        Pipeline::IMPROVED => "improved",
        _ => "components",
    }
}

/// Fig. 7 of each system, in a folder of its own; the markdown that shows them.
pub(super) fn fusion_figures(
    systems: &[SystemConfig],
    seed: u64,
    out: &Path,
) -> anyhow::Result<String> {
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
