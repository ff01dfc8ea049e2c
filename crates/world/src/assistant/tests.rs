use super::*;
use nalgebra::Isometry3;
use otodrill_devices::{MarkerId, Status};
use otodrill_formats::system::{SystemConfig, ToolRole};

use crate::phantom::lateral_block_from;

/// A world of `name` with its lateral block mounted and the standard script from 1 s.
fn scripted(name: &str, seed: u64) -> (World, Assistant, SystemConfig) {
    let cfg = SystemConfig::from_embedded(name).unwrap().unwrap();
    let mut w = World::from_system(&cfg, seed).unwrap();
    let block = lateral_block_from(&cfg.sim.phantoms.lateral);
    w.mount(block.clone());
    let a = Assistant::setup_script(TimeUs::from_secs_f64(1.0), &block, drill_of(&cfg), seed);
    w.set_assistant(Some(a.clone()));
    (w, a, cfg)
}

fn tip(w: &World) -> Option<Point3<f64>> {
    w.cam_t_pointer()
        .map(|p| p * Point3::from(w.pointer_tip_true()))
}

fn at(w: &mut World, t: TimeUs, ms: i64) {
    w.advance_to(TimeUs(t.0 + ms * 1000));
}

/// Samples `f` every 100 ms over `[from_ms, to_ms)` after `t0`.
fn samples<T>(
    w: &mut World,
    t0: TimeUs,
    from_ms: i64,
    to_ms: i64,
    f: impl Fn(&World) -> T,
) -> Vec<T> {
    (from_ms..to_ms)
        .step_by(100)
        .map(|ms| {
            at(w, t0, ms);
            f(w)
        })
        .collect()
}

fn largest_turn_deg(qs: &[UnitQuaternion<f64>]) -> f64 {
    qs.iter()
        .flat_map(|a| qs.iter().map(move |b| a.angle_to(b).to_degrees()))
        .fold(0.0, f64::max)
}

fn spread_mm(ps: &[Point3<f64>]) -> f64 {
    ps.iter().map(|p| (p - ps[0]).norm()).fold(0.0, f64::max)
}

/// A pose sample: the seated tip and the marker's orientation.
fn tip_and_turn(w: &World) -> (Point3<f64>, UnitQuaternion<f64>) {
    (tip(w).unwrap(), w.cam_t_pointer().unwrap().rotation)
}

#[test]
fn the_standard_scripts_timeline() {
    for (name, end_s) in [("hannover", 33.0), ("vanderbilt", 41.0)] {
        let (_, a, _) = scripted(name, 1);
        let t = a.timeline();
        assert_eq!(t.len(), 16, "{name}");
        assert_eq!((t[0].0, t[0].1), (1.0, 8.0), "{name}: the pivot");
        assert_eq!((t[2].0, t[2].1), (8.5, 11.5), "{name}: the first sphere");
        assert!(
            t.windows(2).all(|w| w[0].1 == w[1].0),
            "{name}: back to back"
        );
        assert_eq!(a.end(), TimeUs::from_secs_f64(end_s), "{name}");
        assert!(t.last().unwrap().2.starts_with("away"), "{name}");
    }
}

#[test]
fn during_a_rest_the_tip_stays_on_the_sphere_while_the_hand_trembles() {
    let (mut w, a, cfg) = scripted("hannover", 2);
    let s = a.steps[2];
    let rest = TimeUs(s.start.0 + 1_000_000);
    let got = samples(&mut w, rest, 1, 2000, tip_and_turn);
    let sphere = Point3::from(cfg.sim.phantoms.lateral.spheres_mm[0]);
    let target = w.cam_t_block().unwrap() * sphere;
    let tips: Vec<_> = got.iter().map(|g| g.0).collect();
    let seat = (tips[0] - target).norm();
    assert!(seat > 0.0 && seat < 0.3, "seated {seat} mm off");
    assert!(spread_mm(&tips) < 1e-9, "the tip moved");
    let turn = largest_turn_deg(&got.iter().map(|g| g.1).collect::<Vec<_>>());
    assert!((1.5..3.0).contains(&turn), "tremble {turn}°");
    // The tracker sees the pointer there.
    let now = w.now();
    let frames = w.tracker_mut().poll(now);
    let pointer = MarkerId("pointer".into());
    let seen = frames
        .iter()
        .flat_map(|f| &f.markers)
        .any(|m| m.id == pointer && m.pose.status() == Status::Valid);
    assert!(seen, "the tracker never saw the pointer");
}

