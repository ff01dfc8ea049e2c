//! Golden messages of public RSI peers, error cases and property tests.

use approx::assert_relative_eq;
use proptest::prelude::*;

use super::*;

/// A public MATLAB robot mock found in GitHub code (`Type=`, one line, no RSol/ASPos).
const MATLAB_ROB: &str = r#"<Rob Type="KUKA"><RIst X="540.4" Y="0.0" Z="915.0" A="180.0" B="0.0" C="180.0"/><AIPos A1="0.0" A2="-90.0" A3="90.0" A4="0.0" A5="90.0" A6="0.0"/><Delay D="0"/><IPOC>1343092</IPOC></Rob>"#;
/// What ROS-I's `kuka_rsi_simulator` emits (`TYPE=`, ` />`).
const ROSI_ROB: &str = r#"<Rob TYPE="KUKA"><RIst X="0.0" Y="0.0" Z="0.0" A="0.0" B="0.0" C="0.0" /><RSol X="0.0" Y="0.0" Z="0.0" A="0.0" B="0.0" C="0.0" /><AIPos A1="0.0" A2="-90.0" A3="90.0" A4="0.0" A5="90.0" A6="0.0" /><ASPos A1="0.0" A2="-90.0" A3="90.0" A4="0.0" A5="90.0" A6="0.0" /><Delay D="0" /><IPOC>0</IPOC></Rob>"#;
/// KUKA's RSI 3 example reply, from KUKA's sample server (EStr, AKorr, Tech, DiO, zero-padded
/// IPOC).
const KUKA_EXAMPLE_SEN: &str = r#"<Sen Type="ImFree"><EStr>KRCnexxt - RSI Object ST_ETHERNET</EStr><AKorr A1="0.0000" A2="0.0000" A3="0.0000" A4="0.0000" A5="0.0000" A6="0.0000" /><Tech T21="1.09" T210="10.00"/><DiO>125</DiO><IPOC>0000000000</IPOC></Sen>"#;
/// The reply form of ROS-I's `kuka_rsi_hw_interface` (`rsi_command.h`).
const ROSI_SEN: &str = r#"<Sen Type="ImFree"><AK A1="0.000000" A2="0.000000" A3="0.000000" A4="0.000000" A5="0.000000" A6="0.000000" /><IPOC>4711</IPOC></Sen>"#;

const D90: f64 = std::f64::consts::FRAC_PI_2;

#[test]
fn s1_3_matlab_mock_rob() {
    let rob = decode_rob(MATLAB_ROB.as_bytes()).unwrap();
    assert_eq!(rob.robot_type.as_str(), "KUKA");
    assert_eq!(rob.ipoc.as_str(), "1343092");
    assert_eq!(rob.ipoc.value(), 1_343_092);
    let p = rob.actual_pose.unwrap();
    assert_eq!(p.xyz_mm, [540.4, 0.0, 915.0]);
    assert_relative_eq!(p.abc_rad[0], std::f64::consts::PI);
    assert_relative_eq!(p.abc_rad[2], std::f64::consts::PI);
    let a = rob.actual_axes_rad.unwrap();
    assert_relative_eq!(a[1], -D90);
    assert_relative_eq!(a[4], D90);
    assert_eq!((rob.setpoint_pose, rob.setpoint_axes_rad), (None, None));
    assert_eq!(rob.delay, Some(0));
    // A = C = 180 deg, B = 0: Rz(pi)·Rx(pi) = diag(-1, 1, -1).
    let iso = p.to_isometry();
    let r = iso.rotation.to_rotation_matrix();
    assert_relative_eq!(
        *r.matrix(),
        nalgebra::Matrix3::from_diagonal(&nalgebra::Vector3::new(-1.0, 1.0, -1.0)),
        epsilon = 1e-12
    );
    assert_relative_eq!(iso.translation.vector.x, 540.4);
}

