//! A public DTrack2 frame, the missing-body rules, errors, properties.

use approx::assert_relative_eq;
use proptest::prelude::*;

use super::*;

/// A DTrack2-format frame found in public GitHub code, verbatim (the `6dmt2` line is cut in the
/// source, so it ends in `...`).
const SAMPLE: &str = "fr 3823\nts 44597.741924\n6dcal 1\n6df2 1 1 [0 -1.000 8 3][0.000 0.000 0.000][0.000000 0.000000 0.000000 0.000000 0.000000 0.000000 0.000000 0.000000 0.000000][0 0.00 0.00 0.00]\n6d 1 [0 1.000][84.203 37.681 172.102 99.1970 6.7130 9.6575][0.979069 0.086946 0.184021 -0.166608 -0.176923 0.970021 0.116897 -0.980377 -0.158734]\n3d 0\n6dmt2 1 1 [0 -1.000 1 0.000][...]...";

/// A variant that DTrackSDK's `example_listening` parsed on loopback: `6dcal 2`, the `6d` line,
/// `3d 1`, CRLF.
const LOOPBACK: &str = "fr 3823\r\nts 44597.741924\r\n6dcal 2\r\n6d 1 [0 1.000][84.203 37.681 172.102 99.1970 6.7130 9.6575][0.979069 0.086946 0.184021 -0.166608 -0.176923 0.970021 0.116897 -0.980377 -0.158734]\r\n3d 1 [12 1.000][10.0 20.0 30.0]\r\n";

#[test]
fn s4_5_public_sample() {
    let f = decode(SAMPLE.as_bytes()).unwrap();
    assert_eq!(f.frame_counter, Some(3823));
    assert_eq!(f.timestamp_s, Some(44597.741924));
    assert_eq!(f.calibrated_bodies, Some(1));
    assert_eq!(f.unknown_lines, 2, "6df2 and 6dmt2 ignored");
    assert_eq!(f.markers, vec![]);
    let b = f.bodies[0];
    assert_eq!(
        (b.id, b.quality, b.location_mm),
        (0, 1.0, [84.203, 37.681, 172.102])
    );
    let e = b.euler_rad.unwrap();
    assert_relative_eq!(e[0], 99.197f64.to_radians());
    // Matrix column-wise and Euler Rx·Ry·Rz agree (checked on this sample; row-wise or Z-Y-X
    // do not).
    let from_euler = otodrill_geometry::euler::dtrack_euler_deg_to_rotation(e.map(f64::to_degrees));
    assert_relative_eq!(b.rotation_matrix(), *from_euler.matrix(), epsilon = 2e-5);
    assert_eq!(
        b.rotation_matrix()[(0, 1)],
        -0.166608,
        "b3 is row 0, column 1"
    );
}

#[test]
fn s4_5_loopback_variant_as_dtrack_sdk_printed_it() {
    let f = decode(LOOPBACK.as_bytes()).unwrap();
    let Some(BodyState::Tracked(b)) = f.body(0) else {
        panic!("body 0 tracked")
    };
    // DTrackSDK: quaternion w=0.641 xyz=(0.761, -0.026, 0.099).
    let q = b.to_isometry().unwrap().rotation;
    let s = q.w.signum();
    for (got, want) in [q.w, q.i, q.j, q.k]
        .iter()
        .zip([0.641, 0.761, -0.026, 0.099])
    {
        assert!((got * s - want).abs() < 6e-4);
    }
    assert_eq!(f.body(1), Some(BodyState::NotTracked), "bod 1 not tracked");
    assert_eq!(f.body(2), None, "not calibrated");
    assert_eq!(
        f.markers,
        vec![Marker {
            id: 12,
            quality: 1.0,
            position_mm: [10.0, 20.0, 30.0]
        }]
    );
}

