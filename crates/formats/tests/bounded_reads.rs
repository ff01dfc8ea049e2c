//! Every file reader refuses a device, a pipe or a folder before reading a byte: `/dev/zero` as
//! a point file once took 2 GB before it failed.

use std::path::Path;
use std::time::Instant;

use otodrill_formats::{SystemConfig, read_points, read_poses};

fn refused(what: &str, read: impl Fn(&Path) -> Result<(), String>) {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join(what);
    std::os::unix::fs::symlink("/dev/zero", &p).unwrap();
    let started = Instant::now();
    let e = read(&p).unwrap_err();
    assert!(started.elapsed().as_secs() < 2, "{what}: at once");
    assert!(e.contains("not a regular file") && e.contains(what), "{e}");
}

#[test]
fn dev_zero_is_refused_as_points_poses_and_a_system_file() {
    refused("points.json", |p| {
        read_points(p).map(drop).map_err(|e| e.to_string())
    });
    refused("poses.csv", |p| {
        read_poses(p).map(drop).map_err(|e| e.to_string())
    });
    refused("site.toml", |p| {
        SystemConfig::from_path(p)
            .map(drop)
            .map_err(|e| e.to_string())
    });
}

#[test]
fn a_folder_is_not_a_point_file() {
    let dir = tempfile::tempdir().unwrap();
    let e = read_points(dir.path()).unwrap_err().to_string();
    assert!(
        e.contains("not a regular file") || e.contains("cannot read"),
        "{e}"
    );
}
