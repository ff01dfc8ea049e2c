//! `otodrill figure fusion [--system FILE] [--out DIR] [--seed N]`: the paper's figures on the
//! simulated systems, each written as PNG, SVG and the CSV behind it.

use std::path::PathBuf;

use anyhow::Context;
use otodrill_experiments::fusion_figure::{FusionFigure, WrittenFusionFigure, write_fusion_figure};
use otodrill_formats::system::SystemConfig;
use serde_json::{Map, Value, json};

use crate::output;

#[derive(clap::Subcommand)]
pub enum Command {
    /// Fig. 7: one TCP coordinate during back-and-forth motion, raw optical, 3 Hz low-pass,
    /// the paper's Kalman, the improved filter and the truth, with each one's lag and noise.
    Fusion(FusionArgs),
}

#[derive(clap::Args)]
pub struct FusionArgs {
    /// A system file, or `hannover` / `vanderbilt`.
    #[arg(long, default_value = "hannover")]
    system: String,
    /// The folder for fig7_fusion.{csv,png,svg} (created when missing).
    #[arg(long, default_value = "out")]
    out: PathBuf,
    /// Seed of the simulated world.
    #[arg(long, default_value_t = 2010)]
    seed: u64,
}

pub fn run(c: Command) -> anyhow::Result<()> {
    match c {
        Command::Fusion(a) => fusion(a),
    }
}

fn fusion(a: FusionArgs) -> anyhow::Result<()> {
    let cfg = SystemConfig::load(&a.system)?;
    let written = write_fusion_figure(&cfg, a.seed, &a.out)
        .with_context(|| format!("Fig. 7 on {} into {}", cfg.name, a.out.display()))?;
    output::print(&fusion_json(&written))
}

/// What `otodrill figure fusion` prints: the files, and per signal its lag (ms, the shift of the
/// truth that best explains it), noise (mm RMS against the truth shifted by that lag), offset
/// and plain RMS error (mm).
pub fn fusion_json(w: &WrittenFusionFigure) -> Value {
    let f = &w.figure;
    json!({
        "system": f.system,
        "seed": f.seed,
        "coordinate": "x of the TCP in rob",
        "samples": f.t_s.len(),
        "scored_s": f.scored_s,
        "reversals_s": f.reversals_s,
        "csv": w.csv,
        "png": w.png,
        "svg": w.svg,
        "signals": signals_json(f),
    })
}

fn signals_json(f: &FusionFigure) -> Value {
    let mut m = Map::new();
    for s in &f.signals {
        let c = s.score;
        m.insert(
            s.kind.key().into(),
            json!({
                "label": s.kind.label(),
                "lag_ms": c.lag_ms,
                "noise_rms_mm": c.noise_rms_mm,
                "offset_mm": c.offset_mm,
                "error_rms_mm": c.error_rms_mm,
            }),
        );
    }
    Value::Object(m)
}
