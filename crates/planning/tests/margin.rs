//! The planner's margin from the session's prediction: it grows with the registration's FRE,
//! and with depth when the fiducials sit near the skull's surface.

use nalgebra::Point3;
use otodrill_formats::setup::RegistrationFile;
use otodrill_formats::system::SystemConfig;
use otodrill_geometry::Transform;
use otodrill_planning::margin::{Known, Profile, expected};

fn registration(fre_mm: f64) -> RegistrationFile {
    RegistrationFile {
        schema_version: 1,
        matrix: Transform::identity(),
        fre_rms_mm: fre_mm,
        residuals_mm: Vec::new(),
        fle_estimate_mm: None,
        fle_used_mm: None,
        predicted_tre_rms_mm: Vec::new(),
        n: 4,
        fiducials: Vec::new(),
    }
}

#[test]
fn a_larger_fre_gives_a_margin_that_grows_faster_with_depth() {
    let cfg = SystemConfig::from_embedded("vanderbilt").unwrap().unwrap();
    // Four bone screws around the entry on the skull's surface (z = 35), the target 35 mm deep.
    let fiducials = vec![
        Point3::new(20.0, 0.0, 35.0),
        Point3::new(-20.0, 5.0, 36.0),
        Point3::new(0.0, 22.0, 34.0),
        Point3::new(3.0, -21.0, 35.5),
    ];
    let (entry, target) = (Point3::new(0.0, 0.0, 35.0), Point3::origin());
    let margins = |fre: f64| {
        let reg = registration(fre);
        let known = Known {
            system: &cfg,
            fiducials_img: fiducials.clone(),
            registration: Some(&reg),
            drill: None,
        };
        let p = Profile::along(&expected(&known, &target).unwrap(), &target, &entry).unwrap();
        (p.at(35.0).radius_999_mm, p.at(0.0).radius_999_mm)
    };
    let (entry_small, target_small) = margins(0.2);
    let (entry_large, target_large) = margins(0.8);
    assert!(
        target_small > entry_small,
        "{entry_small} -> {target_small}"
    );
    assert!(
        target_large > entry_large,
        "{entry_large} -> {target_large}"
    );
    assert!(entry_large > entry_small && target_large > target_small);
    assert!(
        target_large - entry_large > target_small - entry_small,
        "growth with depth: {} at FRE 0.8 mm, {} at 0.2 mm",
        target_large - entry_large,
        target_small - entry_small
    );
}
