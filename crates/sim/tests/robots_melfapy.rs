//! Interoperability smoke test: the PyPI package `melfapy` (an independent MXT client) drives
//! our MELFA controller simulator over loopback UDP (tests/peers/melfa_smoke.py).
//!
//! Skips when no Python with melfapy is found, unless `OTODRILL_REQUIRE_PEERS=1`, in which case
//! a missing peer fails. Python is taken from `OTODRILL_PEER_PYTHON`, else the CI venv
//! `target/peers-venv/bin/python`, else `python3`.

use std::path::PathBuf;
use std::process::Command;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use otodrill_sim::melfa::{EndReason, MelfaSim, MelfaSimConfig, MelfaSimState};
use otodrill_sim::pose::PoseIntegrator;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn python() -> Option<PathBuf> {
    let mut candidates = Vec::new();
    if let Ok(p) = std::env::var("OTODRILL_PEER_PYTHON") {
        candidates.push(PathBuf::from(p));
    }
    candidates.push(root().join("target/peers-venv/bin/python"));
    candidates.push(PathBuf::from("python3"));
    let script = root().join("tests/peers/melfa_smoke.py");
    candidates.into_iter().find(|py| {
        Command::new(py)
            .arg(&script)
            .arg("--check")
            .output()
            .is_ok_and(|o| o.status.success())
    })
}

#[test]
fn melfapy_drives_our_melfa_simulator() {
    let required = std::env::var("OTODRILL_REQUIRE_PEERS").is_ok_and(|v| v == "1");
    let Some(py) = python() else {
        assert!(
            !required,
            "OTODRILL_REQUIRE_PEERS=1 but no Python with melfapy (pip install -r tests/peers/requirements.txt)"
        );
        eprintln!("skipping: melfapy not installed (set OTODRILL_REQUIRE_PEERS=1 to fail instead)");
        return;
    };
    let sim = MelfaSim::bind(
        "127.0.0.1:0".parse().unwrap(),
        MelfaSimConfig::default(),
        PoseIntegrator::kr3_home(),
    )
    .unwrap();
    let addr = sim.local_addr().unwrap();
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    let handle = std::thread::spawn(move || {
        let mut sim = sim;
        let end = sim.run_realtime(Some(Duration::from_secs(60)), &flag);
        (sim, end)
    });
    let out = Command::new(&py)
        .arg(root().join("tests/peers/melfa_smoke.py"))
        .arg(addr.ip().to_string())
        .arg(addr.port().to_string())
        .output()
        .expect("run python");
    let (sim, end) = {
        if !out.status.success() {
            stop.store(true, Ordering::Relaxed);
        }
        handle.join().unwrap()
    };
    assert!(
        out.status.success(),
        "melfapy smoke test failed:\n{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(end, MelfaSimState::Ended(EndReason::EndCommand));
    let o = sim.truth().offset();
    assert!(
        (o[0] - 3.0).abs() < 1e-3 && (o[2] + 2.0).abs() < 1e-3,
        "{o:?}"
    );
}
