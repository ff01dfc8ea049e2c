//! Each tracker driver against its simulator over a real socket or pseudo-terminal: NDI over
//! TCP and over a pty (real time, simulator on its own thread, generous deadlines), DTrack over
//! UDP in lockstep (virtual time), and bad input of every kind.

use std::net::UdpSocket;
use std::time::{Duration, Instant};

use otodrill_devices::{DeviceError, MarkerId, Status, TimeUs, Tracker, TrackerFrame};
use otodrill_drivers::dtrack::{DtrackConfig, DtrackTracker};
use otodrill_drivers::ndi::{FaultKind, NdiConfig, NdiTracker};
use otodrill_drivers::url::DeviceUrl;
use otodrill_sim::dtrack::{DtrackSim, DtrackSimConfig};
use otodrill_sim::ndi::{NdiDevice, NdiDeviceConfig, NdiSim};
use otodrill_sim::script::ScriptedTracker;

const DEADLINE: Duration = Duration::from_secs(20);

fn ndi_device(n_wired: usize) -> NdiDevice {
    let truth = ScriptedTracker::default_tools(60.0);
    let ids: Vec<MarkerId> = truth.tools.iter().map(|t| t.id.clone()).collect();
    NdiDevice::new(NdiDeviceConfig::split(&ids, n_wired, 60.0), Box::new(truth))
}

