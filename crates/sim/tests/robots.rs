//! The robot drivers against their simulators over real loopback UDP sockets (ports chosen by
//! binding :0). Lockstep wherever possible: loopback delivery is synchronous, so a datagram
//! sent by one side is readable by the other as soon as `send_to` returns, and the tests do not
//! depend on the machine's timing. The two real-time tests assert only what survives a loaded
//! machine.

use std::net::{SocketAddr, UdpSocket};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use approx::assert_relative_eq;
use nalgebra::{Isometry3, UnitQuaternion, Vector3};
use otodrill_devices::{DeviceError, Robot, RobotCommand, RobotState, Sample, TimeUs};
use otodrill_drivers::melfa::{MelfaConfig, MelfaDriver, MelfaDriverError};
use otodrill_drivers::rsi::motion::increment_between;
use otodrill_drivers::rsi::{RsiConfig, RsiDriverError, RsiServer};
use otodrill_protocols::mxt::{
    self, Command, DataType, MelfaPose, MxtError, Packet, Slot, SlotData,
};
use otodrill_protocols::rsi::{CorrectionMode, RsiError};
use otodrill_sim::melfa::{EndReason, MelfaSim, MelfaSimConfig, MelfaSimState};
use otodrill_sim::pose::PoseIntegrator;
use otodrill_sim::rsi::{LateCounting, RsiSim, RsiSimConfig, SimState, StopReason};

const MODES: [CorrectionMode; 2] = [CorrectionMode::Relative, CorrectionMode::Absolute];
const RSI_CYCLE: i64 = 12_000;

/// A bad datagram and a check of the error it must give.
type Case<E> = (Vec<u8>, fn(&E) -> bool);

fn lo() -> SocketAddr {
    "127.0.0.1:0".parse().unwrap()
}

fn step(dx: f64, dy: f64, dz: f64) -> RobotCommand {
    RobotCommand::Step {
        translation_mm: Vector3::new(dx, dy, dz),
        rotation_rad: Vector3::zeros(),
    }
}

fn rsi_pair(mode: CorrectionMode) -> (RsiSim<PoseIntegrator>, RsiServer) {
    let server = RsiServer::bind(
        lo(),
        RsiConfig {
            mode,
            ..RsiConfig::default()
        },
    )
    .unwrap();
    let sim = RsiSim::new(
        lo(),
        server.local_addr().unwrap(),
        RsiSimConfig {
            mode,
            ..RsiSimConfig::default()
        },
        PoseIntegrator::kr3_home(),
    )
    .unwrap();
    (sim, server)
}

fn t(k: i64, cycle: i64) -> TimeUs {
    TimeUs(k * cycle)
}

/// One lockstep cycle: the controller sends, the server answers with what was queued.
fn rsi_cycle(
    sim: &mut RsiSim<PoseIntegrator>,
    server: &mut RsiServer,
    k: i64,
) -> Sample<RobotState> {
    assert_eq!(sim.step(t(k, RSI_CYCLE)), SimState::Running);
    server
        .poll(t(k, RSI_CYCLE))
        .unwrap()
        .expect("a state every cycle")
}

fn offset_mm(sim: &RsiSim<PoseIntegrator>) -> Vector3<f64> {
    let v = sim.truth().offset();
    Vector3::new(v[0], v[1], v[2])
}

#[test]
fn rsi_jog_then_hold_in_each_mode() {
    for mode in MODES {
        let (mut sim, mut server) = rsi_pair(mode);
        let start = *rsi_cycle(&mut sim, &mut server, 0)
            .value()
            .unwrap()
            .measured_cp
            .isometry();
        server
            .servo(t(0, RSI_CYCLE), step(0.1, -0.05, 0.02))
            .unwrap();
        for k in 1..50 {
            rsi_cycle(&mut sim, &mut server, k);
            server
                .servo(t(k, RSI_CYCLE), step(0.1, -0.05, 0.02))
                .unwrap();
        }
        let mut last = None;
        for k in 50..80 {
            last = Some(rsi_cycle(&mut sim, &mut server, k));
            server.servo(t(k, RSI_CYCLE), RobotCommand::Hold).unwrap();
        }
        // 50 steps were sent and applied; holding moved nothing since.
        assert_relative_eq!(
            offset_mm(&sim),
            Vector3::new(5.0, -2.5, 1.0),
            epsilon = 1e-6
        );
        let measured = *last.unwrap().value().unwrap().measured_cp.isometry();
        assert_relative_eq!(
            measured.translation.vector - start.translation.vector,
            Vector3::new(5.0, -2.5, 1.0),
            epsilon = 2e-4 // RSI Precision 4
        );
        // The hold itself, on the wire: zero in relative mode, the last total in absolute mode.
        let held = sim.last_correction().unwrap();
        match mode {
            CorrectionMode::Relative => assert_eq!(held.xyz_mm, [0.0; 3], "{mode:?}"),
            CorrectionMode::Absolute => {
                assert_relative_eq!(held.xyz_mm[0], 5.0, epsilon = 1e-6);
                assert_relative_eq!(held.xyz_mm[1], -2.5, epsilon = 1e-6);
                assert_relative_eq!(held.xyz_mm[2], 1.0, epsilon = 1e-6);
            }
        }
        assert_relative_eq!(
            server.total_offset().translation.vector,
            offset_mm(&sim),
            epsilon = 1e-9
        );
        let s = server.stats();
        assert_eq!(
            (s.late, s.malformed, s.ipoc_not_increasing),
            (0, 0, 0),
            "{mode:?}"
        );
        assert_eq!(s.replied, s.received);
        let ss = sim.stats();
        assert_eq!(
            (ss.late, ss.wrong_ipoc, ss.malformed, ss.clamped),
            (0, 0, 0, 0),
            "{mode:?}"
        );
    }
}

