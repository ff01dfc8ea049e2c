//! Golden vectors (CRCs, commands on the wire, a PHSR reply, BX and TX replies); errors;
//! session; property tests.

use proptest::prelude::*;

use super::*;

fn hex(s: &str) -> Vec<u8> {
    let s: String = s.split_whitespace().collect();
    (0..s.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap())
        .collect()
}

fn encoded(cmd: &Command, framing: Framing) -> String {
    let mut out = Vec::new();
    encode_command(cmd, framing, &mut out).unwrap();
    String::from_utf8(out).unwrap()
}

/// CRC-16/ARC of public commands and replies (ndicapi, MITK, NDI logs) and of the catalogue
/// check string `123456789`.
#[test]
fn s3_2_crc16_table() {
    let table = [
        ("INIT:", 0xE3A5),
        ("VER:0", 0x65EE),
        ("RESET", 0xBE6F),
        ("OKAY", 0xA896),
        ("WARNING", 0x7423),
        ("030A0010B0010C001", 0xC254),
        ("1", 0xD4C1),
        ("BX:0801", 0x00EC),
        ("TX:0001", 0x031A),
        ("TX:0801", 0xC19B),
        ("BX:0001", 0xC26D),
        ("TSTART:", 0x5423),
        ("TSTOP:", 0x2C14),
        ("PHSR:00", 0x20FF),
        ("PHSR:01", 0xE03E),
        ("PHSR:02", 0xE17E),
        ("PHSR:03", 0x21BF),
        ("PINIT:0A", 0xD5EB),
        ("PENA:0AD", 0xAD1E),
        ("COMM:50000", 0x0048),
        ("APIREV:", 0x443E),
        ("ERROR01", 0x6BC2),
        ("123456789", 0xBB3D),
    ];
    for (input, crc) in table {
        assert_eq!(crc16(input.as_bytes()), crc, "{input}");
    }
}

/// The commands as they go on the wire (ndicapy, ndicapi's Python wrapper, sent `BX:080100EC`
/// and `TX:0001031A`).
#[test]
fn s3_2_command_encodings() {
    let h = 0x0A;
    let cases = [
        (Command::Init, "INIT:E3A5\r"),
        (Command::Ver(0), "VER:065EE\r"),
        (Command::Bx(ReplyOptions(0x0801)), "BX:080100EC\r"),
        (Command::Tx(ReplyOptions(0x0001)), "TX:0001031A\r"),
        (Command::Tx(ReplyOptions(0x0801)), "TX:0801C19B\r"),
        (Command::Bx(ReplyOptions(0x0001)), "BX:0001C26D\r"),
        (Command::Tstart, "TSTART:5423\r"),
        (Command::Tstop, "TSTOP:2C14\r"),
        (Command::Phsr(PhsrFilter::All), "PHSR:0020FF\r"),
        (Command::Phsr(PhsrFilter::ToFree), "PHSR:01E03E\r"),
        (Command::Phsr(PhsrFilter::ToInitialize), "PHSR:02E17E\r"),
        (Command::Phsr(PhsrFilter::ToEnable), "PHSR:0321BF\r"),
        (Command::Pinit(h), "PINIT:0AD5EB\r"),
        (
            Command::Pena {
                handle: h,
                priority: Priority::Dynamic,
            },
            "PENA:0ADAD1E\r",
        ),
        (Command::Comm(CommSettings::FAST), "COMM:500000048\r"),
        (Command::Apirev, "APIREV:443E\r"),
    ];
    for (cmd, wire) in cases {
        assert_eq!(encoded(&cmd, Framing::Crc), wire);
        assert_eq!(
            decode_command(wire.as_bytes()),
            Ok((cmd, Framing::Crc)),
            "{wire}"
        );
    }
    // sawNDITracker's space forms, no CRC.
    assert_eq!(
        encoded(&Command::Tx(ReplyOptions(0x0801)), Framing::Space),
        "TX 0801\r"
    );
    assert_eq!(
        encoded(&Command::Comm(CommSettings::FAST), Framing::Space),
        "COMM 50000\r"
    );
    assert_eq!(encoded(&Command::Init, Framing::Space), "INIT\r");
    assert_eq!(
        decode_command(b"TX 0801\r").unwrap().0,
        Command::Tx(ReplyOptions::DEFAULT)
    );
    assert_eq!(decode_command(b"TSTOP \r").unwrap().0, Command::Tstop);
}

