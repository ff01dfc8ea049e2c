//! 3D Slicer markups: the parser on arbitrary text, then its fiducials and plan; what parses
//! writes and parses back to the same number of markups.
#![no_main]

use libfuzzer_sys::fuzz_target;
use otodrill_formats::markups::{fiducials_of, markups_to_string, parse_markups, plan_of};

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let origin = std::path::Path::new("fuzz.mrk.json");
    if let Ok(m) = parse_markups(text, origin) {
        let _ = fiducials_of(&m, origin);
        let _ = plan_of(&m, origin);
        if let Ok(out) = markups_to_string(&m) {
            let back = parse_markups(&out, origin).expect("written markups parse");
            assert_eq!(back.len(), m.len());
        }
    }
});
