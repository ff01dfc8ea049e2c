//! The command line's contract: JSON keys, exit codes and messages, on real files.

mod common;
use common::*;

use std::path::Path;

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use serde_json::Value;

fn matrices_json(poses: &[Isometry3<f64>]) -> String {
    let rows: Vec<Vec<Vec<f64>>> = poses
        .iter()
        .map(|p| {
            let m = p.to_homogeneous();
            (0..4)
                .map(|r| (0..4).map(|c| m[(r, c)]).collect())
                .collect()
        })
        .collect();
    serde_json::to_string(&rows).unwrap()
}

fn matrix(v: &Value) -> nalgebra::Matrix4<f64> {
    nalgebra::Matrix4::from_fn(|r, c| v[r][c].as_f64().unwrap())
}

fn iso(rx: f64, ry: f64, rz: f64, t: [f64; 3]) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(t[0], t[1], t[2]),
        UnitQuaternion::from_euler_angles(rx, ry, rz),
    )
}

#[test]
fn every_command_has_help() {
    for args in [
        vec!["--help"],
        vec!["register", "--help"],
        vec!["calibrate", "--help"],
        vec!["calibrate", "pivot", "--help"],
        vec!["calibrate", "two-bit", "--help"],
        vec!["calibrate", "detent", "--help"],
        vec!["stats", "--help"],
        vec!["system", "--help"],
        vec!["demo", "--help"],
        vec!["sim", "run", "--help"],
        vec!["figure", "fusion", "--help"],
        vec!["replay", "--help"],
        vec!["plan", "--help"],
    ] {
        assert!(otodrill(&args).status.success(), "{args:?}");
    }
    let help = otodrill(&["calibrate", "hand-eye", "--help"]);
    let text = String::from_utf8_lossy(&help.stdout);
    assert!(
        text.contains("park-martin") && text.contains("tsai-lenz"),
        "{text}"
    );
}

