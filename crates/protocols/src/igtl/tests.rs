//! OpenIGTLink's golden messages (`Testing/igtlutil/igtl_test_data_*.h`: TRANSFORM, TRANSFORM
//! v3, STATUS, STRING, POSITION), the CRC-64 check value, streaming, errors, properties.

use proptest::prelude::*;

use super::*;

fn hex(s: &str) -> Vec<u8> {
    let s: String = s.split_whitespace().collect();
    (0..s.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap())
        .collect()
}

/// `0001 <TYPE 12> "DeviceName" padded, timestamp 0x499602D4, body size, crc`.
fn header(type_name: &str, body_size: u64, crc: u64, version: u16) -> Vec<u8> {
    let mut h = version.to_be_bytes().to_vec();
    let mut t = type_name.as_bytes().to_vec();
    t.resize(12, 0);
    h.extend(t);
    let mut d = b"DeviceName".to_vec();
    d.resize(20, 0);
    h.extend(d);
    h.extend(0x0000_0000_4996_02D4u64.to_be_bytes());
    h.extend(body_size.to_be_bytes());
    h.extend(crc.to_be_bytes());
    h
}

const TRANSFORM_BODY: &str = "bf7473cd 3e4959e6 be63dd98 be4959e6 3e12491b 3f7852d6 3e63dd98 3f7852d6 bdc830ae 42383660 419bc467 42383660";
const TS: Timestamp = Timestamp(0x4996_02D4);

fn golden(type_name: &str, body: &[u8], crc: u64, version: u16) -> Vec<u8> {
    let mut m = header(type_name, body.len() as u64, crc, version);
    m.extend_from_slice(body);
    m
}

fn round_trip(bytes: &[u8]) -> Message {
    let (m, used) = decode(bytes, &DecoderConfig::default()).unwrap();
    assert_eq!(used, bytes.len());
    let mut out = Vec::new();
    encode(&m, &mut out).unwrap();
    assert_eq!(out, bytes, "re-encoding is byte-identical");
    m
}

#[test]
fn s5_2_crc64_check_value() {
    assert_eq!(crc64(b"123456789"), 0x6C40_DF5F_0B49_7347);
    assert_eq!(crc64(b""), 0);
}

#[test]
fn s5_5_transform() {
    let bytes = golden("TRANSFORM", &hex(TRANSFORM_BODY), 0xf6dd_2b8e_b4df_6dd2, 1);
    assert_eq!(bytes.len(), 106);
    // DEVICE_NAME is 20 bytes (`header.md`) and the whole message 106: the header below is
    // the golden one with its name field padded to exactly 20 bytes.
    assert_eq!(&bytes[..58], hex("0001 5452414e53464f524d000000 4465766963654e616d6500000000000000000000 00000000499602d4 0000000000000030 f6dd2b8eb4df6dd2").as_slice());
    let m = round_trip(&bytes);
    assert_eq!(
        (m.device_name.as_str(), m.timestamp, m.version),
        ("DeviceName", TS, 1)
    );
    let Body::Transform(t) = m.body else { panic!() };
    // Column-major: R11 R21 R31 R12 ...
    assert!((t.rotation[(0, 0)] + 0.954892).abs() < 1e-6);
    assert!((t.rotation[(1, 0)] - 0.196632).abs() < 1e-6);
    assert!((t.rotation[(0, 1)] + 0.196632).abs() < 1e-6);
    assert!((t.translation_mm[1] - 19.4709).abs() < 1e-4);
    assert!(t.to_isometry().is_ok(), "the golden matrix is a rotation");
}

#[test]
fn s5_5_transform_v3_with_metadata() {
    let mut body = hex("000c 0012 00000027 00000001");
    body.extend(hex(TRANSFORM_BODY));
    body.extend(hex("0002 0011 0003 00000002 0012 0003 00000002"));
    body.extend_from_slice(b"First patient age22Second patient age25");
    assert_eq!(body.len(), 0x75);
    let bytes = golden("TRANSFORM", &body, 0xf698_f64f_dae2_66dd, 2);
    assert_eq!(bytes.len(), 175);
    let m = round_trip(&bytes);
    assert_eq!((m.version, m.message_id), (2, 1));
    assert_eq!(
        m.metadata,
        vec![
            MetaEntry::text("First patient age", "22"),
            MetaEntry::text("Second patient age", "25")
        ]
    );
    assert!(matches!(m.body, Body::Transform(_)));
}