#[test]
fn rsi_rotations_turn_about_the_tip_in_each_mode() {
    let w = Vector3::new(0.003, -0.002, 0.004);
    for mode in MODES {
        let (mut sim, mut server) = rsi_pair(mode);
        let start = sim.truth().pose();
        rsi_cycle(&mut sim, &mut server, 0);
        for k in 1..=31 {
            if k <= 30 {
                server
                    .servo(
                        t(k - 1, RSI_CYCLE),
                        RobotCommand::Step {
                            translation_mm: Vector3::zeros(),
                            rotation_rad: w,
                        },
                    )
                    .unwrap();
            }
            rsi_cycle(&mut sim, &mut server, k);
        }
        for k in 32..36 {
            rsi_cycle(&mut sim, &mut server, k);
        }
        let pose = sim.truth().pose();
        let expected = UnitQuaternion::from_scaled_axis(w * 30.0) * start.rotation;
        assert!(
            pose.rotation.angle_to(&expected) < 1e-6,
            "{mode:?}: {}",
            pose.rotation.angle_to(&expected)
        );
        // The tip did not move: the rotation is about the TCP.
        assert_relative_eq!(
            pose.translation.vector,
            start.translation.vector,
            epsilon = 1e-9
        );
    }
}

/// A PC-side stand-in that answers the simulator with hand-written replies.
struct FakePc {
    socket: UdpSocket,
    buf: [u8; 4096],
}

impl FakePc {
    fn new() -> Self {
        let socket = UdpSocket::bind(lo()).unwrap();
        socket
            .set_read_timeout(Some(Duration::from_secs(5)))
            .unwrap();
        Self {
            socket,
            buf: [0; 4096],
        }
    }
    fn addr(&self) -> SocketAddr {
        self.socket.local_addr().unwrap()
    }
    /// Reads one `<Rob>`; returns its IPOC text and the sender.
    fn read(&mut self) -> (String, SocketAddr) {
        let (n, from) = self.socket.recv_from(&mut self.buf).unwrap();
        let rob = otodrill_protocols::rsi::decode_rob(&self.buf[..n]).unwrap();
        (rob.ipoc.as_str().to_string(), from)
    }
    fn send(&self, text: &str, to: SocketAddr) {
        self.socket.send_to(text.as_bytes(), to).unwrap();
    }
}

fn sim_against(pc: &FakePc, config: RsiSimConfig) -> RsiSim<PoseIntegrator> {
    RsiSim::new(lo(), pc.addr(), config, PoseIntegrator::kr3_home()).unwrap()
}

fn rkorr(ipoc: &str, x: f64) -> String {
    format!(
        "<Sen Type=\"ImFree\"><RKorr X=\"{x:.4}\" Y=\"0\" Z=\"0\" A=\"0\" B=\"0\" C=\"0\"/><IPOC>{ipoc}</IPOC></Sen>"
    )
}

#[test]
fn rsi_absolute_zero_would_drive_the_robot_back() {
    // Why holding differs per mode: in absolute mode a zero offset means "the start pose".
    let mut pc = FakePc::new();
    let mut sim = sim_against(
        &pc,
        RsiSimConfig {
            mode: CorrectionMode::Absolute,
            ..RsiSimConfig::default()
        },
    );
    let mut k = 0;
    let mut cycle = |pc: &mut FakePc, sim: &mut RsiSim<PoseIntegrator>, x: f64| {
        sim.step(t(k, RSI_CYCLE));
        k += 1;
        let (ipoc, from) = pc.read();
        pc.send(&rkorr(&ipoc, x), from);
    };
    for i in 1..=5 {
        cycle(&mut pc, &mut sim, 0.5 * f64::from(i));
    }
    cycle(&mut pc, &mut sim, 2.5); // the hold: the total repeated
    assert_relative_eq!(offset_mm(&sim).x, 2.5, epsilon = 1e-9);
    for _ in 0..4 {
        cycle(&mut pc, &mut sim, 0.0); // a "zero" hold
    }
    assert_relative_eq!(offset_mm(&sim).x, 0.0, epsilon = 1e-9);
    assert_eq!(sim.stats().clamped, 2, "2.5 mm back at 1 mm per cycle");
}

