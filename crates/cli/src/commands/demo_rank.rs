//! Where the demo's one seed falls among many: its Table 1 values and absolute errors ranked in
//! the committed 20-seed study (`studies/seeds-1-20/study.json`, which `otodrill study accuracy
//! --seeds 1..20 --pipeline both --out studies/seeds-1-20` regenerates).

use std::fmt::Write as _;

use otodrill_experiments::study::summary::rank_among;
use serde_json::{Value, json};

use super::demo_runs::{SystemRows, title};

/// The committed study, as its command wrote it.
const STUDY: &str = include_str!("../../../../studies/seeds-1-20/study.json");

/// The study's path in the repository, for the report.
const STUDY_PATH: &str = "studies/seeds-1-20/study.json";

/// Where `x` falls among the study's `d` (its values, median and percentiles).
fn rank(d: &Value, x: f64) -> Value {
    let values: Vec<f64> = d["values"]
        .as_array()
        .map(|v| v.iter().filter_map(Value::as_f64).collect())
        .unwrap_or_default();
    json!({
        "value": x,
        "rank": rank_among(&values, x),
        "median": d["median"], "p10": d["p10"], "p90": d["p90"],
    })
}

/// report.json's `within_study`: per system and face, the demo's mean + radius and major sd
/// ranked among the study's seeds of the same pipeline; the absolute experiment's mean target
/// and axis errors likewise. `None` when the study did not run this pipeline.
pub(super) fn within_study(rows: &[SystemRows], pipeline: &str) -> Option<Value> {
    let study: Value = serde_json::from_str(STUDY).ok()?;
    let mut systems = serde_json::Map::new();
    for r in rows {
        let mut faces = serde_json::Map::new();
        for (face, st) in &r.faces {
            let s = &study["systems"][&r.name][*face][pipeline];
            if s.is_null() {
                continue;
            }
            faces.insert(
                face.to_string(),
                json!({
                    "mean_plus_radius_mm": rank(&s["mean_plus_radius_mm"], st.mean_plus_radius_paper_mm),
                    "sd_major_mm": rank(&s["sd_major_mm"], st.std_principal_mm[0]),
                }),
            );
        }
        if let Some(a) = &r.absolute {
            let s = &study["absolute"][pipeline];
            if s["system"].as_str() == Some(r.name.as_str()) {
                faces.insert(
                    "absolute".into(),
                    json!({
                        "target_error_mm": rank(&s["target_error_mm"], a.target_error_mm.0),
                        "axis_error_mm": rank(&s["axis_error_mm"], a.axis_error_mm.0),
                    }),
                );
            }
        }
        if !faces.is_empty() {
            systems.insert(r.name.clone(), Value::Object(faces));
        }
    }
    if systems.is_empty() {
        return None;
    }
    Some(json!({
        "study": STUDY_PATH,
        "seeds": study["seeds"],
        "pipeline": pipeline,
        "systems": systems,
    }))
}

/// The markdown of `within_study`.
pub(super) fn markdown(w: &Value) -> String {
    let seeds = &w["seeds"];
    let mut md = format!(
        "## This seed among {} to {}\n\nOne seed is one day in one lab; the committed study (`{}`, pipeline `{}`) ran seeds {} to {}. Rank: the share of its seeds at or below this one.\n\n| system | quantity | this seed | rank | study median | 10th to 90th percentile |\n|---|---|---|---|---|---|\n",
        seeds[0],
        seeds[1],
        STUDY_PATH,
        w["pipeline"].as_str().unwrap_or("?"),
        seeds[0],
        seeds[1]
    );
    for (system, parts) in w["systems"].as_object().into_iter().flatten() {
        for (part, qs) in parts.as_object().into_iter().flatten() {
            for (q, r) in qs.as_object().into_iter().flatten() {
                let n = |k: &str| r[k].as_f64().unwrap_or(f64::NAN);
                let _ = writeln!(
                    md,
                    "| {} | {part}: {q} | {:.3} | {:.0} % | {:.3} | {:.3} to {:.3} |",
                    title(system),
                    n("value"),
                    100.0 * n("rank"),
                    n("median"),
                    n("p10"),
                    n("p90")
                );
            }
        }
    }
    md.push('\n');
    md
}