#[test]
fn s5_5_status() {
    let mut body = hex("000f 000000000000000a");
    let mut name = b"ACTUATOR_DISABLED".to_vec();
    name.resize(20, 0);
    body.extend(name);
    body.extend_from_slice(b"Actuator A is disabled.\0");
    assert_eq!(body.len(), 0x36);
    let bytes = golden("STATUS", &body, 0x98ee_43ee_d8e4_31cf, 1);
    assert_eq!(bytes.len(), 112);
    let Body::Status(s) = round_trip(&bytes).body else {
        panic!()
    };
    assert_eq!((s.code, s.subcode), (StatusCode::DISABLED, 10));
    assert_eq!(s.code.name(), "disabled");
    assert_eq!(
        (s.error_name.as_str(), s.message.as_str()),
        ("ACTUATOR_DISABLED", "Actuator A is disabled.")
    );
}

#[test]
fn s5_5_string() {
    let mut body = hex("0003 0016");
    body.extend_from_slice(b"Welcome to OpenIGTLink");
    let bytes = golden("STRING", &body, 0xcef1_b42a_7011_04d4, 1);
    assert_eq!(bytes.len(), 84);
    let Body::String(s) = round_trip(&bytes).body else {
        panic!()
    };
    assert_eq!((s.encoding, s.text.as_str()), (3, "Welcome to OpenIGTLink"));
}

#[test]
fn s5_5_position_quaternion_reordered_to_scalar_first() {
    let body = hex("42383660 419bc467 42383660 00000000 3f13cd3a 3f13cd3a 3eaaaaab");
    let bytes = golden("POSITION", &body, 0x6bc8_d628_2b79_a3a1, 1);
    assert_eq!(bytes.len(), 86);
    let Body::Position(p) = round_trip(&bytes).body else {
        panic!()
    };
    assert!((p.position_mm[0] - 46.0531).abs() < 1e-4);
    // Wire: ox=0, oy=0.57735, oz=0.57735, w=0.33333.
    let [w, x, y, z] = p.quaternion_wxyz;
    assert!(
        (w - 1.0 / 3.0).abs() < 1e-6
            && x == 0.0
            && (y - 0.57735).abs() < 1e-5
            && (z - 0.57735).abs() < 1e-5
    );
}

#[test]
fn s5_4_point_and_queries() {
    let p = PointRecord {
        name: "F1".into(),
        group: "Fiducial".into(),
        rgba: [255, 0, 0, 255],
        position_mm: [1.0, 2.0, 3.0],
        diameter_mm: 5.0,
        owner: "".into(),
    };
    let m = Message::new("Fids", TS, Body::Point(vec![p.clone(), p.clone(), p]));
    let mut out = Vec::new();
    encode(&m, &mut out).unwrap();
    assert_eq!(out.len(), 58 + 408, "3 points = 408 bytes (§5.4)");
    assert_eq!(decode(&out, &DecoderConfig::default()).unwrap().0, m);
    for (name, target) in [
        ("GET_TRANS", "TRANSFORM"),
        ("GET_TRANSFOR", "TRANSFORM"),
        ("GET_STATUS", "STATUS"),
    ] {
        let bytes = golden(name, &[], 0, 1);
        let Body::Query(q) = decode(&bytes, &DecoderConfig::default()).unwrap().0.body else {
            panic!()
        };
        assert_eq!((q.kind, q.target_type()), (QueryKind::Get, target));
    }
    let rts = golden("RTS_TDATA", &[0], crc64(&[0]), 1);
    let Body::Query(q) = decode(&rts, &DecoderConfig::default()).unwrap().0.body else {
        panic!()
    };
    assert_eq!((q.kind, q.ready_status()), (QueryKind::Ready, Some(0)));
    let stt = Message::new(
        "T",
        TS,
        Body::Query(Query {
            kind: QueryKind::Start,
            target: "TDATA".into(),
            content: vec![0; 36],
        }),
    );
    let mut out = Vec::new();
    encode(&stt, &mut out).unwrap();
    assert_eq!(&out[2..11], b"STT_TDATA");
}