#[test]
fn rsi_sim_checks_ipoc_counts_late_and_stops_at_the_timeout() {
    for counting in [LateCounting::Cumulative, LateCounting::Consecutive] {
        let mut pc = FakePc::new();
        let mut sim = sim_against(
            &pc,
            RsiSimConfig {
                timeout_limit: 5,
                late_counting: counting,
                ..RsiSimConfig::default()
            },
        );
        // Good, wrong IPOC, good, then garbage forever.
        let mut k = 0;
        sim.step(t(k, RSI_CYCLE));
        let (ipoc, from) = pc.read();
        pc.send(&rkorr(&ipoc, 0.1), from);
        k += 1;
        sim.step(t(k, RSI_CYCLE));
        let (_, from) = pc.read();
        pc.send(&rkorr("999999", 0.1), from); // wrong IPOC: ignored, the cycle is late
        pc.send("<Sen><IPOC>1", from); // truncated
        pc.send("not xml at all", from);
        pc.send("<Sen Type=\"ImFree\"><RKorr X=\"NaN\" Y=\"0\" Z=\"0\" A=\"0\" B=\"0\" C=\"0\"/><IPOC>1</IPOC></Sen>", from);
        k += 1;
        sim.step(t(k, RSI_CYCLE));
        let (ipoc, from) = pc.read();
        pc.send(&rkorr(&ipoc, 0.1), from);
        let mut state = SimState::Running;
        for _ in 0..10 {
            k += 1;
            state = sim.step(t(k, RSI_CYCLE));
            if state != SimState::Running {
                break;
            }
            let _ = pc.read(); // and never answer
        }
        assert_eq!(
            state,
            SimState::Stopped(StopReason::Timeout),
            "{counting:?}"
        );
        let s = sim.stats();
        assert_eq!(s.wrong_ipoc, 1);
        assert_eq!(s.malformed, 3);
        assert_eq!(s.applied, 2);
        // Cumulative: the wrong IPOC's late cycle counts toward the limit; consecutive: not.
        let expected_late = match counting {
            LateCounting::Cumulative => 5,
            LateCounting::Consecutive => 6,
        };
        assert_eq!(s.late, expected_late, "{counting:?}");
        assert_relative_eq!(offset_mm(&sim).x, 0.2, epsilon = 1e-9);
    }
}

#[test]
fn rsi_sim_holdon_clamps_and_stop() {
    for holdon in [true, false] {
        let mut pc = FakePc::new();
        let mut sim = sim_against(
            &pc,
            RsiSimConfig {
                holdon,
                max_step_mm: 1.0,
                ..RsiSimConfig::default()
            },
        );
        sim.step(t(0, RSI_CYCLE));
        let (ipoc, from) = pc.read();
        pc.send(&rkorr(&ipoc, 5.0), from); // clamped to 1 mm
        for k in 1..4 {
            sim.step(t(k, RSI_CYCLE));
            let (ipoc, from) = pc.read();
            // No RKorr: HOLDON keeps the last value (relative: the same increment again).
            pc.send(
                &format!("<Sen Type=\"ImFree\"><IPOC>{ipoc}</IPOC></Sen>"),
                from,
            );
        }
        sim.step(t(4, RSI_CYCLE));
        let (ipoc, from) = pc.read();
        pc.send(
            &format!("<Sen Type=\"ImFree\"><Stop>1</Stop><IPOC>{ipoc}</IPOC></Sen>"),
            from,
        );
        assert_eq!(
            sim.step(t(5, RSI_CYCLE)),
            SimState::Stopped(StopReason::StopRequested)
        );
        let expected = if holdon { 4.0 } else { 1.0 };
        assert_relative_eq!(offset_mm(&sim).x, expected, epsilon = 1e-9);
        assert_eq!(sim.stats().clamped, if holdon { 4 } else { 1 });
        assert_eq!(sim.stats().without_correction, 3);
    }
}

#[test]
fn rsi_sim_stops_when_the_total_correction_exceeds_its_monitor() {
    let mut pc = FakePc::new();
    let mut sim = sim_against(
        &pc,
        RsiSimConfig {
            max_offset_mm: 2.5,
            ..RsiSimConfig::default()
        },
    );
    let mut state = SimState::Running;
    for k in 0..10 {
        state = sim.step(t(k, RSI_CYCLE));
        if state != SimState::Running {
            break;
        }
        let (ipoc, from) = pc.read();
        pc.send(&rkorr(&ipoc, 1.0), from);
    }
    assert_eq!(state, SimState::Stopped(StopReason::CorrectionLimit));
    assert_relative_eq!(offset_mm(&sim).x, 2.0, epsilon = 1e-9);
}

