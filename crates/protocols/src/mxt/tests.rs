//! `MXTCMD` layout checks, the ROS drivers' packet sequences, error cases, property tests.

use proptest::prelude::*;

use super::*;

/// Packs values in the order of melfapy's struct format string (PyPI `melfapy`):
/// `<HHHHffffffffIIHHHHHHLHHffffffffIIHHffffffffIIHHffffffffII`, independent of our offsets.
enum V {
    H(u16),
    F(f32),
    I(u32),
}

fn pack(values: &[V]) -> Vec<u8> {
    let mut out = Vec::new();
    for v in values {
        match v {
            V::H(x) => out.extend_from_slice(&x.to_le_bytes()),
            V::F(x) => out.extend_from_slice(&x.to_le_bytes()),
            V::I(x) => out.extend_from_slice(&x.to_le_bytes()),
        }
    }
    out
}

fn joints_then_two_words(j: [f32; 8]) -> Vec<V> {
    let mut v: Vec<V> = j.iter().map(|x| V::F(*x)).collect();
    v.extend([V::I(0), V::I(0)]);
    v
}

/// tork-a's loop packet (`melfa_hardware_interface.cpp`): MOVE, SendType 2, RecvType 2,
/// RecvType1..3 = 5, 8, 11.
fn torka_loop_bytes(j: [f32; 8], c_count: u32) -> Vec<u8> {
    let mut v = vec![V::H(1), V::H(2), V::H(2), V::H(0)];
    v.extend(joints_then_two_words(j));
    v.extend([
        V::H(0),
        V::H(0),
        V::H(0),
        V::H(0),
        V::H(0),
        V::H(0),
        V::I(c_count),
    ]);
    for t in [5u16, 8, 11] {
        v.extend([V::H(t), V::H(0)]);
        v.extend(joints_then_two_words([0.0; 8]));
    }
    pack(&v)
}

fn torka_loop_packet(j: [f64; 8], c_count: u32) -> Packet {
    Packet {
        command: Command::Move,
        dat: Slot {
            data_type: DataType::Joint,
            data: SlotData::Joint(j),
        },
        recv_type: DataType::Joint,
        c_count,
        extra: [
            Slot::zero(DataType::FilteredJoint),
            Slot::zero(DataType::FeedbackJoint),
            Slot::zero(DataType::CurrentFeedback),
        ],
        ..Packet::first(DataType::Joint)
    }
}

#[test]
fn s2_2_melfapy_format_is_196_bytes_and_matches_our_encoding() {
    let j = [0.1f32, -0.5, 1.25, 0.0, 1.5, -3.0, 12.5, 0.0];
    let want = torka_loop_bytes(j, 0x0102_0304);
    assert_eq!(want.len(), PACKET_LEN);
    let got = encode(&torka_loop_packet(j.map(f64::from), 0x0102_0304)).unwrap();
    assert_eq!(got.as_slice(), want.as_slice());
    assert_eq!(
        decode(&want).unwrap(),
        torka_loop_packet(j.map(f64::from), 0x0102_0304)
    );
}

#[test]
fn s2_2_exact_offsets() {
    let mut p = torka_loop_packet([0.0; 8], 0xAABB_CCDD);
    p.t_count = 0x1234;
    p.io_data = 0x5678;
    p.bit_top = 0x0900;
    p.bit_mask = 0xFFFF;
    p.send_io_type = IoType::Output;
    p.recv_io_type = IoType::Input;
    let b = encode(&p).unwrap();
    assert_eq!(b[0..2], [1, 0]); // Command
    assert_eq!(b[2..4], [2, 0]); // SendType
    assert_eq!(b[4..6], [2, 0]); // RecvType
    assert_eq!(b[48..50], [1, 0]); // SendIOType
    assert_eq!(b[50..52], [2, 0]); // RecvIOType
    assert_eq!(b[52..54], [0x00, 0x09]); // BitTop
    assert_eq!(b[54..56], [0xFF, 0xFF]); // BitMask
    assert_eq!(b[56..58], [0x78, 0x56]); // IoData
    assert_eq!(b[58..60], [0x34, 0x12]); // TCount
    assert_eq!(b[60..64], [0xDD, 0xCC, 0xBB, 0xAA]); // CCount
    assert_eq!((b[64], b[108], b[152]), (5, 8, 11)); // RecvType1..3
}

#[test]
fn s2_2_pose_slot_units_and_flags() {
    let pose = MelfaPose {
        xyz_mm: [300.0, -20.5, 450.25],
        abc_rad: [std::f64::consts::PI, 0.0, 0.5],
        l1_l2: [0.0, 0.0],
        flags: [7, 0],
    };
    let p = Packet {
        command: Command::Move,
        dat: Slot {
            data_type: DataType::Pose,
            data: SlotData::Pose(pose),
        },
        ..Packet::first(DataType::FeedbackPose)
    };
    let b = encode(&p).unwrap();
    assert_eq!(b[8..12], 300.0f32.to_le_bytes());
    assert_eq!(b[20..24], std::f32::consts::PI.to_le_bytes()); // a in rad, not deg
    assert_eq!(b[40..44], 7u32.to_le_bytes()); // sflg1
    let back = decode(&b).unwrap();
    assert_eq!(back.recv_type, DataType::FeedbackPose);
    let SlotData::Pose(q) = back.dat.data else {
        panic!("not a pose")
    };
    assert_eq!(q.flags, [7, 0]);
    assert!((q.abc_rad[0] - std::f64::consts::PI).abs() < 1e-6);
}