#[test]
fn errors_are_typed() {
    let good = golden("TRANSFORM", &hex(TRANSFORM_BODY), 0xf6dd_2b8e_b4df_6dd2, 1);
    let cfg = DecoderConfig::default();
    let mut bad = good.clone();
    bad[60] ^= 1;
    assert!(matches!(decode(&bad, &cfg), Err(IgtlError::BadCrc { .. })));
    assert!(
        decode(
            &bad,
            &DecoderConfig {
                verify_crc: false,
                ..cfg
            }
        )
        .is_ok(),
        "CRC check can be turned off"
    );
    assert!(matches!(
        decode(&good[..100], &cfg),
        Err(IgtlError::Truncated { .. })
    ));
    assert!(matches!(
        decode(&good[..57], &cfg),
        Err(IgtlError::Truncated { .. })
    ));
    let small = DecoderConfig {
        max_body_size: 47,
        ..cfg
    };
    assert_eq!(
        decode(&good, &small),
        Err(IgtlError::Oversize {
            size: 48,
            limit: 47
        })
    );
    let mut v = good.clone();
    v[1] = 3;
    assert_eq!(decode(&v, &cfg), Err(IgtlError::UnknownVersion(3)));
    let mut nan = good.clone();
    nan[58..62].copy_from_slice(&f32::NAN.to_be_bytes());
    let nan = golden("TRANSFORM", &nan[58..], crc64(&nan[58..]), 1);
    assert_eq!(decode(&nan, &cfg), Err(IgtlError::NonFinite("TRANSFORM")));
    let short = golden("TRANSFORM", &[0; 40], crc64(&[0; 40]), 1);
    assert!(matches!(
        decode(&short, &cfg),
        Err(IgtlError::BodySize { .. })
    ));
    let garbage_type = golden("TRANS\x01", &[], 0, 1);
    assert_eq!(
        decode(&garbage_type, &cfg),
        Err(IgtlError::Garbage("type name"))
    );
    let long = Message::new(
        "a device name over twenty bytes",
        TS,
        Body::String(StringBody {
            encoding: 3,
            text: "x".into(),
        }),
    );
    assert_eq!(
        encode(&long, &mut Vec::new()),
        Err(IgtlError::TooLong("device name"))
    );
}

#[test]
fn stream_decoder_reassembles_chunks_and_skips_oversize() {
    let t = golden("TRANSFORM", &hex(TRANSFORM_BODY), 0xf6dd_2b8e_b4df_6dd2, 1);
    let mut s_body = hex("0003 0016");
    s_body.extend_from_slice(b"Welcome to OpenIGTLink");
    let s = golden("STRING", &s_body, 0xcef1_b42a_7011_04d4, 1);
    let mut stream = [t.clone(), s.clone(), t.clone()].concat();
    let mut bad = t.clone();
    bad[70] ^= 0xFF;
    stream.extend(&bad);
    stream.extend(&s);
    let mut dec = StreamDecoder::new(DecoderConfig {
        max_body_size: 40,
        ..DecoderConfig::default()
    });
    let mut got = Vec::new();
    for chunk in stream.chunks(7) {
        dec.push(chunk);
        while let Some(m) = dec.next_message() {
            got.push(m.map(|m| m.body));
        }
    }
    assert_eq!(got.len(), 5);
    assert!(matches!(got[0], Err(IgtlError::Oversize { size: 48, .. })));
    assert!(matches!(got[1], Ok(Body::String(_))));
    assert!(matches!(got[2], Err(IgtlError::Oversize { .. })));
    assert!(
        matches!(got[3], Err(IgtlError::Oversize { .. })),
        "bad body skipped with it"
    );
    assert!(matches!(got[4], Ok(Body::String(_))));
    assert_eq!(dec.buffered(), 0);
}

fn name() -> impl Strategy<Value = String> {
    "[A-Za-z0-9_]{0,20}"
}

fn f32v() -> impl Strategy<Value = f64> {
    (-1.0e4f32..1.0e4).prop_map(f64::from)
}

fn body() -> impl Strategy<Value = Body> {
    prop_oneof![
        (prop::array::uniform9(f32v()), prop::array::uniform3(f32v())).prop_map(|(r, t)| {
            Body::Transform(TransformBody {
                rotation: nalgebra::Matrix3::from_column_slice(&r),
                translation_mm: t,
            })
        }),
        (prop::array::uniform3(f32v()), prop::array::uniform4(f32v())).prop_map(|(p, q)| {
            Body::Position(PositionBody {
                position_mm: p,
                quaternion_wxyz: q,
            })
        }),
        (any::<u16>(), any::<i64>(), name(), "[ -~]{0,60}").prop_map(|(c, s, e, m)| Body::Status(
            StatusBody {
                code: StatusCode(c),
                subcode: s,
                error_name: e,
                message: m
            }
        )),
        (any::<u16>(), "\\PC{0,40}").prop_map(|(e, t)| Body::String(StringBody {
            encoding: e,
            text: t
        })),
        prop::collection::vec(
            (
                name(),
                name(),
                any::<[u8; 4]>(),
                prop::array::uniform3(f32v()),
                f32v(),
                name()
            ),
            0..4
        )
        .prop_map(|v| Body::Point(
            v.into_iter()
                .map(|(n, g, rgba, p, d, o)| PointRecord {
                    name: n,
                    group: g,
                    rgba,
                    position_mm: p,
                    diameter_mm: d,
                    owner: o
                })
                .collect()
        )),
        (
            0usize..4,
            "[A-Z]{1,8}",
            prop::collection::vec(any::<u8>(), 0..40)
        )
            .prop_map(|(k, t, c)| Body::Query(Query {
                kind: [
                    QueryKind::Get,
                    QueryKind::Start,
                    QueryKind::Stop,
                    QueryKind::Ready
                ][k],
                target: t,
                content: c
            })),
        (
            "IMAGE|TDATA|NDARRAY",
            prop::collection::vec(any::<u8>(), 0..100)
        )
            .prop_map(|(t, c)| Body::Other {
                type_name: t,
                content: c
            }),
    ]
}

