//! NRRD: the reader on arbitrary bytes as an attached `.nrrd` file (header, encodings raw,
//! gzip and text, byte and line skips, a detached data file it must keep inside the folder).
#![no_main]

use libfuzzer_sys::fuzz_target;
use otodrill_imaging::nrrd::read_nrrd;

fuzz_target!(|data: &[u8]| {
    let file = otodrill_fuzz::scratch("nrrd", data);
    if let Ok(v) = read_nrrd(&file) {
        assert_eq!(v.voxels().len(), v.dims().iter().product::<usize>());
    }
});
