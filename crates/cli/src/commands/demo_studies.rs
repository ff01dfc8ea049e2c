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
use otodrill_session::prediction::TargetPrediction;
use serde_json::{Value, json};

use super::demo::{Args, SystemRows, label, lateral, report_json, run_systems, title, write_json};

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
    args: &Args,
    opts: &RunOptions,
    what: &str,
) -> anyhow::Result<[DeviationStats; 2]> {
    let r = lateral(cfg, args.seed, opts, args.holes, what)?;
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
    args: &Args,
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
    let other = run_systems(systems, args, &other_opts, None)?;
    let (paper, improved) = if opts.pipeline == Pipeline::PAPER {
        (rows, other.as_slice())
    } else {
        (other.as_slice(), rows)
    };
    for (p, r) in [(Pipeline::PAPER, paper), (Pipeline::IMPROVED, improved)] {
        let path = args.out.join(format!("report-{}.json", label(p)));
        write_json(&path, &report_json(r, args.seed, label(p)))?;
    }
    let mut md = String::from(
        "## The paper's pipeline against ours (`--compare`)\n\nSame seed, same simulated systems; mean + radius is the paper's (mean + 3.29 sd major), mm. Each of our components alone on the paper's pipeline: its mean + radius, its change against the paper's, and (where the two pipelines differ by 0.01 mm or more) its share of the paper-to-ours change.\n\n| system, face | paper | improved | ratio | fusion: timestamped-lag | fusion: encoder-propagation | fusion: quaternion-orientation | calibration: refined hand-eye | control: feed-forward (candidate, not in ours) |\n|---|---|---|---|---|---|---|---|---|\n",
    );
    let mut out = serde_json::Map::new();
    for ((cfg, p), i) in systems.iter().zip(paper).zip(improved) {
        let mut alone = Vec::new();
        for (name, pipeline) in COMPONENTS {
            let o = RunOptions { pipeline, ..*opts };
            alone.push((name, lateral_stats(cfg, args, &o, name)?));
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
        &args.out.join("comparison.json"),
        &json!({"seed": args.seed, "systems": out}),
    )?;
    md.push_str("\nShares need not add up to 100 %: the components interact, and any difference of a few hundredths of a millimetre is within what another seed changes.\n\n");
    Ok(md)
}

/// `--budget`: the lateral experiment with each error source off in turn, then all off (what
/// is left is the control loop's own error); budget.json and its table.
pub(super) fn budget(
    systems: &[SystemConfig],
    args: &Args,
    opts: &RunOptions,
    rows: &[SystemRows],
) -> anyhow::Result<String> {
    let mut md = format!(
        "## Error budget (`--budget`, pipeline `{}`)\n\nThe lateral experiment rerun with one error source switched off in the simulation (the tracker without noise or bias; the robot without kinematic errors or play; the true drill tip and robot base instead of calibrating them; the phantom's true pose instead of registering it), then with all off. Mean + radius (paper's), mm; the change is against all sources on.\n\n| system | sources off | top | bottom | bottom change |\n|---|---|---|---|---|\n",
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
            let st = lateral_stats(&c, args, &o, &format!("without {key}"))?;
            let name = match sources.as_slice() {
                [s] => s.name(),
                _ => "all four (control alone)",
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
        &args.out.join("budget.json"),
        &json!({"seed": args.seed, "pipeline": label(opts.pipeline), "systems": out}),
    )?;
    md.push('\n');
    Ok(md)
}

/// What the prediction before drilling said about one face, against what the CMM measured:
/// the median predicted lateral RMS and 99.9% radius over the holes, the measured RMS and
/// largest deviation, and the share of holes inside their own predicted radius.
fn face_prediction(predicted: &[TargetPrediction], measured: &[[f64; 2]]) -> Value {
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
    };
    let size: Vec<f64> = measured.iter().map(|d| d[0].hypot(d[1])).collect();
    let inside = predicted
        .iter()
        .zip(&size)
        .filter(|(p, s)| **s <= p.lateral_radius_999_mm)
        .count();
    let rms = (size.iter().map(|s| s * s).sum::<f64>() / size.len().max(1) as f64).sqrt();
    json!({
        "predicted_lateral_rms_mm": median(predicted.iter().map(|p| p.lateral_rms_mm).collect()),
        "predicted_lateral_radius_999_mm": median(predicted.iter().map(|p| p.lateral_radius_999_mm).collect()),
        "measured_rms_mm": rms,
        "measured_max_mm": size.iter().copied().fold(0.0, f64::max),
        "inside_predicted_radius": inside as f64 / size.len().max(1) as f64,
    })
}

/// The prediction before drilling of one system, as JSON.
pub(super) fn prediction_json(r: &SystemRows) -> Value {
    let l = &r.result;
    let mut v = json!({
        "lateral": {
            "top": face_prediction(&l.predicted_top, &l.top),
            "bottom": face_prediction(&l.predicted_bottom, &l.bottom),
        },
    });
    if let Some(a) = &r.absolute {
        let per: Vec<Value> = a
            .plan
            .iter()
            .zip(&a.predicted)
            .map(|(t, p)| {
                let measured = a
                    .trajectories
                    .iter()
                    .find(|m| m.name == t.label)
                    .map(|m| m.target_error_mm);
                json!({
                    "name": t.label,
                    "predicted_rms_mm": p.rms_mm,
                    "predicted_radius_999_mm": p.radius_999_mm,
                    "terms_rms_mm": {
                        "registration": p.terms.registration_mm,
                        "calibration": p.terms.calibration_mm,
                        "jitter": p.terms.jitter_mm,
                    },
                    "measured_target_error_mm": measured,
                })
            })
            .collect();
        v["absolute"] = Value::Array(per);
    }
    v
}

/// The markdown of the predictions of all systems.
pub(super) fn prediction_markdown(rows: &[SystemRows]) -> String {
    let mut md = String::from(
        "## Prediction before drilling (beyond the paper)\n\nBefore any hole, from what the workstation itself measured (the FLE implied by the registration's FRE, the tracker jitter of its static recording, the calibration's residuals; never the simulator's settings): the error expected at each planned point, next to what was then measured. Lateral: median over the holes of the predicted lateral RMS and 99.9% radius at the face; measured RMS and largest deviation; share of holes inside their own predicted radius. The prediction is zero-mean: a run's shared offset (its registration and calibration are drawn once) shows as measured holes clustered off centre.\n\n| system, face | predicted RMS | predicted 99.9% radius | measured RMS | measured max | inside |\n|---|---|---|---|---|---|\n",
    );
    for r in rows {
        let p = prediction_json(r);
        for face in ["top", "bottom"] {
            let f = &p["lateral"][face];
            let num = |k: &str| f[k].as_f64().unwrap_or(f64::NAN);
            let _ = writeln!(
                md,
                "| {}, {face} | {:.3} | {:.3} | {:.3} | {:.3} | {:.0} % |",
                title(&r.name),
                num("predicted_lateral_rms_mm"),
                num("predicted_lateral_radius_999_mm"),
                num("measured_rms_mm"),
                num("measured_max_mm"),
                100.0 * num("inside_predicted_radius")
            );
        }
    }
    for r in rows {
        let Some(list) = prediction_json(r)["absolute"].as_array().cloned() else {
            continue;
        };
        let _ = writeln!(
            md,
            "\nAbsolute experiment, {}: target error (mm).\n\n| trajectory | predicted RMS | predicted 99.9% radius | measured |\n|---|---|---|---|",
            title(&r.name)
        );
        for t in list {
            let num = |k: &str| t[k].as_f64().unwrap_or(f64::NAN);
            let _ = writeln!(
                md,
                "| {} | {:.3} | {:.3} | {:.3} |",
                t["name"].as_str().unwrap_or("?"),
                num("predicted_rms_mm"),
                num("predicted_radius_999_mm"),
                num("measured_target_error_mm")
            );
        }
    }
    md.push('\n');
    md
}
