//! The lateral accuracy experiment (sec. 6.1-6.2): register the aluminium block by its five
//! spheres, calibrate the drill and the robot base, drill the 24 channels under the scripted
//! operator, and measure every hole with the CMM at the top and the bottom face.

use nalgebra::{Isometry3, Point3, Vector3};
use otodrill_algorithms::calibration::{HandEyeMethod, HandEyeOptions};
use otodrill_algorithms::kalman::{Components, FusionConfig};
use otodrill_algorithms::registration::predicted_tre_rms;
use otodrill_algorithms::trajectory::Channel;
use otodrill_devices::TimeUs;
use otodrill_formats::system::{SystemConfig, TrackerKind};
use otodrill_geometry::Transform;
use otodrill_geometry::frames::{Base, Img, Pat, Rob, Tcp, Tool};
use otodrill_runtime::cycle::{ControlLoop, LoopConfig, Setup};
use otodrill_runtime::procedure::{Event, Procedure, QualityGates, State};
use otodrill_runtime::virtual_time::{
    RunSummary, fusion_from_static, loop_config, run, steady_operator,
};
use otodrill_sim::link::{Direct, SimLink};
use otodrill_sim::lockstep::{Loopback, LoopbackError};
use otodrill_world::cmm::measure_hole;
use otodrill_world::phantom::lateral_block_from;
use otodrill_world::seam::SharedWorld;
use otodrill_world::world::World;
use rand::SeedableRng;

use crate::prediction::{Measured, TargetPrediction, predict_targets};
use crate::procedures::{self as p, Bodies, ProcedureError};
use crate::station::Station;

/// Which pipeline to run: the paper's methods, or ours, component by component : the fusion's three improvements (`Components`), the calibration's (the robot base
/// by Park-Martin refined jointly by least squares instead of the classic closed form of
/// Tsai-Lenz), and a candidate for the control (the desired pose's own motion fed forward on
/// top of the PI, which alone lags a moving target). The feed-forward is not in
/// [`Pipeline::IMPROVED`]: `demo --compare` measured it worse on the Vanderbilt system's 40 ms
/// cycle (+0.07 mm mean + radius at the bottom face, seed 2010), so ours keeps the paper's PI.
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
    /// Per hole drilled, the error predicted before drilling where the planned line meets
    /// the top and the bottom face (from what the workstation measured).
    pub predicted_top: Vec<TargetPrediction>,
    pub predicted_bottom: Vec<TargetPrediction>,
}