#[test]
fn s4_2_ts2_6di_three_value_location_and_extra_block_values() {
    let text = "ts2 1700000000 123456 2500\n6di 2 [3 2 0.5][1 2 3][1 0 0 0 1 0 0 0 1] [4 0 0.0][0 0 0][1 0 0 0 1 0 0 0 1]\n6d 1 [5 0.9 77][1 2 3][1 0 0 0 1 0 0 0 1 9]\n6d_future 3 [x]\n";
    let f = decode(text.as_bytes()).unwrap();
    assert_eq!(
        f.ts2,
        Some(Ts2 {
            sec: 1_700_000_000,
            usec: 123_456,
            latency_us: 2500
        })
    );
    assert_eq!(f.inertial[0].state, InertialState::Optical);
    assert_relative_eq!(f.inertial[0].drift_rad, 0.5f64.to_radians());
    assert_eq!(f.inertial[1].state, InertialState::NotTracked);
    assert_eq!(f.bodies[0].euler_rad, None);
    assert_eq!(f.bodies[0].quality, 0.9);
    assert_eq!(f.unknown_lines, 1);
    // Without 6dcal, any unlisted id is reported not tracked.
    assert_eq!(f.body(9), Some(BodyState::NotTracked));
    assert_eq!(decode(b"6d 0").unwrap().bodies, vec![]);
}

#[test]
fn errors_are_typed() {
    assert_eq!(
        decode(b"6d 2 [0 1][1 2 3][1 0 0 0 1 0 0 0 1]"),
        Err(DtrackError::Truncated("6d"))
    );
    assert_eq!(
        decode(b"6d 1 [0 1][1 2][1 0 0 0 1 0 0 0 1]"),
        Err(DtrackError::Truncated("6d"))
    );
    assert_eq!(
        decode(b"6d 1 [0 1][1 nan 3][1 0 0 0 1 0 0 0 1]"),
        Err(DtrackError::NonFinite("6d"))
    );
    assert_eq!(
        decode(b"6d 1 [0 1][1 inf 3][1 0 0 0 1 0 0 0 1]"),
        Err(DtrackError::NonFinite("6d"))
    );
    assert_eq!(
        decode(b"6d 1 [0.5 1][1 2 3][1 0 0 0 1 0 0 0 1]"),
        Err(DtrackError::Garbage("6d"))
    );
    assert_eq!(decode(b"fr x"), Err(DtrackError::Garbage("fr")));
    assert_eq!(decode(b"fr 1\nfr 2"), Err(DtrackError::Duplicate("fr")));
    assert_eq!(decode(b"ts2 1 2"), Err(DtrackError::Truncated("ts2")));
    assert_eq!(
        decode(b"6di 1 [0 7 0][0 0 0][1 0 0 0 1 0 0 0 1]"),
        Err(DtrackError::Garbage("6di"))
    );
    assert_eq!(decode(&[0xC3, 0xA9]), Err(DtrackError::NotAscii));
    assert_eq!(
        decode(&vec![b' '; MAX_DATAGRAM + 1]),
        Err(DtrackError::Oversize(MAX_DATAGRAM + 1))
    );
    let mut f = decode(LOOPBACK.as_bytes()).unwrap();
    f.bodies[0].location_mm[1] = f64::NAN;
    assert_eq!(
        encode(&f, &mut Vec::new()),
        Err(DtrackError::NonFinite("6d"))
    );
}

#[test]
fn encode_writes_the_dtrack2_line_forms() {
    let f = decode(LOOPBACK.as_bytes()).unwrap();
    let mut out = Vec::new();
    encode(&f, &mut out).unwrap();
    let text = String::from_utf8(out).unwrap();
    assert_eq!(
        text,
        "fr 3823\r\nts 44597.741924\r\n6dcal 2\r\n6d 1 [0 1.000][84.203 37.681 172.102 99.1970 6.7130 9.6575][0.979069 0.086946 0.184021 -0.166608 -0.176923 0.970021 0.116897 -0.980377 -0.158734]\r\n3d 1 [12 1.000][10.000 20.000 30.000]\r\n"
    );
}

fn mm() -> impl Strategy<Value = f64> {
    (-5_000_000i64..5_000_000).prop_map(|v| v as f64 / 1000.0)
}

fn unit6() -> impl Strategy<Value = f64> {
    (-1_000_000i64..=1_000_000).prop_map(|v| v as f64 / 1e6)
}

