//! System files: the two shipped ones parse, typos and out-of-range values are refused with a
//! message naming the key.

use std::path::{Path, PathBuf};

use otodrill_formats::FormatError;
use otodrill_formats::system::{
    CorrectionMode, CorrectionTool, EMBEDDED_SYSTEMS, Endpoint, RobotKind, SystemConfig, ToolRole,
    TrackerId, TrackerKind, embedded,
};

fn systems_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../systems")
}

fn hannover_text() -> String {
    std::fs::read_to_string(systems_dir().join("hannover.toml")).unwrap()
}

#[test]
fn hannover_parses_with_the_papers_numbers() {
    let c = SystemConfig::from_path(&systems_dir().join("hannover.toml")).unwrap();
    assert_eq!(c.name, "hannover");
    assert_eq!(c.robot.kind, RobotKind::KukaRsi);
    assert_eq!(c.robot.cycle_ms, 12.0);
    assert_eq!(c.robot.correction_mode, Some(CorrectionMode::Absolute));
    assert_eq!(c.robot.correction_tool, CorrectionTool::Tcp);
    assert_eq!(c.robot.repeatability_mm, 0.05);
    assert_eq!(
        c.robot_endpoint().unwrap(),
        Endpoint::Udp {
            host: "192.168.1.10".into(),
            port: 49152
        }
    );
    assert_eq!(c.robot.controller_ip, Some("192.168.1.2".parse().unwrap()));
    assert_eq!(c.tracker.sender_ip, Some("192.168.2.2".parse().unwrap()));
    assert_eq!(c.tracker.kind, TrackerKind::Dtrack);
    assert_eq!((c.tracker.rate_hz, c.tracker.latency_ms), (25.0, 40.0));
    assert_eq!(
        c.tracker_endpoint().unwrap(),
        Endpoint::Udp {
            host: "192.168.2.10".into(),
            port: 5000
        }
    );
    assert_eq!(
        c.tool(ToolRole::Tool).map(|t| &t.tracker_id),
        Some(&TrackerId::Number(0))
    );
    assert!(c.tool(ToolRole::Pointer).and_then(|t| t.tip_mm).is_some());
    assert_eq!(
        (c.patient_filter.static_alpha, c.patient_filter.moving_alpha),
        (0.9, 0.05)
    );
    assert_eq!(
        (
            c.patient_filter.slerp_static_alpha,
            c.patient_filter.slerp_moving_alpha
        ),
        (0.05, 0.9)
    );
    assert_eq!(c.kalman.sample_time_s, 0.02);
    assert_eq!(c.igtl.map(|i| i.port), Some(18944));
}

#[test]
fn vanderbilt_parses_with_the_papers_numbers() {
    let c = SystemConfig::from_path(&systems_dir().join("vanderbilt.toml")).unwrap();
    assert_eq!(c.robot.kind, RobotKind::MelfaMxt);
    assert_eq!((c.robot.cycle_ms, c.robot.link_cycle_ms), (40.0, Some(7.1)));
    assert_eq!(c.robot.correction_mode, None);
    assert_eq!(c.robot.repeatability_mm, 0.02);
    assert_eq!(
        c.robot_endpoint().unwrap(),
        Endpoint::Udp {
            host: "192.168.0.20".into(),
            port: 10000
        }
    );
    assert_eq!(c.tracker.kind, TrackerKind::Ndi);
    assert_eq!(c.tracker.noise_rms_mm, 0.25);
    assert_eq!(
        c.tracker_endpoint().unwrap(),
        Endpoint::Serial {
            device: "/dev/ttyUSB0".into(),
            baud: Some(115200)
        }
    );
    assert!(c.tool(ToolRole::Detent).is_some());
    assert_eq!(
        c.tool(ToolRole::Tool).map(|t| &t.tracker_id),
        Some(&TrackerId::Name("rom/8700339.rom".into()))
    );
}

#[test]
fn embedded_copies_are_the_files() {
    for name in EMBEDDED_SYSTEMS {
        let file = std::fs::read_to_string(systems_dir().join(format!("{name}.toml"))).unwrap();
        assert_eq!(embedded(name), Some(file.as_str()));
        assert!(SystemConfig::from_embedded(name).unwrap().is_ok());
    }
    assert_eq!(embedded("nowhere"), None);
}

#[test]
fn a_typo_in_a_key_is_refused_naming_key_and_line() {
    let text = hannover_text().replace("cycle_ms = 12", "cylce_ms = 12");
    let err = SystemConfig::from_str(&text).unwrap_err();
    let msg = err.to_string();
    assert!(matches!(err, FormatError::Toml { .. }), "{msg}");
    assert!(msg.contains("cylce_ms") && msg.contains("line"), "{msg}");

    let text = hannover_text().replace("[kalman]", "[kalman]\nsample_time_ms = 20");
    let msg = SystemConfig::from_str(&text).unwrap_err().to_string();
    assert!(msg.contains("sample_time_ms"), "{msg}");
}

#[test]
fn unknown_kinds_are_refused() {
    let text = hannover_text().replace("kind = \"kuka-rsi\"", "kind = \"kuka-eki\"");
    let msg = SystemConfig::from_str(&text).unwrap_err().to_string();
    assert!(
        msg.contains("kuka-eki") && msg.contains("kuka-rsi"),
        "{msg}"
    );
}

fn config_error(text: &str) -> (String, String) {
    match SystemConfig::from_str(text) {
        Err(FormatError::Config { key, message, .. }) => (key, message),
        other => panic!("expected a Config error, got {other:?}"),
    }
}