#[test]
fn s1_3_rosi_simulator_rob_upper_case_type_and_spaces() {
    let rob = decode_rob(ROSI_ROB.as_bytes()).unwrap();
    assert_eq!(rob.robot_type.as_str(), "KUKA");
    assert_eq!(rob.ipoc.as_str(), "0");
    assert!(rob.setpoint_pose.is_some());
    assert_relative_eq!(rob.setpoint_axes_rad.unwrap()[2], D90);
    assert_eq!(rob.unknown_elements, 0);
}

#[test]
fn s1_3_order_and_attribute_order_do_not_matter_unknowns_counted() {
    let xml = r#"<?xml version="1.0"?>
<Rob Type="KUKA">
  <IPOC> 00042 </IPOC>
  <EIPos E1="1" E2="2" E3="3" E4="4" E5="5" E6="6"/>
  <AIPos A6="6" A5="5" A4="4" A3="3" A2="2" A1="1"/>
  <Tech.C1 C11="0"></Tech.C1>
  <RIst C="3" B="2" A="1" Z="30" Y="20" X="10"/>
</Rob>"#;
    let rob = decode_rob(xml.as_bytes()).unwrap();
    assert_eq!(rob.ipoc.as_str(), "00042");
    assert_eq!(rob.ipoc.value(), 42);
    assert_eq!(rob.unknown_elements, 2);
    assert_eq!(rob.actual_pose.unwrap().xyz_mm, [10.0, 20.0, 30.0]);
    assert_relative_eq!(rob.actual_pose.unwrap().abc_rad[0], 1f64.to_radians());
    assert_relative_eq!(rob.actual_axes_rad.unwrap()[0], 1f64.to_radians());
}

#[test]
fn s1_4_rosi_reply_form_and_kuka_example_decode() {
    let f = SenFormat {
        mode: CorrectionMode::Absolute,
        ..SenFormat::default()
    };
    let sen = decode_sen(ROSI_SEN.as_bytes(), &f).unwrap();
    assert_eq!(sen.ipoc.as_str(), "4711");
    assert_eq!(
        sen.correction.unwrap().value,
        CorrectionValue::Axis([0.0; 6])
    );
    let sen = decode_sen(KUKA_EXAMPLE_SEN.as_bytes(), &f).unwrap();
    assert_eq!(sen.ipoc.as_str(), "0000000000", "IPOC kept verbatim");
    assert_eq!(sen.correction.unwrap().mode, CorrectionMode::Absolute);
}

#[test]
fn s1_4_emit_axis_correction_echoes_ipoc_verbatim() {
    let rob = decode_rob(KUKA_EXAMPLE_SEN.replace("Sen", "Rob").as_bytes()).unwrap();
    let sen = Sen {
        sen_type: InlineStr::new("ImFree").unwrap(),
        ipoc: rob.ipoc,
        correction: Some(Correction {
            mode: CorrectionMode::Absolute,
            value: CorrectionValue::Axis([
                0.0,
                1f64.to_radians(),
                0.0,
                0.0,
                0.0,
                -0.5f64.to_radians(),
            ]),
        }),
        stop: None,
    };
    let f = SenFormat {
        mode: CorrectionMode::Absolute,
        ..SenFormat::default()
    };
    let mut buf = [0u8; MAX_DATAGRAM];
    let n = encode_sen(&sen, &f, &mut buf).unwrap();
    assert_eq!(
        std::str::from_utf8(&buf[..n]).unwrap(),
        r#"<Sen Type="ImFree"><AK A1="0.000000" A2="1.000000" A3="0.000000" A4="0.000000" A5="0.000000" A6="-0.500000"/><IPOC>0000000000</IPOC></Sen>"#
    );
}

#[test]
fn s1_4_emit_cartesian_correction_with_stop() {
    let sen = Sen {
        sen_type: InlineStr::new("KROSHU").unwrap(),
        ipoc: Ipoc::parse("123645634563").unwrap(),
        correction: Some(Correction {
            mode: CorrectionMode::Relative,
            value: CorrectionValue::Cartesian(KukaPose {
                xyz_mm: [0.1, -0.02, 0.0],
                abc_rad: [0.0, 0.0, 0.25f64.to_radians()],
            }),
        }),
        stop: Some(false),
    };
    let f = SenFormat {
        decimals: 4,
        ..SenFormat::default()
    };
    let mut buf = [0u8; 256];
    let n = encode_sen(&sen, &f, &mut buf).unwrap();
    assert_eq!(
        std::str::from_utf8(&buf[..n]).unwrap(),
        r#"<Sen Type="KROSHU"><Stop>0</Stop><RKorr X="0.1000" Y="-0.0200" Z="0.0000" A="0.0000" B="0.0000" C="0.2500"/><IPOC>123645634563</IPOC></Sen>"#
    );
    let back = decode_sen(&buf[..n], &f).unwrap();
    assert_eq!(back.stop, Some(false));
    assert_eq!(back.ipoc, sen.ipoc);
}