fn body() -> impl Strategy<Value = Body> {
    (
        0u32..64,
        0u32..=1000,
        prop::array::uniform3(mm()),
        prop::option::of(prop::array::uniform3(-1_799_999i64..1_799_999)),
        prop::array::uniform9(unit6()),
    )
        .prop_map(|(id, q, location_mm, e, rotation_b)| Body {
            id,
            quality: f64::from(q) / 1000.0,
            location_mm,
            euler_rad: e.map(|e| e.map(|v| (v as f64 / 10_000.0).to_radians())),
            rotation_b,
        })
}

proptest! {
    #[test]
    fn frame_round_trips(fr in prop::option::of(any::<u32>()), cal in prop::option::of(0u32..64),
                         bodies in prop::collection::vec(body(), 0..5),
                         markers in prop::collection::vec((0u32..100, prop::array::uniform3(mm())), 0..4),
                         ts2 in prop::option::of((any::<u32>(), 0u32..1_000_000, any::<u32>())),
                         inertial in prop::collection::vec((0u32..8, 0usize..4, 0u32..1000, prop::array::uniform3(mm()), prop::array::uniform9(unit6())), 0..3)) {
        let states = [InertialState::NotTracked, InertialState::Inertial, InertialState::Optical, InertialState::Both];
        let f = Frame {
            frame_counter: fr,
            timestamp_s: Some(44597.741924),
            ts2: ts2.map(|(s, u, l)| Ts2 { sec: u64::from(s), usec: u, latency_us: l }),
            calibrated_bodies: cal,
            bodies,
            inertial: inertial.into_iter().map(|(id, s, d, location_mm, rotation_b)| InertialBody {
                id, state: states[s], drift_rad: (f64::from(d) / 1000.0).to_radians(), location_mm, rotation_b,
            }).collect(),
            markers: markers.into_iter().map(|(id, position_mm)| Marker { id, quality: 1.0, position_mm }).collect(),
            unknown_lines: 0,
        };
        let mut out = Vec::new();
        encode(&f, &mut out).unwrap();
        let back = decode(&out).unwrap();
        prop_assert_eq!(back.frame_counter, f.frame_counter);
        prop_assert_eq!(back.ts2, f.ts2);
        prop_assert_eq!(back.calibrated_bodies, f.calibrated_bodies);
        prop_assert_eq!(back.bodies.len(), f.bodies.len());
        for (b, a) in back.bodies.iter().zip(&f.bodies) {
            prop_assert_eq!(b.id, a.id);
            prop_assert!((b.quality - a.quality).abs() < 1e-9);
            prop_assert!(b.location_mm.iter().zip(a.location_mm).all(|(x, y)| (x - y).abs() < 1e-6));
            prop_assert!(b.rotation_b.iter().zip(a.rotation_b).all(|(x, y)| (x - y).abs() < 1e-9));
            prop_assert_eq!(b.euler_rad.is_some(), a.euler_rad.is_some());
            if let (Some(x), Some(y)) = (b.euler_rad, a.euler_rad) {
                prop_assert!(x.iter().zip(y).all(|(p, q)| (p - q).abs() < 1e-9));
            }
        }
        prop_assert_eq!(back.inertial.len(), f.inertial.len());
        for (b, a) in back.inertial.iter().zip(&f.inertial) {
            prop_assert_eq!((b.id, b.state), (a.id, a.state));
            prop_assert!((b.drift_rad - a.drift_rad).abs() < 1e-9);
        }
        prop_assert_eq!(back.markers, f.markers);
    }

    #[test]
    fn decode_never_panics(bytes in prop::collection::vec(any::<u8>(), 0..300)) {
        let _ = decode(&bytes);
    }

    #[test]
    fn decode_never_panics_on_mutated_sample(pos in 0usize..LOOPBACK.len(), byte in 0x20u8..0x7F, cut in 0usize..LOOPBACK.len()) {
        let mut b = LOOPBACK.as_bytes().to_vec();
        b[pos] = byte;
        let _ = decode(&b);
        let _ = decode(&LOOPBACK.as_bytes()[..cut]);
    }
}
