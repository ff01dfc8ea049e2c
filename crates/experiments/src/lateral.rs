//! The lateral accuracy experiment (sec. 6.1-6.2): register the aluminium block by its five
//! spheres, calibrate the drill and the robot base, drill the 24 channels under the scripted
//! operator, and measure every hole with the CMM at the top and the bottom face. The set-up
//! and each channel's loop are the session's ([`crate::setup`]).

use nalgebra::{Isometry3, Point3};
use otodrill_algorithms::calibration::{HandEyeMethod, HandEyeOptions};
use otodrill_algorithms::kalman::Components;
use otodrill_formats::system::SystemConfig;
use otodrill_runtime::procedure::State;
use otodrill_sim::link::{Direct, SimLink};
use otodrill_sim::lockstep::{Loopback, LoopbackError};
use otodrill_world::cmm::measure_hole;
use otodrill_world::phantom::{Block, lateral_block_from};
use otodrill_world::seam::SharedWorld;
use otodrill_world::streams::{Source, Streams};
use otodrill_world::world::World;
use rand_chacha::ChaCha8Rng;

use otodrill_session::prediction::{TargetPrediction, predict_targets};

use crate::setup::{Prepared, drill_channel, prepare};

/// Which pipeline to run: the paper's methods, or ours, component by component : the fusion's three improvements (`Components`), the calibration's (the robot base
/// by Park-Martin refined jointly by least squares instead of the classic closed form of
/// Tsai-Lenz), and a candidate for the control (the desired pose's own motion fed forward on
/// top of the PI, which alone lags a moving target). The feed-forward is not in
/// [`Pipeline::IMPROVED`]: `demo --compare` (seed 2010) measured it 0.004 to 0.02 mm worse in
/// mean + radius on three of the four faces and 0.004 mm better on the fourth, so ours keeps the
/// paper's PI.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Pipeline {
    pub fusion: Components,
    pub refined_hand_eye: bool,
    pub feed_forward: bool,
}

impl Pipeline {
    pub const PAPER: Self = Self {
        fusion: Components::PAPER,
        refined_hand_eye: false,
        feed_forward: false,
    };
    pub const IMPROVED: Self = Self {
        fusion: Components::ALL,
        refined_hand_eye: true,
        feed_forward: false,
    };

    /// The hand-eye calibration's options of this pipeline.
    pub fn hand_eye(self) -> HandEyeOptions {
        if self.refined_hand_eye {
            HandEyeOptions::default()
        } else {
            HandEyeOptions {
                method: HandEyeMethod::TsaiLenz,
                refine: false,
                ..HandEyeOptions::default()
            }
        }
    }
}

/// Which of the workstation's own estimates an experiment replaces by the simulation's truth
/// (the error budget switches a source off this way).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Ideal {
    /// The true drill tip and robot base instead of the calibrated ones.
    pub calibration: bool,
    /// The phantom's true pose instead of the pointer registration.
    pub registration: bool,
}

/// How an experiment runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RunOptions {
    pub pipeline: Pipeline,
    pub wire: Wire,
    pub ideal: Ideal,
}

impl RunOptions {
    /// `pipeline` over the real protocols on loopback, nothing idealised.
    pub fn new(pipeline: Pipeline) -> Self {
        Self {
            pipeline,
            wire: Wire::Loopback,
            ideal: Ideal::default(),
        }
    }
}

/// How the drilling reaches the devices: the world directly (virtual time, no protocol), or
/// every device behind its real protocol on loopback, in lockstep (the demo's way), as fast as
/// the machine allows or paced in real time.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wire {
    Direct,
    Loopback,
    LoopbackRealtime,
}

/// Opens the system's devices on `world` for drilling.
pub fn open_link(
    cfg: &SystemConfig,
    world: &SharedWorld,
    wire: Wire,
) -> Result<Box<dyn SimLink>, ExperimentError> {
    Ok(match wire {
        Wire::Direct => Box::new(Direct::new(world.clone())),
        Wire::Loopback => Box::new(Loopback::start(cfg, world.clone())?),
        Wire::LoopbackRealtime => Box::new(Loopback::start(cfg, world.clone())?.paced()),
    })
}

/// The numbers the workstation measured on the way (for the report).
#[derive(Debug, Clone, PartialEq)]
pub struct Preparation {
    pub fre_mm: f64,
    pub predicted_tre_mm: f64,
    pub tool_calibration_rms_mm: f64,
    pub hand_eye_residual_mm: f64,
    /// Calibrated minus true drill tip, mm (the simulation knows the truth).
    pub tcp_error_mm: f64,
}

/// The outcome of the lateral experiment.
#[derive(Debug, Clone, PartialEq)]
pub struct LateralResult {
    pub preparation: Preparation,
    /// Per drilled hole, CMM centre minus planned point, block frame x, y (mm).
    pub top: Vec<[f64; 2]>,
    pub bottom: Vec<[f64; 2]>,
    /// Holes the loop did not finish, with the reason.
    pub failed: Vec<(String, String)>,
    /// Per measured deviation (in the same order), the error predicted before drilling where
    /// the planned line meets the top and the bottom face (from what the workstation measured).
    pub predicted_top: Vec<TargetPrediction>,
    pub predicted_bottom: Vec<TargetPrediction>,
}

