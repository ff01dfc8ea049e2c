//! What the file readers' fuzz targets share.

use std::path::PathBuf;

/// `data` written to this process's scratch file with extension `ext`, alone in its own folder
/// under the system's temp folder (so a NRRD header's data file can name nothing else), and
/// overwritten each run: the path to read.
pub fn scratch(ext: &str, data: &[u8]) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("otodrill-fuzz-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("creating the scratch folder");
    let path = dir.join(format!("input.{ext}"));
    std::fs::write(&path, data).expect("writing the scratch file");
    path
}
