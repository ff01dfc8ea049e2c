//! A drilling in virtual time with faults injected (issue 5, item 9): what stopped the robot,
//! how soon after the workstation had evidence, and how far the true drill tip went.
//!
//! Faults that corrupt a message enter as bytes through the device's codec. Over the loopback
//! link (the default) the robot simulator sends a damaged datagram in place of its state
//! (`robot-garbage`), the tracker simulator a frame with a NaN in a pose (`nan-pose`), and a
//! silent device is not stepped; the workstation's own drivers refuse what they cannot decode.
//! Over the direct link the same bytes go through the codecs and the message is dropped.

use nalgebra::{Isometry3, Point3};
use otodrill_devices::{MarkerId, TimeUs};
use otodrill_formats::system::SystemConfig;
use std::path::Path;

use otodrill_runtime::link::WireFaults;
use otodrill_runtime::procedure::State;
use otodrill_runtime::record::Recorder;
use otodrill_runtime::virtual_time::{run, steady_operator};
use otodrill_world::phantom::lateral_block_from;
use otodrill_world::seam::SharedWorld;
use otodrill_world::world::World;

use crate::lateral::{
    ExperimentError, Pipeline, Prepared, RunOptions, Wire, drill_setup, open_link, prepare, station,
};

/// A fault and when it starts; `duration_s` where it ends by itself.
#[derive(Debug, Clone, PartialEq)]
pub struct Injection {
    pub fault: Fault,
    pub at_s: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub enum Fault {
    OccludeTool(Option<f64>),
    OccludeBase(Option<f64>),
    OccludePatient(Option<f64>),
    RobotSilent,
    TrackerSilent,
    PatientJump(f64),
    RobotGarbage,
    NanPose,
}

impl Injection {
    /// `FAULT@SECONDS`, e.g. `occlude-tool:0.5@12`, `patient-jump:2@10`, `robot-silent@8`.
    pub fn parse(s: &str) -> Result<Self, String> {
        let (f, at) = s
            .rsplit_once('@')
            .ok_or_else(|| format!("{s:?}: expected FAULT@SECONDS"))?;
        let at_s: f64 = at
            .parse()
            .map_err(|_| format!("{s:?}: {at:?} is not a time in seconds"))?;
        let (name, arg) = f.split_once(':').map_or((f, None), |(n, a)| (n, Some(a)));
        let num = |a: Option<&str>| {
            a.map(|v| {
                v.parse::<f64>()
                    .map_err(|_| format!("{s:?}: {v:?} is not a number"))
            })
            .transpose()
        };
        let fault = match name {
            "occlude-tool" => Fault::OccludeTool(num(arg)?),
            "occlude-base" => Fault::OccludeBase(num(arg)?),
            "occlude-patient" => Fault::OccludePatient(num(arg)?),
            "robot-silent" => Fault::RobotSilent,
            "tracker-silent" => Fault::TrackerSilent,
            "patient-jump" => {
                Fault::PatientJump(num(arg)?.ok_or_else(|| format!("{s:?}: patient-jump:MM"))?)
            }
            "robot-garbage" => Fault::RobotGarbage,
            "nan-pose" => Fault::NanPose,
            _ => {
                return Err(format!(
                    "{s:?}: unknown fault; one of occlude-tool, occlude-base, occlude-patient, robot-silent, tracker-silent, patient-jump:MM, robot-garbage, nan-pose"
                ));
            }
        };
        if !(at_s.is_finite() && at_s >= 0.0) {
            return Err(format!("{s:?}: the time must be >= 0"));
        }
        Ok(Self { fault, at_s })
    }
}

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
    let img = block.measured_spheres(cfg.sim.phantoms.lateral.calliper_resolution_mm);
    let (entry, target) =
        plan.unwrap_or_else(|| (block.channels[10].entry, block.channels[10].target));
    let mut link = open_link(cfg, &shared, wire)?;
    let opts = RunOptions {
        wire,
        ..RunOptions::new(Pipeline::IMPROVED)
    };
    let Prepared {
        prep,
        setup0,
        config,
        ..
    } = prepare(
        &mut station(link.as_mut(), cfg)?,
        cfg,
        &opts,
        (&img, &Isometry3::identity()),
        &block.spheres,
        &[target],
    )?;
    let world = shared.lock();
    let (mut lp, script_start) = drill_setup(&world, &config, &setup0, &prep, entry, target)?;
    let start = world.now();
    drop(world);
    let mut recorder = record
        .map(|path| Recorder::create(path, lp.config(), lp.setup(), lp.procedure()))
        .transpose()
        .map_err(|e| ExperimentError::Record(e.to_string()))?;
    let at = |s: f64| TimeUs(start.0 + (s * 1e6) as i64);
    let mut applied = vec![false; faults.len()];
    let fault_at = faults.iter().map(|f| at(f.at_s)).min();
    let mut operator = steady_operator(script_start, 1.0);
    let until = TimeUs(start.0 + 300_000_000);
    let s = run(
        link.as_mut(),
        &mut lp,
        &mut operator,
        (entry, target),
        until,
        recorder.as_mut(),
        |w, t| {
            let mut wire = WireFaults::default();
            if let Some(w) = w {
                for (k, f) in faults.iter().enumerate() {
                    inject(w, t, at(f.at_s), &f.fault, &mut applied[k], &mut wire);
                }
            }
            wire
        },
    );
    if let Some(e) = s.record_error.clone() {
        return Err(ExperimentError::Record(e));
    }
    recorder
        .map(Recorder::finish)
        .transpose()
        .map_err(|e| ExperimentError::Record(e.to_string()))?;
    let cycle_s = config.cycle_us as f64 * 1e-6;
    // The first cycle at or after the fault in which the workstation held evidence of it.
    let evidence_time = fault_at.and_then(|f| s.evidence.iter().copied().find(|e| *e >= f));
    let stop_time_s = s.stop_time.map(|t| t.since(start) as f64 * 1e-6);
    let fault_time_s = fault_at.map(|t| t.since(start) as f64 * 1e-6);
    let cycles_fault_to_stop = match (evidence_time, s.stop_time) {
        (Some(e), Some(st)) => Some((st.since(e).max(0) as f64 / (cycle_s * 1e6)).round() as u64),
        _ => None,
    };
    let target_error_mm = (s.final_state == State::Done)
        .then(|| s.deepest_tip.map_or(f64::NAN, |tip| (tip - target).norm()));
    Ok(FaultRun {
        final_state: s.final_state,
        stopped_by: s.stopped_by,
        fault_time_s,
        stop_time_s,
        cycles_fault_to_stop,
        max_lateral_deviation_mm: s.max_lateral_deviation_mm,
        max_depth_beyond_target_mm: Some(s.max_depth_beyond_target_mm).filter(|d| d.is_finite()),
        target_error_mm,
    })
}