/// Why the experiment could not run.
#[derive(Debug, thiserror::Error)]
pub enum ExperimentError {
    #[error("the set-up")]
    Setup(#[from] otodrill_session::setup::SetupError),
    #[error("the devices")]
    Station(#[from] otodrill_session::station::StationError),
    #[error("the loop")]
    Drill(#[from] otodrill_session::drill::DrillError),
    #[error(transparent)]
    Roles(#[from] otodrill_session::roles::MissingRole),
    #[error("the world")]
    World(#[from] otodrill_world::world::WorldError),
    #[error("no phantom is mounted in the world")]
    NoPhantom,
    #[error("a planned channel has no length")]
    Channel,
    #[error("the recording: {0}")]
    Record(String),
    #[error("the prediction")]
    Prediction(#[from] otodrill_algorithms::prediction::PredictionError),
    #[error("the devices on loopback")]
    Loopback(#[from] LoopbackError),
}

/// Runs the lateral experiment on `cfg`'s system with `seed`, drilling `holes` of the 24
/// (all when `None`). `progress` is called after each hole.
pub fn run_lateral(
    cfg: &SystemConfig,
    seed: u64,
    opts: &RunOptions,
    holes: Option<usize>,
    mut progress: impl FnMut(usize, usize),
) -> Result<LateralResult, ExperimentError> {
    let shared = SharedWorld::new(World::from_system(cfg, seed)?);
    let block = lateral_block_from(&cfg.sim.phantoms.lateral);
    shared.lock().mount(block.clone());
    let mut link = open_link(cfg, &shared, opts.wire)?;
    // Image space of the lateral experiment: the block's own frame, spheres by calliper.
    let img = crate::lateral::calliper_spheres(cfg, &block, seed);
    let targets: Vec<Point3<f64>> = block.channels.iter().map(|c| c.target).collect();
    let p: Prepared = prepare(
        link.as_mut(),
        cfg,
        opts,
        (&img, &Isometry3::identity()),
        &targets,
        seed,
    )?;
    let n = holes
        .unwrap_or(block.channels.len())
        .min(block.channels.len());
    let measured = p.measured(cfg);
    let at_face = |z: f64| -> Vec<(Point3<f64>, Point3<f64>)> {
        let along = |c: &otodrill_world::phantom::PlannedChannel| {
            let f = face_point(c, z);
            (f - (c.target - c.entry).normalize(), f)
        };
        block.channels.iter().take(n).map(along).collect()
    };
    let mut result = LateralResult {
        preparation: p.prep.clone(),
        top: Vec::new(),
        bottom: Vec::new(),
        failed: Vec::new(),
        predicted_top: predict_targets(&measured, &img, &at_face(0.0))?,
        predicted_bottom: predict_targets(&measured, &img, &at_face(-block.size_mm[2]))?,
    };
    for (k, c) in block.channels.iter().take(n).enumerate() {
        let s = drill_channel(link.as_mut(), cfg, &p, c.entry, c.target)?;
        if s.final_state != State::Done {
            result.failed.push((
                c.name.to_string(),
                s.stopped_by.unwrap_or("timeout").to_string(),
            ));
        }
        progress(k + 1, n);
    }
    drop(link);
    let probe_mm = cfg.sim.phantoms.lateral.cmm_probe_error_mm;
    let mut rng = Streams::new(seed).stream(Source::Cmm);
    measure(&shared.lock(), &block, n, probe_mm, &mut rng, &mut result);
    Ok(result)
}

/// The lateral block's sphere positions as the calliper measured them: the image space.
pub fn calliper_spheres(cfg: &SystemConfig, block: &Block, seed: u64) -> Vec<Point3<f64>> {
    let l = &cfg.sim.phantoms.lateral;
    let mut rng = Streams::new(seed).stream(Source::Calliper);
    block.measured_spheres(l.calliper_resolution_mm, l.calliper_error_mm, &mut rng)
}

/// Where the planned line of `c` meets the plane `z` of the block's frame.
fn face_point(c: &otodrill_world::phantom::PlannedChannel, z: f64) -> Point3<f64> {
    let d = c.target - c.entry;
    c.entry + d * ((z - c.entry.z) / d.z)
}

/// The CMM's deviations at both faces, block frame; a hole the drill did not reach at a face
/// has no deviation there, and its prediction is dropped with it.
fn measure(
    world: &World,
    block: &Block,
    n: usize,
    probe_mm: f64,
    rng: &mut ChaCha8Rng,
    r: &mut LateralResult,
) {
    let Some(m) = world.phantom() else { return };
    let (mut top, mut bottom) = (Vec::new(), Vec::new());
    for (k, c) in block.channels.iter().take(n).enumerate() {
        let planned = |z: f64| face_point(c, z).xy();
        for (z, out, predicted) in [
            (0.0, &mut r.top, &mut top),
            (-block.size_mm[2], &mut r.bottom, &mut bottom),
        ] {
            if let Some(h) = measure_hole(&m.cuts, z, planned(z), 5.0, probe_mm, rng) {
                let d = h.centre - planned(z);
                out.push([d.x, d.y]);
                predicted.push(k);
            }
        }
    }
    let keep = |all: &[TargetPrediction], ks: &[usize]| {
        ks.iter().filter_map(|k| all.get(*k).copied()).collect()
    };
    r.predicted_top = keep(&r.predicted_top, &top);
    r.predicted_bottom = keep(&r.predicted_bottom, &bottom);
}