#[test]
fn encode_refuses_nan_wrong_mode_and_small_buffer() {
    let mut sen = Sen {
        sen_type: InlineStr::new("ImFree").unwrap(),
        ipoc: Ipoc::from_value(7),
        correction: Some(Correction {
            mode: CorrectionMode::Relative,
            value: CorrectionValue::Axis([0.0, f64::NAN, 0.0, 0.0, 0.0, 0.0]),
        }),
        stop: None,
    };
    let f = SenFormat::default();
    let mut buf = [0u8; 512];
    assert!(matches!(
        encode_sen(&sen, &f, &mut buf),
        Err(RsiError::NonFinite {
            attribute: "A2",
            ..
        })
    ));
    sen.correction = Some(Correction {
        mode: CorrectionMode::Absolute,
        value: CorrectionValue::Axis([0.0; 6]),
    });
    assert_eq!(
        encode_sen(&sen, &f, &mut buf),
        Err(RsiError::ModeMismatch(CorrectionMode::Absolute))
    );
    sen.correction = None;
    assert_eq!(
        encode_sen(&sen, &f, &mut buf[..20]),
        Err(RsiError::BufferTooSmall)
    );
}

#[test]
fn decode_errors_are_typed() {
    let cases: [(&str, RsiError); 9] = [
        ("", RsiError::Truncated),
        ("<Rob Type=\"KUKA\"><IPOC>1</IPOC>", RsiError::Truncated),
        ("<Rob Type=\"KUKA\"></Rob>", RsiError::MissingIpoc),
        ("<Sen><IPOC>1</IPOC></Sen>", RsiError::WrongRoot("Rob")),
        ("<Rob><IPOC>-1</IPOC></Rob>", RsiError::InvalidIpoc),
        (
            "<Rob><IPOC>123456789012345678901</IPOC></Rob>",
            RsiError::InvalidIpoc,
        ),
        (
            r#"<Rob><RIst X="1" Y="2" Z="3" A="4" B="5"/><IPOC>1</IPOC></Rob>"#,
            RsiError::MissingAttribute {
                element: "RIst",
                attribute: "C",
            },
        ),
        (
            r#"<Rob><AIPos A1="NaN" A2="0" A3="0" A4="0" A5="0" A6="0"/><IPOC>1</IPOC></Rob>"#,
            RsiError::NonFinite {
                element: "AIPos",
                attribute: "A1",
            },
        ),
        (
            "<Rob><IPOC>1</IPOC><IPOC>2</IPOC></Rob>",
            RsiError::Duplicate("IPOC"),
        ),
    ];
    for (xml, want) in cases {
        assert_eq!(decode_rob(xml.as_bytes()), Err(want), "{xml}");
    }
    assert_eq!(decode_rob(&[0xff, 0xfe]), Err(RsiError::NotUtf8));
    assert!(matches!(
        decode_rob(b"<Rob><IPOC>1</IPC></Rob>"),
        Err(RsiError::Xml(_))
    ));
    let bad = r#"<Rob><RIst X="1e999" Y="2" Z="3" A="4" B="5" C="6"/><IPOC>1</IPOC></Rob>"#;
    assert!(matches!(
        decode_rob(bad.as_bytes()),
        Err(RsiError::NonFinite { .. })
    ));
}

#[test]
fn ipoc_from_value_round_trips() {
    assert_eq!(Ipoc::from_value(u64::MAX).as_str(), "18446744073709551615");
    assert_eq!(
        Ipoc::from_value(u64::MAX),
        Ipoc::parse("18446744073709551615").unwrap()
    );
}