/// COMM baud codes (ndicapi's `ndiCOMMHelper`).
#[test]
fn s3_1_comm_baud_codes() {
    let codes = [
        ('0', 9600),
        ('1', 14400),
        ('2', 19200),
        ('3', 38400),
        ('4', 57600),
        ('5', 115_200),
        ('6', 921_600),
        ('7', 1_228_739),
        ('A', 230_400),
    ];
    for (digit, bps) in codes {
        let line = format!("COMM {digit}0000\r");
        let (Command::Comm(s), _) = decode_command(line.as_bytes()).unwrap() else {
            panic!()
        };
        assert_eq!(s.baud.bits_per_second(), bps);
        assert_eq!(encoded(&Command::Comm(s), Framing::Space), line);
    }
    let (Command::Comm(s), _) = decode_command(b"COMM 51211").unwrap() else {
        panic!()
    };
    assert!(s.seven_data_bits && s.stop_bits == StopBits::Two && s.handshake);
    assert_eq!(s.parity, Parity::Even);
    assert!(decode_command(b"COMM 80000").is_err());
}

#[test]
fn s3_2_general_replies() {
    let init = Command::Init;
    assert_eq!(decode_reply(&init, b"OKAYA896\r"), Ok(Reply::Okay));
    assert_eq!(decode_reply(&init, b"RESETBE6F\r"), Ok(Reply::Reset));
    assert_eq!(
        decode_reply(&init, b"WARNING7423\r"),
        Ok(Reply::Warning(None))
    );
    assert_eq!(
        decode_reply(&init, b"ERROR016BC2\r"),
        Ok(Reply::Error(ErrorCode(1)))
    );
    assert_eq!(
        decode_reply(&Command::Beep(1), b"1D4C1\r"),
        Ok(Reply::Text("1".into()))
    );
    let mut out = Vec::new();
    encode_reply(&Reply::Okay, &mut out).unwrap();
    encode_reply(&Reply::Error(ErrorCode(1)), &mut out).unwrap();
    assert_eq!(out, b"OKAYA896\rERROR016BC2\r");
}

/// Meanings by ndicapi's defines (0x04 is invalid CRC, not the off-by-one label 0x05 of its
/// text table).
#[test]
fn s3_3_error_meanings() {
    assert_eq!(ErrorCode(0x04).meaning(), "invalid CRC");
    assert_eq!(ErrorCode(0x0E).meaning(), "port handle not initialized");
    assert_eq!(ErrorCode(0x0F).meaning(), "port handle not enabled");
    assert_eq!(ErrorCode(0x11).meaning(), "unable to stop tracking");
    assert_eq!(ErrorCode(0x7F).meaning(), "unknown error");
}

/// A PHSR reply of a real Aurora, from a public log.
#[test]
fn s3_4_phsr_reply() {
    let r = decode_reply(&Command::Phsr(PhsrFilter::All), b"030A0010B0010C001C254\r").unwrap();
    let want: Vec<_> = [0x0A, 0x0B, 0x0C]
        .map(|handle| HandleInfo { handle, status: 1 })
        .into();
    assert_eq!(r, Reply::Phsr(want.clone()));
    let mut out = Vec::new();
    encode_reply(&Reply::Phsr(want), &mut out).unwrap();
    assert_eq!(out, b"030A0010B0010C001C254\r");
}

const BX_VECTOR: &str = "c4a5 3900 3f43 03 0a01 0000803f 00000000 00000000 00000000 00002041 0000a041 0000f041 cdcccc3d 31000000 34120000 0b02 31000000 34120000 0c04 0000 4230";

fn bx_expected() -> TrackingReply {
    let t = ToolTransform {
        q: [1.0, 0.0, 0.0, 0.0],
        t_mm: [10.0, 20.0, 30.0],
        rms: f64::from(0.1f32),
    };
    TrackingReply {
        tools: vec![
            ToolReport {
                handle: 0x0A,
                record: HandleRecord::Valid {
                    transform: t,
                    port_status: PortStatus(0x31),
                    frame: 0x1234,
                },
            },
            ToolReport {
                handle: 0x0B,
                record: HandleRecord::Missing {
                    port_status: PortStatus(0x31),
                    frame: 0x1234,
                },
            },
            ToolReport {
                handle: 0x0C,
                record: HandleRecord::Disabled,
            },
        ],
        system_status: SystemStatus(0),
    }
}

