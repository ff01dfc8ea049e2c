//! MCAP: the reader of loop recordings on arbitrary bytes (magic, records, a file cut short).
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = otodrill_formats::mcap::read(data);
});