proptest! {
    #[test]
    fn message_round_trips(b in body(), dev in name(), ts in any::<u64>(), v3 in any::<bool>(), id in any::<u32>(),
                           meta in prop::collection::vec(("[a-zA-Z ]{0,20}", "[ -~]{0,20}"), 0..4)) {
        let mut m = Message::new(&dev, Timestamp(ts), b);
        if v3 {
            m.version = 2;
            m.message_id = id;
            m.metadata = meta.iter().map(|(k, v)| MetaEntry::text(k, v)).collect();
        }
        let mut out = Vec::new();
        encode(&m, &mut out).unwrap();
        let (back, used) = decode(&out, &DecoderConfig::default()).unwrap();
        prop_assert_eq!(used, out.len());
        prop_assert_eq!(back, m);
    }

    #[test]
    fn decode_never_panics(bytes in prop::collection::vec(any::<u8>(), 0..300)) {
        let _ = decode(&bytes, &DecoderConfig::default());
        let mut s = StreamDecoder::default();
        s.push(&bytes);
        for _ in 0..4 { let _ = s.next_message(); }
    }

    #[test]
    fn decode_never_panics_on_valid_header_random_body(t in prop::sample::select(vec!["TRANSFORM", "POSITION", "STATUS", "STRING", "POINT", "GET_TRANS", "RTS_TDATA"]),
                                                       body in prop::collection::vec(any::<u8>(), 0..300), v in 1u16..3) {
        let bytes = golden(t, &body, crc64(&body), v);
        let _ = decode(&bytes, &DecoderConfig::default());
    }
}

#[test]
fn a_burst_of_small_messages_decodes_in_linear_time() {
    let mut s_body = hex("0003 0016");
    s_body.extend_from_slice(b"Welcome to OpenIGTLink");
    let one = golden("STRING", &s_body, 0xcef1_b42a_7011_04d4, 1);
    let n = (8 << 20) / one.len();
    let burst = one.repeat(n);
    let mut dec = StreamDecoder::new(DecoderConfig::default());
    let started = std::time::Instant::now();
    let mut decoded = 0;
    for chunk in burst.chunks(1 << 20) {
        dec.push(chunk);
        while let Some(m) = dec.next_message() {
            assert!(matches!(
                m,
                Ok(Message {
                    body: Body::String(_),
                    ..
                })
            ));
            decoded += 1;
        }
    }
    // Removing each message from the front of the buffer took minutes for these 8 MB.
    assert_eq!((decoded, dec.buffered()), (n, 0));
    assert!(
        started.elapsed().as_secs_f64() < 5.0,
        "{:?}",
        started.elapsed()
    );
}

/// Found by the `igtl` fuzz target: a 24-byte POSITION (w left out) decoded w in f64, which
/// the 28-byte encoding rounds to f32, so the message did not decode back to itself.
#[test]
fn a_position_without_w_re_encodes_and_decodes_to_itself() {
    let mut body = Vec::new();
    for v in [0.0f32, 0.0, 1.0, 0.0, -0.5, 0.0] {
        body.extend_from_slice(&v.to_be_bytes());
    }
    let bytes = golden("POSITION", &body, 0, 1);
    let unchecked = DecoderConfig {
        verify_crc: false,
        ..DecoderConfig::default()
    };
    let (m, _) = decode(&bytes, &unchecked).unwrap();
    let Body::Position(p) = &m.body else {
        panic!("{m:?}")
    };
    assert_eq!(p.quaternion_wxyz[0], f64::from(0.75f32.sqrt()));
    let mut out = Vec::new();
    encode(&m, &mut out).unwrap();
    let (back, _) = decode(&out, &DecoderConfig::default()).unwrap();
    assert_eq!(back.body, m.body);
}