/// A controller-side stand-in that sends hand-written `<Rob>` datagrams to the server.
fn rob(ipoc: &str, x: &str) -> String {
    format!(
        "<Rob Type=\"KUKA\"><RIst X=\"{x}\" Y=\"0.0\" Z=\"915.0\" A=\"180.0\" B=\"0.0\" C=\"180.0\"/><AIPos A1=\"0.0\" A2=\"-90.0\" A3=\"90.0\" A4=\"0.0\" A5=\"90.0\" A6=\"0.0\"/><Delay D=\"0\"/><IPOC>{ipoc}</IPOC></Rob>"
    )
}

fn no_reply(socket: &UdpSocket) -> bool {
    socket.set_nonblocking(true).unwrap();
    let mut b = [0u8; 64];
    let none =
        matches!(socket.recv_from(&mut b), Err(e) if e.kind() == std::io::ErrorKind::WouldBlock);
    socket.set_nonblocking(false).unwrap();
    none
}

#[test]
fn rsi_server_refuses_bad_datagrams_and_keeps_working() {
    let mut server = RsiServer::bind(lo(), RsiConfig::default()).unwrap();
    let to = server.local_addr().unwrap();
    let robot = UdpSocket::bind(lo()).unwrap();
    robot
        .set_read_timeout(Some(Duration::from_secs(5)))
        .unwrap();
    let oversize = format!("<Rob>{}</Rob>", "x".repeat(5000));
    let cases: Vec<Case<RsiDriverError>> = vec![
        (Vec::new(), |e| matches!(e, RsiDriverError::Empty)),
        (oversize.into_bytes(), |e| {
            matches!(e, RsiDriverError::Oversize { .. })
        }),
        (rob("1", "540.4").as_bytes()[..60].to_vec(), |e| {
            matches!(
                e,
                RsiDriverError::Decode(RsiError::Truncated | RsiError::Xml(_))
            )
        }),
        (b"\xff\xfe\x00garbage".to_vec(), |e| {
            matches!(e, RsiDriverError::Decode(_))
        }),
        (b"<<<>>>&&".to_vec(), |e| {
            matches!(e, RsiDriverError::Decode(_))
        }),
        (b"<Sen><IPOC>1</IPOC></Sen>".to_vec(), |e| {
            matches!(e, RsiDriverError::Decode(RsiError::WrongRoot(_)))
        }),
        (rob("1", "NaN").into_bytes(), |e| {
            matches!(
                e,
                RsiDriverError::Decode(RsiError::NonFinite { .. } | RsiError::InvalidNumber { .. })
            )
        }),
        (rob("1", "inf").into_bytes(), |e| {
            matches!(
                e,
                RsiDriverError::Decode(RsiError::NonFinite { .. } | RsiError::InvalidNumber { .. })
            )
        }),
        (rob("-1", "540.4").into_bytes(), |e| {
            matches!(e, RsiDriverError::Decode(RsiError::InvalidIpoc))
        }),
        (rob("123456789012345678901234", "540.4").into_bytes(), |e| {
            matches!(e, RsiDriverError::Decode(RsiError::InvalidIpoc))
        }),
        (
            b"<Rob Type=\"KUKA\"><RIst X=\"1\" Y=\"0\" Z=\"0\" A=\"0\" B=\"0\" C=\"0\"/></Rob>"
                .to_vec(),
            |e| matches!(e, RsiDriverError::Decode(RsiError::MissingIpoc)),
        ),
    ];
    let n_bad = cases.len() as u64;
    let mut k = 0;
    for (bytes, is_expected) in cases {
        robot.send_to(&bytes, to).unwrap();
        k += 1;
        let r = server.poll(t(k, RSI_CYCLE));
        assert!(matches!(r, Err(DeviceError::Protocol(_))), "{r:?}");
        let e = server.last_error().unwrap();
        assert!(is_expected(e), "{e:?}");
        assert!(no_reply(&robot), "no IPOC, no reply");
    }
    // The next good datagram is answered, to its source, with the IPOC verbatim.
    robot
        .send_to(rob("000123", "540.4").as_bytes(), to)
        .unwrap();
    k += 1;
    let s = server.poll(t(k, RSI_CYCLE)).unwrap().unwrap();
    assert_eq!(s.value().unwrap().cycle, 123);
    let mut buf = [0u8; 1024];
    let (n, from) = robot.recv_from(&mut buf).unwrap();
    assert_eq!(from, to);
    let reply = std::str::from_utf8(&buf[..n]).unwrap();
    assert!(reply.contains("<IPOC>000123</IPOC>"), "{reply}");
    assert!(reply.starts_with("<Sen Type=\"ImFree\">"), "{reply}");
    // A repeated IPOC is answered (one reply per datagram) but is not a new state.
    robot
        .send_to(rob("000123", "540.4").as_bytes(), to)
        .unwrap();
    assert!(server.poll(t(k, RSI_CYCLE)).unwrap().is_none());
    assert!(!no_reply(&robot));
    assert_eq!(server.stats().ipoc_not_increasing, 1);
    assert_eq!(server.stats().malformed, n_bad);
    // Another sender gets its own reply (the source address, not a configured one).
    let other = UdpSocket::bind(lo()).unwrap();
    other
        .set_read_timeout(Some(Duration::from_secs(5)))
        .unwrap();
    other.send_to(rob("124", "540.5").as_bytes(), to).unwrap();
    assert!(server.poll(t(k, RSI_CYCLE)).unwrap().is_some());
    let (n, _) = other.recv_from(&mut buf).unwrap();
    assert!(
        std::str::from_utf8(&buf[..n])
            .unwrap()
            .contains("<IPOC>124</IPOC>")
    );
    assert!(no_reply(&robot));
    // Silence: lost after more than three cycles, then back on the next good datagram.
    let last = t(k, RSI_CYCLE);
    assert!(
        server
            .poll(TimeUs(last.0 + 3 * RSI_CYCLE))
            .unwrap()
            .is_none()
    );
    let lost = server.poll(TimeUs(last.0 + 3 * RSI_CYCLE + 1));
    assert_eq!(
        lost,
        Err(DeviceError::Lost {
            silent_us: 3 * RSI_CYCLE + 1
        })
    );
    robot.send_to(rob("7", "540.4").as_bytes(), to).unwrap();
    assert!(
        server
            .poll(TimeUs(last.0 + 4 * RSI_CYCLE))
            .unwrap()
            .is_some()
    );
    assert_eq!(server.stats().lost, 1);
}

