//! Interoperability with the NDI CAPI host library (`ndicapi` on PyPI, module `ndicapy`): it
//! runs a Combined API session against our NDI simulator over TCP, with a ROM upload.
//!
//! Skips with a message unless the peer is installed; with `OTODRILL_REQUIRE_PEERS=1` (CI) a
//! missing peer fails. The Python is `OTODRILL_PEER_PYTHON`, or `python3`.

#[path = "../../drivers/tests/peers/mod.rs"]
mod peers;

use std::process::Command;

use otodrill_devices::MarkerId;
use otodrill_sim::ndi::{NdiDevice, NdiDeviceConfig, NdiSim};
use otodrill_sim::script::ScriptedTracker;

#[test]
fn ndicapy_runs_a_session_against_our_simulator() {
    let Some(python) = peers::python_with("ndicapy") else {
        return;
    };
    let truth = ScriptedTracker::default_tools(60.0);
    let ids: Vec<MarkerId> = truth.tools.iter().map(|t| t.id.clone()).collect();
    // Tool 0 wired (0A), tools 1 and 2 passive: the ROM upload gets tool 1. Two enabled tools
    // keep the BX reply under 128 bytes: ndicapy's `ndiCommand` returns the reply as a C
    // string decoded as UTF-8, so a BX length byte of 0x80..0xFF after `C4 A5` raises
    // UnicodeDecodeError in the peer (seen with three tools, 129 bytes; see
    // docs/devices/ndi-polaris.md). Our own driver has no such limit.
    let device = NdiDevice::new(NdiDeviceConfig::split(&ids, 1, 60.0), Box::new(truth));
    let sim = NdiSim::tcp("127.0.0.1:0", device).unwrap();
    let addr = sim.local_addr().unwrap();
    let handle = sim.spawn();
    let dir = std::env::temp_dir().join(format!("otodrill-ndicapy-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let rom = dir.join("passive.rom");
    std::fs::write(
        &rom,
        (0..752u32).map(|i| (i % 251) as u8).collect::<Vec<_>>(),
    )
    .unwrap();
    let out = Command::new(&python)
        .arg(peers::script("ndi_peer.py"))
        .args([addr.ip().to_string(), addr.port().to_string()])
        .arg(&rom)
        .output()
        .unwrap();
    let sim = handle.stop().unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    assert!(
        out.status.success(),
        "ndicapy: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    eprintln!("{r}");
    let okay = &r["NDI_OKAY"];
    for (cmd, err) in r["errors"].as_object().unwrap() {
        assert_eq!(err, okay, "{cmd} failed: {r}");
    }
    // Out of order: refused with the device's error (ndicapi reports the ERRORxx code).
    let refused = |key: &str, code: &str| {
        let e = r[key].as_str().unwrap_or_default().to_string();
        assert!(e.contains(code), "{key}: {e}");
    };
    refused("tstart_before_init_error", "0x10"); // system not initialized
    refused("tx_after_tstop_error", "0x0c"); // invalid in current mode
    let h = r["rom_handle"].as_u64().unwrap() as u8;
    assert_eq!(r["enabled"], serde_json::json!([h, 0x0A]));
    // The uploaded ROM arrived whole (PVWR 64 bytes at a time; ndicapi pads to 1024).
    let written = sim.device().rom(h).unwrap();
    assert!(
        written.len() >= 768 && written.len() % 64 == 0,
        "{}",
        written.len()
    );
    assert!(
        written
            .iter()
            .take(752)
            .enumerate()
            .all(|(i, b)| *b == (i % 251) as u8)
    );
    // Tool 0 (0A) is static at (-200, 0, -1000) mm, identity rotation, in BX and TX.
    for reply in ["bx", "tx"] {
        let t = r[reply]["0A"].as_array().unwrap();
        let v: Vec<f64> = t.iter().map(|v| v.as_f64().unwrap()).collect();
        assert!((v[0] - 1.0).abs() < 1e-3, "{reply} {v:?}");
        assert!(
            (v[4] + 200.0).abs() < 0.01 && (v[6] + 1000.0).abs() < 0.01,
            "{reply} {v:?}"
        );
    }
    let frames: Vec<u64> = r["bx_frames"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f.as_u64().unwrap())
        .collect();
    assert!(frames.windows(2).all(|w| w[1] >= w[0]), "{frames:?}");
    assert!(sim.device().stats().errors >= 2);
}
