//! System files: the TOML parser and every validation rule on arbitrary text.
#![no_main]

use libfuzzer_sys::fuzz_target;
use otodrill_formats::SystemConfig;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    if let Ok(cfg) = SystemConfig::parse(text, std::path::Path::new("fuzz.toml")) {
        let _ = cfg.robot_endpoint();
        let _ = cfg.tracker_endpoint();
    }
});
