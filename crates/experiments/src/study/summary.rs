//! A study's outcomes as distributions over seeds: for each face and pipeline every Table 1
//! column's median, 10th and 90th percentile and a bootstrap 95 % interval of the median; the
//! paired difference of the pipelines on the same seeds; the absolute experiment's errors; and
//! how often the prediction before drilling held (`study.json`'s object).

use std::collections::BTreeMap;

use otodrill_algorithms::stats::{DeviationStats, PAPER_TABLE_1, PaperRow};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use super::{AbsoluteOutcome, FaceOutcome, Job, Outcome, StudyRuns};

/// Resamples of the bootstrap interval, and its seed (fixed: the same study gives the same
/// intervals).
pub const RESAMPLES: usize = 2000;
pub const BOOTSTRAP_SEED: u64 = 2010;

/// The paper's absolute results (sec. 6.4): mean and sd over its six trajectories, mm.
pub const PAPER_TARGET_ERROR_MM: [f64; 2] = [0.62, 0.25];
pub const PAPER_AXIS_ERROR_MM: [f64; 2] = [0.56, 0.27];

/// A Table 1 column of our statistics, and of the paper's row.
pub type Ours = fn(&DeviationStats) -> f64;
pub type Papers = fn(&PaperRow) -> f64;

/// Table 1's columns: their keys in `study.json`, from our statistics and from the paper's row.
pub const TABLE_1: [(&str, Ours, Papers); 8] = [
    ("mean_x_mm", |s| s.mean_mm[0], |p| p.mean_mm[0]),
    ("mean_y_mm", |s| s.mean_mm[1], |p| p.mean_mm[1]),
    ("sd_x_mm", |s| s.std_mm[0], |p| p.std_mm[0]),
    ("sd_y_mm", |s| s.std_mm[1], |p| p.std_mm[1]),
    (
        "sd_major_mm",
        |s| s.std_principal_mm[0],
        |p| p.std_principal_mm[0],
    ),
    (
        "sd_minor_mm",
        |s| s.std_principal_mm[1],
        |p| p.std_principal_mm[1],
    ),
    ("radius_mm", |s| s.radius_paper_mm, |p| p.radius_mm),
    (
        "mean_plus_radius_mm",
        |s| s.mean_plus_radius_paper_mm,
        |p| p.mean_plus_radius_mm,
    ),
];

pub const FACES: [&str; 2] = ["top", "bottom"];

/// One quantity over the seeds.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Distribution {
    pub median: f64,
    pub p10: f64,
    pub p90: f64,
    /// The bootstrap's 2.5th and 97.5th percentile of the median.
    pub median_ci95: [f64; 2],
    /// The values, in the seeds' order.
    pub values: Vec<f64>,
}

/// The `q`-quantile of `v` (0 ≤ q ≤ 1), linear between order statistics; NaN when empty.
pub fn quantile(v: &[f64], q: f64) -> f64 {
    let mut s: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    if s.is_empty() {
        return f64::NAN;
    }
    s.sort_by(f64::total_cmp);
    let h = q.clamp(0.0, 1.0) * (s.len() - 1) as f64;
    let (lo, hi) = (h.floor() as usize, h.ceil() as usize);
    s[lo] + (s[hi] - s[lo]) * (h - lo as f64)
}

impl Distribution {
    pub fn of(values: Vec<f64>) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(BOOTSTRAP_SEED);
        let n = values.len();
        let medians: Vec<f64> = match n {
            0 => Vec::new(),
            _ => (0..RESAMPLES)
                .map(|_| {
                    let r: Vec<f64> = (0..n).map(|_| values[rng.random_range(0..n)]).collect();
                    quantile(&r, 0.5)
                })
                .collect(),
        };
        Self {
            median: quantile(&values, 0.5),
            p10: quantile(&values, 0.1),
            p90: quantile(&values, 0.9),
            median_ci95: [quantile(&medians, 0.025), quantile(&medians, 0.975)],
            values,
        }
    }

    /// The share of the values at or below `x`: where one run falls in the distribution.
    pub fn rank_of(&self, x: f64) -> f64 {
        rank_among(&self.values, x)
    }
}

/// The share of `values` at or below `x` (0 when there are none).
pub fn rank_among(values: &[f64], x: f64) -> f64 {
    let n = values.len().max(1) as f64;
    values.iter().filter(|v| **v <= x).count() as f64 / n
}

/// One face of one system: the paper's row and each pipeline's distributions.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FaceSummary {
    pub table_1: Option<BTreeMap<&'static str, f64>>,
    #[serde(flatten)]
    pub pipelines: BTreeMap<&'static str, BTreeMap<&'static str, Distribution>>,
}

