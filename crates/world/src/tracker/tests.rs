use super::*;
use nalgebra::{Translation3, UnitQuaternion, Vector3};
use otodrill_algorithms::registration::predicted_tre_rms;

/// NDI 8700339's marker layout (as on NDI's tool drawing, not checked against the `.rom`
/// file), with a drill tip 150 mm from its origin.
fn drill_body() -> Body {
    let m = [
        [0.0, 0.0, 0.0],
        [0.0, 28.59, 41.02],
        [0.0, 0.0, 88.0],
        [0.0, -44.32, 40.45],
    ];
    Body {
        id: MarkerId("tool".into()),
        markers_mm: m.iter().map(|v| Point3::new(v[0], v[1], v[2])).collect(),
    }
}

fn params() -> TrackerParams {
    TrackerParams {
        period_us: 40_000,
        latency_us: 40_000,
        latency_jitter_us: 0,
        error: MarkerErrorParams {
            accuracy_rms_mm: 0.25,
            jitter_rms_mm: 0.25,
            drift_rms_mm: 0.0,
            drift_time_constant_s: 10.0,
            bias_length_scale_mm: 300.0,
            depth_ratio: 1.0,
            reference_distance_mm: 0.0,
        },
        volume: MeasurementVolume::Pyramid {
            near_mm: 950.0,
            far_mm: 2400.0,
            half_angle_x_deg: 30.0,
            half_angle_y_deg: 25.0,
        },
        drop_probability: 0.0,
        occlusion_rate_per_s: 0.0,
        occlusion_mean_s: 0.5,
    }
}

fn pose_at(z: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(30.0, -20.0, z),
        UnitQuaternion::from_euler_angles(0.3, 1.2, -0.4),
    )
}

/// Runs the tracker for `seconds` on a static body and returns the delivered frames.
fn run(p: TrackerParams, seed: u64, seconds: i64, truth: Isometry3<f64>) -> Vec<TrackerFrame> {
    let mut t = SimTracker::new(p, vec![drill_body()], &Streams::new(seed));
    let mut frames = Vec::new();
    for ms in 0..seconds * 1000 {
        let now = TimeUs(ms * 1000);
        t.capture(now, &|_| Some(truth));
        frames.extend(t.poll(now));
    }
    frames
}

fn valid_poses(frames: &[TrackerFrame]) -> Vec<Isometry3<f64>> {
    frames
        .iter()
        .filter_map(|f| f.markers[0].pose.value().map(|p| *p.isometry()))
        .collect()
}

#[test]
fn frames_arrive_at_25_hz_and_40_ms_late() {
    let frames = run(params(), 1, 2, pose_at(1500.0));
    assert_eq!(
        frames.len(),
        50 - 1,
        "25 Hz for 2 s, the last frame still in flight"
    );
    for (k, f) in frames.iter().enumerate() {
        assert_eq!(f.measured_at, TimeUs(k as i64 * 40_000));
        assert_eq!(f.received_at.since(f.measured_at), 40_000);
        assert_eq!(f.frame_number, k as u64 + 1);
    }
}

#[test]
fn marker_noise_is_measured_back_from_the_fit() {
    let frames = run(params(), 2, 80, pose_at(1500.0));
    // <FRE^2> = (1 - 2/N) <FLE^2> with N = 4 markers (Fitzpatrick 1998, eq. 10).
    let fre2: Vec<f64> = frames
        .iter()
        .filter_map(|f| f.markers[0].quality)
        .map(|q| q * q)
        .collect();
    let fle = (fre2.iter().sum::<f64>() / fre2.len() as f64 / 0.5).sqrt();
    assert!(
        (fle / 0.25 - 1.0).abs() < 0.04,
        "FLE measured back {fle} mm from {} frames",
        fre2.len()
    );
}

#[test]
fn tip_jitter_comes_out_of_the_geometry() {
    // The jitter of a drill tip 150 mm out is the TRE of the marker fit at that point.
    let truth = pose_at(1500.0);
    let tip = Point3::new(0.0, 150.0, -60.0);
    let poses = valid_poses(&run(params(), 3, 80, truth));
    let want = truth * tip;
    let ms: f64 = poses
        .iter()
        .map(|p| (p * tip - want).norm_squared())
        .sum::<f64>()
        / poses.len() as f64;
    let predicted = predicted_tre_rms(&drill_body().markers_mm, 0.25, &tip).unwrap();
    assert!(
        (ms.sqrt() / predicted - 1.0).abs() < 0.06,
        "tip jitter {} vs predicted {predicted}",
        ms.sqrt()
    );
    // And it is larger than the jitter at the markers' centroid.
    assert!(predicted > 0.25 / 2.0);
}

