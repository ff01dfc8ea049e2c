//! The fit of the simulator's unknown magnitudes to the paper's lateral experiment (Table 1):
//! for each system, the free magnitudes are searched within their cited ranges so that the
//! paper's pipeline, over the seeds, gives each face's median mean + radius and median sd of
//! the major axis near the paper's. The absolute experiment takes no part: it is the check.
//!
//! The objective of one system is Σ over its two faces of (r₁/0.15)² + (r₂/0.25)², with r₁ the
//! relative residual of the median mean + radius and r₂ that of the median sd of the major axis:
//! inside both tolerances every term is below 1. The search is a grid over each magnitude's
//! range, then golden-section steps in the best grid cell; every candidate runs on the same
//! seeds (common random numbers), so the objective changes only with the magnitude.

use std::collections::BTreeMap;

use otodrill_formats::system::SystemConfig;
use serde::Serialize;

use super::summary::{FACES, Ours, paper_row, quantile};
use super::{StudyError, StudyOptions, run_study};
use crate::lateral::Pipeline;

/// The tolerances of the fit's targets, relative.
pub const TOLERANCE_MEAN_PLUS_RADIUS: f64 = 0.15;
pub const TOLERANCE_SD_MAJOR: f64 = 0.25;

/// A magnitude the fit may choose, by its system file key.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Free {
    pub system: String,
    pub key: &'static str,
    /// The cited range it is searched in.
    pub range: [f64; 2],
    pub value: f64,
}

/// The keys the fit knows how to set.
pub const KEYS: [&str; 1] = ["sim.tracker.drift_rms_mm"];

/// The magnitudes the fit chooses for `cfg`, with their ranges: the tracker's drift, at most
/// what its accuracy figure leaves beside its jitter.
pub fn free_magnitudes(cfg: &SystemConfig) -> Vec<Free> {
    let (acc, jitter) = (cfg.tracker.noise_rms_mm, cfg.sim.tracker.jitter_rms_mm);
    let room = (acc * acc - jitter * jitter).max(0.0).sqrt();
    vec![Free {
        system: cfg.name.clone(),
        key: KEYS[0],
        range: [0.0, (room * 1e3).floor() / 1e3],
        value: cfg.sim.tracker.drift_rms_mm,
    }]
}

/// `cfg` with `key` set to `value`.
pub fn with_value(cfg: &SystemConfig, key: &str, value: f64) -> SystemConfig {
    let mut c = cfg.clone();
    if key == KEYS[0] {
        c.sim.tracker.drift_rms_mm = value;
    }
    c
}

/// One target of one face: the paper's value, the median over the seeds, the relative residual.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Target {
    pub paper: f64,
    pub median: f64,
    pub residual: f64,
    pub tolerance: f64,
}

/// One candidate's medians and objective.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Evaluation {
    pub value: f64,
    pub objective: f64,
    pub faces: BTreeMap<&'static str, BTreeMap<&'static str, Target>>,
}

/// What the fit chose for one system, and every candidate it ran.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SystemFit {
    pub free: Free,
    pub best: Evaluation,
    pub within_tolerance: bool,
    pub evaluations: Vec<Evaluation>,
}

/// `fit.json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FitReport {
    pub seeds: [u64; 2],
    pub pipeline: &'static str,
    pub systems: BTreeMap<String, SystemFit>,
    pub wall_s: f64,
}

/// How the search runs.
#[derive(Debug, Clone, PartialEq)]
pub struct FitOptions {
    pub seeds: std::ops::RangeInclusive<u64>,
    pub jobs: usize,
    /// Grid points over the range (at least 2: its ends).
    pub grid: usize,
    /// Golden-section steps after the grid.
    pub refine: usize,
}