#[test]
fn rsi_server_answers_superseded_datagrams_with_a_hold_and_counts_them_late() {
    let mut server = RsiServer::bind(lo(), RsiConfig::default()).unwrap();
    let to = server.local_addr().unwrap();
    let robot = UdpSocket::bind(lo()).unwrap();
    robot
        .set_read_timeout(Some(Duration::from_secs(5)))
        .unwrap();
    robot.send_to(rob("1", "540.4").as_bytes(), to).unwrap();
    server.poll(TimeUs(0)).unwrap();
    let mut buf = [0u8; 1024];
    robot.recv_from(&mut buf).unwrap();
    server.servo(TimeUs(0), step(0.3, 0.0, 0.0)).unwrap();
    robot.send_to(rob("2", "540.4").as_bytes(), to).unwrap();
    robot.send_to(rob("3", "540.4").as_bytes(), to).unwrap();
    let s = server.poll(TimeUs(1)).unwrap().unwrap();
    assert_eq!(s.value().unwrap().cycle, 3);
    let (n, _) = robot.recv_from(&mut buf).unwrap();
    let first = String::from_utf8_lossy(&buf[..n]).to_string();
    let (n, _) = robot.recv_from(&mut buf).unwrap();
    let second = String::from_utf8_lossy(&buf[..n]).to_string();
    assert!(
        first.contains("<IPOC>2</IPOC>") && first.contains("X=\"0.000000\""),
        "{first}"
    );
    assert!(
        second.contains("<IPOC>3</IPOC>") && second.contains("X=\"0.300000\""),
        "{second}"
    );
    assert_eq!(server.stats().late, 1);
}

#[test]
fn rsi_driver_stop_ends_the_simulated_correction() {
    for mode in MODES {
        let (mut sim, mut server) = rsi_pair(mode);
        rsi_cycle(&mut sim, &mut server, 0);
        server.servo(TimeUs(0), step(0.2, 0.0, 0.0)).unwrap();
        rsi_cycle(&mut sim, &mut server, 1);
        server.stop(t(1, RSI_CYCLE)).unwrap();
        assert!(matches!(
            server.servo(t(1, RSI_CYCLE), RobotCommand::Hold),
            Err(DeviceError::Refused(_))
        ));
        assert_eq!(sim.step(t(2, RSI_CYCLE)), SimState::Running); // applies the 0.2 mm
        server.poll(t(2, RSI_CYCLE)).unwrap(); // answers with Stop
        assert_eq!(
            sim.step(t(3, RSI_CYCLE)),
            SimState::Stopped(StopReason::StopRequested)
        );
        assert_relative_eq!(offset_mm(&sim).x, 0.2, epsilon = 1e-9);
        assert_eq!(server.stats().stops_sent, 1);
    }
}

