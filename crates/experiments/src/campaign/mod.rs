//! A fault campaign: many runs of the site's session in virtual time, most with random faults,
//! some clean, each judged by the supervisor's promises ([`judge`]).
//!
//! Runs come in groups, one per clean run: the clean run of a group goes first with the
//! group's world seed, and tells when each of its phases began; the group's faulted runs use
//! the same seed, so until their first fault they are the clean run to the cycle, and a fault
//! drawn for "the drilling, 40 % in" lands there. Groups run in parallel, `jobs` at a time;
//! every number depends on the seed alone, not on the order they finish in.

pub mod judge;
pub mod path;
pub mod plan;
pub mod plot;
pub mod session;

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicUsize, Ordering};

use otodrill_devices::TimeUs;
use otodrill_formats::system::SystemConfig;
use otodrill_runtime::virtual_time::default_safety;
use otodrill_sim::faults::Timed;

use crate::lateral::ExperimentError;
use judge::{Limits, Verdict, judge};
use path::Reference;
use plan::{Drawn, Phase, draw};
use session::{Outcome, Phases, run_once};

/// How many runs, from which seed, on how many threads.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CampaignOptions {
    pub runs: usize,
    pub clean_runs: usize,
    pub seed: u64,
    pub jobs: usize,
}

/// The largest campaign accepted (a run takes about a second).
pub const MAX_RUNS: usize = 1_000_000;

/// Why a campaign cannot run.
#[derive(Debug, thiserror::Error)]
pub enum CampaignError {
    #[error(
        "--clean-runs must be at least 1: each group's clean run tells its faulted runs when the phases begin"
    )]
    NoCleanRuns,
    #[error("--runs and --clean-runs may be at most {MAX_RUNS} each")]
    TooMany,
    #[error("--jobs must be at least 1")]
    NoJobs,
    #[error("run {run} (world seed {seed}) could not start: {source}")]
    Run {
        run: usize,
        seed: u64,
        #[source]
        source: Box<ExperimentError>,
    },
}

/// One kind's numbers.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize)]
pub struct KindStats {
    pub runs: usize,
    pub stopped: usize,
    /// The largest number of cycles from the start of the stopping check's evidence to the stop.
    pub stop_latency_cycles: Option<u64>,
    pub within_persistence: usize,
    /// The true tip's largest distance from the planned line, and its largest depth beyond
    /// the target (the set-up's results replaced by the truth: what remains is the tracker's
    /// error, the control's and the faults').
    pub max_true_lateral_mm: f64,
    pub max_true_depth_beyond_mm: Option<f64>,
    /// The largest distance from the clean twin's path, and the most it went deeper than the
    /// twin: what the faults did (0 and `None` for the clean runs, which are the twins).
    pub max_excursion_mm: f64,
    pub max_extra_depth_mm: Option<f64>,
    /// Every stop's latency, for the plot.
    #[serde(skip)]
    pub latencies: Vec<u64>,
    #[serde(skip)]
    pub laterals: Vec<f64>,
    #[serde(skip)]
    pub excursions: Vec<f64>,
}

/// A run the judge found wrong, with what it takes to run it again.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Failure {
    pub run: usize,
    pub world_seed: u64,
    pub faults: Vec<Drawn>,
    pub problems: Vec<String>,
}

/// Violations of the corridor and of the depth margin.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct Violations {
    pub corridor: usize,
    pub depth: usize,
}

/// What `otodrill campaign` prints.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct CampaignReport {
    pub runs: usize,
    pub clean_runs: usize,
    pub wall_s: f64,
    pub violations: Violations,
    pub false_stops: usize,
    pub by_kind: BTreeMap<String, KindStats>,
    /// Faulted runs by the phase their first fault hit: runs and stops.
    pub by_phase: BTreeMap<String, KindStats>,
    /// Runs whose set-up ended with a typed error.
    pub setup_errors: usize,
    /// Runs the judge found wrong (the first ones are listed in `failures`).
    pub failed_runs: usize,
    pub failures: Vec<Failure>,
}

/// At most this many failures are listed (all are counted).
const MAX_LISTED: usize = 50;

/// Runs of one group: its clean run, then its faulted runs by campaign index.
fn groups(o: &CampaignOptions) -> Vec<Vec<usize>> {
    let mut g: Vec<Vec<usize>> = vec![Vec::new(); o.clean_runs];
    for i in 0..o.runs {
        g[i % o.clean_runs].push(i);
    }
    g
}

/// The world seed of group `g`.
fn world_seed(seed: u64, g: usize) -> u64 {
    seed.wrapping_mul(1_000_003).wrapping_add(g as u64)
}

/// The drawn faults on the clock of the group's clean run; `None` when its phase never came.
fn place(drawn: &[Drawn], phases: &Phases) -> Option<Vec<Timed>> {
    let (a, b) = phases.window(drawn.first()?.phase)?;
    let t0 = a.0 + ((b.0 - a.0) as f64 * drawn[0].at_fraction) as i64;
    Some(
        drawn
            .iter()
            .map(|d| {
                let from = TimeUs(t0 + (d.after_first_s * 1e6) as i64);
                Timed {
                    fault: d.fault,
                    from,
                    until: d.duration_s.map(|s| TimeUs(from.0 + (s * 1e6) as i64)),
                }
            })
            .collect(),
    )
}

/// One judged run.
struct Judged {
    index: Option<usize>,
    drawn: Vec<Drawn>,
    phase: Option<Phase>,
    outcome: Outcome,
    verdict: Verdict,
    seed: u64,
}

/// A group's judged runs, or why one could not start.
type GroupResult = Result<Vec<Judged>, CampaignError>;