/// Evaluates each system's candidate value at the same time (one study over all of them).
fn evaluate(
    systems: &[SystemConfig],
    values: &[f64],
    o: &FitOptions,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<Vec<Evaluation>, StudyError> {
    let cfgs: Vec<SystemConfig> = systems
        .iter()
        .zip(values)
        .map(|(c, v)| with_value(c, free_magnitudes(c)[0].key, *v))
        .collect();
    let study = StudyOptions {
        seeds: o.seeds.clone(),
        pipelines: vec![("paper", Pipeline::PAPER)],
        jobs: o.jobs,
        absolute: false,
    };
    let runs = run_study(&cfgs, &study, progress)?;
    Ok((0..cfgs.len())
        .map(|s| {
            let mut faces = BTreeMap::new();
            let mut objective = 0.0;
            for (f, face) in FACES.iter().enumerate() {
                let col = |g: Ours| quantile(&runs.column(s, 0, f, g), 0.5);
                let Some(row) = paper_row(&cfgs[s].name, face) else {
                    continue;
                };
                let target = |paper: f64, median: f64, tolerance: f64| Target {
                    paper,
                    median,
                    residual: median / paper - 1.0,
                    tolerance,
                };
                let m = target(
                    row.mean_plus_radius_mm,
                    col(|st| st.mean_plus_radius_paper_mm),
                    TOLERANCE_MEAN_PLUS_RADIUS,
                );
                let sd = target(
                    row.std_principal_mm[0],
                    col(|st| st.std_principal_mm[0]),
                    TOLERANCE_SD_MAJOR,
                );
                objective +=
                    (m.residual / m.tolerance).powi(2) + (sd.residual / sd.tolerance).powi(2);
                faces.insert(
                    *face,
                    BTreeMap::from([("mean_plus_radius_mm", m), ("sd_major_mm", sd)]),
                );
            }
            Evaluation {
                value: values[s],
                objective,
                faces,
            }
        })
        .collect())
}

/// The golden-section point between `a` and `b`, nearer `a`.
fn golden(a: f64, b: f64) -> f64 {
    a + (b - a) * (1.0 - 0.5 * (5f64.sqrt() - 1.0))
}

/// Runs the fit on `systems`; `progress(done, total)` counts experiments across all candidates.
pub fn run_fit(
    systems: &[SystemConfig],
    o: &FitOptions,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<FitReport, StudyError> {
    let started = std::time::Instant::now();
    let free: Vec<Free> = systems
        .iter()
        .map(|c| free_magnitudes(c)[0].clone())
        .collect();
    let per_candidate = (o.seeds.end() - o.seeds.start() + 1) as usize * systems.len();
    let n = o.grid.max(2);
    let candidates = n + o.refine;
    let mut all: Vec<Vec<Evaluation>> = vec![Vec::new(); systems.len()];
    for k in 0..candidates {
        // The grid over each range first; then, for each system, the best so far and its
        // nearest neighbours bracket the minimum, and the next candidate goes into the larger
        // side of that bracket.
        let values: Vec<f64> = match k < n {
            true => free
                .iter()
                .map(|f| f.range[0] + (f.range[1] - f.range[0]) * k as f64 / (n - 1) as f64)
                .collect(),
            false => all.iter().map(|e| next_candidate(e)).collect(),
        };
        let step = |d: usize, _: usize| progress(k * per_candidate + d, candidates * per_candidate);
        for (s, e) in evaluate(systems, &values, o, &step)?
            .into_iter()
            .enumerate()
        {
            all[s].push(e);
        }
    }
    let fits = free
        .into_iter()
        .zip(all)
        .map(|(mut f, evaluations)| {
            let best = evaluations
                .iter()
                .min_by(|a, b| a.objective.total_cmp(&b.objective))
                .cloned()
                .unwrap_or_else(|| unreachable!("the grid has at least two candidates"));
            f.value = best.value;
            let within = best
                .faces
                .values()
                .flat_map(|t| t.values())
                .all(|t| t.residual.abs() <= t.tolerance);
            (
                f.system.clone(),
                SystemFit {
                    free: f,
                    within_tolerance: within,
                    best,
                    evaluations,
                },
            )
        })
        .collect();
    Ok(FitReport {
        seeds: [*o.seeds.start(), *o.seeds.end()],
        pipeline: "paper",
        systems: fits,
        wall_s: started.elapsed().as_secs_f64(),
    })
}

/// The next value to try: golden-section into the larger side of the bracket around the best
/// candidate so far.
fn next_candidate(e: &[Evaluation]) -> f64 {
    let mut v: Vec<(f64, f64)> = e.iter().map(|e| (e.value, e.objective)).collect();
    v.sort_by(|a, b| a.0.total_cmp(&b.0));
    let best = (0..v.len())
        .min_by(|a, b| v[*a].1.total_cmp(&v[*b].1))
        .unwrap_or(0);
    let x = v[best].0;
    let left = best.checked_sub(1).map(|k| v[k].0);
    let right = v.get(best + 1).map(|p| p.0);
    match (left, right) {
        (Some(l), Some(r)) if r - x >= x - l => golden(x, r),
        (Some(l), _) => golden(x, l),
        (None, Some(r)) => golden(x, r),
        (None, None) => x,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ev(value: f64, objective: f64) -> Evaluation {
        Evaluation {
            value,
            objective,
            faces: BTreeMap::new(),
        }
    }

    #[test]
    fn the_next_candidate_goes_into_the_larger_side_of_the_best_bracket() {
        let e = [ev(0.0, 5.0), ev(0.1, 1.0), ev(0.3, 2.0)];
        let x = next_candidate(&e);
        assert!(x > 0.1 && x < 0.3, "{x}");
        assert!((x - (0.1 + 0.2 * 0.381_966)).abs() < 1e-6);
        // The best at an end: the next one lies toward its only neighbour.
        let e = [ev(0.0, 0.5), ev(0.2, 1.0)];
        assert!((0.0..0.2).contains(&next_candidate(&e)));
    }

    #[test]
    fn the_drift_is_free_up_to_what_the_accuracy_leaves() {
        let cfg = SystemConfig::from_embedded("vanderbilt").unwrap().unwrap();
        let f = &free_magnitudes(&cfg)[0];
        let room = (0.25f64.powi(2) - cfg.sim.tracker.jitter_rms_mm.powi(2)).sqrt();
        assert!(f.range[0] == 0.0 && (f.range[1] - room).abs() < 1e-3);
        let c = with_value(&cfg, f.key, 0.123);
        assert_eq!(c.sim.tracker.drift_rms_mm, 0.123);
        assert!(c.validate().is_ok());
    }
}
