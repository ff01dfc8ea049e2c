//! `otodrill figure fusion`: Fig. 7 as PNG, SVG and CSV, and its scores as JSON.

mod common;
use common::*;

#[test]
fn figure_fusion_writes_the_csv_png_and_svg_and_prints_the_scores() {
    assert!(otodrill(&["figure", "fusion", "--help"]).status.success());
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("fig");
    let v = ok_json(&[
        "figure",
        "fusion",
        "--system",
        "hannover",
        "--out",
        s(&out),
        "--seed",
        "3",
    ]);
    assert_eq!(v["system"], "hannover");
    assert_eq!(v["seed"], 3);

    let csv = std::fs::read_to_string(out.join("fig7_fusion.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(
        lines.next(),
        Some("t_s,truth_mm,raw_mm,lowpass_mm,kalman_paper_mm,kalman_improved_mm")
    );
    let rows = lines.count();
    assert_eq!(rows as u64, v["samples"].as_u64().unwrap());
    // At least 9 s of 20 ms filter steps.
    assert!(rows >= 450, "{rows} rows");

    let png = std::fs::read(out.join("fig7_fusion.png")).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    assert!(png.len() > 20_000, "PNG of {} bytes", png.len());
    let svg = std::fs::read_to_string(out.join("fig7_fusion.svg")).unwrap();
    assert!(
        svg.len() > 20_000 && svg.contains("<svg"),
        "SVG of {} bytes",
        svg.len()
    );
    assert!(svg.contains("Fig. 7"), "the title is in the SVG");

    for key in ["raw", "lowpass", "kalman_paper", "kalman_improved"] {
        let s = &v["signals"][key];
        assert!(s["lag_ms"].as_f64().unwrap().is_finite(), "{key}: {s}");
        let noise = s["noise_rms_mm"].as_f64().unwrap();
        assert!(noise > 0.0 && noise < 1.0, "{key}: {s}");
        // The legend carries each signal's lag and noise.
        let lag = format!("lag {:.0} ms", s["lag_ms"].as_f64().unwrap());
        assert!(svg.contains(&lag), "{key}: {lag} in the legend");
    }
}

#[test]
fn figure_fusion_refuses_an_unknown_system() {
    let dir = tempfile::tempdir().unwrap();
    fails_with(
        &[
            "figure",
            "fusion",
            "--system",
            s(&dir.path().join("nope.toml")),
            "--out",
            s(dir.path()),
        ],
        "nope.toml",
    );
}