#[test]
fn out_of_volume_and_occlusion_make_the_body_unusable() {
    let far = run(params(), 4, 1, pose_at(3000.0));
    assert!(
        far.iter()
            .all(|f| f.markers[0].pose.status() == Status::OutOfVolume)
    );
    let mut p = params();
    p.occlusion_rate_per_s = 0.5;
    p.occlusion_mean_s = 0.4;
    let frames = run(p, 5, 200, pose_at(1500.0));
    let missing = frames
        .iter()
        .filter(|f| f.markers[0].pose.status() == Status::Missing)
        .count();
    let fraction = missing as f64 / frames.len() as f64;
    // Episodes start at 0.5 /s while visible and last 0.4 s on average: 0.2 / 1.2 of the time.
    assert!(
        (fraction - 0.2 / 1.2).abs() < 0.05,
        "occluded fraction {fraction}"
    );
    assert!(frames.iter().all(
        |f| f.markers[0].pose.status() != Status::Valid || f.markers[0].pose.value().is_some()
    ));
}

#[test]
fn injected_occlusion_and_dropped_frames() {
    let mut t = SimTracker::new(params(), vec![drill_body()], &Streams::new(6));
    t.occlude(&MarkerId("tool".into()), TimeUs(200_000), TimeUs(400_000));
    let mut seen = Vec::new();
    for ms in 0..1000 {
        let now = TimeUs(ms * 1000);
        t.capture(now, &|_| Some(pose_at(1500.0)));
        seen.extend(t.poll(now));
    }
    for f in &seen {
        let hidden = (200_000..400_000).contains(&f.measured_at.0);
        assert_eq!(
            f.markers[0].pose.status() == Status::Missing,
            hidden,
            "frame at {}",
            f.measured_at
        );
    }
    let mut p = params();
    p.drop_probability = 0.2;
    let frames = run(p, 7, 40, pose_at(1500.0));
    let lost = 999 - frames.len();
    assert!((150..250).contains(&lost), "{lost} of 999 frames lost");
    // Frame numbers keep counting across the gaps.
    assert!(
        frames
            .windows(2)
            .all(|w| w[1].frame_number > w[0].frame_number)
    );
}

#[test]
fn one_seed_one_stream_of_frames() {
    let a = run(params(), 8, 2, pose_at(1500.0));
    let b = run(params(), 8, 2, pose_at(1500.0));
    let c = run(params(), 9, 2, pose_at(1500.0));
    assert_eq!(a, b);
    assert_ne!(a, c);
}

#[test]
fn accuracy_splits_into_a_constant_bias_and_a_small_jitter() {
    let mut p = params();
    p.error.jitter_rms_mm = 0.09;
    let truth = pose_at(1500.0);
    let tip = Point3::new(0.0, 150.0, -60.0);
    let poses = valid_poses(&run(p, 10, 40, truth));
    let tips: Vec<_> = poses.iter().map(|q| q * tip).collect();
    let mean = tips.iter().map(|t| t.coords).sum::<Vector3<f64>>() / tips.len() as f64;
    let jitter = (tips
        .iter()
        .map(|t| (t.coords - mean).norm_squared())
        .sum::<f64>()
        / tips.len() as f64)
        .sqrt();
    let want_jitter = predicted_tre_rms(&drill_body().markers_mm, 0.09, &tip).unwrap();
    assert!(
        (jitter / want_jitter - 1.0).abs() < 0.1,
        "jitter {jitter} vs {want_jitter}"
    );
    // A static marker sees the same bias in every frame: the mean is off the truth.
    let bias = (mean - (truth * tip).coords).norm();
    assert!(
        bias > 3.0 * jitter / (tips.len() as f64).sqrt(),
        "bias {bias} mm"
    );
}

#[test]
fn one_bodys_visibility_does_not_shift_the_others_noise() {
    let other = Body {
        id: MarkerId("other".into()),
        markers_mm: drill_body().markers_mm,
    };
    let run_with = |hide_other: bool| {
        let mut t = SimTracker::new(
            params(),
            vec![drill_body(), other.clone()],
            &Streams::new(12),
        );
        let mut poses = Vec::new();
        for ms in 0..1000 {
            let now = TimeUs(ms * 1000);
            let truth = |id: &MarkerId| {
                if hide_other && id.0 == "other" {
                    None
                } else {
                    Some(pose_at(1500.0))
                }
            };
            t.capture(now, &truth);
            if let Some(f) = t.poll(now) {
                poses.push(f.markers[0].pose.value().map(|p| *p.isometry()));
            }
        }
        poses
    };
    assert_eq!(
        run_with(false),
        run_with(true),
        "the drill's measurements do not depend on the other body"
    );
}