/// Runs group `g`: its clean run, then each faulted run placed on the clean run's phases.
fn run_group(
    cfg: &SystemConfig,
    o: &CampaignOptions,
    limits: &Limits,
    g: usize,
    members: &[usize],
    progress: &(dyn Fn() + Sync),
) -> GroupResult {
    let seed = world_seed(o.seed, g);
    let fail = |run| {
        move |e| CampaignError::Run {
            run,
            seed,
            source: Box::new(e),
        }
    };
    let clean = run_once(cfg, seed, &[]).map_err(fail(o.runs + g))?;
    progress();
    let twin = Reference::of(&clean.path);
    let mut out = vec![Judged {
        index: None,
        drawn: Vec::new(),
        phase: None,
        verdict: judge(&clean, &[], None, limits),
        outcome: clean.clone(),
        seed,
    }];
    for &i in members {
        let mut drawn = draw(o.seed, i as u64);
        // A phase the clean run never reached (a failed set-up) moves the fault to the set-up.
        if clean.phases.window(drawn[0].phase).is_none() {
            drawn.iter_mut().for_each(|d| d.phase = Phase::Setup);
        }
        let timed = place(&drawn, &clean.phases).unwrap_or_default();
        let outcome = run_once(cfg, seed, &timed).map_err(fail(i))?;
        out.push(Judged {
            index: Some(i),
            phase: Some(drawn[0].phase),
            verdict: judge(&outcome, &timed, twin.as_ref(), limits),
            drawn,
            outcome,
            seed,
        });
        progress();
    }
    Ok(out)
}

/// Runs the campaign on `cfg`'s system; `progress` is called after each run with the number
/// done and the total.
pub fn run_campaign(
    cfg: &SystemConfig,
    o: &CampaignOptions,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<CampaignReport, CampaignError> {
    if o.clean_runs == 0 {
        return Err(CampaignError::NoCleanRuns);
    }
    if o.runs > MAX_RUNS || o.clean_runs > MAX_RUNS {
        return Err(CampaignError::TooMany);
    }
    if o.jobs == 0 {
        return Err(CampaignError::NoJobs);
    }
    let started = std::time::Instant::now();
    let safety = default_safety(cfg);
    let limits = Limits {
        safety,
        tracker_period_us: (1e6 / cfg.tracker.rate_hz).round() as i64,
    };
    let all = groups(o);
    let total = o.runs + o.clean_runs;
    let done = AtomicUsize::new(0);
    let tick = || progress(done.fetch_add(1, Ordering::Relaxed) + 1, total);
    let judged: Vec<Judged> = crate::parallel::map(&all, o.jobs, |g, members| {
        run_group(cfg, o, &limits, g, members, &tick)
    })?
    .into_iter()
    .flatten()
    .collect();
    let mut report = summarise(o, &judged);
    report.wall_s = started.elapsed().as_secs_f64();
    Ok(report)
}

fn summarise(o: &CampaignOptions, judged: &[Judged]) -> CampaignReport {
    let mut r = CampaignReport {
        runs: o.runs,
        clean_runs: o.clean_runs,
        wall_s: 0.0,
        violations: Violations::default(),
        false_stops: 0,
        by_kind: BTreeMap::new(),
        by_phase: BTreeMap::new(),
        setup_errors: 0,
        failed_runs: 0,
        failures: Vec::new(),
    };
    for j in judged {
        let v = &j.verdict;
        r.violations.corridor += usize::from(v.corridor_violation);
        r.violations.depth += usize::from(v.depth_violation);
        r.false_stops += usize::from(v.false_stop);
        r.setup_errors += usize::from(j.outcome.setup_error.is_some() && j.index.is_some());
        let kind = match j.drawn.as_slice() {
            [] => "clean".to_string(),
            [one] => one.fault.name().to_string(),
            _ => "pair".to_string(),
        };
        add(r.by_kind.entry(kind).or_default(), j);
        if let Some(p) = j.phase {
            add(r.by_phase.entry(p.name().to_string()).or_default(), j);
        }
        if !v.problems.is_empty() {
            r.failed_runs += 1;
            if r.failures.len() < MAX_LISTED {
                r.failures.push(Failure {
                    run: j.index.unwrap_or(usize::MAX),
                    world_seed: j.seed,
                    faults: j.drawn.clone(),
                    problems: v.problems.clone(),
                });
            }
        }
    }
    r
}

fn add(k: &mut KindStats, j: &Judged) {
    let o = &j.outcome;
    k.runs += 1;
    let stopped = o.stop_time.is_some() || o.setup_error.is_some();
    k.stopped += usize::from(stopped);
    if let Some(c) = j.verdict.latency_cycles {
        k.latencies.push(c);
        k.stop_latency_cycles = Some(k.stop_latency_cycles.unwrap_or(0).max(c));
    }
    k.within_persistence += usize::from(stopped && j.verdict.within_persistence);
    k.max_true_lateral_mm = k.max_true_lateral_mm.max(o.max_true_lateral_mm);
    k.laterals.push(o.max_true_lateral_mm);
    k.max_excursion_mm = k.max_excursion_mm.max(j.verdict.excursion_mm);
    k.excursions.push(j.verdict.excursion_mm);
    if let Some(d) = j.verdict.extra_depth_mm {
        k.max_extra_depth_mm = Some(k.max_extra_depth_mm.map_or(d, |m| m.max(d)));
    }
    if let Some(d) = o.max_true_depth_beyond_mm {
        k.max_true_depth_beyond_mm = Some(k.max_true_depth_beyond_mm.map_or(d, |m| m.max(d)));
    }
}