/// A BX:0801 reply that ndicapy decodes to these tools, decoded and re-encoded byte for byte.
#[test]
fn s3_7_bx_vector() {
    let bytes = hex(BX_VECTOR);
    assert_eq!(reply_len(&bytes), Ok(Some(bytes.len())));
    let sent = Command::Bx(ReplyOptions::DEFAULT);
    assert_eq!(decode_reply(&sent, &bytes), Ok(Reply::Bx(bx_expected())));
    let mut out = Vec::new();
    encode_bx(&bx_expected(), &mut out).unwrap();
    assert_eq!(out, bytes);
    // CRC of data followed by its own little-endian CRC is 0 (ndicapi's one-pass check).
    assert_eq!(crc16(&bytes[6..]), 0);
    assert_eq!(crc16(&bytes[..6]), 0);
}

#[test]
fn s3_7_bx_errors() {
    let bytes = hex(BX_VECTOR);
    let o = ReplyOptions::DEFAULT;
    let mut bad = bytes.clone();
    bad[10] ^= 1;
    assert!(matches!(decode_bx(&bad, o), Err(NdiError::BadCrc { .. })));
    let mut bad = bytes.clone();
    bad[4] ^= 1;
    assert!(matches!(decode_bx(&bad, o), Err(NdiError::BadCrc { .. })));
    assert_eq!(
        decode_bx(&bytes[..bytes.len() - 1], o),
        Err(NdiError::Truncated)
    );
    let mut long = bytes.clone();
    long.push(0);
    assert_eq!(decode_bx(&long, o), Err(NdiError::TrailingBytes(1)));
    assert_eq!(
        decode_bx(&bytes, ReplyOptions(0x0009)),
        Err(NdiError::UnsupportedOptions(9))
    );
    let mut nan = bx_expected();
    if let HandleRecord::Valid { transform, .. } = &mut nan.tools[0].record {
        transform.t_mm[0] = f64::NAN;
    }
    assert_eq!(
        encode_bx(&nan, &mut Vec::new()),
        Err(NdiError::NonFinite("BX transform"))
    );
}

const TX_VECTOR: &[u8] = b"020A+10000+00000+00000+00000+001000-002050-150075+001200000003100001234\n0BMISSING0000003100001234\n0000B14E\r";

/// A TX:0001 reply that ndicapy decodes to these tools.
#[test]
fn s3_8_tx_vector() {
    let r = decode_reply(&Command::Tx(ReplyOptions(1)), TX_VECTOR).unwrap();
    let Reply::Tx(t) = &r else { panic!("{r:?}") };
    let HandleRecord::Valid {
        transform,
        port_status,
        frame,
    } = t.tools[0].record
    else {
        panic!()
    };
    assert_eq!(transform.q, [1.0, 0.0, 0.0, 0.0]);
    assert_eq!(transform.t_mm, [10.0, -20.5, -1500.75]);
    assert!((transform.rms - 0.012).abs() < 1e-12);
    assert_eq!((port_status, frame), (PortStatus(0x31), 0x1234));
    assert_eq!(
        t.tools[1].record,
        HandleRecord::Missing {
            port_status: PortStatus(0x31),
            frame: 0x1234
        }
    );
    let mut out = Vec::new();
    encode_tx(t, &mut out).unwrap();
    assert_eq!(out, TX_VECTOR);
}

#[test]
fn s3_8_tx_disabled_unoccupied_and_errors() {
    // DISABLED with nothing after it (NDI's sample host) and with 8 hex (sawNDITracker).
    let mut body = b"030CDISABLED\n0DDISABLED00000000\n0EUNOCCUPIED\n0080".to_vec();
    let crc = crc16(&body);
    body.extend_from_slice(format!("{crc:04X}\r").as_bytes());
    let t = decode_tx(&body).unwrap();
    assert_eq!(t.tools[1].record, HandleRecord::Disabled);
    assert_eq!(t.tools[2].record, HandleRecord::Unoccupied);
    assert!(t.system_status.has(SystemStatus::PORT_UNOCCUPIED));
    let mut bad = TX_VECTOR.to_vec();
    bad[5] = b'x';
    assert!(matches!(decode_tx(&bad), Err(NdiError::BadCrc { .. })));
    assert_eq!(decode_tx(b"0A\r"), Err(NdiError::Truncated));
    let far = TrackingReply {
        tools: vec![ToolReport {
            handle: 1,
            record: HandleRecord::Valid {
                transform: ToolTransform {
                    q: [1.0, 0.0, 0.0, 0.0],
                    t_mm: [1e6, 0.0, 0.0],
                    rms: 0.0,
                },
                port_status: PortStatus(0),
                frame: 0,
            },
        }],
        system_status: SystemStatus(0),
    };
    assert_eq!(
        encode_tx(&far, &mut Vec::new()),
        Err(NdiError::OutOfRange("TX transform field"))
    );
}

