//! The absolute experiment end to end on the simulated Vanderbilt system.

use otodrill_experiments::absolute::run_absolute;
use otodrill_experiments::lateral::{Pipeline, RunOptions};
use otodrill_formats::system::SystemConfig;
use otodrill_world::ct::CtParams;

#[test]
fn six_channels_scanned_before_and_after() {
    let cfg = SystemConfig::from_embedded("vanderbilt").unwrap().unwrap();
    let ct = CtParams {
        voxel_mm: 0.4,
        ..CtParams::default()
    };
    let r = run_absolute(&cfg, 2, &RunOptions::new(Pipeline::IMPROVED), &ct).unwrap();
    eprintln!(
        "{:?}\n{:?}\ntarget {:?} axis {:?} failed {:?}",
        r.preparation, r.trajectories, r.target_error_mm, r.axis_error_mm, r.failed
    );
    assert!(r.failed.is_empty(), "{:?}", r.failed);
    assert_eq!(r.trajectories.len(), 6);
    // Submillimetric, as the paper's 0.62 ± 0.25 mm and 0.56 ± 0.27 mm.
    assert!(
        r.target_error_mm.0 < 1.0 && r.axis_error_mm.0 < 1.0,
        "{:?} {:?}",
        r.target_error_mm,
        r.axis_error_mm
    );
    assert!(r.axis_error_mm.0 <= r.target_error_mm.0 + 0.3);
}
