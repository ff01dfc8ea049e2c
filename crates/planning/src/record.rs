//! The plan's record: what the planner found for the chosen channel, printed as JSON and kept
//! beside the plan (`<plan>.clearance.json`), where `run` reads it before drilling.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use nalgebra::{Point3, Vector3};
use serde::{Deserialize, Serialize};

use crate::distance::DistanceField;
use crate::error::{PlanError, file_err};
use crate::search::Line;
use crate::structures::Structure;

/// One structure's nearest approach, in the record.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StructureRecord {
    /// Least distance from the drill's surface, mm.
    pub clearance_mm: f64,
    /// Required there from the drill's surface: the predicted 99.9 % radius plus the
    /// clinical minimum, mm.
    pub required_mm: f64,
    pub excess_mm: f64,
    /// Where the excess is least: distance from the entry along the channel, mm.
    pub at_depth_mm: f64,
    pub clinical_minimum_mm: f64,
    pub contact_probability: f64,
}

/// A distinct plan beside the best.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunnerUp {
    pub entry_lps_mm: [f64; 3],
    pub min_clearance_mm: f64,
    pub excess_mm: f64,
    pub limiting_structure: String,
    pub angle_from_best_deg: f64,
}

/// The record of a plan (`<plan>.clearance.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlanRecord {
    pub entry_lps_mm: [f64; 3],
    pub target_lps_mm: [f64; 3],
    /// The least distance from the drill's surface to any structure, mm.
    pub min_clearance_mm: f64,
    /// The structure with the least excess over its requirement.
    pub limiting_structure: String,
    /// Per structure: the least distance from the drill's surface, mm.
    pub clearances_mm: BTreeMap<String, f64>,
    /// The facial nerve's surface to the chorda's across the channel where their distances
    /// to it add up least, mm (none without both).
    pub facial_recess_width_mm: Option<f64>,
    /// What the limiting structure required from the drill's surface where it limits, mm.
    pub required_clearance_mm: f64,
    pub margin_ok: bool,
    pub shortfall_mm: f64,
    /// Per structure: the probability that the drill touches it under the predicted error.
    pub contact_probability: BTreeMap<String, f64>,
    pub runners_up: Vec<RunnerUp>,
    /// The smallest excess over all structures, mm (negative: short of the margin).
    pub excess_mm: f64,
    pub depth_mm: f64,
    pub drill_diameter_mm: f64,
    /// The predicted 99.9 % radius across the channel at the entry and at the target, mm.
    pub margin_at_entry_mm: f64,
    pub margin_at_target_mm: f64,
    pub margin_source: String,
    pub structures: BTreeMap<String, StructureRecord>,
    /// Distances are capped here: a clearance of the cap means at least the cap.
    pub distance_cap_mm: f64,
    /// Structures to keep clear of that the label map does not name (not checked).
    #[serde(default)]
    pub missing_structures: Vec<String>,
}

fn arr(p: &Point3<f64>) -> [f64; 3] {
    [p.x, p.y, p.z]
}

/// Q(x) = P(N(0, 1) > x).
fn upper_tail(x: f64) -> f64 {
    0.5 * statrs::function::erf::erfc(x / std::f64::consts::SQRT_2)
}

/// The probability that the drill touches a structure: at each sample along the channel, the
/// chance that the error carries the drill's surface across the clearance there, toward the
/// structure (the error's sigma along the direction to it, across the channel); the most over
/// the channel. The error is one rigid offset of the whole channel, so the samples are not
/// independent and the largest is the probability's lower bound Noble et al. 2010 (Int J Med
/// Robot 6:281) integrate over the structure.
fn contact_probability(
    scene_target: &Point3<f64>,
    line: &Line,
    field: &DistanceField,
    radius: f64,
    step_mm: f64,
) -> f64 {
    let u = line.outward.into_inner();
    let n = (line.depth_mm / step_mm).ceil().max(1.0) as usize;
    let mut p_max: f64 = 0.0;
    for k in 0..=n {
        let t = line.depth_mm * k as f64 / n as f64;
        let p = scene_target + u * t;
        if field.beyond_cap(&p) {
            continue;
        }
        let d = field.surface_distance_mm(&p);
        let Some(away) = field.away_from(&p) else {
            p_max = p_max.max(0.5);
            continue;
        };
        let across = away - u * away.dot(&u);
        let Some(n_dir) = across.try_normalize(1e-9) else {
            continue;
        };
        let cov = line.profile.at(t).covariance_mm2;
        let sigma = (n_dir.transpose() * cov * n_dir)[(0, 0)].max(1e-18).sqrt();
        p_max = p_max.max(upper_tail((d - radius) / sigma));
    }
    p_max
}