/// Port status bits, out of volume and partially in volume.
#[test]
fn s3_6_port_status_bits() {
    let p = PortStatus(0x31 | 0x40 | 0x80);
    assert!(p.occupied() && p.initialized() && p.enabled());
    assert!(p.out_of_volume() && p.partially_in_volume());
    assert!(!PortStatus(0x31).out_of_volume());
}

#[test]
fn command_errors_map_to_device_errors() {
    assert_eq!(
        decode_command(b"INIT:E3A6\r").unwrap_err().device_error(),
        ErrorCode::INVALID_CRC
    );
    assert_eq!(decode_command(b"FOO:1234\r"), Err(NdiError::UnknownCommand));
    assert_eq!(
        decode_command(b"FOO\r").unwrap_err().device_error(),
        ErrorCode::INVALID_COMMAND
    );
    assert!(matches!(
        decode_command(b"PENA 0AX"),
        Err(NdiError::InvalidArgument(_))
    ));
    assert!(matches!(
        decode_command(b"PINIT 0"),
        Err(NdiError::InvalidArgument(_))
    ));
    assert_eq!(command_len(b"INIT:E3A5\rTX"), Ok(Some(10)));
    assert_eq!(command_len(b"INIT"), Ok(None));
    assert_eq!(command_len(&[b'A'; 300]), Err(NdiError::Oversize(256)));
    assert_eq!(reply_len(&[0xC4]), Ok(None));
}

/// The serial sequence with a passive tool, host and device agreeing step by step.
#[test]
fn s3_4_session_sequence() {
    let mut s = Session::new();
    assert_eq!(
        s.check(&Command::Tstart),
        Err(ErrorCode::SYSTEM_NOT_INITIALIZED)
    );
    assert_eq!(s.apply(&Command::Init, &Reply::Okay), Transition::None);
    assert_eq!(s.mode(), Mode::Setup);
    let comm = Command::Comm(CommSettings::FAST);
    assert_eq!(s.check(&comm), Ok(()));
    assert_eq!(
        s.apply(&comm, &Reply::Okay),
        Transition::SwitchComm(CommSettings::FAST)
    );
    assert_eq!(s.comm().baud.bits_per_second(), 115_200);
    assert_eq!(
        s.check(&Command::Bx(ReplyOptions::DEFAULT)),
        Err(ErrorCode::INVALID_MODE)
    );
    let h = s.next_free_handle().unwrap();
    assert_eq!(s.check(&Command::Pinit(h)), Err(ErrorCode::INVALID_HANDLE));
    assert_eq!(
        s.apply(&Command::phrq_passive(), &Reply::Handle(h)),
        Transition::Allocated(h)
    );
    let pvwr = Command::Pvwr {
        handle: h,
        address: 0,
        data: [0xAB; 64],
    };
    assert_eq!(s.check(&pvwr), Ok(()));
    s.apply(&pvwr, &Reply::Okay);
    let pena = Command::Pena {
        handle: h,
        priority: Priority::Dynamic,
    };
    assert_eq!(s.check(&pena), Err(ErrorCode::NOT_INITIALIZED_HANDLE));
    assert_eq!(
        s.phsr(PhsrFilter::ToInitialize),
        vec![HandleInfo {
            handle: h,
            status: 0x001
        }]
    );
    s.apply(&Command::Pinit(h), &Reply::Okay);
    assert_eq!(s.phsr(PhsrFilter::ToEnable).len(), 1);
    // An error reply changes nothing.
    s.apply(&pena, &Reply::Error(ErrorCode(0x09)));
    assert_eq!(s.handle(h).unwrap().enabled, None);
    s.apply(&pena, &Reply::Okay);
    assert_eq!(
        s.phsr(PhsrFilter::Enabled),
        vec![HandleInfo {
            handle: h,
            status: 0x031
        }]
    );
    s.apply(&Command::Tstart, &Reply::Okay);
    assert_eq!(s.mode(), Mode::Tracking);
    assert_eq!(s.check(&Command::Bx(ReplyOptions::DEFAULT)), Ok(()));
    assert_eq!(s.check(&Command::Pinit(h)), Err(ErrorCode::INVALID_MODE));
    assert_eq!(s.check(&Command::Init), Err(ErrorCode::INVALID_MODE));
    s.apply(&Command::Tstop, &Reply::Okay);
    assert_eq!(s.mode(), Mode::Setup);
    assert_eq!(s.apply(&Command::Init, &Reply::Reset), Transition::Reset);
    assert_eq!((s.mode(), s.comm()), (Mode::Reset, CommSettings::DEFAULT));
}

