//! The planning experiment end to end on the simulated Vanderbilt system: the phantom's CT and
//! labels, the set-up, the plan with the predicted margin, the drilled channel, the clearance
//! the drilled axis achieved.

use otodrill_experiments::lateral::{Pipeline, RunOptions};
use otodrill_experiments::planning::run_planning;
use otodrill_formats::system::SystemConfig;
use otodrill_world::ct::CtParams;

#[test]
fn the_drilled_channel_keeps_the_planned_clearance_within_the_predicted_margin() {
    let cfg = SystemConfig::from_embedded("vanderbilt").unwrap().unwrap();
    let ct = CtParams {
        voxel_mm: 0.3,
        ..CtParams::default()
    };
    let r = run_planning(&cfg, 3, &RunOptions::new(Pipeline::PAPER), &ct).unwrap();
    let rec = &r.plan.record;
    eprintln!(
        "planned {:?}\nachieved {:?}\ntarget error {:?} stopped {:?}\nmargin {} .. {} mm, recess {:?}",
        r.planned,
        r.achieved,
        r.target_error_mm,
        r.stopped_by,
        rec.margin_at_entry_mm,
        rec.margin_at_target_mm,
        rec.facial_recess_width_mm
    );
    // The record is consistent: short of its margin exactly when the shortfall is positive.
    // (With the simulated Vanderbilt system's predicted 99.9 % radius of about 1.8 mm, a 3 mm
    // recess cannot hold the margin: the experiment drills the best plan regardless.)
    assert_eq!(rec.margin_ok, rec.shortfall_mm == 0.0, "{rec:#?}");
    assert!(rec.shortfall_mm >= 0.0 && rec.required_clearance_mm > 0.0);
    // The channel passes the facial recess, between nerve and chorda.
    let width = rec
        .facial_recess_width_mm
        .expect("nerve and chorda on either side");
    assert!((2.5..3.6).contains(&width), "{width}");
    assert!(rec.limiting_structure == "chorda_tympani" || rec.limiting_structure == "facial_nerve");
    let achieved = r.achieved.as_ref().expect("the loop finished the channel");
    // The drilled axis lies within the predicted 99.9 % radius of the planned one, so it loses
    // at most that much clearance.
    let margin = rec.margin_at_entry_mm.max(rec.margin_at_target_mm);
    assert!(
        (r.planned.min_mm - achieved.min_mm).abs() <= margin,
        "{} -> {} (margin {margin})",
        r.planned.min_mm,
        achieved.min_mm
    );
    assert!(r.target_error_mm.unwrap() < margin);
}