#[test]
fn out_of_range_values_are_refused_naming_the_key() {
    let h = hannover_text();
    let cases: &[(&str, &str, &str)] = &[
        (
            "static_alpha = 0.9 ",
            "static_alpha = 1.9 ",
            "patient_filter.static_alpha",
        ),
        ("rate_hz = 25", "rate_hz = -25", "tracker.rate_hz"),
        ("cycle_ms = 12", "cycle_ms = 10", "robot.cycle_ms"),
        (
            "correction_mode = \"absolute\"",
            "",
            "robot.correction_mode",
        ),
        (
            "udp://192.168.2.10:5000",
            "tcp://192.168.2.10:5000",
            "tracker.url",
        ),
        (
            "udp://192.168.1.10:49152",
            "udp://192.168.1.10:0",
            "robot.url",
        ),
        ("max_step_mm = 0.1", "max_step_mm = 0", "robot.max_step_mm"),
        ("tracker_id = 3", "tracker_id = 2", "tools[3].tracker_id"),
        (
            "tracker_id = 3",
            "tracker_id = \"pointer.rom\"",
            "tools[3].tracker_id",
        ),
        (
            "sample_time_s = 0.02",
            "sample_time_s = 0",
            "kalman.sample_time_s",
        ),
        ("port = 18944", "port = 0", "igtl.port"),
    ];
    for (from, to, key) in cases {
        assert!(h.contains(from), "fixture lacks {from:?}");
        let (got, message) = config_error(&h.replacen(from, to, 1));
        assert_eq!(&got, key, "{from} -> {to}: {message}");
    }
    let (_, message) = config_error(&h.replacen("static_alpha = 0.9 ", "static_alpha = 1.9 ", 1));
    assert!(
        message.contains("1.9") && message.contains("[0, 1]"),
        "{message}"
    );
    let err = SystemConfig::from_str(&h.replacen("rate_hz = 25", "rate_hz = 0", 1)).unwrap_err();
    assert!(err.to_string().contains("`tracker.rate_hz`"), "{err}");
}

#[test]
fn swapped_slerp_alphas_are_caught() {
    // The classic mistake: using eq. 7's sense of alpha in eq. 9.
    let h = hannover_text()
        .replace("slerp_static_alpha = 0.05", "slerp_static_alpha = 0.9")
        .replace("slerp_moving_alpha = 0.9", "slerp_moving_alpha = 0.05");
    let (key, message) = config_error(&h);
    assert_eq!(key, "patient_filter.slerp_static_alpha");
    assert!(message.contains("eq. 9"), "{message}");
}

#[test]
fn melfa_and_ndi_specific_rules() {
    let v = std::fs::read_to_string(systems_dir().join("vanderbilt.toml")).unwrap();
    let cases: &[(&str, &str, &str)] = &[
        (
            "link_cycle_ms = 7.1",
            "link_cycle_ms = 70",
            "robot.link_cycle_ms",
        ),
        (
            "cycle_ms = 40",
            "cycle_ms = 40\ncorrection_mode = \"relative\"",
            "robot.correction_mode",
        ),
        ("?baud=115200", "?baud=115201", "tracker.url"),
        (
            "serial:///dev/ttyUSB0",
            "udp://10.0.0.2:8765",
            "tracker.url",
        ),
        ("tip_mm = [0, 0, -130]", "", "tools[3].tip_mm"),
        (
            "cycle_ms = 40",
            "cycle_ms = 40\ncontroller_ip = \"192.168.0.20\"",
            "robot.controller_ip",
        ),
        (
            "rate_hz = 25 ",
            "rate_hz = 25\nsender_ip = \"192.168.0.30\"",
            "tracker.sender_ip",
        ),
    ];
    for (from, to, key) in cases {
        assert!(v.contains(from), "fixture lacks {from:?}");
        let text = if to.is_empty() {
            // Move the pointer's tip onto the patient's marker, which has none (only pointers
            // and detent markers have one).
            v.replacen(from, "", 1).replacen(
                "role = \"patient\"",
                "role = \"patient\"\ntip_mm = [0, 0, 1]",
                1,
            )
        } else {
            v.replacen(from, to, 1)
        };
        let key = if to.is_empty() {
            "tools[1].tip_mm"
        } else {
            key
        };
        let (got, message) = config_error(&text);
        assert_eq!(got, key, "{from} -> {to}: {message}");
    }
    // NDI over TCP (Vega) is fine.
    let tcp = v.replacen(
        "serial:///dev/ttyUSB0?baud=115200",
        "tcp://10.0.0.2:8765",
        1,
    );
    assert!(SystemConfig::from_str(&tcp).is_ok());
}

#[test]
fn endpoint_parsing() {
    assert_eq!(
        Endpoint::parse("tcp://[::1]:8765").unwrap(),
        Endpoint::Tcp {
            host: "::1".into(),
            port: 8765
        }
    );
    assert_eq!(
        Endpoint::parse("serial:///dev/ttyS0").unwrap(),
        Endpoint::Serial {
            device: "/dev/ttyS0".into(),
            baud: None
        }
    );
    for bad in [
        "0.0.0.0:5000",
        "udp://0.0.0.0",
        "udp://:5000",
        "udp://h:70000",
        "serial://ttyS0",
        "http://h:1",
    ] {
        assert!(Endpoint::parse(bad).is_err(), "{bad}");
    }
}