fn command() -> impl Strategy<Value = Command> {
    let handle = any::<u8>();
    let comm = (
        0usize..9,
        any::<bool>(),
        0usize..3,
        any::<bool>(),
        any::<bool>(),
    )
        .prop_map(|(b, d, p, s, h)| {
            let bauds = [
                Baud::B9600,
                Baud::B14400,
                Baud::B19200,
                Baud::B38400,
                Baud::B57600,
                Baud::B115200,
                Baud::B921600,
                Baud::B1228739,
                Baud::B230400,
            ];
            CommSettings {
                baud: bauds[b],
                seven_data_bits: d,
                parity: [Parity::None, Parity::Odd, Parity::Even][p],
                stop_bits: if s { StopBits::Two } else { StopBits::One },
                handshake: h,
            }
        });
    let filters = [
        PhsrFilter::All,
        PhsrFilter::ToFree,
        PhsrFilter::ToInitialize,
        PhsrFilter::ToEnable,
        PhsrFilter::Enabled,
    ];
    let prios = [Priority::Static, Priority::Dynamic, Priority::ButtonBox];
    prop_oneof![
        Just(Command::Init),
        Just(Command::Apirev),
        Just(Command::Tstart),
        Just(Command::Tstop),
        comm.prop_map(Command::Comm),
        (0u8..16).prop_map(Command::Ver),
        (0u8..16).prop_map(Command::Beep),
        prop::sample::select(filters.to_vec()).prop_map(Command::Phsr),
        prop::array::uniform14(0x21u8..0x7F).prop_map(Command::Phrq),
        (handle, any::<u16>(), prop::collection::vec(any::<u8>(), 64)).prop_map(
            |(handle, address, d)| Command::Pvwr {
                handle,
                address,
                data: d.try_into().unwrap()
            }
        ),
        handle.prop_map(Command::Phf),
        handle.prop_map(Command::Pinit),
        handle.prop_map(Command::Pdis),
        (handle, prop::sample::select(prios.to_vec()))
            .prop_map(|(handle, priority)| Command::Pena { handle, priority }),
        any::<u16>().prop_map(|o| Command::Bx(ReplyOptions(o))),
        any::<u16>().prop_map(|o| Command::Tx(ReplyOptions(o))),
    ]
}

fn tool_report(tx: bool) -> impl Strategy<Value = ToolReport> {
    let scale = |v: i32, div: f64| f64::from(v) / div;
    let transform = (
        prop::array::uniform4(-10_000i32..10_000),
        prop::array::uniform3(-99_999i32..99_999),
        0i32..10_000,
    )
        .prop_map(move |(q, t, rms)| ToolTransform {
            q: q.map(|v| scale(v, 10_000.0)),
            t_mm: t.map(|v| scale(v, 100.0)),
            rms: scale(rms, 10_000.0),
        });
    let record = prop_oneof![
        (transform, any::<u32>(), any::<u32>()).prop_map(|(transform, p, frame)| {
            HandleRecord::Valid {
                transform,
                port_status: PortStatus(p),
                frame,
            }
        }),
        (any::<u32>(), any::<u32>()).prop_map(|(p, frame)| HandleRecord::Missing {
            port_status: PortStatus(p),
            frame
        }),
        Just(HandleRecord::Disabled),
        Just(if tx {
            HandleRecord::Unoccupied
        } else {
            HandleRecord::Disabled
        }),
    ];
    (any::<u8>(), record).prop_map(|(handle, record)| ToolReport { handle, record })
}

fn tracking(tx: bool) -> impl Strategy<Value = TrackingReply> {
    (prop::collection::vec(tool_report(tx), 0..6), any::<u16>()).prop_map(|(tools, s)| {
        TrackingReply {
            tools,
            system_status: SystemStatus(s),
        }
    })
}

fn close(a: &TrackingReply, b: &TrackingReply) -> bool {
    let near = |x: &ToolTransform, y: &ToolTransform| {
        x.values()
            .iter()
            .zip(y.values())
            .all(|(p, q)| (p - q).abs() <= 1e-5 * (1.0 + q.abs()))
    };
    a.system_status == b.system_status
        && a.tools.len() == b.tools.len()
        && a.tools.iter().zip(&b.tools).all(|(x, y)| {
            x.handle == y.handle
                && match (&x.record, &y.record) {
                    (
                        HandleRecord::Valid {
                            transform: t,
                            port_status: p,
                            frame: f,
                        },
                        HandleRecord::Valid {
                            transform: u,
                            port_status: q,
                            frame: g,
                        },
                    ) => near(t, u) && p == q && f == g,
                    (r, s) => r == s,
                }
        })
}