fn angle() -> impl Strategy<Value = f64> {
    -3.1f64..3.1
}

fn pose() -> impl Strategy<Value = KukaPose> {
    (
        prop::array::uniform3(-2000.0f64..2000.0),
        prop::array::uniform3(angle()),
    )
        .prop_map(|(xyz_mm, abc_rad)| KukaPose { xyz_mm, abc_rad })
}

fn close(a: &[f64], b: &[f64], tol: f64) -> bool {
    a.iter().zip(b).all(|(x, y)| (x - y).abs() <= tol)
}

proptest! {
    #[test]
    fn rob_round_trips(p in pose(), q in prop::option::of(pose()), ax in prop::array::uniform6(angle()),
                       ipoc in any::<u64>(), delay in prop::option::of(0u64..1000)) {
        let rob = Rob {
            robot_type: InlineStr::new("KUKA").unwrap(), ipoc: Ipoc::from_value(ipoc),
            actual_pose: Some(p), setpoint_pose: q, actual_axes_rad: Some(ax), setpoint_axes_rad: None,
            delay, unknown_elements: 0,
        };
        let mut buf = [0u8; MAX_DATAGRAM];
        let n = encode_rob(&rob, 6, &mut buf).unwrap();
        let back = decode_rob(&buf[..n]).unwrap();
        prop_assert_eq!(back.ipoc, rob.ipoc);
        prop_assert_eq!(back.delay, delay);
        let bp = back.actual_pose.unwrap();
        prop_assert!(close(&bp.xyz_mm, &p.xyz_mm, 1e-6));
        prop_assert!(close(&bp.abc_rad, &p.abc_rad, 1e-7));
        prop_assert!(close(&back.actual_axes_rad.unwrap(), &ax, 1e-7));
        prop_assert_eq!(back.setpoint_pose.is_some(), q.is_some());
    }

    #[test]
    fn sen_round_trips(p in pose(), ax in prop::array::uniform6(angle()), cart in any::<bool>(),
                       stop in prop::option::of(any::<bool>()), ipoc in "[0-9]{1,20}") {
        prop_assume!(ipoc.parse::<u64>().is_ok());
        let value = if cart { CorrectionValue::Cartesian(p) } else { CorrectionValue::Axis(ax) };
        let f = SenFormat { mode: CorrectionMode::Absolute, ..SenFormat::default() };
        let sen = Sen {
            sen_type: InlineStr::new("ImFree").unwrap(), ipoc: Ipoc::parse(&ipoc).unwrap(),
            correction: Some(Correction { mode: f.mode, value }), stop,
        };
        let mut buf = [0u8; MAX_DATAGRAM];
        let n = encode_sen(&sen, &f, &mut buf).unwrap();
        let back = decode_sen(&buf[..n], &f).unwrap();
        prop_assert_eq!(back.ipoc.as_str(), ipoc.as_str());
        prop_assert_eq!(back.stop, stop);
        match (back.correction.unwrap().value, value) {
            (CorrectionValue::Cartesian(b), CorrectionValue::Cartesian(a)) => {
                prop_assert!(close(&b.xyz_mm, &a.xyz_mm, 1e-6));
                prop_assert!(close(&b.abc_rad, &a.abc_rad, 1e-7));
            }
            (CorrectionValue::Axis(b), CorrectionValue::Axis(a)) => prop_assert!(close(&b, &a, 1e-7)),
            _ => prop_assert!(false, "correction kind changed"),
        }
    }

    #[test]
    fn decode_never_panics(bytes in prop::collection::vec(any::<u8>(), 0..300)) {
        let _ = decode_rob(&bytes);
        let _ = decode_sen(&bytes, &SenFormat::default());
    }

    #[test]
    fn decode_never_panics_on_mutated_xml(pos in 0usize..220, byte in any::<u8>()) {
        let mut b = MATLAB_ROB.as_bytes().to_vec();
        if let Some(x) = b.get_mut(pos) { *x = byte; }
        let _ = decode_rob(&b);
    }
}
