//! `otodrill demo [--system FILE] [--seed N] [--out DIR] [--pipeline paper|improved]`: the
//! paper's experiments on the simulated systems through the workstation's own pipeline: the
//! lateral experiment (sec. 6.1-6.2) on Hannover and Vanderbilt and the absolute one (sec.
//! 6.3-6.4) on Vanderbilt (`--system` runs both on one system), with Table 1 and the absolute
//! errors printed beside the paper's and a report with figures, CT scans and the plan in DIR.

use std::fs;
use std::path::PathBuf;

use anyhow::Context;
use otodrill_experiments::lateral::{Pipeline, RunOptions, Wire};
use otodrill_formats::system::SystemConfig;

use super::demo_rank::within_study;
use super::demo_report::{markdown, prediction_markdown, report_json, table, write_json};
use super::demo_runs::{Runs, fusion_figures, label, run_systems};
use super::demo_studies::{budget, compare};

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
    /// Leave out the planning experiment (beyond the paper): the paper's experiments only.
    #[arg(long)]
    pub(super) no_planning: bool,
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

pub(super) fn systems(arg: &Option<PathBuf>) -> anyhow::Result<Vec<SystemConfig>> {
    match arg {
        Some(p) => Ok(vec![SystemConfig::load(&p.to_string_lossy())?]),
        None => Ok(vec![
            SystemConfig::load("hannover")?,
            SystemConfig::load("vanderbilt")?,
        ]),
    }
}

pub fn run(args: Args) -> anyhow::Result<()> {
    if let Some(h) = args.holes {
        anyhow::ensure!(
            (2..=24).contains(&h),
            "--holes takes 2 to 24 (Table 1's spread needs two holes or more), got {h}"
        );
    }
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
    let runs = Runs {
        seed: args.seed,
        holes: args.holes,
        write_ct: args.write_ct,
        planning: !args.no_planning,
        out: args.out.clone(),
    };
    let rows = run_systems(&systems, &runs, &opts, Some(&args.out))?;
    let mut report = report_json(&rows, args.seed, label(pipeline));
    let within = within_study(&rows, label(pipeline));
    if let Some(w) = &within {
        report["within_study"] = w.clone();
    }
    write_json(&args.out.join("report.json"), &report)?;
    let mut md = markdown(&rows, args.seed, label(pipeline));
    if let Some(w) = &within {
        md.push_str(&super::demo_rank::markdown(w));
    }
    md.push_str(&prediction_markdown(&rows));
    md.push_str(&fusion_figures(&systems, args.seed, &args.out)?);
    if args.compare {
        md.push_str(&compare(&systems, &runs, &opts, &rows)?);
    }
    if args.budget {
        md.push_str(&budget(&systems, &runs, &opts, &rows)?);
    }
    fs::write(args.out.join("report.md"), &md)?;
    print!("{}", table(&rows));
    eprintln!("wrote {}", args.out.join("report.md").display());
    Ok(())
}