#[test]
fn rsi_in_real_time_with_the_simulator_on_its_own_thread() {
    for mode in MODES {
        let mut server = RsiServer::bind(
            lo(),
            RsiConfig {
                mode,
                cycle_us: 4_000,
                ..RsiConfig::default()
            },
        )
        .unwrap();
        let sim = RsiSim::new(
            lo(),
            server.local_addr().unwrap(),
            RsiSimConfig {
                mode,
                cycle_us: 4_000,
                timeout_limit: 1_000_000,
                ..RsiSimConfig::default()
            },
            PoseIntegrator::kr3_home(),
        )
        .unwrap();
        let stop = Arc::new(AtomicBool::new(false));
        let flag = stop.clone();
        let handle = std::thread::spawn(move || {
            let mut sim = sim;
            let end = sim.run_realtime(Some(Duration::from_secs(30)), &flag);
            (sim, end)
        });
        let t0 = Instant::now();
        let now = || TimeUs(t0.elapsed().as_micros() as i64);
        let mut sent = 0;
        let mut holds = 0;
        while t0.elapsed() < Duration::from_secs(20) && holds < 25 {
            if !server.wait_readable(Duration::from_millis(100)).unwrap() {
                continue;
            }
            match server.poll(now()) {
                Ok(Some(_)) => {}
                _ => continue,
            }
            if sent < 40 {
                server.servo(now(), step(0.05, 0.0, 0.0)).unwrap();
                sent += 1;
            } else {
                server.servo(now(), RobotCommand::Hold).unwrap();
                holds += 1;
            }
        }
        server.stop(now()).unwrap();
        while server.stats().stops_sent == 0 && t0.elapsed() < Duration::from_secs(25) {
            if server.wait_readable(Duration::from_millis(100)).unwrap() {
                let _ = server.poll(now());
            }
        }
        let (sim, end) = handle.join().unwrap();
        stop.store(true, Ordering::Relaxed);
        assert_eq!(
            end,
            SimState::Stopped(StopReason::StopRequested),
            "{mode:?}"
        );
        let x = offset_mm(&sim).x;
        match mode {
            // Late replies are not applied, so increments can be lost; never more than sent.
            CorrectionMode::Relative => assert!(x <= 2.0 + 1e-9 && x > 0.0, "{x}"),
            // The total is repeated every cycle, so the robot ends at exactly 2 mm.
            CorrectionMode::Absolute => assert_relative_eq!(x, 2.0, epsilon = 1e-6),
        }
    }
}

// --- MELFA -------------------------------------------------------------------------------

const MXT_CYCLE: i64 = 7_100;

fn melfa_pair() -> (MelfaSim<PoseIntegrator>, MelfaDriver) {
    let sim = MelfaSim::bind(lo(), MelfaSimConfig::default(), PoseIntegrator::kr3_home()).unwrap();
    let drv =
        MelfaDriver::connect(lo(), sim.local_addr().unwrap(), MelfaConfig::default()).unwrap();
    (sim, drv)
}

fn melfa_offset(sim: &MelfaSim<PoseIntegrator>) -> Vector3<f64> {
    let v = sim.truth().offset();
    Vector3::new(v[0], v[1], v[2])
}

#[test]
fn melfa_sequence_target_repeated_between_40_ms_updates_hold_and_end() {
    let (mut sim, mut drv) = melfa_pair();
    assert_eq!(drv.poll(TimeUs(0)).unwrap(), None); // sends the first packet
    assert_eq!(sim.state(), MelfaSimState::Waiting);
    let mut next_target = 0;
    let mut targets = 0;
    let mut states = 0;
    for k in 0..200 {
        let now = t(k, MXT_CYCLE);
        assert_eq!(sim.step(now), MelfaSimState::Running);
        if drv.poll(now).unwrap().is_some() {
            states += 1;
        }
        // The runtime sets a new target every 40 ms; the link answers every 7.1 ms.
        if now.0 >= next_target && targets < 10 {
            drv.servo(now, step(0.5, 0.25, 0.0)).unwrap();
            targets += 1;
            next_target += 40_000;
        }
    }
    assert_eq!(states, 200);
    assert_relative_eq!(
        melfa_offset(&sim),
        Vector3::new(5.0, 2.5, 0.0),
        epsilon = 1e-3
    );
    let s = sim.stats();
    assert_eq!(s.missed, 0, "every monitor packet was answered");
    assert_eq!(
        s.moves, 199,
        "the target went out every cycle, repeated between updates"
    );
    assert_eq!(s.malformed, 0);
    // Hold: the current pose becomes the target.
    drv.servo(t(200, MXT_CYCLE), RobotCommand::Hold).unwrap();
    let held = drv.target().unwrap();
    let before = sim.truth().pose();
    for k in 200..210 {
        sim.step(t(k, MXT_CYCLE));
        drv.poll(t(k, MXT_CYCLE)).unwrap();
    }
    assert_relative_eq!(
        sim.truth().pose().translation.vector,
        before.translation.vector,
        epsilon = 1e-3
    );
    assert_relative_eq!(
        held.translation.vector,
        before.translation.vector,
        epsilon = 1e-3
    );
    // END on stop.
    drv.stop(t(210, MXT_CYCLE)).unwrap();
    assert_eq!(
        sim.step(t(211, MXT_CYCLE)),
        MelfaSimState::Ended(EndReason::EndCommand)
    );
    assert!(matches!(
        drv.servo(t(211, MXT_CYCLE), RobotCommand::Hold),
        Err(DeviceError::Refused(_))
    ));
}

