//! Helpers shared by the command-line tests: run the binary, expect JSON or a failure.

#![allow(dead_code)] // each test binary uses its own subset

use std::ffi::OsStr;
use std::net::UdpSocket;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};

use serde_json::Value;

pub fn otodrill(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_otodrill"))
        .args(args)
        .output()
        .expect("run otodrill")
}

/// Runs; fails the test with stderr if the command failed.
pub fn ok(args: &[&str]) -> Output {
    let out = otodrill(args);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "otodrill {args:?} failed: {stderr}");
    out
}

/// Runs and parses stdout as JSON; fails the test with stderr if the command failed.
pub fn ok_json(args: &[&str]) -> Value {
    serde_json::from_slice(&ok(args).stdout).expect("stdout is JSON")
}

/// Starts the binary with piped stdout and stderr.
pub fn spawn(args: &[impl AsRef<OsStr>]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_otodrill"))
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn otodrill")
}

/// A free UDP port on loopback (bound, read, released).
pub fn free_udp_port() -> u16 {
    let s = UdpSocket::bind("127.0.0.1:0").unwrap();
    s.local_addr().unwrap().port()
}

/// Runs and expects a failure: nothing on stdout, `needle` in the message.
pub fn fails_with(args: &[&str], needle: &str) {
    let out = otodrill(args);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "otodrill {args:?} should fail");
    assert!(out.stdout.is_empty(), "nothing on stdout when failing");
    assert!(
        stderr.contains(needle),
        "stderr {stderr:?} should mention {needle:?}"
    );
}

pub fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

pub fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}