#[test]
fn during_the_pivot_the_tip_stays_in_the_divot_while_the_marker_sweeps() {
    let (mut w, a, _) = scripted("hannover", 3);
    let s = a.steps[0];
    let got = samples(&mut w, s.start, 1, 7000, tip_and_turn);
    let divot = w.cam_t_block().unwrap() * Point3::from(DIVOT_IN_BLOCK_MM);
    let tips: Vec<_> = got.iter().map(|g| g.0).collect();
    assert!((tips[0] - divot).norm() < 0.3);
    assert!(spread_mm(&tips) < 1e-9, "the tip moved");
    let turn = largest_turn_deg(&got.iter().map(|g| g.1).collect::<Vec<_>>());
    assert!(turn > 20.0, "the pivot spans {turn}°");
}

#[test]
fn during_a_move_the_tip_is_neither_still_nor_on_the_target() {
    let (mut w, a, cfg) = scripted("hannover", 4);
    let s = a.steps[4];
    let sphere = Point3::from(cfg.sim.phantoms.lateral.spheres_mm[1]);
    let target = w.cam_t_block().unwrap() * sphere;
    at(&mut w, s.start, 1);
    let from_away = (tip(&w).unwrap() - target).norm();
    assert!(
        (29.5..30.5).contains(&from_away),
        "starts {from_away} mm off"
    );
    at(&mut w, s.start, 500);
    let half = tip(&w).unwrap();
    at(&mut w, s.start, 600);
    let later = tip(&w).unwrap();
    assert!((half - target).norm() > 10.0 && (half - later).norm() > 2.0);
}

#[test]
fn the_bit_touches_rest_on_the_balls() {
    let (mut w, a, _) = scripted("hannover", 5);
    for (i, length_mm) in [(12, 40.0), (14, 55.0)] {
        let s = a.steps[i];
        at(&mut w, s.start, 1500);
        let off = (tip(&w).unwrap() - w.bit_ball(length_mm)).norm();
        assert!(off < 0.3, "{length_mm} mm bit: {off} mm off");
    }
}

#[test]
fn the_detent_pivots_about_the_drill_and_both_tools_end_away() {
    let (mut w, a, cfg) = scripted("vanderbilt", 6);
    let detent = MarkerId("detent".into());
    let centre = Point3::from(cfg.tool(ToolRole::Detent).unwrap().tip_mm.unwrap());
    let deflection = Vector3::from(cfg.sim.tools.calibration_deflection_mm);
    for (i, back_mm) in [(12, 0.0), (14, DETENT_BACK_MM)] {
        let s = a.steps[i];
        let got = samples(&mut w, s.start, 1, 7000, |w| {
            let d = w.truth(&detent).unwrap();
            (d * centre, d.rotation, w.true_tcp())
        });
        let bend = if back_mm == 0.0 {
            deflection
        } else {
            Vector3::zeros()
        };
        // The detent's centre stays on its point of the drill (which holds still but for its
        // repeatability).
        for (p, _, tcp) in &got {
            let want = tcp * Point3::from(bend - Vector3::z() * back_mm);
            assert!(
                (p - want).norm() < 1e-9,
                "{back_mm} mm back: the detent slid"
            );
        }
        let turn = largest_turn_deg(&got.iter().map(|g| g.1).collect::<Vec<_>>());
        assert!(turn > 20.0, "{back_mm} mm back: {turn}°");
        assert!(tip(&w).is_none(), "the pointer is away meanwhile");
    }
    w.advance_to(a.end());
    assert!(w.truth(&detent).is_none() && w.cam_t_pointer().is_none());
}