/// The absolute experiment under one pipeline: per seed, the mean and sd over its
/// trajectories (the paper's mean ± sd), and every trajectory pooled.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AbsoluteSummary {
    pub system: String,
    pub target_error_mm: Distribution,
    pub target_error_sd_mm: Distribution,
    pub axis_error_mm: Distribution,
    pub axis_error_sd_mm: Distribution,
    pub pooled_target_error_mm: Distribution,
    pub pooled_axis_error_mm: Distribution,
    pub paper: BTreeMap<&'static str, [f64; 2]>,
    /// Trajectories the loop did not finish, by the check that stopped them.
    pub failed_trajectories: BTreeMap<String, usize>,
}

/// How the prediction before drilling held under one pipeline, lateral (2-D, at both faces)
/// and absolute (3-D, at the target).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Held {
    pub lateral: f64,
    pub absolute: f64,
    pub lateral_n: usize,
    pub absolute_n: usize,
}

/// `prediction`: the share inside the predicted 99 % radius (and 99.9 %), and the median
/// predicted 99 % radius over the pooled measured 99th percentile.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PredictionSummary {
    pub coverage: BTreeMap<&'static str, Held>,
    pub coverage_999: BTreeMap<&'static str, Held>,
    pub radius_ratio: BTreeMap<&'static str, Held>,
}

/// `study.json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StudySummary {
    pub seeds: [u64; 2],
    pub pipelines: Vec<&'static str>,
    pub bootstrap_resamples: usize,
    pub bootstrap_seed: u64,
    pub wall_s: f64,
    /// The simulator's fitted magnitudes this study ran with, per system and key.
    pub simulator: BTreeMap<String, BTreeMap<&'static str, f64>>,
    pub systems: BTreeMap<String, BTreeMap<&'static str, FaceSummary>>,
    /// Improved minus paper, seed by seed (present when both ran).
    pub paired: BTreeMap<String, BTreeMap<&'static str, BTreeMap<&'static str, Distribution>>>,
    pub absolute: BTreeMap<&'static str, AbsoluteSummary>,
    pub prediction: PredictionSummary,
    /// Holes the loop did not finish, by the check that stopped them.
    pub failed_holes: BTreeMap<String, usize>,
}

/// "hannover" as a title: "Hannover".
pub fn title(name: &str) -> String {
    let mut c = name.chars();
    c.next()
        .map_or(String::new(), |f| f.to_uppercase().chain(c).collect())
}

/// The paper's Table 1 row of `system`'s `face`.
pub fn paper_row(system: &str, face: &str) -> Option<&'static PaperRow> {
    let label = format!("{}, {face} side", title(system));
    PAPER_TABLE_1.iter().find(|r| r.experiment == label)
}

impl StudyRuns {
    fn laterals(
        &self,
        system: usize,
        pipeline: usize,
    ) -> impl Iterator<Item = (u64, [&FaceOutcome; 2])> {
        self.runs.iter().filter_map(move |(j, o)| match o {
            Outcome::Lateral(l) if j.system == system && j.pipeline == pipeline => {
                Some((j.seed, [&l.top, &l.bottom]))
            }
            _ => None,
        })
    }

    fn absolutes(&self, pipeline: usize) -> impl Iterator<Item = (&Job, &AbsoluteOutcome)> {
        self.runs.iter().filter_map(move |(j, o)| match o {
            Outcome::Absolute(a) if j.pipeline == pipeline => Some((j, a)),
            _ => None,
        })
    }

    /// One column's values over the seeds, of `system`'s `face` (0 top, 1 bottom) under
    /// `pipeline` (indices into the study's systems and pipelines).
    pub fn column(
        &self,
        system: usize,
        pipeline: usize,
        face: usize,
        f: fn(&DeviationStats) -> f64,
    ) -> Vec<f64> {
        self.laterals(system, pipeline)
            .map(|(_, fs)| f(&fs[face].stats))
            .collect()
    }

    fn face_summary(&self, system: usize, face: usize) -> FaceSummary {
        let row = paper_row(&self.systems[system], FACES[face]);
        let pipelines = self
            .options
            .pipelines
            .iter()
            .enumerate()
            .map(|(p, (name, _))| {
                let cols = TABLE_1
                    .iter()
                    .map(|(key, ours, _)| {
                        (*key, Distribution::of(self.column(system, p, face, *ours)))
                    })
                    .collect();
                (*name, cols)
            })
            .collect();
        FaceSummary {
            table_1: row.map(|r| TABLE_1.iter().map(|(k, _, paper)| (*k, paper(r))).collect()),
            pipelines,
        }
    }