proptest! {
    #[test]
    fn command_round_trips(cmd in command(), crc in any::<bool>()) {
        let framing = if crc { Framing::Crc } else { Framing::Space };
        let mut out = Vec::new();
        encode_command(&cmd, framing, &mut out).unwrap();
        prop_assert_eq!(command_len(&out), Ok(Some(out.len())));
        prop_assert_eq!(decode_command(&out), Ok((cmd, framing)));
    }

    #[test]
    fn bx_round_trips(t in tracking(false)) {
        let mut out = Vec::new();
        encode_reply(&Reply::Bx(t.clone()), &mut out).unwrap();
        prop_assert_eq!(reply_len(&out), Ok(Some(out.len())));
        let Ok(Reply::Bx(back)) = decode_reply(&Command::Bx(ReplyOptions::DEFAULT), &out) else {
            return Err(TestCaseError::fail("not a BX reply"));
        };
        prop_assert!(close(&back, &t), "{:?} != {:?}", back, t);
    }

    #[test]
    fn tx_round_trips(t in tracking(true)) {
        let mut out = Vec::new();
        encode_reply(&Reply::Tx(t.clone()), &mut out).unwrap();
        prop_assert_eq!(reply_len(&out), Ok(Some(out.len())));
        let Ok(Reply::Tx(back)) = decode_reply(&Command::Tx(ReplyOptions(1)), &out) else {
            return Err(TestCaseError::fail("not a TX reply"));
        };
        prop_assert!(close(&back, &t), "{:?} != {:?}", back, t);
    }

    #[test]
    fn ascii_replies_round_trip(code in any::<u8>(), h in any::<u8>(), list in prop::collection::vec((any::<u8>(), 0u16..0x1000), 0..5)) {
        let phsr = Reply::Phsr(list.into_iter().map(|(handle, status)| HandleInfo { handle, status }).collect());
        let cases = [
            (Command::Init, Reply::Okay), (Command::Init, Reply::Reset), (Command::Init, Reply::Error(ErrorCode(code))),
            (Command::Init, Reply::Warning(Some(code))), (Command::phrq_passive(), Reply::Handle(h)),
            (Command::Phsr(PhsrFilter::All), phsr), (Command::Apirev, Reply::Text("G.001.005".into())),
        ];
        for (cmd, reply) in cases {
            let mut out = Vec::new();
            encode_reply(&reply, &mut out).unwrap();
            prop_assert_eq!(decode_reply(&cmd, &out), Ok(reply));
        }
    }

    #[test]
    fn decoders_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..200), opts in any::<u16>()) {
        let _ = decode_command(&bytes);
        let _ = command_len(&bytes);
        let _ = reply_len(&bytes);
        for cmd in [Command::Bx(ReplyOptions(opts)), Command::Tx(ReplyOptions(opts)), Command::Phsr(PhsrFilter::All), Command::phrq_passive(), Command::Init] {
            let _ = decode_reply(&cmd, &bytes);
        }
        let _ = decode_tx(&bytes);
    }

    #[test]
    fn bx_decoder_never_panics_on_mutations(pos in 0usize..61, byte in any::<u8>(), cut in 0usize..62) {
        let mut b = hex(BX_VECTOR);
        b[pos] = byte;
        let _ = decode_bx(&b, ReplyOptions::DEFAULT);
        let _ = decode_bx(&b[..cut.min(b.len())], ReplyOptions::DEFAULT);
    }

    #[test]
    fn session_never_panics(cmds in prop::collection::vec(command(), 0..20), ok in prop::collection::vec(any::<bool>(), 20)) {
        let mut s = Session::new();
        for (cmd, ok) in cmds.iter().zip(ok) {
            let reply = match (s.check(cmd), ok) {
                (Err(e), _) => Reply::Error(e),
                (Ok(()), true) => if matches!(cmd, Command::Phrq(_)) { Reply::Handle(s.next_free_handle().unwrap_or(1)) } else { Reply::Okay },
                (Ok(()), false) => Reply::Error(ErrorCode(1)),
            };
            s.apply(cmd, &reply);
        }
    }
}
