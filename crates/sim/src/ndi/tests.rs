//! The host against the device over an in-process serial line, in lockstep (virtual time):
//! the session, the baud switch after COMM's OKAY, polling, bad replies and a silent device.
//!
//! The line ([`Line`]) models what a pty cannot: both ends have a baud rate, and bytes sent at
//! one rate and read at another arrive garbled. A host that switched before reading the OKAY,
//! or never switched, therefore fails here.

use std::io;
use std::sync::atomic::{AtomicI64, Ordering};
use std::sync::{Arc, Mutex};

use otodrill_devices::{DeviceError, Status, TimeUs, Tracker};
use otodrill_protocols::ndi::{
    Command, Framing, HandleRecord, Mode, PortStatus, Reply, SystemStatus, ToolReport,
    ToolTransform, TrackingReply, encode_command, encode_reply,
};

use super::*;
use crate::script::ScriptedTracker;
use otodrill_drivers::ndi::*;

#[derive(Default)]
struct LineState {
    events: Vec<String>,
    /// Bytes from the device and the baud they were sent at.
    to_host: Vec<(u8, u32)>,
    /// When set, the device answers nothing (silent) or this instead of its reply.
    silent: bool,
    replace_reply: Option<Vec<u8>>,
}

/// An in-process serial line between the host driver and an [`NdiDevice`].
#[derive(Clone)]
struct Line {
    device: Arc<Mutex<NdiDevice>>,
    state: Arc<Mutex<LineState>>,
    host_baud: Arc<AtomicI64>,
    clock: Arc<AtomicI64>,
}

fn garble(b: u8) -> u8 {
    b.rotate_left(3) ^ 0x5A
}

impl Line {
    fn new(n_wired: usize) -> Self {
        let truth = ScriptedTracker::default_tools(60.0);
        let ids: Vec<_> = truth.tools.iter().map(|t| t.id.clone()).collect();
        let device = NdiDevice::new(NdiDeviceConfig::split(&ids, n_wired, 60.0), Box::new(truth));
        Self {
            device: Arc::new(Mutex::new(device)),
            state: Arc::new(Mutex::new(LineState::default())),
            host_baud: Arc::new(AtomicI64::new(9600)),
            clock: Arc::new(AtomicI64::new(0)),
        }
    }
    fn device_baud(&self) -> u32 {
        self.device
            .lock()
            .unwrap()
            .session()
            .comm()
            .baud
            .bits_per_second()
    }
    fn events(&self) -> Vec<String> {
        self.state.lock().unwrap().events.clone()
    }
}

impl NdiLink for Line {
    fn write(&mut self, bytes: &[u8]) -> io::Result<usize> {
        let host = self.host_baud.load(Ordering::SeqCst) as u32;
        let dev_baud = self.device_baud();
        let text = String::from_utf8_lossy(bytes).trim_end().to_string();
        let mut st = self.state.lock().unwrap();
        st.events.push(format!("write@{host} {text}"));
        let seen: Vec<u8> = if host == dev_baud {
            bytes.to_vec()
        } else {
            bytes
                .iter()
                .map(|b| if *b == b'\r' { b'\r' } else { garble(*b) })
                .collect()
        };
        let mut out = Vec::new();
        self.device.lock().unwrap().receive(
            TimeUs(self.clock.load(Ordering::SeqCst)),
            &seen,
            &mut out,
        );
        if st.silent {
            return Ok(bytes.len());
        }
        if let Some(r) = st.replace_reply.take() {
            out = r;
        }
        st.to_host.extend(out.into_iter().map(|b| (b, dev_baud)));
        Ok(bytes.len())
    }
    fn read_available(&mut self, buf: &mut Vec<u8>) -> io::Result<usize> {
        let host = self.host_baud.load(Ordering::SeqCst) as u32;
        let mut st = self.state.lock().unwrap();
        let n = st.to_host.len();
        for (b, baud) in st.to_host.drain(..) {
            buf.push(if baud == host { b } else { garble(b) });
        }
        Ok(n)
    }
    fn set_baud(&mut self, baud: u32) -> io::Result<()> {
        self.state
            .lock()
            .unwrap()
            .events
            .push(format!("baud {baud}"));
        self.host_baud.store(i64::from(baud), Ordering::SeqCst);
        Ok(())
    }
    fn send_break(&mut self) -> io::Result<()> {
        self.state.lock().unwrap().events.push("break".into());
        self.host_baud.store(9600, Ordering::SeqCst);
        let mut out = Vec::new();
        self.device.lock().unwrap().serial_break(&mut out);
        let mut st = self.state.lock().unwrap();
        st.to_host.extend(out.into_iter().map(|b| (b, 9600)));
        Ok(())
    }
    fn baud(&self) -> Option<u32> {
        Some(self.host_baud.load(Ordering::SeqCst) as u32)
    }
}