    /// Improved minus paper per seed, where both ran.
    fn paired(&self, system: usize, face: usize) -> Option<BTreeMap<&'static str, Distribution>> {
        let find = |n: &str| self.options.pipelines.iter().position(|(p, _)| *p == n);
        let (paper, improved) = (find("paper")?, find("improved")?);
        let base: BTreeMap<u64, &FaceOutcome> = self
            .laterals(system, paper)
            .map(|(s, f)| (s, f[face]))
            .collect();
        Some(
            TABLE_1
                .iter()
                .map(|(key, f, _)| {
                    let d = self
                        .laterals(system, improved)
                        .filter_map(|(s, o)| Some(f(&o[face].stats) - f(&base.get(&s)?.stats)))
                        .collect();
                    (*key, Distribution::of(d))
                })
                .collect(),
        )
    }

    fn absolute_summary(&self, pipeline: usize) -> Option<AbsoluteSummary> {
        let runs: Vec<(&Job, &AbsoluteOutcome)> = self.absolutes(pipeline).collect();
        let (first, _) = runs.first()?;
        let per = |f: fn(&AbsoluteOutcome) -> &Vec<f64>, sd: bool| {
            let v = runs
                .iter()
                .map(|(_, a)| mean_sd(f(a))[usize::from(sd)])
                .collect();
            Distribution::of(v)
        };
        let pooled = |f: fn(&AbsoluteOutcome) -> &Vec<f64>| {
            Distribution::of(
                runs.iter()
                    .flat_map(|(_, a)| f(a).iter().copied())
                    .collect(),
            )
        };
        Some(AbsoluteSummary {
            system: self.systems[first.system].clone(),
            target_error_mm: per(|a| &a.target_errors_mm, false),
            target_error_sd_mm: per(|a| &a.target_errors_mm, true),
            axis_error_mm: per(|a| &a.axis_errors_mm, false),
            axis_error_sd_mm: per(|a| &a.axis_errors_mm, true),
            pooled_target_error_mm: pooled(|a| &a.target_errors_mm),
            pooled_axis_error_mm: pooled(|a| &a.axis_errors_mm),
            paper: BTreeMap::from([
                ("target_error_mm", PAPER_TARGET_ERROR_MM),
                ("axis_error_mm", PAPER_AXIS_ERROR_MM),
            ]),
            failed_trajectories: count(runs.iter().flat_map(|(_, a)| &a.failed)),
        })
    }

    /// Per measured hole or target: its error and its predicted radius at `confidence`'s key.
    fn predicted_pairs(&self, pipeline: usize, c99: bool) -> [Vec<(f64, f64)>; 2] {
        let mut lateral = Vec::new();
        for s in 0..self.systems.len() {
            for (_, faces) in self.laterals(s, pipeline) {
                for f in faces {
                    lateral.extend(f.deviations.iter().zip(&f.predicted).map(|(d, p)| {
                        let r = if c99 {
                            p.lateral_radius_99_mm
                        } else {
                            p.lateral_radius_999_mm
                        };
                        (d[0].hypot(d[1]), r)
                    }));
                }
            }
        }
        let absolute = self
            .absolutes(pipeline)
            .flat_map(|(_, a)| {
                a.target_errors_mm
                    .iter()
                    .zip(&a.predicted)
                    .map(move |(e, p)| (*e, if c99 { p.radius_99_mm } else { p.radius_999_mm }))
            })
            .collect();
        [lateral, absolute]
    }

    fn prediction(&self) -> PredictionSummary {
        let mut out = PredictionSummary {
            coverage: BTreeMap::new(),
            coverage_999: BTreeMap::new(),
            radius_ratio: BTreeMap::new(),
        };
        for (p, (name, _)) in self.options.pipelines.iter().enumerate() {
            let [l, a] = self.predicted_pairs(p, true);
            let [l9, a9] = self.predicted_pairs(p, false);
            out.coverage.insert(*name, held(inside, &l, &a));
            out.coverage_999.insert(*name, held(inside, &l9, &a9));
            out.radius_ratio.insert(*name, held(radius_ratio, &l, &a));
        }
        out
    }

    /// `study.json`'s object.
    pub fn summary(&self) -> StudySummary {
        let mut systems = BTreeMap::new();
        let mut paired = BTreeMap::new();
        for (s, name) in self.systems.iter().enumerate() {
            let faces = (0..2)
                .map(|f| (FACES[f], self.face_summary(s, f)))
                .collect();
            systems.insert(name.clone(), faces);
            let pairs: BTreeMap<_, _> = (0..2)
                .filter_map(|f| Some((FACES[f], self.paired(s, f)?)))
                .collect();
            if !pairs.is_empty() {
                paired.insert(name.clone(), pairs);
            }
        }
        let absolute = (0..self.options.pipelines.len())
            .filter_map(|p| Some((self.options.pipelines[p].0, self.absolute_summary(p)?)))
            .collect();
        StudySummary {
            seeds: [*self.options.seeds.start(), *self.options.seeds.end()],
            pipelines: self.options.pipelines.iter().map(|(n, _)| *n).collect(),
            bootstrap_resamples: RESAMPLES,
            bootstrap_seed: BOOTSTRAP_SEED,
            wall_s: self.wall_s,
            simulator: self
                .systems
                .iter()
                .zip(&self.fitted)
                .map(|(s, f)| (s.clone(), f.iter().map(|f| (f.key, f.value)).collect()))
                .collect(),
            systems,
            paired,
            absolute,
            prediction: self.prediction(),
            failed_holes: count(self.runs.iter().flat_map(|(_, o)| match o {
                Outcome::Lateral(l) => l.failed.as_slice(),
                Outcome::Absolute(_) => &[],
            })),
        }
    }
}

