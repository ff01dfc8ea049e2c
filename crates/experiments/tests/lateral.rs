//! The lateral experiment end to end on a few holes of each system, every device behind its
//! real protocol on loopback.

use otodrill_experiments::lateral::{Pipeline, RunOptions, run_lateral};
use otodrill_formats::system::SystemConfig;

#[test]
fn a_few_holes_on_each_system() {
    for system in ["hannover", "vanderbilt"] {
        let cfg = SystemConfig::from_embedded(system).unwrap().unwrap();
        let r = run_lateral(
            &cfg,
            1,
            &RunOptions::new(Pipeline::PAPER),
            Some(3),
            |_, _| {},
        )
        .unwrap();
        eprintln!(
            "{system}: {:?}\n top {:?}\n bottom {:?}\n failed {:?}",
            r.preparation, r.top, r.bottom, r.failed
        );
        assert!(r.failed.is_empty(), "{system}: {:?}", r.failed);
        assert_eq!((r.top.len(), r.bottom.len()), (3, 3));
        assert!(
            r.preparation.fre_mm < 0.5,
            "{system}: FRE {}",
            r.preparation.fre_mm
        );
        for d in r.top.iter().chain(&r.bottom) {
            assert!(d[0].hypot(d[1]) < 1.5, "{system}: deviation {d:?}");
        }
    }
}