#[test]
fn one_seed_gives_the_same_hands_and_leaves_the_worlds_streams_alone() {
    let poses = |seed| {
        let (mut w, _, _) = scripted("hannover", 8);
        w.set_assistant(Some(Assistant::setup_script(
            TimeUs::from_secs_f64(1.0),
            &w.phantom().unwrap().block.clone(),
            DrillCalibration::TwoBit {
                short_mm: 40.0,
                long_mm: 55.0,
            },
            seed,
        )));
        let got: Vec<Option<Isometry3<f64>>> =
            samples(&mut w, TimeUs(0), 0, 12_000, |w| w.cam_t_pointer());
        (got, w)
    };
    let (a, mut wa) = poses(1);
    let (b, _) = poses(1);
    let (c, _) = poses(2);
    assert_eq!(a, b);
    assert_ne!(a, c, "another seed seats the pointer elsewhere");
    // The world's tool stream is untouched: the next manual touch seats as without an assistant.
    let (mut plain, _, _) = scripted("hannover", 8);
    plain.set_assistant(None);
    plain.advance_to(wa.now());
    let (p, q) = (Point3::new(0.0, 0.0, 1500.0), pointer_touching());
    wa.set_assistant(None);
    wa.touch_with_pointer(&p, &q);
    plain.touch_with_pointer(&p, &q);
    assert_eq!(wa.cam_t_pointer(), plain.cam_t_pointer());
}

#[test]
fn the_tracker_sees_the_hands_whenever_they_hold_still_or_pivot() {
    use crate::phantom::absolute_block_from;
    for name in ["hannover", "vanderbilt"] {
        for absolute in [false, true] {
            let (mut w, _, cfg) = scripted(name, 9);
            if absolute {
                let block = absolute_block_from(&cfg.sim.phantoms.absolute);
                w.mount(block.clone());
                let a = Assistant::setup_script(TimeUs(1_000_000), &block, drill_of(&cfg), 9);
                w.set_assistant(Some(a));
            }
            let a = w.assistant().unwrap().clone();
            let mut checked = 0;
            while w.now() < a.end() {
                let t = TimeUs(w.now().0 + 20_000);
                w.advance_to(t);
                let Some(f) = w.tracker_mut().poll(t) else {
                    continue;
                };
                let Some((id, _)) = held_still(&a, f.measured_at) else {
                    continue;
                };
                let m = f.markers.iter().find(|m| m.id.0 == id).unwrap();
                assert_eq!(
                    m.pose.status(),
                    Status::Valid,
                    "{name} {absolute} {id} at {}",
                    f.measured_at
                );
                checked += 1;
            }
            assert!(checked > 300, "{name}: {checked} frames");
        }
    }
}

fn drill_of(cfg: &SystemConfig) -> DrillCalibration {
    match cfg.tool(ToolRole::Detent) {
        Some(_) => DrillCalibration::Detent,
        None => DrillCalibration::TwoBit {
            short_mm: 40.0,
            long_mm: 55.0,
        },
    }
}

/// The tool that `a` holds at `t` in a pivot or a touch's rest (0.1 s in), and the act.
fn held_still(a: &Assistant, t: TimeUs) -> Option<(&'static str, Act)> {
    let s = a.steps.iter().find(|s| s.start <= t && t < s.end)?;
    let settled = |after_s: f64| t.since(s.start) > TimeUs::from_secs_f64(after_s + 0.1).0;
    match s.act {
        Act::PivotPointer { .. } if settled(0.0) => Some(("pointer", s.act)),
        Act::Touch { move_s, .. } if settled(move_s) => Some(("pointer", s.act)),
        Act::PivotDetent { .. } if settled(0.0) => Some(("detent", s.act)),
        _ => None,
    }
}
