//! `otodrill plan` on a small recess written as files 3D Slicer writes (a `.seg.nrrd`
//! segmentation and a NIfTI CT), and `otodrill run`'s check of the plan's record.

mod common;
use common::*;

use std::path::Path;

use nalgebra::{Matrix3, Point3, Vector3};
use otodrill_imaging::nrrd::{Encoding, header_text};
use otodrill_imaging::synth::{Shape, label};
use otodrill_imaging::{Volume, affine, write_volume};

/// A bone block (surface z = 30 mm) over a facial nerve and a chorda 3.15 mm apart (surface to surface) at z = 15,
/// the ear canal beyond the chorda and the sigmoid sinus beyond the nerve (so the way between
/// nerve and chorda is the only one), a round window below them at z = 2; 0.2 mm voxels.
fn scene(dir: &Path) {
    let lps = affine(
        &Matrix3::from_diagonal_element(0.2),
        &Vector3::new(-10.0, -10.0, -2.0),
    );
    let dims = [101, 101, 176];
    let mut labels = Volume::filled(dims, 0.0, lps).unwrap();
    let tube = |x: f64, z: f64, r: f64| Shape::Cylinder {
        start_lps_mm: Point3::new(x, -9.0, z),
        end_lps_mm: Point3::new(x + 1.0, 9.0, z),
        radius_mm: r,
    };
    label(&mut labels, &tube(-2.0, 15.0, 0.6), 1.0);
    label(&mut labels, &tube(2.0, 15.0, 0.25), 2.0);
    label(&mut labels, &tube(5.5, 20.0, 2.5), 4.0);
    label(&mut labels, &tube(-6.5, 20.0, 3.0), 5.0);
    label(
        &mut labels,
        &Shape::Sphere {
            centre_lps_mm: Point3::new(0.0, 0.0, 2.0),
            radius_mm: 0.7,
        },
        3.0,
    );
    let mut ct = Volume::filled(dims, 1500.0, lps).unwrap();
    for (n, v) in ct.voxels_mut().iter_mut().enumerate() {
        if -2.0 + 0.2 * (n / (dims[0] * dims[1])) as f64 > 30.0 {
            *v = -1000.0;
        }
    }
    write_volume(&dir.join("ct.nii.gz"), &ct).unwrap();
    // A segmentation as 3D Slicer writes it: one layer, the names in key/value pairs.
    let mut header =
        header_text(&labels, Encoding::Raw, None).replace("type: float", "type: unsigned char");
    header.pop();
    let names = [
        "Facial nerve",
        "Chorda tympani",
        "Round window",
        "External auditory canal",
        "Sigmoid sinus",
    ];
    for (k, name) in names.iter().enumerate() {
        header.push_str(&format!(
            "Segment{k}_ID:=Segment_{k}\nSegment{k}_Name:={name}\nSegment{k}_LabelValue:={}\nSegment{k}_Layer:=0\n",
            k + 1
        ));
    }
    header.push('\n');
    let mut bytes = header.into_bytes();
    bytes.extend(labels.voxels().iter().map(|v| *v as u8));
    std::fs::write(dir.join("labels.seg.nrrd"), bytes).unwrap();
}

/// `otodrill plan` on the scene in `dir` with `target` and `margin`, the plan to `out`.
fn plan_args(dir: &Path, target: &str, margin: &str, out: &Path) -> Vec<String> {
    let ct = dir.join("ct.nii.gz");
    let labels = dir.join("labels.seg.nrrd");
    [
        "plan",
        "--ct",
        s(&ct),
        "--labels",
        s(&labels),
        "--target",
        target,
        "--margin-mm",
        margin,
        "--out",
        s(out),
    ]
    .map(String::from)
    .to_vec()
}

#[test]
fn plan_prints_the_record_writes_the_plan_and_run_checks_its_margin() {
    let dir = tempfile::tempdir().unwrap();
    scene(dir.path());
    let out_plan = dir.path().join("plan.mrk.json");
    let args = |margin: &str| plan_args(dir.path(), "round window", margin, &out_plan);
    let a: Vec<String> = args("0.1");
    let r = ok_json(&a.iter().map(String::as_str).collect::<Vec<_>>());
    for key in [
        "entry_lps_mm",
        "target_lps_mm",
        "min_clearance_mm",
        "limiting_structure",
        "clearances_mm",
        "facial_recess_width_mm",
        "required_clearance_mm",
        "margin_ok",
        "shortfall_mm",
        "contact_probability",
        "runners_up",
    ] {
        assert!(
            !r[key].is_null() || key == "facial_recess_width_mm",
            "{key}: {r:#}"
        );
    }
    assert_eq!(r["margin_ok"], true, "{r:#}");
    // The channel passes between the two tubes: its entry lies on the surface above the gap.
    let entry = r["entry_lps_mm"].as_array().unwrap();
    let (x, z) = (entry[0].as_f64().unwrap(), entry[2].as_f64().unwrap());
    assert!((z - 30.0).abs() < 0.3 && (-2.0..2.0).contains(&x), "{r:#}");
    let width = r["facial_recess_width_mm"].as_f64().unwrap();
    assert!((2.0..3.5).contains(&width), "{width}");
    assert!(
        r["contact_probability"]["facial_nerve"].as_f64().unwrap() < 1e-3,
        "{r:#}"
    );
    let plan = otodrill_formats::markups::read_plan(&out_plan).unwrap();
    assert_eq!(plan.len(), 1);
    assert!(dir.path().join("plan.clearance.json").is_file());
    assert!(dir.path().join("plan.png").is_file() && dir.path().join("plan.svg").is_file());

    // A margin the recess cannot hold: the record says so, and run refuses it.
    let a = args("3");
    let r = ok_json(&a.iter().map(String::as_str).collect::<Vec<_>>());
    assert_eq!(r["margin_ok"], false, "{r:#}");
    assert!(r["shortfall_mm"].as_f64().unwrap() > 0.5);
    let run = [
        "run",
        "--system",
        "hannover",
        "--plan",
        s(&out_plan),
        "--connect-timeout-s",
        "0.2",
    ];
    fails_with(&run, "short of its margin");
    // Accepted, the check passes and the run goes on to the devices (none answer here).
    let mut accepted = run.to_vec();
    accepted.push("--accept-margin-shortfall");
    let o = otodrill(&accepted);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && !err.contains("short of its margin"),
        "{err}"
    );
}

#[test]
fn plan_refuses_bad_input_clearly() {
    let dir = tempfile::tempdir().unwrap();
    scene(dir.path());
    let out = dir.path().join("p.mrk.json");
    let base = |target: &str, margin: &str| plan_args(dir.path(), target, margin, &out);
    let check = |a: Vec<String>, needle: &str| {
        fails_with(&a.iter().map(String::as_str).collect::<Vec<_>>(), needle)
    };
    check(base("cochlea", "0.1"), "not in the label map");
    check(base("1,2", "0.1"), "neither X,Y,Z");
    check(base("round_window", "-1"), "--margin-mm");
    // The auto margin needs the registration's fiducials: this CT has no spheres.
    check(base("round_window", "auto"), "fiducial");
}