/// How often each reason occurs.
fn count<'a>(reasons: impl Iterator<Item = &'a String>) -> BTreeMap<String, usize> {
    let mut m = BTreeMap::new();
    for r in reasons {
        *m.entry(r.clone()).or_insert(0) += 1;
    }
    m
}

/// (measured error, predicted radius) of holes or targets.
type Pairs = [(f64, f64)];

/// The share of errors at or inside their predicted radius.
fn inside(v: &Pairs) -> f64 {
    v.iter().filter(|(e, r)| e <= r).count() as f64 / v.len().max(1) as f64
}

/// The median predicted radius over the measured errors' 99th percentile.
fn radius_ratio(v: &Pairs) -> f64 {
    let predicted: Vec<f64> = v.iter().map(|(_, r)| *r).collect();
    let measured: Vec<f64> = v.iter().map(|(e, _)| *e).collect();
    quantile(&predicted, 0.5) / quantile(&measured, 0.99)
}

fn held(f: fn(&Pairs) -> f64, lateral: &Pairs, absolute: &Pairs) -> Held {
    Held {
        lateral: f(lateral),
        absolute: f(absolute),
        lateral_n: lateral.len(),
        absolute_n: absolute.len(),
    }
}

/// Mean and sample sd; NaN where undefined.
fn mean_sd(v: &[f64]) -> [f64; 2] {
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0);
    [mean, var.sqrt()]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_interpolate_between_order_statistics() {
        let v = [5.0, 1.0, 3.0, 2.0, 4.0];
        assert_eq!(quantile(&v, 0.5), 3.0);
        assert_eq!(quantile(&v, 0.0), 1.0);
        assert_eq!(quantile(&v, 1.0), 5.0);
        assert!((quantile(&v, 0.1) - 1.4).abs() < 1e-12);
        assert!(quantile(&[], 0.5).is_nan());
    }

    #[test]
    fn the_bootstrap_interval_holds_the_median_and_narrows_with_more_seeds() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let few: Vec<f64> = (0..10).map(|_| rng.random::<f64>()).collect();
        let many: Vec<f64> = (0..200).map(|_| rng.random::<f64>()).collect();
        let (a, b) = (Distribution::of(few), Distribution::of(many));
        for d in [&a, &b] {
            assert!(d.median_ci95[0] <= d.median && d.median <= d.median_ci95[1]);
            assert!(d.p10 < d.median && d.median < d.p90);
        }
        let width = |d: &Distribution| d.median_ci95[1] - d.median_ci95[0];
        assert!(
            width(&b) < width(&a) / 2.0,
            "{} vs {}",
            width(&b),
            width(&a)
        );
        assert_eq!(
            Distribution::of(vec![1.0, 2.0, 3.0]),
            Distribution::of(vec![1.0, 2.0, 3.0])
        );
        assert_eq!(b.rank_of(f64::INFINITY), 1.0);
        assert_eq!(b.rank_of(-2.0), 0.0);
    }

    #[test]
    fn every_face_of_both_systems_has_its_paper_row() {
        for s in ["hannover", "vanderbilt"] {
            for f in FACES {
                let r = paper_row(s, f).unwrap();
                let m = TABLE_1
                    .iter()
                    .find(|c| c.0 == "mean_plus_radius_mm")
                    .unwrap();
                assert_eq!(m.2(r), r.mean_plus_radius_mm);
            }
        }
        assert!(paper_row("elsewhere", "top").is_none());
    }
}
