//! The site's set-up on a simulated system, through the session's own steps: the simulated
//! assistant's hands act the set-up script on the world's clock (pivot the pointer in a divot,
//! touch the phantom's spheres, calibrate the drill, hands away), while the session prompts,
//! watches the tracker over the devices' protocols and takes each measurement when it sees it,
//! then turns the robot for its base's calibration and records the static noise, exactly as
//! `otodrill run` does at a site.

use nalgebra::{Isometry3, Point3};
use otodrill_algorithms::calibration::BitLengths;
use otodrill_algorithms::trajectory::Channel;
use otodrill_devices::TimeUs;
use otodrill_formats::markups::Fiducial;
use otodrill_formats::system::SystemConfig;
use otodrill_geometry::Transform;
use otodrill_runtime::cycle::{ControlLoop, LoopConfig};
use otodrill_runtime::virtual_time::{RunSummary, run, steady_operator};
use otodrill_session::drill;
use otodrill_session::prediction::{Hardware, Measured};
use otodrill_session::setup::{self as session, DrillCalibration, Given, SetupPlan, SetupResult};
use otodrill_session::station::Station;
use otodrill_sim::link::SimLink;
use otodrill_world::assistant::{Assistant, DrillCalibration as Hands};
use otodrill_world::world::{DRILL_LENGTH_MM, World};

use crate::lateral::{ExperimentError, Ideal, Preparation, RunOptions};

/// The calibration bits of the two-bit method, mm.
pub const SHORT_BIT_MM: f64 = 40.0;
pub const LONG_BIT_MM: f64 = 55.0;

/// The assistant starts this long after the set-up begins, µs.
const ASSISTANT_START_US: i64 = 500_000;

/// How long the robot holds before a channel, for the drill's roll, µs.
const ROLL_HOLD_US: i64 = 100_000;

/// The bits' lengths and the simulated drill's length.
pub fn bit_lengths() -> BitLengths {
    BitLengths {
        short_bit_mm: SHORT_BIT_MM,
        long_bit_mm: LONG_BIT_MM,
        drill_mm: DRILL_LENGTH_MM,
    }
}

/// The image's fiducials as the workstation is given them: labelled `S1`, `S2`, ... in the
/// order found or measured.
pub fn fiducials(points: &[Point3<f64>]) -> Vec<Fiducial> {
    points
        .iter()
        .enumerate()
        .map(|(k, p)| Fiducial {
            label: format!("S{}", k + 1),
            position_lps_mm: *p,
        })
        .collect()
}

/// What the set-up established, as the loop and the report use it.
#[derive(Debug, Clone)]
pub struct Prepared {
    pub plan: SetupPlan,
    pub result: SetupResult,
    pub prep: Preparation,
    pub config: LoopConfig,
}

impl Prepared {
    /// What the prediction before drilling reads: the set-up's measurements and the site's
    /// hardware from `cfg`.
    pub fn measured(&self, cfg: &SystemConfig) -> Measured {
        Measured {
            hardware: Hardware::of(cfg, &self.result),
            ..Measured::of(&self.plan, &self.result)
        }
    }
}

/// The hands' script for the site's drill calibration.
fn hands(plan: &SetupPlan) -> Hands {
    match plan.drill {
        DrillCalibration::TwoBit(l) => Hands::TwoBit {
            short_mm: l.short_bit_mm,
            long_mm: l.long_bit_mm,
        },
        DrillCalibration::Detent => Hands::Detent,
    }
}

/// Replaces what `ideal` names by the world's truth (the error budget switches a source off so;
/// the steps still ran, so the simulation's random streams are the same either way).
fn idealise(r: &mut SetupResult, world: &World, ideal: Ideal, img_t_block: &Isometry3<f64>) {
    if ideal.calibration {
        r.drill.tool_t_tcp = Transform::from_isometry(world.scene().tool_t_tcp);
        r.hand_eye.rob_t_base = Some(Transform::from_isometry(world.scene().rob_t_base));
    }
    if let Some(m) = world.phantom().filter(|_| ideal.registration) {
        r.registration.matrix = Transform::from_isometry(*img_t_block * m.pat_t_block.inverse());
    }
}

/// Runs the set-up on the world behind `link`: the fiducials `img` (image coordinates, where
/// the mounted block lies at `img_t_block`), the TRE predicted at `targets`; the assistant's
/// hands seeded with `seed`.
pub fn prepare(
    link: &mut dyn SimLink,
    cfg: &SystemConfig,
    opts: &RunOptions,
    (img, img_t_block): (&[Point3<f64>], &Isometry3<f64>),
    targets: &[Point3<f64>],
    seed: u64,
) -> Result<Prepared, ExperimentError> {
    let drill = DrillCalibration::for_site(cfg, bit_lengths());
    let mut plan = SetupPlan::for_site(cfg, fiducials(img), targets.to_vec(), drill)?;
    plan.hand_eye = opts.pipeline.hand_eye();
    let world = link.world().clone();
    {
        let mut w = world.lock();
        let block = w.phantom().ok_or(ExperimentError::NoPhantom)?.block.clone();
        let start = TimeUs(w.now().0 + ASSISTANT_START_US);
        w.set_assistant(Some(Assistant::setup_script(
            start,
            &block,
            hands(&plan),
            seed,
        )));
    }
    let mut st = Station::new(link.as_link(), cfg);
    let mut result = session::run(&mut st, cfg, &plan, Given::default(), &mut |_| {})?;
    let w = world.lock();
    let tcp_error_mm =
        (result.drill.tool_t_tcp.translation_mm() - w.scene().tool_t_tcp.translation.vector).norm();
    idealise(&mut result, &w, opts.ideal, img_t_block);
    drop(w);
    let prep = Preparation {
        fre_mm: result.registration.fre_rms_mm,
        predicted_tre_mm: result.registration.worst_predicted_tre_mm(),
        tool_calibration_rms_mm: result.drill.gated_residual_mm(),
        hand_eye_residual_mm: result.hand_eye.translation_residual_mm,
        tcp_error_mm,
    };
    let config = drill::config(
        cfg,
        &result,
        opts.pipeline.fusion,
        opts.pipeline.feed_forward,
    );
    Ok(Prepared {
        plan,
        result,
        prep,
        config,
    })
}

/// A fresh loop for the channel from `entry` to `target` (image coordinates), after a short
/// hold for the drill's roll; the time the operator starts.
pub fn channel_loop(
    link: &mut dyn SimLink,
    cfg: &SystemConfig,
    p: &Prepared,
    entry: Point3<f64>,
    target: Point3<f64>,
) -> Result<(ControlLoop, TimeUs), ExperimentError> {
    let channel = Channel::new(entry, target).map_err(|_| ExperimentError::Channel)?;
    let mut st = Station::new(link.as_link(), cfg);
    let frames = st.record(ROLL_HOLD_US)?;
    let at = st.now();
    let lp = drill::control_loop(
        p.config.clone(),
        &p.plan.roles,
        &p.result,
        channel,
        &frames,
        at,
    )?;
    Ok((lp, at))
}

/// Drills one channel (image coordinates `entry`, `target`) with a fresh loop and the scripted
/// operator; the run's summary.
pub fn drill_channel(
    link: &mut dyn SimLink,
    cfg: &SystemConfig,
    p: &Prepared,
    entry: Point3<f64>,
    target: Point3<f64>,
) -> Result<RunSummary, ExperimentError> {
    let (mut lp, start) = channel_loop(link, cfg, p, entry, target)?;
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
