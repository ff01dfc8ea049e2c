//! The repository's tool-definition files for the simulated NDI tools (`systems/rom/`) are the
//! images of the built-in Vanderbilt system's `markers_mm`, byte for byte, and read back as
//! those markers by the layout's independent description (marker count at byte 28, positions
//! as `f32` from byte 72).

use std::path::PathBuf;

use otodrill_formats::system::SystemConfig;
use otodrill_sim::ndi::tool_definitions;

#[test]
fn the_committed_tool_definitions_are_the_system_files_markers() {
    let cfg = SystemConfig::load("vanderbilt").unwrap();
    let systems = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../systems");
    let files = tool_definitions(&cfg).unwrap();
    assert_eq!(files.len(), 5);
    for (rel, image) in &files {
        let committed = std::fs::read(systems.join(rel)).unwrap();
        assert_eq!(
            committed.as_slice(),
            image.as_slice(),
            "{rel}: regenerate with `otodrill sim tool-definitions --system vanderbilt --out systems`"
        );
        assert_eq!(
            cfg.tool_definition(rel).unwrap(),
            committed,
            "{rel}: the built-in copy"
        );
        let tool = cfg
            .tools
            .iter()
            .find(|t| matches!(&t.tracker_id, otodrill_formats::system::TrackerId::Name(p) if p == rel))
            .unwrap();
        assert_eq!(usize::from(committed[28]), tool.markers_mm.len());
        for (k, m) in tool.markers_mm.iter().enumerate() {
            for (j, v) in m.iter().enumerate() {
                let at = 72 + 12 * k + 4 * j;
                let f = f32::from_le_bytes(committed[at..at + 4].try_into().unwrap());
                assert!((f64::from(f) - v).abs() < 1e-4, "{rel} marker {k}");
            }
        }
    }
}
