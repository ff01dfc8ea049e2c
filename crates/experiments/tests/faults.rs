//! Injected faults in a simulated drilling: each is stopped for its own reason, within its
//! persistence, and the robot is held from then on.

use otodrill_experiments::faults::{Injection, run_with_faults};
use otodrill_experiments::lateral::Wire;
use otodrill_formats::system::SystemConfig;
use otodrill_runtime::procedure::State;

/// Every fault over the real protocols on loopback (RSI + DTrack in Hannover, MXT + NDI in
/// Vanderbilt), and a clean drilling for comparison.
fn faults_stop_the_drilling(system: &str, at_s: f64, frame_cycles: u64, max_error_mm: f64) {
    let cfg = SystemConfig::from_embedded(system).unwrap().unwrap();
    let cases = [
        ("occlude-tool:0.5@30", "occlusion-tool", 1),
        ("occlude-base@30", "occlusion-base", 1),
        ("robot-silent@30", "robot-link", 1),
        ("tracker-silent@30", "tracker-silent", 1),
        ("robot-garbage@30", "malformed", 1),
        ("nan-pose@30", "malformed", 1),
        // Frame-counted persistence: 3 frames of 40 ms. The jump moves the bone across the
        // channel too, so the corridor (0.5 mm) may see it before patient motion (three times
        // the tracker's accuracy) does; either stops it in time.
        ("patient-jump:2@30", "patient-motion|corridor", frame_cycles),
    ];
    for (fault, reason, within) in cases {
        let f = [Injection::parse(&fault.replace("@30", &format!("@{at_s}"))).unwrap()];
        let r = run_with_faults(&cfg, 3, None, &f, Wire::Loopback, None).unwrap();
        assert_eq!(r.final_state, State::Fault, "{system} {fault}: {r:?}");
        let by = r.stopped_by.unwrap_or("none");
        assert!(
            reason.split('|').any(|x| x == by),
            "{fault}: stopped by {by}"
        );
        let n = r
            .cycles_fault_to_stop
            .expect("cycles from evidence to stop");
        assert!(n <= within, "{fault}: {n} cycles");
        assert!(
            r.stop_time_s.unwrap() >= at_s && r.stop_time_s.unwrap() < at_s + 0.5,
            "{fault}: {r:?}"
        );
        assert_eq!(r.target_error_mm, None);
    }
    let clean = run_with_faults(&cfg, 3, None, &[], Wire::Loopback, None).unwrap();
    assert_eq!((clean.final_state, clean.stopped_by), (State::Done, None));
    assert!(
        clean.max_lateral_deviation_mm < max_error_mm
            && clean.target_error_mm.unwrap() < max_error_mm,
        "{clean:?}"
    );
}

#[test]
fn each_fault_stops_the_drilling_for_its_reason_hannover() {
    // 12 ms cycles: 3 frames of 40 ms are 10-11 cycles.
    faults_stop_the_drilling("hannover", 30.0, 11, 0.5);
}

#[test]
fn each_fault_stops_the_drilling_for_its_reason_vanderbilt() {
    // 40 ms cycles: 3 frames are 3-4 cycles; its approach is slower, drilling runs at 45 s.
    // The paper's Vanderbilt system is the less accurate one (0.62 mm mean target error).
    faults_stop_the_drilling("vanderbilt", 45.0, 4, 1.0);
}

#[test]
fn fault_names_are_checked() {
    assert!(Injection::parse("teleport@3").is_err() && Injection::parse("robot-silent").is_err());
}