#[test]
fn melfa_sim_fills_requested_types_counts_and_times_out() {
    let mut sim = MelfaSim::bind(
        lo(),
        MelfaSimConfig {
            timeout_cycles: Some(3),
            ..MelfaSimConfig::default()
        },
        PoseIntegrator::kr3_home(),
    )
    .unwrap();
    let pc = UdpSocket::bind(lo()).unwrap();
    pc.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
    let to = sim.local_addr().unwrap();
    let mut first = Packet::first(DataType::Joint);
    first.extra = [
        Slot::zero(DataType::FeedbackPose),
        Slot::zero(DataType::FilteredPulse),
        Slot::zero(DataType::CurrentFeedback),
    ];
    pc.send_to(&mxt::encode(&first).unwrap(), to).unwrap();
    pc.send_to(&[0u8; 100], to).unwrap(); // truncated: refused by the controller, counted
    sim.step(TimeUs(0));
    let mut buf = [0u8; 512];
    let (n, _) = pc.recv_from(&mut buf).unwrap();
    let m = mxt::decode(&buf[..n]).unwrap();
    assert_eq!(m.command, Command::Null);
    assert_eq!(m.recv_type, DataType::Joint);
    assert_eq!(m.dat.data_type, DataType::Joint);
    assert!(matches!(m.dat.data, SlotData::Joint(j) if (j[1] + 90f64.to_radians()).abs() < 1e-6));
    assert!(matches!(m.extra[0].data, SlotData::Pose(p) if (p.xyz_mm[0] - 540.4).abs() < 1e-3));
    assert_eq!(m.extra[1].data_type, DataType::FilteredPulse);
    assert_eq!(m.extra[2].data_type, DataType::CurrentFeedback);
    assert_eq!((m.c_count, m.t_count), (0, 0));
    assert_eq!(sim.stats().malformed, 1);
    assert!(matches!(sim.last_error(), Some(MxtError::Truncated(100))));
    // No more commands: TCount counts, MXTTOUT (3 cycles) ends it.
    let mut end = MelfaSimState::Running;
    for k in 1..10 {
        end = sim.step(t(k, MXT_CYCLE));
        if end != MelfaSimState::Running {
            break;
        }
        let (n, _) = pc.recv_from(&mut buf).unwrap();
        let m = mxt::decode(&buf[..n]).unwrap();
        assert_eq!(m.t_count as i64, k);
        assert_eq!(m.c_count as i64, k);
    }
    assert_eq!(end, MelfaSimState::Ended(EndReason::Timeout));
}

fn monitor(x: f64, c_count: u32) -> [u8; mxt::PACKET_LEN] {
    let mut p = Packet::first(DataType::Pose);
    p.command = Command::Null;
    p.c_count = c_count;
    p.dat = Slot {
        data_type: DataType::Pose,
        data: SlotData::Pose(MelfaPose {
            xyz_mm: [x, 0.0, 300.0],
            abc_rad: [std::f64::consts::PI, 0.0, 0.0],
            l1_l2: [0.0; 2],
            flags: [7, 0],
        }),
    };
    mxt::encode(&p).unwrap()
}

