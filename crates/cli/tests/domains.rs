//! Every number from a file is checked for its domain: a command refuses what it cannot mean,
//! naming the file, instead of printing `null` or a meaningless `0.0` with exit 0; and work
//! that grows with its input grows linearly.

mod common;
use common::*;

use std::time::Instant;

#[test]
fn an_outlier_of_1e160_is_refused_by_stats_calibrate_and_register() {
    let dir = tempfile::tempdir().unwrap();
    let dev = write(
        dir.path(),
        "dev.json",
        "[[1e160, 0], [0.1, 0.2], [0.3, -0.1], [0.2, 0.1]]",
    );
    fails_with(&["stats", "--deviations", s(&dev)], "beyond 1000000 mm");
    let identity_at = |x: &str| format!("[[1,0,0,{x}],[0,1,0,0],[0,0,1,0],[0,0,0,1]]");
    let poses = format!(
        "[{}, {}, {}]",
        identity_at("1e160"),
        identity_at("0"),
        identity_at("1")
    );
    let p = write(dir.path(), "pivot.json", &poses);
    fails_with(&["calibrate", "pivot", "--poses", s(&p)], "pivot.json");
    let fixed = write(
        dir.path(),
        "fixed.json",
        "[[0,0,0],[1e160,0,0],[0,1,0],[0,0,1]]",
    );
    let moving = write(
        dir.path(),
        "moving.json",
        "[[0,0,0],[1,0,0],[0,1,0],[0,0,1]]",
    );
    fails_with(
        &["register", "--fixed", s(&fixed), "--moving", s(&moving)],
        "fixed.json",
    );
}

#[test]
fn register_predicts_the_tre_at_many_targets_in_linear_time() {
    let dir = tempfile::tempdir().unwrap();
    let n = 100_000;
    let points: Vec<[f64; 3]> = (0..n)
        .map(|i| {
            let t = i as f64 * 0.001;
            [100.0 * t.cos(), 100.0 * t.sin(), 10.0 * (3.0 * t).sin()]
        })
        .collect();
    let text = serde_json::to_string(&points).unwrap();
    let fixed = write(dir.path(), "fixed.json", &text);
    let moving = write(dir.path(), "moving.json", &text);
    let targets = write(dir.path(), "targets.json", &text);
    let started = Instant::now();
    let out = ok_json(&[
        "register",
        "--fixed",
        s(&fixed),
        "--moving",
        s(&moving),
        "--target",
        s(&targets),
        "--fle-mm",
        "0.3",
    ]);
    // One target at a time over every fiducial took 10^10 steps here.
    assert!(started.elapsed().as_secs() < 30, "{:?}", started.elapsed());
    assert_eq!(out["predicted_tre_rms_mm"].as_array().unwrap().len(), n);
}
