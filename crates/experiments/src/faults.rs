//! A drilling in virtual time with faults injected: what stopped the robot,
//! how soon after the workstation had evidence, and how far the true drill tip went.
//!
//! Faults that corrupt a message enter as bytes through the device's codec. Over the loopback
//! link (the default) the robot simulator sends a damaged datagram in place of its state
//! (`robot-garbage`), the tracker simulator a frame with a NaN in a pose (`nan-pose`), and a
//! silent device is not stepped; the workstation's own drivers refuse what they cannot decode.
//! Over the direct link the same bytes go through the codecs and the message is dropped.

use nalgebra::{Isometry3, Point3};
use otodrill_devices::TimeUs;
use otodrill_formats::system::SystemConfig;
use std::path::Path;

use otodrill_runtime::procedure::State;
use otodrill_runtime::record::{CycleRecorder, Recorder};
use otodrill_runtime::virtual_time::{run, steady_operator};
use otodrill_sim::faults::Schedule;
pub use otodrill_sim::faults::{Fault, Injection};
use otodrill_sim::truth::{Both, Truth};
use otodrill_world::phantom::lateral_block_from;
use otodrill_world::seam::SharedWorld;
use otodrill_world::world::World;

use crate::lateral::{ExperimentError, Pipeline, RunOptions, Wire, open_link};
use crate::setup::{channel_loop, prepare};

/// What `otodrill sim run` prints.
#[derive(Debug, Clone, PartialEq)]
pub struct FaultRun {
    pub final_state: State,
    pub stopped_by: Option<&'static str>,
    pub fault_time_s: Option<f64>,
    pub stop_time_s: Option<f64>,
    pub cycles_fault_to_stop: Option<u64>,
    pub max_lateral_deviation_mm: f64,
    /// `None` when the drill never entered the material.
    pub max_depth_beyond_target_mm: Option<f64>,
    pub target_error_mm: Option<f64>,
}

/// Drills one channel (`plan` in the block's frame, default hole H33) with `faults`, over
/// `wire`; with `record`, the loop's inputs and outputs go into that MCAP file.
pub fn run_with_faults(
    cfg: &SystemConfig,
    seed: u64,
    plan: Option<(Point3<f64>, Point3<f64>)>,
    faults: &[Injection],
    wire: Wire,
    record: Option<&Path>,
) -> Result<FaultRun, ExperimentError> {
    let shared = SharedWorld::new(World::from_system(cfg, seed)?);
    let block = lateral_block_from(&cfg.sim.phantoms.lateral);
    shared.lock().mount(block.clone());
    let img = crate::lateral::calliper_spheres(cfg, &block, seed);
    let (entry, target) =
        plan.unwrap_or_else(|| (block.channels[10].entry, block.channels[10].target));
    let mut link = open_link(cfg, &shared, wire)?;
    let opts = RunOptions {
        wire,
        ..RunOptions::new(Pipeline::IMPROVED)
    };
    let p = prepare(
        link.as_mut(),
        cfg,
        &opts,
        (&img, &Isometry3::identity()),
        &[target],
        seed,
    )?;
    let (mut lp, start) = channel_loop(link.as_mut(), cfg, &p, entry, target)?;
    let mut recorder = record
        .map(|path| Recorder::create(path, lp.config(), lp.setup(), lp.procedure()))
        .transpose()
        .map_err(|e| ExperimentError::Record(e.to_string()))?;
    let mut schedule = Schedule::new(shared.clone(), link.faults().clone(), start, faults);
    let fault_at = schedule.first();
    let mut truth = Truth::new(shared.clone(), (entry, target));
    let mut operator = steady_operator(start, 1.0);
    let until = TimeUs(start.0 + 300_000_000);
    let s = run(
        link.as_link(),
        &mut lp,
        &mut operator,
        until,
        recorder.as_mut().map(|r| r as &mut dyn CycleRecorder),
        &mut Both(&mut schedule, &mut truth),
    );
    if let Some(e) = s.record_error.clone() {
        return Err(ExperimentError::Record(e));
    }
    recorder
        .map(Recorder::finish)
        .transpose()
        .map_err(|e| ExperimentError::Record(e.to_string()))?;
    let cycle_s = p.config.cycle_us as f64 * 1e-6;
    // The first cycle at or after the fault in which the workstation held evidence of it.
    let evidence_time = fault_at.and_then(|f| s.evidence.iter().copied().find(|e| *e >= f));
    let stop_time_s = s.stop_time.map(|t| t.since(start) as f64 * 1e-6);
    let fault_time_s = fault_at.map(|t| t.since(start) as f64 * 1e-6);
    let cycles_fault_to_stop = match (evidence_time, s.stop_time) {
        (Some(e), Some(st)) => Some((st.since(e).max(0) as f64 / (cycle_s * 1e6)).round() as u64),
        _ => None,
    };
    let target_error_mm =
        (s.final_state == State::Done).then(|| truth.target_error_mm().unwrap_or(f64::NAN));
    Ok(FaultRun {
        final_state: s.final_state,
        stopped_by: s.stopped_by,
        fault_time_s,
        stop_time_s,
        cycles_fault_to_stop,
        max_lateral_deviation_mm: truth.max_lateral_deviation_mm,
        max_depth_beyond_target_mm: truth.depth_beyond_target_mm(),
        target_error_mm,
    })
}