/// Why the experiment could not run.
#[derive(Debug, thiserror::Error)]
pub enum ExperimentError {
    #[error(transparent)]
    Procedure(#[from] ProcedureError),
    #[error("the world: {0}")]
    World(#[from] otodrill_world::world::WorldError),
    #[error("the procedure refused a step: {0}")]
    Refused(#[from] otodrill_runtime::procedure::Refused),
    #[error("no static recording for the fusion's noise")]
    Noise,
    #[error("bad safety limits: {0}")]
    Limits(#[from] otodrill_runtime::safety::BadLimit),
    #[error("the recording: {0}")]
    Record(String),
    #[error("the prediction: {0}")]
    Prediction(#[from] otodrill_algorithms::prediction::PredictionError),
    #[error("the devices on loopback: {0}")]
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
    let img = block.measured_spheres(cfg.sim.phantoms.lateral.calliper_resolution_mm);
    let targets: Vec<Point3<f64>> = block.channels.iter().map(|c| c.target).collect();
    let Prepared {
        prep,
        setup0,
        config,
        ..
    } = prepare(
        &mut station(link.as_mut(), cfg),
        cfg,
        opts,
        (&img, &Isometry3::identity()),
        &block.spheres,
        &targets,
    )?;
    let n = holes
        .unwrap_or(block.channels.len())
        .min(block.channels.len());
    let mut result = LateralResult {
        preparation: prep.clone(),
        top: Vec::new(),
        bottom: Vec::new(),
        failed: Vec::new(),
        predicted_top: Vec::new(),
        predicted_bottom: Vec::new(),
    };
    let measured = Measured::new(&prep, cfg.tracker.kind, &config.fusion);
    let at_face = |z: f64| -> Vec<(Point3<f64>, Point3<f64>)> {
        let along = |c: &otodrill_world::phantom::PlannedChannel| {
            let p = face_point(c, z);
            (p - (c.target - c.entry).normalize(), p)
        };
        block.channels.iter().take(n).map(along).collect()
    };
    result.predicted_top = predict_targets(&measured, &img, &at_face(0.0))?;
    result.predicted_bottom = predict_targets(&measured, &img, &at_face(-block.size_mm[2]))?;
    for (k, c) in block.channels.iter().take(n).enumerate() {
        let s = drill_channel(link.as_mut(), &config, &setup0, &prep, c.entry, c.target)?;
        if s.final_state != State::Done {
            result.failed.push((
                c.name.to_string(),
                s.stopped_by.unwrap_or("timeout").to_string(),
            ));
        }
        progress(k + 1, n);
    }
    drop(link);
    measure(&shared.lock(), &block, n, &mut result);
    Ok(result)
}

/// The fusion's configuration: R from a static recording through the tracker (2 s, the
/// robot holding), the paper's filter or ours.
pub fn fusion(
    st: &mut Station,
    setup: &Setup,
    cfg: &SystemConfig,
    pipeline: Pipeline,
) -> Result<FusionConfig, ExperimentError> {
    let frames = st.record(2_000_000);
    let f = fusion_from_static(&frames, &setup.markers, &setup.tool_t_tcp, cfg)
        .ok_or(ExperimentError::Noise)?;
    Ok(f.with(pipeline.fusion))
}

/// What the preparation before drilling established through the devices.
pub struct Prepared {
    pub calibrated: Calibrated,
    pub prep: Preparation,
    /// The loop's setup without a channel yet.
    pub setup0: Setup,
    pub config: LoopConfig,
}

/// A station on `link`, one robot cycle per step.
pub fn station<'a>(link: &'a mut dyn SimLink, cfg: &SystemConfig) -> Station<'a> {
    let cycle_us = (cfg.robot.cycle_ms * 1e3).round() as i64;
    Station::new(link, cycle_us)
}

/// Calibrates (pointer, drill, robot base), registers the mounted block by its spheres
/// (`img`: their image coordinates, and where the block lies in image space), and measures the
/// fusion's noise, all through `st`; `targets` (image space) are where the TRE is predicted.
pub fn prepare(
    st: &mut Station,
    cfg: &SystemConfig,
    opts: &RunOptions,
    (img, img_t_block): (&[Point3<f64>], &Isometry3<f64>),
    spheres_block: &[Point3<f64>],
    targets: &[Point3<f64>],
) -> Result<Prepared, ExperimentError> {
    let b = Bodies::default();
    let cal = calibrate(st, cfg, &b, opts.pipeline)?;
    let cal = idealised(cal, &st.world(), opts.ideal);
    let truth = p::block_points_in_cam(&st.world(), spheres_block);
    let reg = p::register_spheres(st, &b, &cal.pointer_tip, img, &truth)?;
    let prep = preparation(&cal, reg.fre_rms_mm, img, targets)?;
    let registration = reg.fixed_t_moving.inverse();
    let pat_t_img = registered_in(registration, &st.world(), opts.ideal, img_t_block);
    let setup0 = base_setup(&cal, pat_t_img, &b);
    let config = LoopConfig {
        feed_forward: opts.pipeline.feed_forward,
        ..loop_config(cfg, fusion(st, &setup0, cfg, opts.pipeline)?)
    };
    Ok(Prepared {
        calibrated: cal,
        prep,
        setup0,
        config,
    })
}

/// The calibration, or with `ideal.calibration` the scene's true drill tip and robot base
/// (the procedures still ran, so the simulation's random streams are the same either way).
pub fn idealised(mut c: Calibrated, world: &World, ideal: Ideal) -> Calibrated {
    if ideal.calibration {
        c.tool_t_tcp = Transform::from_isometry(world.scene().tool_t_tcp);
        c.rob_t_base = Transform::from_isometry(world.scene().rob_t_base);
        c.tcp_error_mm = 0.0;
    }
    c
}

/// The registration `pat_t_img`, or with `ideal.registration` the mounted phantom's true one
/// (image space in which the block sits at `img_t_block`).
pub fn registered_in(
    pat_t_img: Transform<Pat, Img>,
    world: &World,
    ideal: Ideal,
    img_t_block: &Isometry3<f64>,
) -> Transform<Pat, Img> {
    match world.phantom().filter(|_| ideal.registration) {
        Some(m) => Transform::from_isometry(m.pat_t_block * img_t_block.inverse()),
        None => pat_t_img,
    }
}

/// The numbers of the preparation, with the TRE predicted at the worst target.
pub fn preparation(
    c: &Calibrated,
    fre_mm: f64,
    fiducials_img: &[Point3<f64>],
    targets_img: &[Point3<f64>],
) -> Result<Preparation, ExperimentError> {
    let fle = otodrill_algorithms::registration::fle_from_fre(fre_mm, fiducials_img.len())
        .map_err(ProcedureError::from)?;
    let predicted_tre_mm = targets_img
        .iter()
        .map(|t| predicted_tre_rms(fiducials_img, fle, t).unwrap_or(f64::INFINITY))
        .fold(0.0, f64::max);
    Ok(Preparation {
        fre_mm,
        predicted_tre_mm,
        tool_calibration_rms_mm: c.tool_rms_mm,
        hand_eye_residual_mm: c.hand_eye_residual_mm,
        tcp_error_mm: c.tcp_error_mm,
    })
}

/// A channel of the phantom is always long enough; this keeps `run_lateral` total.
fn unreachable_channel() -> Channel {
    Channel::new(Point3::origin(), Point3::new(0.0, 0.0, -35.0))
        .unwrap_or_else(|_| panic!("a 35 mm channel is valid"))
}

/// Where the planned line of `c` meets the plane `z` of the block's frame.
fn face_point(c: &otodrill_world::phantom::PlannedChannel, z: f64) -> Point3<f64> {
    let d = c.target - c.entry;
    c.entry + d * ((z - c.entry.z) / d.z)
}

/// The CMM's deviations at both faces, block frame.
fn measure(world: &World, block: &otodrill_world::phantom::Block, n: usize, r: &mut LateralResult) {
    let Some(m) = world.phantom() else { return };
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    for c in block.channels.iter().take(n) {
        let planned = |z: f64| face_point(c, z).xy();
        for (z, out) in [(0.0, &mut r.top), (-block.size_mm[2], &mut r.bottom)] {
            if let Some(h) = measure_hole(&m.cuts, z, planned(z), 5.0, 0.001, &mut rng) {
                let d = h.centre - planned(z);
                out.push([d.x, d.y]);
            }
        }
    }
}

/// The drill's and the base's calibration, and the pointer's tip.
#[derive(Debug, Clone, PartialEq)]
pub struct Calibrated {
    pub pointer_tip: Vector3<f64>,
    pub tool_t_tcp: Transform<Tool, Tcp>,
    pub tool_rms_mm: f64,
    pub rob_t_base: Transform<Rob, Base>,
    pub hand_eye_residual_mm: f64,
    pub tcp_error_mm: f64,
}

/// Pointer pivot (in a divot beside the block), the site's drill calibration (two-bit with an
/// ART tracker as in Hannover, detent with an NDI one as in Vanderbilt) and hand-eye.
pub fn calibrate(
    st: &mut Station,
    cfg: &SystemConfig,
    b: &Bodies,
    pipeline: Pipeline,
) -> Result<Calibrated, ExperimentError> {
    let divot = st
        .world()
        .cam_t_block()
        .map_or(Point3::origin(), |t| t * Point3::new(-20.0, 37.5, 0.0));
    let pointer_tip = p::pivot_pointer(st, b, &divot)?;
    let (tool_t_tcp, tool_rms_mm) = match cfg.tracker.kind {
        TrackerKind::Dtrack => {
            let r = p::calibrate_two_bit(st, b, &pointer_tip)?;
            (r.tool_t_tcp, r.length_check_mm.abs())
        }
        TrackerKind::Ndi => {
            let r = p::calibrate_detent(st, b)?;
            (r.tool_t_tcp, r.tip_rms_mm)
        }
    };
    let he = p::calibrate_hand_eye(
        st,
        b,
        cfg.robot.max_step_mm,
        cfg.robot.max_step_deg.to_radians(),
        &pipeline.hand_eye(),
    )?;
    let scene = *st.world().scene();
    let rob_t_base = he
        .rob_t_base
        .unwrap_or_else(|| Transform::from_isometry(scene.rob_t_base));
    let tcp_error_mm = (tool_t_tcp.translation_mm() - scene.tool_t_tcp.translation.vector).norm();
    Ok(Calibrated {
        pointer_tip,
        tool_t_tcp,
        tool_rms_mm,
        rob_t_base,
        hand_eye_residual_mm: he.translation_residual_mm,
        tcp_error_mm,
    })
}

/// The loop's setup without a channel yet (each channel fills in its own).
pub fn base_setup(c: &Calibrated, pat_t_img: Transform<Pat, Img>, b: &Bodies) -> Setup {
    Setup {
        tool_t_tcp: c.tool_t_tcp,
        rob_t_base: c.rob_t_base,
        pat_t_img,
        markers: [b.tool.clone(), b.base.clone(), b.patient.clone()],
        channel: unreachable_channel(),
        img_r_tcp: nalgebra::UnitQuaternion::identity(),
    }
}

/// A fresh loop for one channel (image coordinates `entry`, `target`), its procedure past the
/// gates, and the time the scripted operator starts.
pub fn drill_setup(
    world: &World,
    config: &LoopConfig,
    setup0: &Setup,
    prep: &Preparation,
    entry: Point3<f64>,
    target: Point3<f64>,
) -> Result<(ControlLoop, TimeUs), ExperimentError> {
    let channel = Channel::new(entry, target).unwrap_or_else(|_| unreachable_channel());
    // Keep the drill's roll about its axis (the marker keeps facing the camera): the true TCP's
    // x axis in image coordinates through the registration.
    let cam_t_pat = world
        .truth(&setup0.markers[2])
        .unwrap_or_else(Isometry3::identity);
    let img_t_cam = setup0.pat_t_img.inverse().isometry() * cam_t_pat.inverse();
    let roll_hint = (img_t_cam * world.true_tcp()).rotation * Vector3::x();
    let setup = Setup {
        channel,
        img_r_tcp: channel.facing_rotation(&Vector3::x(), &roll_hint),
        ..setup0.clone()
    };
    let mut procedure = Procedure::new(QualityGates::DEFAULT);
    procedure.handle(
        world.now(),
        Event::Registration {
            fre_mm: prep.fre_mm,
            predicted_tre_mm: prep.predicted_tre_mm,
        },
    )?;
    procedure.handle(
        world.now(),
        Event::Calibration {
            rms_mm: prep.tool_calibration_rms_mm,
            hand_eye_residual_mm: prep.hand_eye_residual_mm,
        },
    )?;
    Ok((
        ControlLoop::new(config.clone(), setup, procedure)?,
        world.now(),
    ))
}

/// Drills one channel (image coordinates `entry`, `target`) with a fresh loop; the run's
/// summary.
pub fn drill_channel(
    link: &mut dyn SimLink,
    config: &LoopConfig,
    setup0: &Setup,
    prep: &Preparation,
    entry: Point3<f64>,
    target: Point3<f64>,
) -> Result<RunSummary, ExperimentError> {
    let world = link.world().clone();
    let (mut lp, start) = drill_setup(&world.lock(), config, setup0, prep, entry, target)?;
    let until = TimeUs(start.0 + 300_000_000);
    Ok(run(
        link.as_link(),
        &mut lp,
        &mut steady_operator(start, 1.0),
        until,
        None,
        &mut (),
    ))
}