fn config() -> NdiConfig {
    NdiConfig {
        reply_timeout: std::time::Duration::from_millis(200),
        reset_timeout: std::time::Duration::from_millis(20),
        ..NdiConfig::default()
    }
}

#[test]
fn serial_session_switches_baud_after_the_okay_of_comm() {
    let line = Line::new(2);
    let t = NdiTracker::open(Box::new(line.clone()), true, config()).unwrap();
    let ev = line.events();
    let comm = ev
        .iter()
        .position(|e| e.starts_with("write@9600 COMM:50000"))
        .unwrap();
    let switch = ev.iter().position(|e| e == "baud 115200").unwrap();
    assert_eq!(ev[0], "break");
    assert_eq!(switch, comm + 1, "switch right after COMM's OKAY: {ev:?}");
    assert!(ev[switch + 1].starts_with("write@115200 PHSR:02"), "{ev:?}");
    assert!(ev.last().unwrap().starts_with("write@115200 TSTART:"));
    assert_eq!(line.device_baud(), 115_200);
    assert_eq!(line.device.lock().unwrap().mode(), Mode::Tracking);
    assert_eq!(t.session().mode(), Mode::Tracking);
    assert_eq!(t.session().comm().baud.bits_per_second(), 115_200);
}

#[test]
fn the_line_model_garbles_a_host_that_switches_too_early() {
    let mut line = Line::new(2);
    let mut cmd = Vec::new();
    encode_command(&Command::Init, Framing::Crc, &mut cmd).unwrap();
    line.write(&cmd).unwrap();
    let mut b = Vec::new();
    line.read_available(&mut b).unwrap();
    assert_eq!(b, b"OKAYA896\r");
    cmd.clear();
    let comm = Command::Comm(otodrill_protocols::ndi::CommSettings::FAST);
    encode_command(&comm, Framing::Crc, &mut cmd).unwrap();
    line.write(&cmd).unwrap();
    line.set_baud(115_200).unwrap(); // before reading the OKAY: wrong
    b.clear();
    line.read_available(&mut b).unwrap();
    assert_ne!(b, b"OKAY0000\r".to_vec());
    assert!(otodrill_protocols::ndi::decode_reply(&comm, &b).is_err());
}

#[test]
fn a_host_that_never_switches_gets_no_answer_it_can_read() {
    let line = Line::new(2);
    // A line that cannot switch: the host's set_baud is a no-op.
    struct Stuck(Line);
    impl NdiLink for Stuck {
        fn write(&mut self, b: &[u8]) -> io::Result<usize> {
            self.0.write(b)
        }
        fn read_available(&mut self, b: &mut Vec<u8>) -> io::Result<usize> {
            self.0.read_available(b)
        }
        fn set_baud(&mut self, _: u32) -> io::Result<()> {
            Ok(())
        }
        fn send_break(&mut self) -> io::Result<()> {
            self.0.send_break()
        }
        fn baud(&self) -> Option<u32> {
            self.0.baud()
        }
    }
    let r = NdiTracker::open(Box::new(Stuck(line)), true, config());
    assert!(r.is_err());
}

fn tracking(n_wired: usize) -> (Line, NdiTracker) {
    let line = Line::new(n_wired);
    let t = NdiTracker::open(Box::new(line.clone()), false, config()).unwrap();
    (line, t)
}

/// Polls at `now_us`, with the device's clock at the same time.
fn poll(
    line: &Line,
    t: &mut NdiTracker,
    now_us: i64,
) -> Result<Option<otodrill_devices::TrackerFrame>, DeviceError> {
    line.clock.store(now_us, Ordering::SeqCst);
    t.poll(TimeUs(now_us))
}

