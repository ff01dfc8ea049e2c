//! NIfTI-1: the parser on arbitrary bytes, and the file reader (gzip-compressed or not, told by
//! its first bytes) on the same bytes written to a file. Neither may panic or allocate beyond
//! the header's bounds; a volume read is whole.
#![no_main]

use libfuzzer_sys::fuzz_target;
use otodrill_imaging::nifti::{parse_nifti, read_nifti};

fuzz_target!(|data: &[u8]| {
    let path = std::path::Path::new("fuzz.nii");
    if let Ok(v) = parse_nifti(data, path) {
        assert_eq!(v.voxels().len(), v.dims().iter().product::<usize>());
    }
    let file = otodrill_fuzz::scratch("nii", data);
    let _ = read_nifti(&file);
});
