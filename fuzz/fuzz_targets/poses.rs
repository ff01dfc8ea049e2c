//! Pose lists (JSON and CSV), point sets and deviations: the parsers on arbitrary text; every
//! pose list that parses writes and parses back to as many poses.
#![no_main]

use libfuzzer_sys::fuzz_target;
use otodrill_formats::deviations::parse_deviations;
use otodrill_formats::points::parse_points;
use otodrill_formats::poses::{CsvLayout, parse_poses_csv, parse_poses_json, poses_to_csv};

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let origin = std::path::Path::new("fuzz");
    for parsed in [parse_poses_json(text, origin), parse_poses_csv(text, origin)] {
        if let Ok(poses) = parsed {
            if let Ok(csv) = poses_to_csv(&poses, CsvLayout::Matrix16) {
                let back = parse_poses_csv(&csv, origin).expect("written poses parse");
                assert_eq!(back.len(), poses.len());
            }
        }
    }
    let _ = parse_points(text, origin);
    let _ = parse_deviations(text, origin);
});