#[test]
fn register_prints_the_contract_keys() {
    let dir = tempfile::tempdir().unwrap();
    let moving = [
        [0.0, 0.0, 0.0],
        [60.0, 0.0, 5.0],
        [0.0, 40.0, -3.0],
        [50.0, 45.0, 20.0],
    ];
    let t = iso(0.2, -0.4, 1.0, [10.0, -20.0, 30.0]);
    let fixed: Vec<[f64; 3]> = moving
        .iter()
        .map(|m| {
            let p = t.transform_point(&Point3::new(m[0], m[1], m[2]));
            [p.x, p.y, p.z]
        })
        .collect();
    let f = write(
        dir.path(),
        "fixed.json",
        &serde_json::to_string(&fixed).unwrap(),
    );
    let m = write(
        dir.path(),
        "moving.json",
        &serde_json::to_string(&moving).unwrap(),
    );
    let targets = write(dir.path(), "t.json", "[[25, 20, 5], [25, 20, 80]]");
    let out = ok_json(&[
        "register",
        "--fixed",
        s(&f),
        "--moving",
        s(&m),
        "--target",
        s(&targets),
        "--fle-mm",
        "0.3",
    ]);
    assert!((matrix(&out["matrix"]) - t.to_homogeneous()).abs().max() < 1e-9);
    assert!(out["fre_rms_mm"].as_f64().unwrap() < 1e-9);
    assert_eq!(out["residuals_mm"].as_array().unwrap().len(), 4);
    assert!(out["fle_estimate_mm"].as_f64().is_some());
    let tre: Vec<f64> = out["predicted_tre_rms_mm"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    // The deeper target is further from the fiducials: its predicted TRE is larger.
    assert!(
        tre.len() == 2 && tre[1] > tre[0] && tre[0] > 0.3 / 2.0 - 1e-9,
        "{tre:?}"
    );
}

#[test]
fn register_reads_slicer_markups_in_ras() {
    let dir = tempfile::tempdir().unwrap();
    let pts = [[10.0, 20.0, 30.0], [-15.0, 5.0, 2.0], [40.0, -30.0, 8.0]];
    let cps: Vec<String> = pts
        .iter()
        .enumerate()
        .map(|(i, p)| {
            format!(
                r#"{{"id": "{i}", "label": "F-{i}", "position": [{}, {}, {}]}}"#,
                p[0], p[1], p[2]
            )
        })
        .collect();
    let mrk = format!(
        r#"{{"markups": [{{"type": "Fiducial", "coordinateSystem": "RAS", "controlPoints": [{}]}}]}}"#,
        cps.join(",")
    );
    let ras = write(dir.path(), "f.mrk.json", &mrk);
    // The same points in LPS: x and y negated.
    let lps: Vec<[f64; 3]> = pts.iter().map(|p| [-p[0], -p[1], p[2]]).collect();
    let plain = write(
        dir.path(),
        "lps.json",
        &serde_json::to_string(&lps).unwrap(),
    );
    let out = ok_json(&["register", "--fixed", s(&plain), "--moving", s(&ras)]);
    assert!(
        (matrix(&out["matrix"]) - nalgebra::Matrix4::identity())
            .abs()
            .max()
            < 1e-9
    );
}

#[test]
fn register_refuses_bad_input_with_a_message() {
    let dir = tempfile::tempdir().unwrap();
    let three = write(dir.path(), "3.json", "[[0,0,0],[1,0,0],[0,1,0]]");
    let four = write(dir.path(), "4.json", "[[0,0,0],[1,0,0],[0,1,0],[0,0,1]]");
    let line = write(dir.path(), "line.json", "[[0,0,0],[1,1,1],[2,2,2]]");
    let broken = write(dir.path(), "broken.json", "[[0,0,0],[1,0]");
    fails_with(
        &["register", "--fixed", s(&three), "--moving", s(&four)],
        "corresponding points",
    );
    fails_with(
        &["register", "--fixed", s(&line), "--moving", s(&line)],
        "collinear",
    );
    fails_with(
        &["register", "--fixed", s(&broken), "--moving", s(&three)],
        "broken.json",
    );
    fails_with(
        &[
            "register",
            "--fixed",
            "/nonexistent.json",
            "--moving",
            s(&three),
        ],
        "nonexistent",
    );
}

#[test]
fn the_demo_refuses_fewer_than_two_holes_before_it_runs() {
    let dir = tempfile::tempdir().unwrap();
    for holes in ["0", "1", "25"] {
        fails_with(
            &["demo", "--holes", holes, "--out", s(dir.path())],
            "--holes",
        );
    }
}

/// Tool orientations (roll, pitch, yaw in rad) of a pivoting session about two and more axes.
const PIVOT_ANGLES: [(f64, f64, f64); 6] = [
    (0.3, 0.0, 0.0),
    (-0.3, 0.1, 0.5),
    (0.0, 0.35, -0.4),
    (0.2, -0.3, 1.0),
    (-0.1, -0.2, 2.0),
    (0.25, 0.25, 3.0),
];

fn pivot_poses(tip: Vector3<f64>, pivot: Vector3<f64>) -> Vec<Isometry3<f64>> {
    PIVOT_ANGLES
        .iter()
        .map(|&(a, b, c)| {
            let q = UnitQuaternion::from_euler_angles(a, b, c);
            Isometry3::from_parts(Translation3::from(pivot - q * tip), q)
        })
        .collect()
}

#[test]
fn pivot_from_seven_column_csv() {
    let dir = tempfile::tempdir().unwrap();
    let tip = Vector3::new(1.0, -2.0, 150.0);
    let pivot = Vector3::new(30.0, 40.0, -900.0);
    let mut csv = String::from("x,y,z,q0,qx,qy,qz\n");
    for p in pivot_poses(tip, pivot) {
        let (t, q) = (p.translation.vector, p.rotation);
        csv += &format!("{},{},{},{},{},{},{}\n", t.x, t.y, t.z, q.w, q.i, q.j, q.k);
    }
    let f = write(dir.path(), "pivot.csv", &csv);
    let out = ok_json(&["calibrate", "pivot", "--poses", s(&f)]);
    let got = |k: &str, i: usize| out[k][i].as_f64().unwrap();
    for i in 0..3 {
        assert!((got("tip_in_tool_mm", i) - tip[i]).abs() < 1e-6);
        assert!((got("pivot_in_tracker_mm", i) - pivot[i]).abs() < 1e-6);
    }
    assert!(out["rms_mm"].as_f64().unwrap() < 1e-6);
    let off = write(
        dir.path(),
        "off.csv",
        "x,y,z,q0,qx,qy,qz\n0,0,0,1.01,0,0,0\n",
    );
    fails_with(
        &["calibrate", "pivot", "--poses", s(&off)],
        "quaternion norm",
    );
}

/// The true `ee_T_tool` and `cam_T_base` of the hand-eye tests.
fn hand_eye_truth() -> (Isometry3<f64>, Isometry3<f64>) {
    (
        iso(0.1, 0.2, -0.3, [5.0, 10.0, 80.0]),
        iso(1.2, -0.4, 0.3, [300.0, -200.0, 1500.0]),
    )
}

#[test]
fn hand_eye_prints_the_contract_keys_and_rob_t_base() {
    let dir = tempfile::tempdir().unwrap();
    let (x, cam_t_base) = hand_eye_truth();
    let rob_t_base = iso(0.0, 0.0, 0.5, [-100.0, 50.0, 0.0]);
    let cam_t_rob = cam_t_base * rob_t_base.inverse();
    let robot: Vec<_> = [
        (0.0, 0.0, 0.0),
        (0.4, 0.0, 0.1),
        (0.0, 0.5, -0.2),
        (-0.3, 0.2, 0.6),
        (0.2, -0.4, -0.5),
    ]
    .iter()
    .enumerate()
    .map(|(i, &(a, b, c))| iso(a, b, c, [500.0 + 20.0 * i as f64, -30.0 * i as f64, 400.0]))
    .collect();
    let tracker: Vec<_> = robot.iter().map(|b| cam_t_base * b * x).collect();
    let r = write(dir.path(), "robot.json", &matrices_json(&robot));
    let t = write(dir.path(), "tracker.json", &matrices_json(&tracker));
    let b = write(
        dir.path(),
        "rob.json",
        &matrices_json(&vec![cam_t_rob; robot.len()]),
    );
    for method in ["park-martin", "tsai-lenz"] {
        let out = ok_json(&[
            "calibrate",
            "hand-eye",
            "--robot",
            s(&r),
            "--tracker",
            s(&t),
            "--base-marker",
            s(&b),
            "--method",
            method,
        ]);
        assert!((matrix(&out["ee_T_tool"]) - x.to_homogeneous()).abs().max() < 1e-6);
        assert!(
            (matrix(&out["cam_T_base"]) - cam_t_base.to_homogeneous())
                .abs()
                .max()
                < 1e-5
        );
        assert!(
            (matrix(&out["rob_T_base"]) - rob_t_base.to_homogeneous())
                .abs()
                .max()
                < 1e-5
        );
        assert!(out["rotation_residual_deg"].as_f64().unwrap() < 1e-6);
        assert!(out["translation_residual_mm"].as_f64().unwrap() < 1e-6);
        assert_eq!(out["method"], method);
    }
    let out = ok_json(&[
        "calibrate",
        "hand-eye",
        "--robot",
        s(&r),
        "--tracker",
        s(&t),
    ]);
    assert!(out.get("rob_T_base").is_none());
    fails_with(
        &[
            "calibrate",
            "hand-eye",
            "--robot",
            s(&r),
            "--tracker",
            s(&t),
            "--method",
            "magic",
        ],
        "park-martin",
    );
    // Rotations about one axis only cannot determine the calibration.
    let flat: Vec<_> = (0..5)
        .map(|i| iso(0.0, 0.0, 0.3 * i as f64, [500.0, 0.0, 400.0]))
        .collect();
    let r1 = write(dir.path(), "r1.json", &matrices_json(&flat));
    let t1 = write(
        dir.path(),
        "t1.json",
        &matrices_json(&flat.iter().map(|b| cam_t_base * b * x).collect::<Vec<_>>()),
    );
    fails_with(
        &[
            "calibrate",
            "hand-eye",
            "--robot",
            s(&r1),
            "--tracker",
            s(&t1),
        ],
        "parallel",
    );
}

#[test]
fn hand_eye_pairs_timestamped_samples_by_time() {
    let dir = tempfile::tempdir().unwrap();
    let (x, cam_t_base) = hand_eye_truth();
    let robot: Vec<_> = [
        (0.0, 0.0, 0.0),
        (0.4, 0.0, 0.1),
        (0.0, 0.5, -0.2),
        (-0.3, 0.2, 0.6),
    ]
    .iter()
    .map(|&(a, b, c)| iso(a, b, c, [500.0, 0.0, 400.0]))
    .collect();
    let timed = |poses: &[Isometry3<f64>], times: &[f64]| {
        let m: Vec<Value> = serde_json::from_str(&matrices_json(poses)).unwrap();
        let objs: Vec<Value> = m
            .into_iter()
            .zip(times)
            .map(|(m, t)| serde_json::json!({"t_s": t, "matrix": m}))
            .collect();
        serde_json::to_string(&objs).unwrap()
    };
    let tracker: Vec<_> = robot.iter().map(|b| cam_t_base * b * x).collect();
    // The tracker file lists its samples in another order, 3 ms off the robot's clock.
    let order = [2usize, 0, 3, 1];
    let shuffled: Vec<_> = order.iter().map(|&i| tracker[i]).collect();
    let times: Vec<f64> = order.iter().map(|&i| i as f64 + 0.003).collect();
    let r = write(dir.path(), "r.json", &timed(&robot, &[0.0, 1.0, 2.0, 3.0]));
    let t = write(dir.path(), "t.json", &timed(&shuffled, &times));
    let out = ok_json(&[
        "calibrate",
        "hand-eye",
        "--robot",
        s(&r),
        "--tracker",
        s(&t),
    ]);
    assert!((matrix(&out["ee_T_tool"]) - x.to_homogeneous()).abs().max() < 1e-6);
    fails_with(
        &[
            "calibrate",
            "hand-eye",
            "--robot",
            s(&r),
            "--tracker",
            s(&t),
            "--max-dt-ms",
            "1",
        ],
        "",
    );
    // One tracker sample dropped; the base marker has all four, 2 ms off: all three streams
    // are paired by time and the calibration uses the three complete samples.
    let rob_t_base = iso(0.0, 0.0, 0.5, [-100.0, 50.0, 0.0]);
    let cam_t_rob = cam_t_base * rob_t_base.inverse();
    let t3 = write(
        dir.path(),
        "t3.json",
        &timed(&tracker[1..], &[1.003, 2.003, 3.003]),
    );
    let b = write(
        dir.path(),
        "b.json",
        &timed(&[cam_t_rob; 4], &[3.002, 2.002, 1.002, 0.002]),
    );
    let out = ok_json(&[
        "calibrate",
        "hand-eye",
        "--robot",
        s(&r),
        "--tracker",
        s(&t3),
        "--base-marker",
        s(&b),
    ]);
    assert_eq!(out["n"], 3);
    assert!(
        (matrix(&out["rob_T_base"]) - rob_t_base.to_homogeneous())
            .abs()
            .max()
            < 1e-6
    );
}

#[test]
fn two_bit_and_detent_give_the_tcp() {
    let dir = tempfile::tempdir().unwrap();
    let cam_t_tool = iso(0.3, -0.2, 0.9, [100.0, 50.0, -1200.0]);
    // Bits along the tool's -y axis from a holder at (0, -40, 10); balls at 60 and 80 mm.
    let holder = Vector3::new(0.0, -40.0, 10.0);
    let axis = -Vector3::y();
    let ball = |l: f64| Point3::from(holder + axis * l);
    let pointer_tip = Vector3::new(0.0, 0.0, -120.0);
    let pointer_at = |p: Point3<f64>, turn: f64| {
        // A pointer pose whose tip lands on p (in the tool frame), seen by the camera.
        let q = UnitQuaternion::from_euler_angles(turn, 0.5, -0.2);
        let tool_t_pointer =
            Isometry3::from_parts(Translation3::from(p.coords - q * pointer_tip), q);
        cam_t_tool * tool_t_pointer
    };
    let files = |name: &str, p: Point3<f64>| {
        let ptr: Vec<_> = (0..4).map(|i| pointer_at(p, 0.1 * i as f64)).collect();
        let tool = vec![cam_t_tool; ptr.len()];
        (
            write(
                dir.path(),
                &format!("{name}-tool.json"),
                &matrices_json(&tool),
            ),
            write(
                dir.path(),
                &format!("{name}-ptr.json"),
                &matrices_json(&ptr),
            ),
        )
    };
    let (st, sp) = files("short", ball(60.0));
    let (lt, lp) = files("long", ball(80.0));
    let out = ok_json(&[
        "calibrate",
        "two-bit",
        "--pointer-tip-mm",
        "0,0,-120",
        "--short-tool",
        s(&st),
        "--short-pointer",
        s(&sp),
        "--long-tool",
        s(&lt),
        "--long-pointer",
        s(&lp),
        "--short-length-mm",
        "60",
        "--long-length-mm",
        "80",
        "--drill-length-mm",
        "95",
    ]);
    let tcp = matrix(&out["tool_T_tcp"]);
    let want = holder + axis * 95.0;
    for i in 0..3 {
        assert!((tcp[(i, 3)] - want[i]).abs() < 1e-6, "{tcp}");
        assert!(
            (tcp[(i, 2)] - axis[i]).abs() < 1e-9,
            "z axis along the shaft: {tcp}"
        );
    }
    assert!(out["length_check_mm"].as_f64().unwrap().abs() < 1e-6);

    // Detent: a marker whose detent (at d in its frame) sits on the tip, then on a shaft point.
    let d = Vector3::new(0.0, 0.0, -30.0);
    let marker_files = |name: &str, p: Vector3<f64>| {
        let tool = vec![cam_t_tool; 6];
        let marker: Vec<_> = PIVOT_ANGLES
            .iter()
            .map(|&(a, b, c)| {
                let q = UnitQuaternion::from_euler_angles(a, b, c);
                cam_t_tool * Isometry3::from_parts(Translation3::from(p - q * d), q)
            })
            .collect();
        (
            write(dir.path(), &format!("{name}-t.json"), &matrices_json(&tool)),
            write(
                dir.path(),
                &format!("{name}-m.json"),
                &matrices_json(&marker),
            ),
        )
    };
    let (tt, tm) = marker_files("tip", want);
    let (ht, hm) = marker_files("shaft", holder + axis * 70.0);
    let out = ok_json(&[
        "calibrate",
        "detent",
        "--tip-tool",
        s(&tt),
        "--tip-marker",
        s(&tm),
        "--shaft-tool",
        s(&ht),
        "--shaft-marker",
        s(&hm),
    ]);
    let tcp2 = matrix(&out["tool_T_tcp"]);
    assert!(
        (tcp2 - tcp).abs().max() < 1e-6,
        "both methods give the same TCP frame: {tcp2} vs {tcp}"
    );
}

#[test]
fn stats_reads_csv_and_json() {
    let dir = tempfile::tempdir().unwrap();
    let csv = write(
        dir.path(),
        "d.csv",
        "x,y\n0.1,0.2\n-0.1,0.0\n0.3,0.1\n0.0,-0.2\n",
    );
    let json = write(
        dir.path(),
        "d.json",
        "[[0.1,0.2],[-0.1,0.0],[0.3,0.1],[0.0,-0.2]]",
    );
    let a = ok_json(&["stats", "--deviations", s(&csv)]);
    let b = ok_json(&["stats", "--deviations", s(&json), "--confidence", "0.999"]);
    assert_eq!(a, b);
    for key in [
        "n",
        "mean_mm",
        "std_mm",
        "std_principal_mm",
        "major_axis_deg",
        "confidence",
        "radius_paper_mm",
        "radius_2d_mm",
        "mean_plus_radius_paper_mm",
        "mean_plus_radius_2d_mm",
    ] {
        assert!(a.get(key).is_some(), "missing key {key}");
    }
    assert_eq!(a["n"], 4);
    let angle = a["major_axis_deg"].as_f64().unwrap();
    assert!(angle > -90.0 && angle <= 90.0);
    let ratio = a["radius_2d_mm"].as_f64().unwrap() / a["radius_paper_mm"].as_f64().unwrap();
    assert!((ratio - 3.7169 / 3.2905).abs() < 1e-3);
    fails_with(
        &["stats", "--deviations", s(&csv), "--confidence", "1.5"],
        "confidence",
    );
}

#[test]
fn system_files_are_checked() {
    let out = ok_json(&["system", "hannover"]);
    assert!(out.get("robot").is_some() && out.get("tracker").is_some());
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../systems/vanderbilt.toml");
    ok_json(&["system", path]);
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(path)
        .unwrap()
        .replacen("cycle_ms", "cycle_msec", 1);
    let bad = write(dir.path(), "bad.toml", &text);
    fails_with(&["system", s(&bad)], "cycle_msec");
    fails_with(&["system", "atlantis"], "built-in");
}

#[test]
fn demo_writes_a_report_with_figures() {
    let dir = tempfile::tempdir().unwrap();
    let demo = |d: &Path| {
        ok(&[
            "demo",
            "--out",
            s(d),
            "--seed",
            "7",
            "--system",
            "hannover",
            "--holes",
            "2",
        ])
    };
    demo(dir.path());
    let text = std::fs::read_to_string(dir.path().join("report.json")).unwrap();
    let report: Value = serde_json::from_str(&text).unwrap();
    assert_eq!(report["seed"], 7);
    assert_eq!(report["pipeline"], "improved");
    let lateral = &report["systems"]["hannover"]["lateral"];
    for face in ["top", "bottom"] {
        let st = &lateral[face];
        assert_eq!(st["n"], 2, "{face}");
        // A simulated hole lands within a millimetre of the plan.
        let m = &st["mean_mm"];
        assert!(
            m[0].as_f64().unwrap().hypot(m[1].as_f64().unwrap()) < 1.0,
            "{face}: {m}"
        );
        let png = std::fs::read(dir.path().join(format!("lateral-hannover-{face}.png"))).unwrap();
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
        assert!(
            dir.path()
                .join(format!("lateral-hannover-{face}.svg"))
                .exists()
        );
    }
    assert_eq!(
        report["lateral"], *lateral,
        "the first system again at the top level"
    );
    // Beyond the paper: a plan in the temporal-bone phantom, drilled, its clearance measured.
    let planning = &report["planning"];
    for key in [
        "entry_lps_mm",
        "min_clearance_mm",
        "limiting_structure",
        "margin_ok",
        "contact_probability",
    ] {
        assert!(
            !planning["record"][key].is_null(),
            "planning.record.{key}: {planning:#}"
        );
    }
    assert!(
        planning["planned"]["min_clearance_mm"].as_f64().is_some(),
        "{planning:#}"
    );
    assert!(
        planning["achieved"]["min_clearance_mm"].as_f64().is_some(),
        "{planning:#}"
    );
    for f in [
        "plan.mrk.json",
        "plan.clearance.json",
        "plan.png",
        "plan.svg",
    ] {
        assert!(
            dir.path().join("planning").join(f).is_file(),
            "planning/{f}"
        );
    }
    // Where this seed falls among the committed study's seeds, and the prediction's radii.
    let w = &report["within_study"];
    assert_eq!(w["study"], "studies/seeds-1-20/study.json");
    let rank = &w["systems"]["hannover"]["top"]["mean_plus_radius_mm"];
    assert!(
        (0.0..=1.0).contains(&rank["rank"].as_f64().unwrap()),
        "{rank}"
    );
    assert!(rank["p10"].as_f64().unwrap() <= rank["p90"].as_f64().unwrap());
    let p = &report["systems"]["hannover"]["prediction"]["lateral"]["top"];
    assert!(
        p["predicted_lateral_radius_99_mm"].as_f64().unwrap()
            < p["predicted_lateral_radius_999_mm"].as_f64().unwrap(),
        "{p}"
    );
    assert!(
        p["inside_predicted_radius_99"].as_f64().unwrap()
            <= p["inside_predicted_radius"].as_f64().unwrap()
    );
    let md = std::fs::read_to_string(dir.path().join("report.md")).unwrap();
    assert!(md.contains("Hannover, top side | paper") && md.contains("lateral-hannover-top.png"));
    // Same seed, same report.
    let again = tempfile::tempdir().unwrap();
    demo(again.path());
    assert_eq!(
        text,
        std::fs::read_to_string(again.path().join("report.json")).unwrap()
    );
}

/// `sim run` over the real protocols with a fault, recorded; `replay` reproduces every command
/// (exit 0) and, with another gain, reports where the commands part (exit 0: asked for).
#[test]
fn a_faulted_drilling_is_recorded_and_replays_bit_for_bit() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("run.mcap");
    let r = ok_json(&[
        "sim",
        "run",
        "--system",
        "hannover",
        "--seed",
        "4",
        "--inject",
        "occlude-tool@8",
        "--record",
        s(&log),
    ]);
    assert_eq!(r["stopped_by"], "occlusion-tool", "{r}");
    assert_eq!(r["final_state"], "fault");
    assert!(r["max_depth_beyond_target_mm"].is_null(), "{r}");
    let same = ok_json(&["replay", s(&log)]);
    assert_eq!(same["identical"], true, "{same}");
    assert!(same["cycles"].as_u64().unwrap() > 100);
    let other = ok_json(&["replay", s(&log), "--kp-position", "0.05"]);
    assert_eq!(other["identical"], false, "{other}");
    assert!(other["first_divergence_cycle"].is_u64());
    std::fs::write(&log, b"not a recording").unwrap();
    fails_with(&["replay", s(&log)], "MCAP");
}