#[test]
fn melfa_driver_refuses_bad_packets_and_keeps_working() {
    let robot = UdpSocket::bind(lo()).unwrap();
    robot
        .set_read_timeout(Some(Duration::from_secs(5)))
        .unwrap();
    let mut drv =
        MelfaDriver::connect(lo(), robot.local_addr().unwrap(), MelfaConfig::default()).unwrap();
    let to = drv.local_addr().unwrap();
    assert_eq!(drv.poll(TimeUs(0)).unwrap(), None);
    let mut buf = [0u8; 512];
    let (n, from) = robot.recv_from(&mut buf).unwrap();
    assert_eq!(from, to);
    let first = mxt::decode(&buf[..n]).unwrap();
    assert_eq!(
        (first.command, first.dat.data_type, first.recv_type),
        (Command::Null, DataType::Null, DataType::Pose)
    );
    let good = monitor(400.0, 1);
    let mut nan = good;
    nan[8..12].copy_from_slice(&f32::NAN.to_le_bytes());
    let mut inf = good;
    inf[12..16].copy_from_slice(&f32::INFINITY.to_le_bytes());
    let mut unknown_type = good;
    unknown_type[4..6].copy_from_slice(&99u16.to_le_bytes());
    let mut unknown_command = good;
    unknown_command[0..2].copy_from_slice(&7u16.to_le_bytes());
    let mut no_pose = Packet::first(DataType::Joint);
    no_pose.dat = Slot::zero(DataType::Joint);
    let cases: Vec<Case<MelfaDriverError>> = vec![
        (good[..100].to_vec(), |e| {
            matches!(e, MelfaDriverError::Decode(MxtError::Truncated(100)))
        }),
        ([&good[..], &[0u8; 60]].concat(), |e| {
            matches!(e, MelfaDriverError::Decode(MxtError::Oversize(256)))
        }),
        (vec![0xAB; 196], |e| {
            matches!(e, MelfaDriverError::Decode(_))
        }),
        (nan.to_vec(), |e| {
            matches!(e, MelfaDriverError::Decode(MxtError::NonFinite(_)))
        }),
        (inf.to_vec(), |e| {
            matches!(e, MelfaDriverError::Decode(MxtError::NonFinite(_)))
        }),
        (unknown_type.to_vec(), |e| {
            matches!(e, MelfaDriverError::Decode(MxtError::UnknownDataType(99)))
        }),
        (unknown_command.to_vec(), |e| {
            matches!(e, MelfaDriverError::Decode(MxtError::UnknownCommand(7)))
        }),
        (mxt::encode(&no_pose).unwrap().to_vec(), |e| {
            matches!(e, MelfaDriverError::NoPose)
        }),
    ];
    let n_bad = cases.len() as u64;
    for (k, (bytes, is_expected)) in cases.into_iter().enumerate() {
        robot.send_to(&bytes, to).unwrap();
        let r = drv.poll(TimeUs(k as i64 * 100));
        assert!(matches!(r, Err(DeviceError::Protocol(_))), "{r:?}");
        let e = drv.last_error().unwrap();
        assert!(is_expected(e), "{e:?}");
        assert!(no_reply(&robot));
    }
    // A foreign sender is refused too.
    let stranger = UdpSocket::bind(lo()).unwrap();
    stranger.send_to(&good, to).unwrap();
    assert!(drv.poll(TimeUs(1000)).is_err());
    assert!(matches!(
        drv.last_error(),
        Some(MelfaDriverError::Foreign(_))
    ));
    // The next good monitor packet is answered with the current pose as target (hold).
    robot.send_to(&good, to).unwrap();
    let s = drv.poll(TimeUs(2000)).unwrap().unwrap();
    assert_relative_eq!(
        s.value().unwrap().measured_cp.translation_mm().x,
        400.0,
        epsilon = 1e-4
    );
    let (n, _) = robot.recv_from(&mut buf).unwrap();
    let answer = mxt::decode(&buf[..n]).unwrap();
    assert_eq!(answer.command, Command::Move);
    assert!(
        matches!(answer.dat.data, SlotData::Pose(p) if (p.xyz_mm[0] - 400.0).abs() < 1e-4 && p.flags == [7, 0])
    );
    assert_eq!(drv.stats().malformed, n_bad + 1);
    // Silence: lost after more than three link cycles.
    assert!(drv.poll(TimeUs(2000 + 3 * MXT_CYCLE)).unwrap().is_none());
    assert!(matches!(
        drv.poll(TimeUs(2001 + 3 * MXT_CYCLE)),
        Err(DeviceError::Lost { .. })
    ));
    robot.send_to(&monitor(401.0, 2), to).unwrap();
    assert!(drv.poll(TimeUs(3000 + 4 * MXT_CYCLE)).unwrap().is_some());
}

#[test]
fn melfa_in_real_time_with_the_simulator_on_its_own_thread() {
    let (sim, mut drv) = melfa_pair();
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    let handle = std::thread::spawn(move || {
        let mut sim = sim;
        let end = sim.run_realtime(Some(Duration::from_secs(30)), &flag);
        (sim, end)
    });
    let t0 = Instant::now();
    let now = || TimeUs(t0.elapsed().as_micros() as i64);
    let mut start: Option<Isometry3<f64>> = None;
    let mut next_target = 0;
    let mut targets = 0;
    let mut done = false;
    while t0.elapsed() < Duration::from_secs(20) && !done {
        let _ = drv.wait_readable(Duration::from_millis(20));
        let Ok(Some(s)) = drv.poll(now()) else {
            continue;
        };
        let m = *s.value().unwrap().measured_cp.isometry();
        let p0 = *start.get_or_insert(m);
        if targets < 8 && now().0 >= next_target {
            drv.servo(now(), step(0.25, 0.0, -0.25)).unwrap();
            targets += 1;
            next_target = now().0 + 40_000;
        }
        let moved = increment_between(&p0, &m);
        done = targets == 8 && (moved[0] - 2.0).abs() < 1e-3;
    }
    drv.stop(now()).unwrap();
    let (sim, end) = handle.join().unwrap();
    stop.store(true, Ordering::Relaxed);
    assert_eq!(end, MelfaSimState::Ended(EndReason::EndCommand));
    assert_relative_eq!(
        melfa_offset(&sim),
        Vector3::new(2.0, 0.0, -2.0),
        epsilon = 1e-3
    );
}
