//! The guided set-up (`otodrill_runtime::capture`, what `otodrill run` does without setup
//! files) in virtual time, against the world's simulated assistant (`otodrill_world::
//! assistant`): the workstation sees the pointer's pivot, the phantom's spheres touched in
//! turn and the drill's calibration only as tracker frames through the device protocols, and
//! what it measures is compared with the world's truth.

use nalgebra::{Point3, Vector3};
use otodrill_algorithms::calibration::BitLengths;
use otodrill_devices::{MarkerId, TimeUs};
use otodrill_experiments::lateral::{Wire, open_link, station};
use otodrill_experiments::procedures::{LONG_BIT_MM, SHORT_BIT_MM};
use otodrill_formats::markups::Fiducial;
use otodrill_formats::system::{SystemConfig, ToolRole};
use otodrill_geometry::Transform;
use otodrill_geometry::frames::{Tcp, Tool};
use otodrill_runtime::capture::{self, Bodies, CaptureConfig};
use otodrill_world::assistant::{Act, Assistant, DIVOT_IN_BLOCK_MM, DrillCalibration, Target};
use otodrill_world::phantom::{Block, lateral_block_from};
use otodrill_world::seam::SharedWorld;
use otodrill_world::world::{DRILL_LENGTH_MM, World};

/// The world's seed; `GUIDED_SEED` overrides it (to see the spread over seeds).
fn seed() -> u64 {
    std::env::var("GUIDED_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(11)
}

/// The bounds on what the guided set-up measures. The tracker's error (0.26 mm RMS a marker,
/// mostly a bias that changes slowly over the volume) tilts the pointer's apparent pose, and
/// its tip 120 mm away moves more: over seeds 1 to 24 the registration is 0.1 to 1.2 mm off on
/// average over the block's 24 hole targets (0.2 to 1.35 mm at the worst hole; 0.48 mm over
/// all seeds in Hannover, 0.49 in Vanderbilt), as the experiments' scripted touches (four
/// orientations a sphere) give for the same seeds (0.41 and 0.51 mm over all), and the two-bit drill tip 0.1 to 1.1 mm off (detent: up to
/// 0.3 mm). A wrong sphere, a rest taken while arriving or a ball taken twice is several
/// millimetres off.
const WORST_TARGET_MM: f64 = 1.6;
const MEAN_TARGET_MM: f64 = 1.3;
const DRILL_TIP_MM: f64 = 1.5;
const DRILL_AXIS_DEG: f64 = 2.0;

fn bodies(cfg: &SystemConfig) -> Bodies {
    let id = |r| cfg.tool(r).map(|t| MarkerId(t.name.clone()));
    Bodies {
        pointer: id(ToolRole::Pointer).unwrap(),
        patient: id(ToolRole::Patient).unwrap(),
        tool: id(ToolRole::Tool).unwrap(),
        detent: id(ToolRole::Detent),
    }
}

/// The block's spheres as the image's fiducials: the phantom's CT has its image frame at the
/// block's frame (so the image's true `img_T_pat` is `block_T_pat`).
fn fiducials(block: &Block) -> Vec<Fiducial> {
    block
        .spheres
        .iter()
        .enumerate()
        .map(|(k, p)| Fiducial {
            label: format!("S{}", k + 1),
            position_lps_mm: *p,
        })
        .collect()
}

/// The world of `system` with the lateral block mounted and the assistant's set-up script
/// from 0.5 s.
fn world(cfg: &SystemConfig, drill: DrillCalibration) -> (SharedWorld, Block, TimeUs) {
    let mut w = World::from_system(cfg, seed()).unwrap();
    let block = lateral_block_from(&cfg.sim.phantoms.lateral);
    w.mount(block.clone());
    let a = Assistant::setup_script(TimeUs(500_000), &block, drill, seed());
    let end = a.end();
    w.set_assistant(Some(a));
    (SharedWorld::new(w), block, end)
}

/// The tip's and the axis's error of a measured `tool_T_tcp` against the truth, mm and deg.
fn drill_error(m: &Transform<Tool, Tcp>, truth: &Transform<Tool, Tcp>) -> (f64, f64) {
    let tip = (m.translation_mm() - truth.translation_mm()).norm();
    let z = |t: &Transform<Tool, Tcp>| t.rotation() * Vector3::z();
    (tip, z(m).angle(&z(truth)).to_degrees())
}

fn guided_setup(system: &str, wire: Wire) {
    let cfg = SystemConfig::load(system).unwrap();
    let has_detent = cfg.tool(ToolRole::Detent).is_some();
    let drill = match has_detent {
        true => DrillCalibration::Detent,
        false => DrillCalibration::TwoBit {
            short_mm: SHORT_BIT_MM,
            long_mm: LONG_BIT_MM,
        },
    };
    let (shared, block, script_end) = world(&cfg, drill);
    let mut link = open_link(&cfg, &shared, wire).unwrap();
    let mut st = station(link.as_mut(), &cfg);
    let (b, c) = (bodies(&cfg), CaptureConfig::default());
    let mut said: Vec<String> = Vec::new();
    let mut say = |s: &str| {
        eprintln!("{system}: {s}");
        said.push(s.to_string());
    };

    let tip = capture::pivot_pointer(&mut st, &b, &c, &mut say).unwrap();
    assert!(tip.rms_mm < 0.5 && tip.tilt_deg >= 20.0, "{tip:?}");
    let fids = fiducials(&block);
    let touched = capture::touch_fiducials(&mut st, &b, &tip, &fids, &c, &mut say).unwrap();
    let targets: Vec<Point3<f64>> = block.channels.iter().map(|h| h.target).collect();
    let reg = capture::register_touched(&fids, &touched, &targets).unwrap();
    // The truth: image (block) coordinates of the patient's frame.
    let pat_t_block = st.world().phantom().unwrap().pat_t_block;
    let errors: Vec<f64> = targets
        .iter()
        .map(|t| {
            (reg.registration
                .fixed_t_moving
                .transform_point(&(pat_t_block * t))
                - t)
                .norm()
        })
        .collect();
    let worst_target = errors.iter().copied().fold(0.0, f64::max);
    let mean_target = errors.iter().sum::<f64>() / errors.len() as f64;
    assert!(
        reg.registration.fre_rms_mm < 0.6,
        "{system}: FRE {}",
        reg.registration.fre_rms_mm
    );
    assert!(
        worst_target < WORST_TARGET_MM && mean_target < MEAN_TARGET_MM,
        "{system}: the registration is {mean_target} mm off on average, {worst_target} at worst"
    );

    let truth = Transform::<Tool, Tcp>::from_isometry(st.world().scene().tool_t_tcp);
    let tool_t_tcp = match drill {
        DrillCalibration::TwoBit { short_mm, long_mm } => {
            let lengths = BitLengths {
                short_bit_mm: short_mm,
                long_bit_mm: long_mm,
                drill_mm: DRILL_LENGTH_MM,
            };
            let leave = touched.last().unwrap().at_cam;
            capture::two_bit(&mut st, &b, (&tip, leave), &lengths, &c, &mut say)
                .unwrap()
                .tool_t_tcp
        }
        DrillCalibration::Detent => {
            capture::detent(&mut st, &b, &c, &mut say)
                .unwrap()
                .tool_t_tcp
        }
    };
    let (tip_mm, axis_deg) = drill_error(&tool_t_tcp, &truth);
    assert!(
        tip_mm < DRILL_TIP_MM && axis_deg < DRILL_AXIS_DEG,
        "{system}: drill {tip_mm} mm, {axis_deg}°"
    );
    // Each step was taken while the assistant did it: all before the script's end.
    let done = st.world().now();
    assert!(
        done <= script_end,
        "{system}: done at {done}, the script ends at {script_end}"
    );
    let prompts = said
        .iter()
        .filter(|s| s.starts_with("touch fiducial"))
        .count();
    assert_eq!(prompts, fids.len(), "{said:#?}");
    eprintln!(
        "{system}: FRE {:.3} mm, mean target {mean_target:.3} mm, worst target {worst_target:.3} mm, drill tip {tip_mm:.3} mm, \
         axis {axis_deg:.2}°, done at {done}",
        reg.registration.fre_rms_mm
    );
}

#[test]
fn hannover_registers_and_calibrates_two_bits_by_watching_the_assistant() {
    guided_setup("hannover", Wire::Direct);
}

#[test]
fn vanderbilt_registers_and_calibrates_the_detent_over_the_ndi_protocol() {
    guided_setup("vanderbilt", Wire::Loopback);
}

/// The assistant touches the fifth sphere where the fourth is asked for: the rest lies tens of
/// millimetres from where the first three put the fourth, so it is refused and the prompt
/// repeats; the right touches that follow register as well as in order.
#[test]
fn a_wrong_sphere_is_refused_and_asked_for_again() {
    let cfg = SystemConfig::load("hannover").unwrap();
    let mut w = World::from_system(&cfg, seed()).unwrap();
    let block = lateral_block_from(&cfg.sim.phantoms.lateral);
    w.mount(block.clone());
    let touch = |k: usize| Act::Touch {
        at: Target::Phantom(block.spheres[k]),
        move_s: 1.0,
        rest_s: 2.0,
    };
    let mut acts = vec![Act::PivotPointer {
        at: Point3::from(DIVOT_IN_BLOCK_MM),
        s: 7.0,
    }];
    for k in [0, 1, 2, 4, 3, 4] {
        acts.extend([Act::Away { s: 0.5 }, touch(k)]);
    }
    acts.push(Act::Away { s: 0.5 });
    w.set_assistant(Some(Assistant::new(TimeUs(500_000), acts, seed())));
    let shared = SharedWorld::new(w);
    let mut link = open_link(&cfg, &shared, Wire::Direct).unwrap();
    let mut st = station(link.as_mut(), &cfg);
    let (b, c) = (bodies(&cfg), CaptureConfig::default());
    let mut said: Vec<String> = Vec::new();
    let mut say = |s: &str| said.push(s.to_string());
    let tip = capture::pivot_pointer(&mut st, &b, &c, &mut say).unwrap();
    let fids = fiducials(&block);
    let touched = capture::touch_fiducials(&mut st, &b, &tip, &fids, &c, &mut say).unwrap();
    let refused: Vec<&String> = said.iter().filter(|s| s.starts_with("refused")).collect();
    assert_eq!(refused.len(), 1, "{said:#?}");
    assert!(refused[0].contains("S4"), "{}", refused[0]);
    let asked = |n: &str| {
        said.iter()
            .filter(|s| s.contains(&format!("fiducial {n} ")))
            .count()
    };
    assert_eq!((asked("S4"), asked("S5")), (2, 1), "{said:#?}");
    let reg = capture::register_touched(&fids, &touched, &[]).unwrap();
    assert!(
        reg.registration.fre_rms_mm < 0.6,
        "{}",
        reg.registration.fre_rms_mm
    );
}