/// The facial recess's width across `line`: the least, over the channel, of the nerve's and
/// the chorda's surface distances from the axis where they lie on opposite sides of it.
fn recess_width(
    target: &Point3<f64>,
    line: &Line,
    nerve: &DistanceField,
    chorda: &DistanceField,
    step_mm: f64,
) -> Option<f64> {
    let u = line.outward.into_inner();
    let n = (line.depth_mm / step_mm).ceil().max(1.0) as usize;
    (0..=n)
        .filter_map(|k| {
            let p = target + u * (line.depth_mm * k as f64 / n as f64);
            let (a, b) = (
                nerve.surface_distance_mm(&p),
                chorda.surface_distance_mm(&p),
            );
            let opposite = match (nerve.away_from(&p), chorda.away_from(&p)) {
                (Some(x), Some(y)) => {
                    let (x, y): (Vector3<f64>, Vector3<f64>) =
                        (x - u * x.dot(&u), y - u * y.dot(&u));
                    x.dot(&y) < 0.0
                }
                _ => false,
            };
            (opposite && !nerve.beyond_cap(&p) && !chorda.beyond_cap(&p)).then_some(a + b)
        })
        .min_by(f64::total_cmp)
}

impl PlanRecord {
    /// The record of `lines[0]` with `lines[1..]` as runners-up.
    pub fn of(
        target: &Point3<f64>,
        lines: &[Line],
        fields: &[DistanceField],
        drill_diameter_mm: f64,
        margin_source: String,
        step_mm: f64,
    ) -> Self {
        let best = &lines[0];
        let radius = 0.5 * drill_diameter_mm;
        let field = |s| fields.iter().find(|f| f.structure == s);
        let mut structures = BTreeMap::new();
        for (a, f) in best.approaches.iter().zip(fields) {
            structures.insert(
                a.structure.name().to_string(),
                StructureRecord {
                    clearance_mm: a.clearance_mm,
                    required_mm: a.required_mm,
                    excess_mm: a.excess_mm,
                    at_depth_mm: best.depth_mm - a.at_mm,
                    clinical_minimum_mm: a.structure.clinical_minimum_mm(),
                    contact_probability: contact_probability(target, best, f, radius, step_mm),
                },
            );
        }
        let limiting = best.limiting();
        let excess = best.score();
        let cap = fields.first().map_or(0.0, |f| f.cap_mm()) - radius;
        Self {
            entry_lps_mm: arr(&best.entry),
            target_lps_mm: arr(target),
            min_clearance_mm: best
                .approaches
                .iter()
                .map(|a| a.clearance_mm)
                .fold(cap, f64::min),
            limiting_structure: limiting.map_or("none".into(), |a| a.structure.name().into()),
            clearances_mm: structures
                .iter()
                .map(|(k, v)| (k.clone(), v.clearance_mm))
                .collect(),
            facial_recess_width_mm: match (
                field(Structure::FacialNerve),
                field(Structure::ChordaTympani),
            ) {
                (Some(n), Some(c)) => recess_width(target, best, n, c, step_mm),
                _ => None,
            },
            required_clearance_mm: limiting.map_or(0.0, |a| a.required_mm),
            margin_ok: excess >= 0.0,
            shortfall_mm: (-excess).max(0.0),
            contact_probability: structures
                .iter()
                .map(|(k, v)| (k.clone(), v.contact_probability))
                .collect(),
            runners_up: lines[1..]
                .iter()
                .map(|l| RunnerUp {
                    entry_lps_mm: arr(&l.entry),
                    min_clearance_mm: l
                        .approaches
                        .iter()
                        .map(|a| a.clearance_mm)
                        .fold(cap, f64::min),
                    excess_mm: l.score(),
                    limiting_structure: l
                        .limiting()
                        .map_or("none".into(), |a| a.structure.name().into()),
                    angle_from_best_deg: l.outward.angle(&best.outward).to_degrees(),
                })
                .collect(),
            excess_mm: excess,
            depth_mm: best.depth_mm,
            drill_diameter_mm,
            margin_at_entry_mm: best.profile.at(best.depth_mm).radius_999_mm,
            margin_at_target_mm: best.profile.at(0.0).radius_999_mm,
            margin_source,
            structures,
            distance_cap_mm: fields.first().map_or(0.0, |f| f.cap_mm()),
            missing_structures: Vec::new(),
        }
    }
}