#[test]
fn lockstep_polling_gives_frames_with_names_statuses_and_device_frame_numbers() {
    let (line, mut t) = tracking(3);
    let mut frames = Vec::new();
    for k in 0..400 {
        // 100 Hz control cycle against a 60 Hz device.
        if let Some(f) = poll(&line, &mut t, 1_000_000 + k * 10_000).unwrap() {
            frames.push(f);
        }
    }
    assert!(frames.len() > 150, "{}", frames.len());
    for w in frames.windows(2) {
        assert!(w[1].frame_number > w[0].frame_number, "no repeats");
    }
    let f = &frames[0];
    let names: Vec<_> = f.markers.iter().map(|m| m.id.0.as_str()).collect();
    assert_eq!(names, ["Tool0A", "Tool0B", "Tool0C"]);
    assert_eq!(f.frame_number, 60); // the device's clock at 1 s
    assert!(f.markers.iter().all(|m| m.pose.status() == Status::Valid));
    let p = f.markers[0].pose.value().unwrap().translation_mm();
    assert!((p.x + 200.0).abs() < 0.01 && (p.z + 1000.0).abs() < 0.01);
    // Tool 2 is occluded 4.0..4.5 s of every 5 s: missing, never NaN.
    let occluded = frames
        .iter()
        .find(|f| f.measured_at.0 >= 4_100_000)
        .unwrap();
    assert_eq!(occluded.markers[2].pose.status(), Status::Missing);
    assert!(occluded.markers[2].pose.value().is_none());
    assert!(t.faults().count(FaultKind::RepeatedFrame) > 0);
    assert_eq!(t.faults().errors(), 0);
}

