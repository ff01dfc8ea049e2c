//! The session's set-up (`otodrill_session::setup`, what `otodrill run` and the demo both run)
//! in virtual time, against the world's simulated assistant (`otodrill_world::assistant`): the
//! workstation sees the pointer's pivot, the phantom's spheres touched and the drill's
//! calibration only as tracker frames through the device protocols, turns the robot for its
//! base's calibration and records the static noise; what it measured is compared with the
//! world's truth.

use nalgebra::{Isometry3, Point3, Vector3};
use otodrill_devices::TimeUs;
use otodrill_experiments::lateral::{Pipeline, RunOptions, Wire, open_link};
use otodrill_experiments::setup::{fiducials, prepare};
use otodrill_formats::system::SystemConfig;
use otodrill_geometry::Transform;
use otodrill_geometry::frames::{Base, Rob, Tcp, Tool};
use otodrill_session::capture::{self, Bodies, CaptureConfig};
use otodrill_session::roles::Roles;
use otodrill_session::station::Station;
use otodrill_world::assistant::{Act, Assistant, DIVOT_IN_BLOCK_MM, Target};
use otodrill_world::phantom::lateral_block_from;
use otodrill_world::seam::SharedWorld;
use otodrill_world::world::World;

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
/// all seeds in Hannover, 0.49 in Vanderbilt), and the two-bit drill tip 0.1 to 1.1 mm off
/// (detent: up to 0.3 mm). A wrong sphere, a rest taken while arriving or a ball taken twice is
/// several millimetres off.
const WORST_TARGET_MM: f64 = 1.6;
const MEAN_TARGET_MM: f64 = 1.3;
const DRILL_TIP_MM: f64 = 1.5;
const DRILL_AXIS_DEG: f64 = 2.0;

/// The tip's and the axis's error of a measured `tool_T_tcp` against the truth, mm and deg.
fn drill_error(m: &Transform<Tool, Tcp>, truth: &Transform<Tool, Tcp>) -> (f64, f64) {
    let tip = (m.translation_mm() - truth.translation_mm()).norm();
    let z = |t: &Transform<Tool, Tcp>| t.rotation() * Vector3::z();
    (tip, z(m).angle(&z(truth)).to_degrees())
}

fn guided_setup(system: &str, wire: Wire) {
    let cfg = SystemConfig::load(system).unwrap();
    let shared = SharedWorld::new(World::from_system(&cfg, seed()).unwrap());
    let block = lateral_block_from(&cfg.sim.phantoms.lateral);
    shared.lock().mount(block.clone());
    // The image's fiducials in another order than the assistant touches them.
    let mut img = block.spheres.clone();
    img.rotate_left(2);
    img.swap(0, 1);
    let targets: Vec<Point3<f64>> = block.channels.iter().map(|h| h.target).collect();
    let mut link = open_link(&cfg, &shared, wire).unwrap();
    let opts = RunOptions {
        wire,
        ..RunOptions::new(Pipeline::IMPROVED)
    };
    let p = prepare(
        link.as_mut(),
        &cfg,
        &opts,
        (&img, &Isometry3::identity()),
        &targets,
        seed(),
    )
    .unwrap();
    let r = &p.result;
    assert!(r.registration_made && r.drill_made && r.hand_eye_made);
    assert_eq!(
        r.registration.fiducials,
        fiducials(&img)
            .iter()
            .map(|f| f.label.clone())
            .collect::<Vec<_>>()
    );
    // The truth: image (block) coordinates of the patient's frame.
    let w = shared.lock();
    let pat_t_block = w.phantom().unwrap().pat_t_block;
    let errors: Vec<f64> = targets
        .iter()
        .map(|t| (r.registration.matrix.transform_point(&(pat_t_block * t)) - t).norm())
        .collect();
    let worst_target = errors.iter().copied().fold(0.0, f64::max);
    let mean_target = errors.iter().sum::<f64>() / errors.len() as f64;
    let fre = r.registration.fre_rms_mm;
    assert!(fre < 0.6, "{system}: FRE {fre}");
    assert!(
        worst_target < WORST_TARGET_MM && mean_target < MEAN_TARGET_MM,
        "{system}: the registration is {mean_target} mm off on average, {worst_target} at worst"
    );
    let truth = Transform::<Tool, Tcp>::from_isometry(w.scene().tool_t_tcp);
    let (tip_mm, axis_deg) = drill_error(&r.drill.tool_t_tcp, &truth);
    assert!(
        tip_mm < DRILL_TIP_MM && axis_deg < DRILL_AXIS_DEG,
        "{system}: drill {tip_mm} mm, {axis_deg}°"
    );
    let he = r.hand_eye.translation_residual_mm;
    assert!(he < 0.3, "{system}: hand-eye residual {he} mm");
    let base = r.hand_eye.rob_t_base.unwrap();
    let base_error = (base.inverse() * Transform::<Rob, Base>::from_isometry(w.scene().rob_t_base))
        .rotation()
        .angle()
        .to_degrees();
    assert!(base_error < 2.0, "{system}: rob_T_base {base_error}° off");
    eprintln!(
        "{system}: FRE {fre:.3} mm, mean target {mean_target:.3} mm, worst target \
         {worst_target:.3} mm, drill tip {tip_mm:.3} mm, axis {axis_deg:.2}°, hand-eye \
         {he:.3} mm, rob_T_base {base_error:.2}°, done at {}",
        w.now()
    );
}

#[test]
fn hannover_sets_up_by_watching_the_assistant_with_the_fiducials_in_another_order() {
    guided_setup("hannover", Wire::Direct);
}

#[test]
fn vanderbilt_sets_up_with_the_detent_over_the_ndi_and_mxt_protocols() {
    guided_setup("vanderbilt", Wire::Loopback);
}

/// The assistant touches the second sphere again in place of the fourth: the rest is where one
/// was taken already, so it is refused and the next touches complete the set, which registers
/// as well as without the slip.
#[test]
fn a_sphere_touched_twice_is_refused_and_the_others_still_register() {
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
    for k in [0, 1, 2, 1, 3, 4] {
        acts.extend([Act::Away { s: 0.5 }, touch(k)]);
    }
    acts.push(Act::Away { s: 0.5 });
    w.set_assistant(Some(Assistant::new(TimeUs(500_000), acts, seed())));
    let shared = SharedWorld::new(w);
    let mut link = open_link(&cfg, &shared, Wire::Direct).unwrap();
    let mut st = Station::new(link.as_link(), &cfg);
    let roles = Roles::of(&cfg).unwrap();
    let b = Bodies {
        pointer: roles.pointer.clone().unwrap(),
        patient: roles.patient.clone(),
        tool: roles.drill.clone(),
        detent: None,
    };
    let c = CaptureConfig::default();
    let mut said: Vec<String> = Vec::new();
    let mut say = |s: &str| said.push(s.to_string());
    let tip = capture::pivot_pointer(&mut st, &b, &c, &mut say).unwrap();
    let fids = fiducials(&block.spheres);
    let (touched, _) = capture::touch_fiducials(&mut st, &b, &tip, &fids, &c, &mut say).unwrap();
    let refused: Vec<&String> = said.iter().filter(|s| s.starts_with("refused")).collect();
    assert_eq!(refused.len(), 1, "{said:#?}");
    assert!(refused[0].contains("second"), "{}", refused[0]);
    let reg = capture::register_touched(&fids, &touched, &[]).unwrap();
    let fre = reg.registration.fre_rms_mm;
    assert!(fre < 0.6, "{fre}");
}