/// Applies one fault at cycle time `t` (it starts at `at`): to the world, or as a wire fault.
fn inject(
    w: &mut World,
    t: TimeUs,
    at: TimeUs,
    fault: &Fault,
    applied: &mut bool,
    wire: &mut WireFaults,
) {
    if t < at {
        return;
    }
    let until = |d: &Option<f64>| d.map_or(TimeUs(i64::MAX), |d| TimeUs(at.0 + (d * 1e6) as i64));
    let occlude = |w: &mut World, name: &str, d: &Option<f64>| {
        w.tracker_mut()
            .occlude(&MarkerId(name.into()), at, until(d))
    };
    let first = !*applied;
    *applied = true;
    match fault {
        Fault::OccludeTool(d) if first => occlude(w, "drill", d),
        Fault::OccludeBase(d) if first => occlude(w, "robot-base", d),
        Fault::OccludePatient(d) if first => occlude(w, "patient", d),
        Fault::PatientJump(mm) if first => {
            w.patient_mut()
                .push(t, Isometry3::translation(*mm, 0.0, 0.0), 50_000)
        }
        Fault::RobotSilent => wire.robot_silent = true,
        Fault::TrackerSilent => wire.tracker_silent = true,
        Fault::RobotGarbage => wire.robot_garbage = true,
        Fault::NanPose => wire.nan_pose = true,
        _ => {}
    }
}