/// Polls in real time (5 ms cycle) until `n` new frames came or the deadline passed.
fn collect(t: &mut dyn Tracker, n: usize) -> Vec<TrackerFrame> {
    let start = Instant::now();
    let mut frames = Vec::new();
    while frames.len() < n && start.elapsed() < DEADLINE {
        let now = TimeUs(start.elapsed().as_micros() as i64);
        if let Ok(Some(f)) = t.poll(now) {
            frames.push(f);
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    frames
}

fn check_frames(frames: &[TrackerFrame], names: &[&str]) {
    assert!(frames.len() >= 10, "only {} frames", frames.len());
    for w in frames.windows(2) {
        assert!(
            w[1].frame_number > w[0].frame_number,
            "a repeated frame is not new"
        );
    }
    let got: Vec<_> = frames[0].markers.iter().map(|m| m.id.0.as_str()).collect();
    assert_eq!(got, names);
    for f in frames {
        for m in &f.markers {
            if let Some(p) = m.pose.value() {
                assert!(p.translation_mm().iter().all(|v| v.is_finite()));
            } else {
                assert_ne!(m.pose.status(), Status::Valid);
            }
        }
    }
}

#[test]
fn ndi_over_tcp_against_the_simulator() {
    let sim = NdiSim::tcp("127.0.0.1:0", ndi_device(3)).unwrap();
    let addr = sim.address();
    let handle = sim.spawn();
    let url = DeviceUrl::parse(&format!("ndi-tcp://{addr}")).unwrap();
    let mut t = NdiTracker::connect(&url, NdiConfig::default()).unwrap();
    let frames = collect(&mut t, 20);
    check_frames(&frames, &["Tool0A", "Tool0B", "Tool0C"]);
    t.stop().unwrap();
    let sim = handle.stop().unwrap();
    assert_eq!(sim.device().mode(), otodrill_protocols::ndi::Mode::Setup);
    assert!(sim.device().stats().frames_served >= 20);
}

#[test]
fn ndi_over_a_pty_with_rom_upload_and_baud_switch() {
    let sim = NdiSim::pty(ndi_device(1)).unwrap();
    let path = sim.address();
    assert!(path.starts_with("/dev/"), "{path}");
    let handle = sim.spawn();
    let dir = std::env::temp_dir().join(format!("otodrill-trackers-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let rom = dir.join("tool.rom");
    std::fs::write(&rom, vec![0x5Au8; 100]).unwrap();
    let url = DeviceUrl::parse(&format!("ndi-serial://{path}?baud=921600")).unwrap();
    let cfg = NdiConfig {
        roms: vec![otodrill_drivers::ndi::RomTool {
            path: rom,
            name: Some("Pointer".into()),
            image: None,
        }],
        ..NdiConfig::default()
    };
    let mut t = NdiTracker::connect(&url, cfg).unwrap();
    assert_eq!(t.session().comm().baud.bits_per_second(), 921_600);
    let frames = collect(&mut t, 15);
    check_frames(&frames, &["Pointer", "Tool0A"]);
    t.stop().unwrap();
    let sim = handle.stop().unwrap();
    assert_eq!(sim.device().rom(0x01).map(|r| r.len()), Some(128));
    assert_eq!(
        sim.device().session().comm().baud.bits_per_second(),
        921_600,
        "the device switched too"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn ndi_device_that_goes_away_is_lost_not_a_panic() {
    let sim = NdiSim::tcp("127.0.0.1:0", ndi_device(2)).unwrap();
    let addr = sim.address();
    let handle = sim.spawn();
    let url = DeviceUrl::parse(&format!("ndi-tcp://{addr}")).unwrap();
    let mut t = NdiTracker::connect(&url, NdiConfig::default()).unwrap();
    assert!(!collect(&mut t, 3).is_empty());
    drop(handle); // the device disappears
    let start = Instant::now();
    let mut saw = None;
    while start.elapsed() < DEADLINE {
        if let Err(
            e @ (DeviceError::Lost { .. } | DeviceError::Io(_) | DeviceError::NotConnected),
        ) = t.poll(TimeUs(60_000_000 + start.elapsed().as_micros() as i64))
        {
            let lost = matches!(e, DeviceError::Lost { .. });
            saw = Some(e);
            if lost {
                break;
            }
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    assert!(matches!(saw, Some(DeviceError::Lost { .. })), "{saw:?}");
    assert!(t.faults().count(FaultKind::Lost) >= 1);
}

#[test]
fn a_second_ndi_host_finds_the_device_in_a_usable_state() {
    let sim = NdiSim::tcp("127.0.0.1:0", ndi_device(2)).unwrap();
    let addr = sim.address();
    let handle = sim.spawn();
    let url = DeviceUrl::parse(&format!("ndi-tcp://{addr}")).unwrap();
    {
        let mut t = NdiTracker::connect(&url, NdiConfig::default()).unwrap();
        assert!(!collect(&mut t, 3).is_empty());
        // dropped without stop(): best-effort TSTOP
    }
    std::thread::sleep(Duration::from_millis(100));
    let mut t = NdiTracker::connect(&url, NdiConfig::default()).unwrap();
    assert!(collect(&mut t, 5).len() >= 5);
    drop(handle);
}

#[test]
fn ndi_in_lockstep_over_tcp_after_a_threaded_setup() {
    // The session runs with the simulator on a thread (connect waits for replies); then the
    // simulator comes back to this thread and both are stepped in virtual time.
    let sim = NdiSim::tcp("127.0.0.1:0", ndi_device(3)).unwrap();
    let url = DeviceUrl::parse(&format!("ndi-tcp://{}", sim.address())).unwrap();
    let handle = sim.spawn();
    let mut t = NdiTracker::connect(&url, NdiConfig::default()).unwrap();
    let mut sim = handle.stop().unwrap();
    let mut frames = Vec::new();
    for k in 0..200i64 {
        let now = TimeUs(10_000_000 + k * 20_000); // 50 Hz control cycle, 60 Hz device
        let _ = t.poll(now); // sends the request
        let start = Instant::now();
        // The device answers at `now` in virtual time; the loop only absorbs socket latency.
        while sim.device().stats().frames_served < (k + 1) as u64 && start.elapsed() < DEADLINE {
            sim.step(now).unwrap();
            std::thread::sleep(Duration::from_micros(200));
        }
        let start = Instant::now();
        loop {
            match t.poll(TimeUs(now.0 + 1)) {
                Ok(Some(f)) => {
                    frames.push(f);
                    break;
                }
                Ok(None) if start.elapsed() < DEADLINE => {
                    std::thread::sleep(Duration::from_micros(200))
                }
                r => panic!("step {k}: {r:?}"),
            }
        }
    }
    check_frames(&frames, &["Tool0A", "Tool0B", "Tool0C"]);
    // Frame numbers are the device's clock at the virtual time of each request.
    assert_eq!(frames[0].frame_number, 600);
    assert_eq!(
        frames[199].frame_number,
        (60.0 * (10.0 + 199.0 * 0.02f64)).floor() as u64
    );
    assert_eq!(t.faults().errors(), 0);
}

// ---- DTrack, lockstep in virtual time ----

fn dtrack_pair(cfg: DtrackSimConfig) -> (DtrackSim, DtrackTracker) {
    let rx = DtrackTracker::bind(
        "127.0.0.1:0",
        DtrackConfig {
            rate_hz: cfg.rate_hz,
            ..DtrackConfig::default()
        },
    )
    .unwrap();
    let target = rx.local_addr().unwrap().to_string();
    let truth = ScriptedTracker::default_tools(cfg.rate_hz);
    let sim = DtrackSim::new(&target, cfg, Box::new(truth)).unwrap();
    (sim, rx)
}

/// Polls at virtual time `now` until something arrives (loopback delivery is immediate in
/// practice; the retries only absorb scheduling on a loaded machine).
fn poll_settled(rx: &mut DtrackTracker, now: TimeUs) -> Result<Option<TrackerFrame>, DeviceError> {
    let start = Instant::now();
    loop {
        let r = rx.poll(now);
        if !matches!(r, Ok(None)) || start.elapsed() > Duration::from_secs(2) {
            return r;
        }
        std::thread::sleep(Duration::from_millis(1));
    }
}

fn ids() -> Vec<MarkerId> {
    ScriptedTracker::default_tools(25.0)
        .tools
        .iter()
        .map(|t| t.id.clone())
        .collect()
}

#[test]
fn dtrack_lockstep_frames_names_and_not_tracked_bodies() {
    let (mut sim, mut rx) = dtrack_pair(DtrackSimConfig::new(ids(), 25.0));
    let mut frames = Vec::new();
    for k in 0..130 {
        let now = TimeUs(k * 40_000);
        assert_eq!(sim.step(now).unwrap(), 1);
        frames.push(poll_settled(&mut rx, now).unwrap().unwrap());
    }
    check_frames(&frames, &["Body0", "Body1", "Body2"]);
    assert_eq!(frames[100].frame_number, 100);
    // Body 2 is occluded 4.0..4.5 s: absent from 6d, reported missing (6dcal 3).
    assert_eq!(frames[105].markers[2].pose.status(), Status::Missing);
    assert_eq!(frames[99].markers[2].pose.status(), Status::Valid);
    assert_eq!(frames[105].markers[2].pose.value(), None);
    let p = frames[0].markers[0].pose.value().unwrap().translation_mm();
    assert!((p.x + 200.0).abs() < 1e-3 && (p.z + 1000.0).abs() < 1e-3);
    // Silent for more than three periods: lost; then found again.
    let now = TimeUs(130 * 40_000 + 130_000);
    assert!(matches!(rx.poll(now), Err(DeviceError::Lost { .. })));
    sim.step(now).unwrap();
    assert!(poll_settled(&mut rx, now).unwrap().is_some());
}

#[test]
fn dtrack_ts2_latency_sets_the_measurement_time() {
    let mut cfg = DtrackSimConfig::new(ids(), 25.0);
    cfg.ts2 = true;
    cfg.latency_us = 40_000;
    cfg.day_offset_s = 86_399.0; // crosses midnight after 1 s
    let (mut sim, mut rx) = dtrack_pair(cfg);
    for k in 0..60 {
        let now = TimeUs(k * 40_000);
        sim.step(now).unwrap();
        let f = poll_settled(&mut rx, now).unwrap().unwrap();
        assert!(f.received_at.since(f.measured_at) >= 40_000, "k {k}: {f:?}");
        assert!(f.received_at.since(f.measured_at) < 60_000, "k {k}");
    }
}

#[test]
fn dtrack_bad_datagrams_are_typed_counted_and_the_next_good_one_used() {
    let (mut sim, mut rx) = dtrack_pair(DtrackSimConfig::new(ids(), 25.0));
    let peer = UdpSocket::bind("127.0.0.1:0").unwrap();
    let to = rx.local_addr().unwrap();
    let mut k = 0;
    let good = |sim: &mut DtrackSim, rx: &mut DtrackTracker, k: &mut i64| {
        *k += 1;
        let now = TimeUs(*k * 40_000);
        sim.step(now).unwrap();
        poll_settled(rx, now)
    };
    assert!(good(&mut sim, &mut rx, &mut k).unwrap().is_some());
    let oversize = vec![b'x'; 40_000];
    let cases: Vec<(Vec<u8>, FaultKind)> = vec![
        (
            b"fr 50001\r\n6d 1 [0 1.0][1 2 3][1 0 0 0 1 0 0 0".to_vec(),
            FaultKind::Truncated,
        ),
        (
            b"fr 50002\r\n6d 1 [0 1.0][nan 2 3][1 0 0 0 1 0 0 0 1]\r\n".to_vec(),
            FaultKind::NonFinite,
        ),
        (
            b"fr 50003\r\n6d 1 [0 1.0][inf 2 3][1 0 0 0 1 0 0 0 1]\r\n".to_vec(),
            FaultKind::NonFinite,
        ),
        (
            b"fr 50004\r\n6d 1 [0 1.0][1 2 3][2 0 0 0 2 0 0 0 2]\r\n".to_vec(),
            FaultKind::NonFinite,
        ),
        (vec![0xFF, 0xFE, 0x00, 0x80], FaultKind::Garbage),
        (b"fr banana\r\n".to_vec(), FaultKind::Garbage),
        (oversize, FaultKind::Oversize),
    ];
    for (bytes, kind) in cases {
        let before = rx.faults().count(kind);
        peer.send_to(&bytes, to).unwrap();
        let r = poll_settled(&mut rx, TimeUs(k * 40_000 + 1));
        assert!(
            matches!(r, Err(DeviceError::Protocol(_))),
            "{kind:?}: {r:?}"
        );
        assert_eq!(rx.faults().count(kind), before + 1, "{kind:?}");
        assert!(
            good(&mut sim, &mut rx, &mut k).unwrap().is_some(),
            "ready after {kind:?}"
        );
    }
    // A repeated frame number is not a new sample.
    let dup = b"fr 99999\r\n6d 0\r\n";
    peer.send_to(dup, to).unwrap();
    assert!(
        poll_settled(&mut rx, TimeUs(k * 40_000 + 2))
            .unwrap()
            .is_some()
    );
    peer.send_to(dup, to).unwrap();
    std::thread::sleep(Duration::from_millis(50));
    assert!(rx.poll(TimeUs(k * 40_000 + 3)).unwrap().is_none());
    assert_eq!(rx.faults().count(FaultKind::RepeatedFrame), 1);
    // Unknown lines are ignored.
    peer.send_to(b"fr 100000\r\nfuture 1 2 3\r\n6d 0\r\n", to)
        .unwrap();
    assert!(
        poll_settled(&mut rx, TimeUs(k * 40_000 + 4))
            .unwrap()
            .is_some()
    );
    assert!(rx.faults().recent().count() >= 7);
}

#[test]
fn dtrack_simulator_in_real_time() {
    let rx = DtrackTracker::bind("127.0.0.1:0", DtrackConfig::default()).unwrap();
    let target = rx.local_addr().unwrap().to_string();
    let sim = DtrackSim::new(
        &target,
        DtrackSimConfig::new(ids(), 60.0),
        Box::new(ScriptedTracker::default_tools(60.0)),
    )
    .unwrap();
    let handle = sim.spawn();
    let mut rx = rx;
    let frames = collect(&mut rx, 20);
    check_frames(&frames, &["Body0", "Body1", "Body2"]);
    let sim = handle.stop().unwrap();
    assert!(sim.sent() >= 20);
}