#[test]
fn s2_2_every_data_type_id_round_trips_and_selects_its_union_member() {
    for id in 0..12u16 {
        let t = DataType::from_id(id).unwrap();
        assert_eq!(t.id(), id);
        let mut p = Packet::first(t);
        p.extra[0] = Slot::zero(t);
        let back = decode(&encode(&p).unwrap()).unwrap();
        assert_eq!(back.extra[0], Slot::zero(t));
    }
    assert_eq!(DataType::CurrentFeedback.layout(), Layout::Pulse);
    assert_eq!(DataType::FilteredJoint.layout(), Layout::Joint);
    assert_eq!(DataType::FeedbackPose.layout(), Layout::Pose);
}

#[test]
fn s2_3_end_command_and_first_packet() {
    let first = encode(&Packet::first(DataType::Joint)).unwrap();
    assert_eq!(&first[0..6], &[0, 0, 0, 0, 2, 0]);
    assert!(first[6..].iter().all(|b| *b == 0));
    let end = Packet {
        command: Command::End,
        ..Packet::first(DataType::Joint)
    };
    assert_eq!(encode(&end).unwrap()[0..2], [255, 0]);
}

#[test]
fn errors_are_typed() {
    let good = encode(&Packet::first(DataType::Joint)).unwrap();
    assert_eq!(decode(&good[..195]), Err(MxtError::Truncated(195)));
    assert_eq!(decode(&[0u8; 197]), Err(MxtError::Oversize(197)));
    let mut b = good;
    b[0] = 2;
    assert_eq!(decode(&b), Err(MxtError::UnknownCommand(2)));
    let mut b = good;
    b[64] = 12;
    assert_eq!(decode(&b), Err(MxtError::UnknownDataType(12)));
    let mut b = good;
    b[48] = 3;
    assert_eq!(decode(&b), Err(MxtError::UnknownIoType(3)));
    let mut b = good;
    b[2] = 2; // dat is JOINT
    b[12..16].copy_from_slice(&f32::NAN.to_le_bytes());
    assert_eq!(decode(&b), Err(MxtError::NonFinite(DataType::Joint)));
    let mut p = Packet::first(DataType::Joint);
    p.dat = Slot {
        data_type: DataType::Joint,
        data: SlotData::Pulse([0; 8]),
    };
    assert_eq!(encode(&p), Err(MxtError::MismatchedData(DataType::Joint)));
    p.dat = Slot {
        data_type: DataType::Joint,
        data: SlotData::Joint([1e300, 0., 0., 0., 0., 0., 0., 0.]),
    };
    assert_eq!(encode(&p), Err(MxtError::NonFinite(DataType::Joint)));
}

fn real() -> impl Strategy<Value = f64> {
    (-1.0e4f32..1.0e4).prop_map(f64::from)
}

fn slot() -> impl Strategy<Value = Slot> {
    (
        0u16..12,
        prop::array::uniform8(real()),
        prop::array::uniform8(any::<i32>()),
        any::<[u32; 2]>(),
    )
        .prop_map(|(id, r, i, flags)| {
            let data_type = DataType::from_id(id).unwrap_or(DataType::Null);
            let data = match data_type.layout() {
                Layout::Null => SlotData::Null,
                Layout::Pose => SlotData::Pose(MelfaPose {
                    xyz_mm: [r[0], r[1], r[2]],
                    abc_rad: [r[3], r[4], r[5]],
                    l1_l2: [r[6], r[7]],
                    flags,
                }),
                Layout::Joint => SlotData::Joint(r),
                Layout::Pulse => SlotData::Pulse(i),
            };
            Slot { data_type, data }
        })
}

proptest! {
    #[test]
    fn packet_round_trips(cmd in prop::sample::select(vec![Command::Null, Command::Move, Command::End]),
                          dat in slot(), extra in prop::array::uniform3(slot()), recv in 0u16..12,
                          io in (0u16..3, 0u16..3), words in any::<[u16; 4]>(), c_count in any::<u32>()) {
        let p = Packet {
            command: cmd, dat, recv_type: DataType::from_id(recv).unwrap(),
            send_io_type: IoType::from_id(io.0).unwrap(), recv_io_type: IoType::from_id(io.1).unwrap(),
            bit_top: words[0], bit_mask: words[1], io_data: words[2], t_count: words[3], c_count, extra,
        };
        prop_assert_eq!(decode(&encode(&p).unwrap()).unwrap(), p);
    }

    #[test]
    fn decode_never_panics(bytes in prop::collection::vec(any::<u8>(), 0..400)) {
        let _ = decode(&bytes);
    }

    #[test]
    fn decode_never_panics_on_196_random_bytes(bytes in prop::array::uniform32(any::<u8>()), fill in any::<u8>()) {
        let mut b = [fill; PACKET_LEN];
        b[..32].copy_from_slice(&bytes);
        if let Ok(p) = decode(&b) {
            prop_assert!(encode(&p).is_ok());
        }
    }
}