/// Where a plan's record lives: `<plan>.clearance.json` beside `plan.mrk.json`
/// (`<plan>` the plan's name without `.mrk.json` or `.json`).
pub fn record_path(plan: &Path) -> PathBuf {
    let mut name = plan_stem(plan).into_os_string();
    name.push(".clearance.json");
    PathBuf::from(name)
}

/// The plan's path without `.mrk.json` or `.json`: the stem its record and figure share.
pub fn plan_stem(plan: &Path) -> PathBuf {
    let name = plan.file_name().and_then(|n| n.to_str()).unwrap_or("plan");
    let stem = [".mrk.json", ".json"]
        .iter()
        .find_map(|e| name.strip_suffix(e))
        .unwrap_or(name);
    plan.with_file_name(stem)
}

pub fn write_record(path: &Path, record: &PlanRecord) -> Result<(), PlanError> {
    let text = serde_json::to_string_pretty(record).map_err(|e| file_err(path, e.to_string()))?;
    std::fs::write(path, text + "\n").map_err(|e| file_err(path, e.to_string()))
}

/// The record beside `plan`, if there is one.
pub fn read_record(plan: &Path) -> Result<Option<PlanRecord>, PlanError> {
    let path = record_path(plan);
    if !path.exists() {
        return Ok(None);
    }
    let text = std::fs::read_to_string(&path).map_err(|e| file_err(&path, e.to_string()))?;
    serde_json::from_str(&text)
        .map(Some)
        .map_err(|e| file_err(&path, format!("not a plan's clearance record: {e}")))
}

/// What a run makes of a plan's record.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PlanCheck {
    pub plan_checked: bool,
    pub margin_ok: Option<bool>,
    pub shortfall_mm: Option<f64>,
    pub limiting_structure: Option<String>,
    /// The shortfall was accepted by the operator.
    pub shortfall_accepted: bool,
}

/// Checks the record beside `plan` against the trajectory to drill (`entry`, `target`, image
/// coordinates): a record of another channel, or one short of its margin (unless
/// `accept_shortfall`), is refused; no record is allowed and says so.
pub fn check_plan(
    plan: &Path,
    entry: &Point3<f64>,
    target: &Point3<f64>,
    accept_shortfall: bool,
) -> Result<PlanCheck, PlanError> {
    let Some(r) = read_record(plan)? else {
        return Ok(PlanCheck {
            plan_checked: false,
            margin_ok: None,
            shortfall_mm: None,
            limiting_structure: None,
            shortfall_accepted: false,
        });
    };
    let path = record_path(plan);
    let off = |a: [f64; 3], b: &Point3<f64>| (Point3::from(a) - b).norm();
    if off(r.entry_lps_mm, entry) > 1e-3 || off(r.target_lps_mm, target) > 1e-3 {
        return Err(file_err(
            &path,
            "its channel is not the trajectory to drill: plan again, or remove the record",
        ));
    }
    if !r.margin_ok && !accept_shortfall {
        return Err(file_err(
            &path,
            format!(
                "the plan falls {:.2} mm short of its margin at the {}; \
                 --accept-margin-shortfall drills it anyway",
                r.shortfall_mm, r.limiting_structure
            ),
        ));
    }
    Ok(PlanCheck {
        plan_checked: true,
        margin_ok: Some(r.margin_ok),
        shortfall_mm: Some(r.shortfall_mm),
        limiting_structure: Some(r.limiting_structure),
        shortfall_accepted: !r.margin_ok,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_record_sits_beside_the_plan() {
        assert_eq!(
            record_path(Path::new("/a/plan.mrk.json")),
            Path::new("/a/plan.clearance.json")
        );
        assert_eq!(
            record_path(Path::new("p.json")),
            Path::new("p.clearance.json")
        );
    }

    #[test]
    fn the_tail_is_the_normal_one() {
        assert!((upper_tail(0.0) - 0.5).abs() < 1e-12);
        assert!((upper_tail(3.090_232) - 0.001).abs() < 1e-6);
    }
}
