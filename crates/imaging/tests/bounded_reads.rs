//! Readers bound what they allocate: a header that claims too many voxels, gzip data that
//! expands past the header's size, a NRRD data file outside the header's folder, or a device
//! as input gets a clear error before the memory is taken.

use std::path::{Path, PathBuf};
use std::time::Instant;

use nalgebra::Matrix4;
use otodrill_imaging::{Volume, gz, read_volume, write_volume};

fn small(dir: &Path, name: &str) -> PathBuf {
    let p = dir.join(name);
    let v = Volume::filled([2, 2, 2], 1.0, Matrix4::identity()).unwrap();
    write_volume(&p, &v).unwrap();
    p
}

fn error_of(p: &Path) -> String {
    let started = Instant::now();
    let e = read_volume(p).unwrap_err().to_string();
    assert!(started.elapsed().as_secs() < 5, "refused at once: {e}");
    assert!(e.contains(&p.display().to_string()), "names the file: {e}");
    e
}

#[test]
fn a_nifti_header_claiming_32767_cubed_voxels_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let p = small(dir.path(), "huge.nii");
    let mut bytes = std::fs::read(&p).unwrap();
    for i in 1..=3 {
        let at = 40 + 2 * i; // dim[i], little-endian i16
        bytes[at..at + 2].copy_from_slice(&32767i16.to_le_bytes());
    }
    std::fs::write(&p, bytes).unwrap();
    assert!(error_of(&p).contains("voxels read at most"));
}

#[test]
fn a_nrrd_header_claiming_100000_cubed_voxels_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("huge.nrrd");
    let header =
        "NRRD0004\ntype: float\ndimension: 3\nsizes: 100000 100000 100000\nencoding: raw\n\n";
    std::fs::write(&p, header).unwrap();
    assert!(error_of(&p).contains("voxels read at most"));
}

#[test]
fn a_nii_gz_that_expands_past_its_header_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let p = small(dir.path(), "bomb.nii");
    let mut raw = std::fs::read(&p).unwrap();
    raw.resize(raw.len() + (256 << 20), 0); // 256 MB of zeros: about 250 KB compressed
    let gz_path = dir.path().join("bomb.nii.gz");
    std::fs::write(&gz_path, gz::gzip(&raw).unwrap()).unwrap();
    drop(raw);
    assert!(error_of(&gz_path).contains("expands past"));
}

#[test]
fn nrrd_gzip_data_that_expands_past_the_voxels_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("bomb.nrrd");
    let mut bytes =
        b"NRRD0004\ntype: float\ndimension: 3\nsizes: 2 2 2\nencoding: gzip\n\n".to_vec();
    bytes.extend(gz::gzip(&vec![0u8; 64 << 20]).unwrap());
    std::fs::write(&p, bytes).unwrap();
    assert!(error_of(&p).contains("expands past"));
}

#[test]
fn a_nrrd_data_file_outside_the_headers_folder_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let inner = dir.path().join("scan");
    std::fs::create_dir(&inner).unwrap();
    std::fs::write(dir.path().join("secret.raw"), vec![0u8; 32]).unwrap();
    std::os::unix::fs::symlink(dir.path().join("secret.raw"), inner.join("link.raw")).unwrap();
    for name in ["/dev/zero", "/etc/passwd", "../secret.raw", "link.raw"] {
        let p = inner.join("scan.nhdr");
        let header = format!(
            "NRRD0004\ntype: float\ndimension: 3\nsizes: 2 2 1\nencoding: raw\ndata file: {name}\n"
        );
        std::fs::write(&p, header).unwrap();
        let e = error_of(&p);
        assert!(e.contains("not inside the header's folder"), "{name}: {e}");
    }
    // Inside the folder it is read.
    std::fs::write(inner.join("ok.raw"), vec![0u8; 16]).unwrap();
    let p = inner.join("ok.nhdr");
    std::fs::write(
        &p,
        "NRRD0004\ntype: float\ndimension: 3\nsizes: 2 2 1\nencoding: raw\ndata file: ok.raw\n",
    )
    .unwrap();
    assert_eq!(read_volume(&p).unwrap().dims(), [2, 2, 1]);
}

#[test]
fn dev_zero_as_a_volume_is_refused_before_a_byte_is_read() {
    let dir = tempfile::tempdir().unwrap();
    for name in ["zero.nii", "zero.nii.gz", "zero.nrrd"] {
        let p = dir.path().join(name);
        std::os::unix::fs::symlink("/dev/zero", &p).unwrap();
        assert!(error_of(&p).contains("not a regular file"), "{name}");
    }
}