#[test]
fn rom_files_are_written_and_their_tools_named() {
    let dir = std::env::temp_dir().join(format!("otodrill-rom-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let rom = dir.join("8700339.rom");
    let image: Vec<u8> = (0..150u32).map(|i| (i * 7) as u8).collect();
    std::fs::write(&rom, &image).unwrap();
    let line = Line::new(2);
    let cfg = NdiConfig {
        roms: vec![RomTool {
            path: rom.clone(),
            name: Some("Stylus".into()),
            image: None,
        }],
        ..config()
    };
    let mut t = NdiTracker::open(Box::new(line.clone()), false, cfg).unwrap();
    let written = line.device.lock().unwrap().rom(0x01).unwrap().to_vec();
    assert_eq!(&written[..150], image.as_slice());
    assert_eq!(written.len(), 192); // three PVWR of 64 bytes
    let f = (0..20)
        .find_map(|k| poll(&line, &mut t, 500_000 + k * 20_000).unwrap())
        .unwrap();
    let names: Vec<_> = f.markers.iter().map(|m| m.id.0.as_str()).collect();
    assert_eq!(names, ["Stylus", "Tool0A", "Tool0B"]);
    // A missing ROM file is an error at connect, not a panic.
    let bad = NdiConfig {
        roms: vec![RomTool {
            path: dir.join("nope.rom"),
            name: None,
            image: None,
        }],
        ..config()
    };
    assert!(matches!(
        NdiTracker::open(Box::new(Line::new(2)), false, bad),
        Err(DeviceError::Io(_))
    ));
    let _ = std::fs::remove_dir_all(&dir);
}

fn bx(tools: Vec<ToolReport>) -> Vec<u8> {
    let mut out = Vec::new();
    encode_reply(
        &Reply::Bx(TrackingReply {
            tools,
            system_status: SystemStatus(0),
        }),
        &mut out,
    )
    .unwrap();
    out
}

fn valid(handle: u8, q: [f64; 4], port: u32, frame: u32) -> ToolReport {
    ToolReport {
        handle,
        record: HandleRecord::Valid {
            transform: ToolTransform {
                q,
                t_mm: [1.0, 2.0, 3.0],
                rms: 0.1,
            },
            port_status: PortStatus(port),
            frame,
        },
    }
}

#[test]
fn bad_replies_are_typed_counted_and_the_next_good_one_is_used() {
    let (line, mut t) = tracking(1);
    let mut now = 1_000_000;
    let mut step = |line: &Line, t: &mut NdiTracker, reply: Option<Vec<u8>>| {
        line.state.lock().unwrap().replace_reply = reply;
        now += 20_000;
        // The request goes out in this poll; its (replaced) reply is read in the next one.
        let _ = poll(line, t, now);
        now += 20_000;
        poll(line, t, now)
    };
    assert!(step(&line, &mut t, None).unwrap().is_some());
    let good = bx(vec![valid(0x0A, [1.0, 0.0, 0.0, 0.0], 0x31, 5000)]);
    let mut bad_crc = good.clone();
    let last = bad_crc.len() - 1;
    bad_crc[last] ^= 0xFF;
    let mut bad_header = good.clone();
    bad_header[4] ^= 0xFF;
    let truncated = good[..good.len() - 5].to_vec();
    let nan = {
        let mut b = good.clone();
        // q0 is at body offset 3 (after count, handle, status): header 6 bytes.
        b[6 + 3..6 + 7].copy_from_slice(&f32::NAN.to_le_bytes());
        // Re-seal the body CRC so only the NaN is wrong.
        let body_end = b.len() - 2;
        let crc = otodrill_protocols::ndi::crc16(&b[6..body_end]);
        b[body_end..].copy_from_slice(&crc.to_le_bytes());
        b
    };
    let zero_q = bx(vec![valid(0x0A, [0.0, 0.0, 0.0, 0.0], 0x31, 5001)]);
    let garbage = b"\x00\x01garbage without end".to_vec();
    let device_error = {
        let mut b = Vec::new();
        encode_reply(
            &Reply::Error(otodrill_protocols::ndi::ErrorCode(0x0C)),
            &mut b,
        )
        .unwrap();
        b
    };
    for (bad, kind) in [
        (bad_crc, FaultKind::BadCrc),
        (bad_header, FaultKind::BadCrc),
        (nan, FaultKind::NonFinite),
        (zero_q, FaultKind::NonFinite),
        (device_error, FaultKind::DeviceError),
    ] {
        let before = t.faults().count(kind);
        let r = step(&line, &mut t, Some(bad));
        assert!(r.is_err(), "{kind:?}: {r:?}");
        assert_eq!(t.faults().count(kind), before + 1, "{kind:?}");
        // Ready for the next good message.
        let mut ok = None;
        for _ in 0..4 {
            if let Ok(Some(f)) = step(&line, &mut t, None) {
                ok = Some(f);
                break;
            }
        }
        assert!(ok.is_some(), "recovered after {kind:?}");
    }
    // Truncated and garbage replies: the host waits, times out the request, counts, asks again.
    for bad in [truncated, garbage] {
        let before = t.faults().errors();
        let _ = step(&line, &mut t, Some(bad));
        let mut ok = None;
        for _ in 0..10 {
            if let Ok(Some(f)) = step(&line, &mut t, None) {
                ok = Some(f);
                break;
            }
        }
        assert!(ok.is_some());
        assert!(t.faults().errors() > before);
    }
    // Out of volume (port status 0x40 with 0x0800) is a status, not a pose.
    let oov = bx(vec![valid(0x0A, [1.0, 0.0, 0.0, 0.0], 0x71, 900_000)]);
    let f = step(&line, &mut t, Some(oov)).unwrap().unwrap();
    assert_eq!(f.markers[0].pose.status(), Status::OutOfVolume);
    assert!(f.markers[0].pose.value().is_none());
    assert!(t.faults().recent().count() > 0);
}

#[test]
fn a_silent_device_is_lost_after_three_frame_periods_and_found_again() {
    let (line, mut t) = tracking(2);
    let mut now = 1_000_000;
    for _ in 0..5 {
        now += 10_000;
        poll(&line, &mut t, now).unwrap();
    }
    line.state.lock().unwrap().silent = true;
    let mut lost = None;
    for _ in 0..20 {
        now += 10_000;
        if let Err(DeviceError::Lost { silent_us }) = poll(&line, &mut t, now) {
            lost = Some(silent_us);
            break;
        }
    }
    let silent = lost.expect("lost");
    assert!(silent > 3 * 16_666 && silent <= 70_000, "{silent}");
    assert_eq!(t.faults().count(FaultKind::Lost), 1);
    line.state.lock().unwrap().silent = false;
    let mut back = false;
    for _ in 0..10 {
        now += 10_000;
        if let Ok(Some(_)) = poll(&line, &mut t, now) {
            back = true;
            break;
        }
    }
    assert!(back, "tracking again after the device speaks");
}

#[test]
fn tx_polling_decodes_the_same_frames() {
    let line = Line::new(2);
    let cfg = NdiConfig {
        poll: PollCommand::Tx,
        ..config()
    };
    let mut t = NdiTracker::open(Box::new(line.clone()), false, cfg).unwrap();
    let f = (0..10)
        .find_map(|k| poll(&line, &mut t, 2_000_000 + k * 20_000).unwrap())
        .unwrap();
    assert_eq!(f.markers.len(), 2);
    let p = f.markers[0].pose.value().unwrap().translation_mm();
    assert!((p.x + 200.0).abs() < 0.01, "TX has 0.01 mm resolution");
}

#[test]
fn a_device_left_tracking_is_stopped_and_initialised_again() {
    let line = Line::new(2);
    let t = NdiTracker::open(Box::new(line.clone()), false, config()).unwrap();
    std::mem::forget(t); // no TSTOP: the device stays tracking
    assert_eq!(line.device.lock().unwrap().mode(), Mode::Tracking);
    let mut t2 = NdiTracker::open(Box::new(line.clone()), false, config()).unwrap();
    assert_eq!(t2.session().mode(), Mode::Tracking);
    t2.stop().unwrap();
    assert_eq!(line.device.lock().unwrap().mode(), Mode::Setup);
}