/// `demo --compare --budget` on a few holes: both pipelines' reports, each component alone, and
/// each error source off, in their JSON files and the report.
#[test]
fn the_demo_compares_pipelines_and_budgets_the_error() {
    let dir = tempfile::tempdir().unwrap();
    ok(&[
        "demo",
        "--out",
        s(dir.path()),
        "--system",
        "hannover",
        "--holes",
        "2",
        "--compare",
        "--budget",
    ]);
    let json = |name: &str| -> Value {
        serde_json::from_str(&std::fs::read_to_string(dir.path().join(name)).unwrap()).unwrap()
    };
    assert_eq!(json("report-paper.json")["pipeline"], "paper");
    assert_eq!(json("report-improved.json")["pipeline"], "improved");
    let bottom = &json("comparison.json")["systems"]["hannover"]["bottom"];
    assert!(
        bottom["ratio"].as_f64().is_some_and(|r| r > 0.0),
        "{bottom}"
    );
    assert_eq!(bottom["components"].as_object().unwrap().len(), 5);
    let budget = &json("budget.json")["systems"]["hannover"];
    for case in [
        "none",
        "tracker-jitter",
        "tracker-drift",
        "tracker-bias",
        "robot",
        "calibration",
        "registration",
        "measurement",
        "all",
    ] {
        assert!(
            budget[case]["bottom"]["mean_plus_radius_mm"].is_f64(),
            "{case}"
        );
    }
    // With every source off, nothing measurable is left.
    let all = budget["all"]["bottom"]["mean_plus_radius_mm"]
        .as_f64()
        .unwrap();
    let none = budget["none"]["bottom"]["mean_plus_radius_mm"]
        .as_f64()
        .unwrap();
    assert!(all < 0.05 && all < none, "{all} against {none}");
    let md = std::fs::read_to_string(dir.path().join("report.md")).unwrap();
    assert!(md.contains("--compare") && md.contains("Error budget") && md.contains("Prediction"));
}
