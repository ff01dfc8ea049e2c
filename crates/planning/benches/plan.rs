//! Planning in a 512 x 512 x 300 label map and CT (0.2 mm voxels, 102 x 102 x 60 mm): a bone
//! block whose surface is 30 mm above a round window, a facial nerve and a chorda 3 mm apart
//! across the way, the ear canal, the sigmoid sinus, the middle fossa's dura and the ossicles
//! around it; the whole sphere of directions searched, the margin from the session's
//! prediction. Goal: under 10 s on the 2-core machine. The volumes are built outside the timing.

use std::collections::BTreeMap;
use std::sync::OnceLock;

use nalgebra::{Matrix3, Point3, Rotation3, Vector3};
use otodrill_formats::system::SystemConfig;
use otodrill_imaging::synth::{Shape, label};
use otodrill_imaging::{Volume, affine};
use otodrill_planning::margin::{Known, expected};
use otodrill_planning::{LabelMap, Request, SearchOptions, Target, plan};

fn main() {
    divan::main();
}

const TARGET: [f64; 3] = [51.0, 51.0, 20.0];

fn scene() -> &'static (Volume, LabelMap) {
    static SCENE: OnceLock<(Volume, LabelMap)> = OnceLock::new();
    SCENE.get_or_init(|| {
        let lps = affine(&Matrix3::from_diagonal_element(0.2), &Vector3::zeros());
        let dims = [512, 512, 300];
        let mut labels = Volume::filled(dims, 0.0, lps).expect("label map");
        let t = Point3::from(TARGET);
        let tube = |from: [f64; 3], to: [f64; 3], r: f64| Shape::Cylinder {
            start_lps_mm: t + Vector3::from(from),
            end_lps_mm: t + Vector3::from(to),
            radius_mm: r,
        };
        let shapes = [
            (1, tube([-2.0, -12.0, 14.0], [-2.5, 6.0, 16.0], 0.6)),
            (2, tube([-2.0, -8.0, 14.2], [1.6, 5.0, 15.5], 0.25)),
            (3, tube([9.0, -20.0, 20.0], [9.0, 20.0, 20.0], 3.5)),
            (4, tube([-12.0, -30.0, 18.0], [-12.0, 30.0, 22.0], 4.0)),
            (
                5,
                Shape::Cuboid {
                    centre_lps_mm: t + Vector3::new(0.0, 0.0, 27.0),
                    half_extent_mm: Vector3::new(30.0, 30.0, 0.5),
                    rotation: Rotation3::from_euler_angles(0.0, 0.25, 0.0),
                },
            ),
            (6, tube([2.0, 3.0, 9.0], [3.5, 6.0, 11.0], 1.2)),
            (
                7,
                Shape::Sphere {
                    centre_lps_mm: t,
                    radius_mm: 0.75,
                },
            ),
        ];
        for (v, s) in &shapes {
            label(&mut labels, s, *v as f32);
        }
        let names: BTreeMap<u32, String> = [
            "facial nerve",
            "chorda tympani",
            "external auditory canal",
            "sigmoid sinus",
            "dura",
            "ossicles",
            "round window",
        ]
        .iter()
        .enumerate()
        .map(|(k, n)| ((k + 1) as u32, n.to_string()))
        .collect();
        let mut ct = Volume::filled(dims, 1500.0, lps).expect("CT");
        for (n, v) in ct.voxels_mut().iter_mut().enumerate() {
            if 0.2 * (n / (dims[0] * dims[1])) as f64 > TARGET[2] + 30.0 {
                *v = -1000.0;
            }
        }
        (
            ct,
            LabelMap {
                volume: labels,
                names,
            },
        )
    })
}

#[divan::bench(sample_count = 3, sample_size = 1)]
fn plan_512x512x300(bencher: divan::Bencher) {
    let (ct, labels) = scene();
    let cfg = SystemConfig::from_embedded("vanderbilt")
        .expect("embedded")
        .expect("valid");
    let t = Point3::from(TARGET);
    let fiducials = [
        [25.0, 0.0, 29.0],
        [-25.0, 5.0, 30.0],
        [0.0, 25.0, 28.0],
        [5.0, -25.0, 29.5],
    ]
    .map(|d| t + Vector3::from(d))
    .to_vec();
    let known = Known {
        system: &cfg,
        fiducials_img: fiducials,
        registration: None,
        drill: None,
    };
    let error = expected(&known, &t).expect("the prediction");
    bencher.bench(|| {
        let request = Request {
            ct,
            labels,
            target: Target::Label("round_window".into()),
            entry_region: None,
            options: SearchOptions::default(),
            error: &error,
        };
        let p = plan(&request, &|_, _| {}).expect("a plan");
        assert!(p.record.margin_ok, "{:?}", p.record);
        p
    });
}
