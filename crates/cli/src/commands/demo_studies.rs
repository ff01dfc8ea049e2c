//! The demo's opt-in studies: `--compare` runs the paper's pipeline and
//! ours on the same seed and each fusion improvement alone; `--budget` reruns the lateral
//! experiment with each error source switched off. Both write JSON beside the report and
//! return the markdown that report.md shows.

use std::fmt::Write as _;

use anyhow::Context;
use otodrill_algorithms::kalman::Components;
use otodrill_algorithms::stats::{DeviationStats, deviation_stats};
use otodrill_experiments::budget::{Source, without};
use otodrill_experiments::lateral::{Pipeline, RunOptions};
use otodrill_formats::system::SystemConfig;
use serde_json::{Value, json};

use super::demo_report::{report_json, write_json};
use super::demo_runs::{Runs, SystemRows, label, lateral, run_systems, title};

/// What one face's deviations come to: |mean|, the major sd, and the paper's mean + radius.
fn face_json(st: &DeviationStats) -> Value {
    json!({
        "mean_mm": st.mean_mm[0].hypot(st.mean_mm[1]),
        "sd_major_mm": st.std_principal_mm[0],
        "mean_plus_radius_mm": st.mean_plus_radius_paper_mm,
    })
}

fn faces(rows: &SystemRows) -> [(&'static str, &DeviationStats); 2] {
    let find = |f: &str| {
        rows.faces
            .iter()
            .find(|(n, _)| *n == f)
            .map(|(_, s)| s)
            .unwrap_or_else(|| panic!("analyse() gives both faces"))
    };
    [("top", find("top")), ("bottom", find("bottom"))]
}

/// The lateral experiment's statistics of both faces for `opts` on `cfg`.
fn lateral_stats(
    cfg: &SystemConfig,
    runs: &Runs,
    opts: &RunOptions,
    what: &str,
) -> anyhow::Result<[DeviationStats; 2]> {
    let r = lateral(cfg, runs.seed, opts, runs.holes, what)?;
    let stats = |d: &[[f64; 2]], face: &str| {
        deviation_stats(d, 0.999).with_context(|| format!("{}, {face} side ({what})", cfg.name))
    };
    Ok([stats(&r.top, "top")?, stats(&r.bottom, "bottom")?])
}

/// Below this difference between the two pipelines (mm), shares are not given.
const MEANINGFUL_MM: f64 = 0.01;

/// Our pipeline's improvements, each alone on top of the paper's pipeline.
const COMPONENTS: [(&str, Pipeline); 5] = [
    (
        "fusion: timestamped-lag",
        Pipeline {
            fusion: Components {
                timestamped_lag: true,
                ..Components::PAPER
            },
            ..Pipeline::PAPER
        },
    ),
    (
        "fusion: encoder-propagation",
        Pipeline {
            fusion: Components {
                encoder_propagation: true,
                ..Components::PAPER
            },
            ..Pipeline::PAPER
        },
    ),
    (
        "fusion: quaternion-orientation",
        Pipeline {
            fusion: Components {
                quaternion_orientation: true,
                ..Components::PAPER
            },
            ..Pipeline::PAPER
        },
    ),
    (
        "calibration: refined hand-eye",
        Pipeline {
            refined_hand_eye: true,
            ..Pipeline::PAPER
        },
    ),
    (
        "control: feed-forward (candidate)",
        Pipeline {
            feed_forward: true,
            ..Pipeline::PAPER
        },
    ),
];

/// `--compare`: both pipelines in full (report-paper.json, report-improved.json), each fusion
/// component alone (lateral only), comparison.json and its table.
pub(super) fn compare(
    systems: &[SystemConfig],
    runs: &Runs,
    opts: &RunOptions,
    rows: &[SystemRows],
) -> anyhow::Result<String> {
    let other_pipeline = if opts.pipeline == Pipeline::PAPER {
        Pipeline::IMPROVED
    } else {
        Pipeline::PAPER
    };
    let other_opts = RunOptions {
        pipeline: other_pipeline,
        ..*opts
    };
    let other = run_systems(systems, runs, &other_opts, None)?;
    let (paper, improved) = if opts.pipeline == Pipeline::PAPER {
        (rows, other.as_slice())
    } else {
        (other.as_slice(), rows)
    };
    for (p, r) in [(Pipeline::PAPER, paper), (Pipeline::IMPROVED, improved)] {
        let path = runs.out.join(format!("report-{}.json", label(p)));
        write_json(&path, &report_json(r, runs.seed, label(p)))?;
    }
    let mut md = String::from(
        "## The paper's pipeline against ours (`--compare`)\n\nSame seed, same simulated systems; mean + radius is the paper's (mean + 3.29 sd major), mm. Each of our components alone on the paper's pipeline: its mean + radius, its change against the paper's, and (where the two pipelines differ by 0.01 mm or more) its share of the paper-to-ours change.\n\n| system, face | paper | improved | ratio | fusion: timestamped-lag | fusion: encoder-propagation | fusion: quaternion-orientation | calibration: refined hand-eye | control: feed-forward (candidate, not in ours) |\n|---|---|---|---|---|---|---|---|---|\n",
    );
    let mut out = serde_json::Map::new();
    for ((cfg, p), i) in systems.iter().zip(paper).zip(improved) {
        let mut alone = Vec::new();
        for (name, pipeline) in COMPONENTS {
            let o = RunOptions { pipeline, ..*opts };
            alone.push((name, lateral_stats(cfg, runs, &o, name)?));
        }
        let mut sys = serde_json::Map::new();
        for (k, ((face, ps), (_, is))) in faces(p).into_iter().zip(faces(i)).enumerate() {
            let (a, b) = (ps.mean_plus_radius_paper_mm, is.mean_plus_radius_paper_mm);
            // A share of a difference within the runs' noise means nothing: none then.
            let share = |m: f64| Some((a - m) / (a - b)).filter(|_| (a - b).abs() >= MEANINGFUL_MM);
            let _ = write!(
                md,
                "| {}, {face} | {a:.3} | {b:.3} | {:.2} |",
                title(&cfg.name),
                b / a
            );
            let mut comps = serde_json::Map::new();
            for (name, st) in &alone {
                let m = st[k].mean_plus_radius_paper_mm;
                let _ = match share(m) {
                    Some(f) => write!(md, " {m:.3} ({:+.3}, {:.0} %) |", m - a, 100.0 * f),
                    None => write!(md, " {m:.3} ({:+.3}) |", m - a),
                };
                comps.insert(
                    (*name).into(),
                    json!({"alone": face_json(&st[k]), "share": share(m)}),
                );
            }
            md.push('\n');
            sys.insert(
                face.into(),
                json!({"paper": face_json(ps), "improved": face_json(is), "ratio": b / a, "components": comps}),
            );
        }
        out.insert(cfg.name.clone(), Value::Object(sys));
    }
    write_json(
        &runs.out.join("comparison.json"),
        &json!({"seed": runs.seed, "systems": out}),
    )?;
    md.push_str("\nShares need not add up to 100 %: the components interact, and any difference of a few hundredths of a millimetre is within what another seed changes.\n\n");
    Ok(md)
}

/// `--budget`: the lateral experiment with each error source off in turn, then all off (what
/// is left is the control loop's own error); budget.json and its table.
pub(super) fn budget(
    systems: &[SystemConfig],
    runs: &Runs,
    opts: &RunOptions,
    rows: &[SystemRows],
) -> anyhow::Result<String> {
    let mut md = format!(
        "## Error budget (`--budget`, pipeline `{}`)\n\nThe lateral experiment rerun with one error source switched off in the simulation (each of the tracker's three parts alone, the others as they were: its white jitter, its slow drift, its bias over the volume; the robot without kinematic errors or play; the true drill tip and robot base instead of calibrating them; the phantom's true pose instead of registering it; the calliper and the CMM without error), then with all off. Mean + radius (paper's), mm; the change is against all sources on.\n\n| system | sources off | top | bottom | bottom change |\n|---|---|---|---|---|\n",
        label(opts.pipeline)
    );
    let mut out = serde_json::Map::new();
    for (cfg, base) in systems.iter().zip(rows) {
        let [(_, top0), (_, bottom0)] = faces(base);
        let _ = writeln!(
            md,
            "| {} | none | {:.3} | {:.3} | |",
            title(&cfg.name),
            top0.mean_plus_radius_paper_mm,
            bottom0.mean_plus_radius_paper_mm
        );
        let mut sys = serde_json::Map::new();
        sys.insert(
            "none".into(),
            json!({"top": face_json(top0), "bottom": face_json(bottom0)}),
        );
        let cases: Vec<(&str, Vec<Source>)> = Source::ALL
            .iter()
            .map(|s| (s.key(), vec![*s]))
            .chain([("all", Source::ALL.to_vec())])
            .collect();
        for (key, sources) in cases {
            let (c, o) = without(cfg, opts, &sources);
            let st = lateral_stats(&c, runs, &o, &format!("without {key}"))?;
            let name = match sources.as_slice() {
                [s] => s.name(),
                _ => "all (control alone)",
            };
            let (t, b) = (
                st[0].mean_plus_radius_paper_mm,
                st[1].mean_plus_radius_paper_mm,
            );
            let _ = writeln!(
                md,
                "| {} | {name} | {t:.3} | {b:.3} | {:+.3} |",
                title(&cfg.name),
                b - bottom0.mean_plus_radius_paper_mm
            );
            sys.insert(
                key.into(),
                json!({"top": face_json(&st[0]), "bottom": face_json(&st[1])}),
            );
        }
        out.insert(cfg.name.clone(), Value::Object(sys));
    }
    write_json(
        &runs.out.join("budget.json"),
        &json!({"seed": runs.seed, "pipeline": label(opts.pipeline), "systems": out}),
    )?;
    md.push('\n');
    Ok(md)
}
