//! The NDI host: the Combined API start-up session (`otodrill_protocols::ndi::Session`) at
//! connect time, then non-blocking BX (or TX) polling that implements [`Tracker`].
//!
//! Connect (blocking, with timeouts, before the control loop starts): serial only: break and
//! wait briefly for `RESET`; `INIT` (a device left tracking by an earlier host answers ERROR0C:
//! `TSTOP` and `INIT` again); serial only: `COMM` and the baud switch *after* its `OKAY`;
//! for each ROM file `PHRQ` + `PVWR` 64 bytes at a time; `PHSR:02` -> `PINIT` until none are
//! left; `PHSR:03` -> `PENA` (dynamic); `TSTART`. Every command is checked against the host's
//! copy of the session state machine before it is sent.
//!
//! Poll (at the control rate, never waits, no clock read): reads what arrived, decodes at most
//! the one outstanding reply, and sends the next request when none is outstanding (no faster
//! than twice the frame rate). The frame number is the BX/TX frame number; a repeated one is
//! counted and is not a new sample. A device that gives no new frame for three frame periods
//! is `Lost`. Bad replies are typed errors, counted and logged in [`FaultLog`]; the input is
//! resynchronised and the next request goes out, so the next good reply is used.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use otodrill_devices::{
    DeviceError, MarkerId, Sample, Status, TimeUs, TrackedMarker, Tracker, TrackerFrame,
};
use otodrill_geometry::Transform;
use otodrill_protocols::ndi::{
    Baud, CommSettings, Command, Framing, HandleRecord, NdiError, PhsrFilter, Priority, Reply,
    ReplyOptions, Session, TrackingReply, Transition, crc16, decode_reply, encode_command,
    reply_len,
};

use super::link::{NdiLink, SerialLink, TcpLink, write_all_within};
use crate::faults::{FaultKind, FaultLog};
use crate::url::DeviceUrl;

/// BX (binary, the default of sksurgery) or TX (ASCII).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PollCommand {
    Bx,
    Tx,
}

/// A passive tool's definition (ROM) file and the name its pose goes by.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct RomTool {
    /// Where the definition comes from (read from here unless `image` holds it).
    pub path: PathBuf,
    /// The definition's bytes, when the caller has them already (a built-in system's).
    pub image: Option<Vec<u8>>,
    /// `None`: `Tool<hh>` after the handle PHRQ gives it.
    pub name: Option<String>,
}

/// Host settings. Defaults in [`NdiConfig::default`].
#[derive(Debug, Clone, PartialEq)]
pub struct NdiConfig {
    /// The device's frame rate [Hz] (Polaris 60): request pacing and the Lost threshold.
    pub rate_hz: f64,
    /// Serial: the baud rate to switch to after COMM [bit/s] (115200; 9600 sends no COMM).
    pub baud: u32,
    /// Passive tools' ROM files, uploaded in order.
    pub roms: Vec<RomTool>,
    /// Names for port handles, overriding `Tool<hh>`.
    pub names: Vec<(u8, String)>,
    /// BX/TX reply options (0x0801: transforms, and out-of-volume ones flagged).
    pub options: ReplyOptions,
    pub poll: PollCommand,
    /// PENA priority (dynamic).
    pub priority: Priority,
    /// Longest wait for one reply during setup (5 s).
    pub reply_timeout: Duration,
    /// How long to wait for `RESET` after the serial break (0.5 s; a pty never answers).
    pub reset_timeout: Duration,
    /// How old a frame is when its reply is requested [us] (0: unknown; set from the system
    /// file's `latency_ms`).
    pub latency_us: i64,
}

impl Default for NdiConfig {
    fn default() -> Self {
        Self {
            rate_hz: 60.0,
            baud: 115_200,
            roms: Vec::new(),
            names: Vec::new(),
            options: ReplyOptions::DEFAULT,
            poll: PollCommand::Bx,
            priority: Priority::Dynamic,
            reply_timeout: Duration::from_secs(5),
            reset_timeout: Duration::from_millis(500),
            latency_us: 0,
        }
    }
}

fn baud_of(bps: u32) -> Option<Baud> {
    [
        Baud::B9600,
        Baud::B14400,
        Baud::B19200,
        Baud::B38400,
        Baud::B57600,
        Baud::B115200,
        Baud::B921600,
        Baud::B1228739,
        Baud::B230400,
    ]
    .into_iter()
    .find(|b| b.bits_per_second() == bps)
}

pub(crate) fn fault_kind(e: &NdiError) -> FaultKind {
    match e {
        NdiError::Truncated => FaultKind::Truncated,
        NdiError::Oversize(_) => FaultKind::Oversize,
        NdiError::BadCrc { .. } => FaultKind::BadCrc,
        NdiError::NonFinite(_) => FaultKind::NonFinite,
        _ => FaultKind::Garbage,
    }
}

/// The default name of port handle `h`: `Tool0A` (PLUS naming).
pub fn tool_name(handle: u8) -> String {
    format!("Tool{handle:02X}")
}

/// A connected, tracking NDI device.
pub struct NdiTracker {
    link: Box<dyn NdiLink>,
    serial: bool,
    session: Session,
    config: NdiConfig,
    names: Vec<(u8, MarkerId)>,
    request: Vec<u8>,
    request_cmd: Command,
    inbuf: Vec<u8>,
    /// One reply, copied out of `inbuf` (reused: no allocation per poll once warm).
    scratch: Vec<u8>,
    outstanding: Option<TimeUs>,
    last_request: Option<TimeUs>,
    last_frame: Option<u32>,
    stall_since: Option<TimeUs>,
    /// The last new frame (or the first poll): silence is counted from here once the link broke.
    progress_at: Option<TimeUs>,
    lost: bool,
    broken: bool,
    synthetic_frame: u64,
    frames: u64,
    faults: FaultLog,
}

impl NdiTracker {
    /// Connects to `ndi-tcp://HOST:PORT` or `ndi-serial://PATH?baud=N` and starts tracking.
    pub fn connect(url: &DeviceUrl, mut config: NdiConfig) -> Result<Self, DeviceError> {
        match url {
            DeviceUrl::NdiTcp { host } => {
                let link = TcpLink::connect(host, config.reply_timeout)
                    .map_err(|e| DeviceError::Io(format!("{host}: {e}")))?;
                Self::open(Box::new(link), false, config)
            }
            DeviceUrl::NdiSerial { device, baud } => {
                config.baud = *baud;
                let link = SerialLink::open(device, 9600)
                    .map_err(|e| DeviceError::Io(format!("{device}: {e}")))?;
                Self::open(Box::new(link), true, config)
            }
            other => Err(DeviceError::Io(format!("{other} is not an NDI tracker"))),
        }
    }

    /// Runs the session over `link` (`serial`: break, COMM and baud switch) and starts tracking.
    pub fn open(
        link: Box<dyn NdiLink>,
        serial: bool,
        config: NdiConfig,
    ) -> Result<Self, DeviceError> {
        let request_cmd = match config.poll {
            PollCommand::Bx => Command::Bx(config.options),
            PollCommand::Tx => Command::Tx(config.options),
        };
        let mut request = Vec::new();
        encode_command(&request_cmd, Framing::Crc, &mut request)
            .map_err(|e| DeviceError::Protocol(e.to_string()))?;
        let mut t = Self {
            link,
            serial,
            session: Session::new(),
            names: config
                .names
                .iter()
                .map(|(h, n)| (*h, MarkerId(n.clone())))
                .collect(),
            config,
            request,
            request_cmd,
            inbuf: Vec::with_capacity(4096),
            scratch: Vec::with_capacity(4096),
            outstanding: None,
            last_request: None,
            last_frame: None,
            stall_since: None,
            progress_at: None,
            lost: false,
            broken: false,
            synthetic_frame: 0,
            frames: 0,
            faults: FaultLog::new(),
        };
        t.setup()?;
        Ok(t)
    }

    /// When the poll command still unanswered was sent, if one is.
    pub fn awaiting_reply_since(&self) -> Option<TimeUs> {
        self.outstanding
    }

    pub fn faults(&self) -> &FaultLog {
        &self.faults
    }

    pub fn faults_mut(&mut self) -> &mut FaultLog {
        &mut self.faults
    }

    /// New frames delivered so far.
    pub fn frames(&self) -> u64 {
        self.frames
    }

    /// The host's copy of the session (mode, handles, serial settings in force).
    pub fn session(&self) -> &Session {
        &self.session
    }

    /// The marker names by port handle, as the tracker reports them.
    pub fn names(&self) -> Vec<(u8, MarkerId)> {
        let mut v: Vec<_> = self
            .session
            .handles()
            .iter()
            .map(|h| (h.handle, self.name(h.handle)))
            .collect();
        v.sort();
        v
    }

    fn name(&self, handle: u8) -> MarkerId {
        self.names
            .iter()
            .find(|(h, _)| *h == handle)
            .map(|(_, n)| n.clone())
            .unwrap_or_else(|| MarkerId(tool_name(handle)))
    }

    fn period_us(&self) -> i64 {
        if self.config.rate_hz > 0.0 {
            (1e6 / self.config.rate_hz) as i64
        } else {
            16_667
        }
    }

    // ---- setup (blocking with timeouts; before the control loop) ----

    fn read_reply(&mut self, timeout: Duration) -> Result<Vec<u8>, DeviceError> {
        let start = Instant::now();
        loop {
            match reply_len(&self.inbuf) {
                Ok(Some(n)) if n <= self.inbuf.len() => {
                    return Ok(self.inbuf.drain(..n).collect());
                }
                Ok(_) => {}
                Err(e) => {
                    self.inbuf.clear();
                    self.faults.record(fault_kind(&e), e.to_string());
                    return Err(DeviceError::Protocol(e.to_string()));
                }
            }
            if start.elapsed() > timeout {
                return Err(DeviceError::Io(format!(
                    "no reply within {:.1} s",
                    timeout.as_secs_f64()
                )));
            }
            match self.link.read_available(&mut self.inbuf) {
                Ok(0) => std::thread::sleep(Duration::from_millis(1)),
                Ok(_) => {}
                Err(e) => return Err(DeviceError::Io(e.to_string())),
            }
        }
    }

    /// Sends `cmd` (checked against the session unless `unchecked`), returns the reply; an
    /// `ERRORxx` is `Refused`. A COMM's OKAY switches the line's baud rate.
    fn transact_inner(&mut self, cmd: &Command, checked: bool) -> Result<Reply, DeviceError> {
        if checked {
            self.session.check(cmd).map_err(|code| {
                DeviceError::Refused(format!(
                    "{} not allowed now ({})",
                    cmd.kind().name(),
                    code.meaning()
                ))
            })?;
        }
        let mut line = Vec::new();
        encode_command(cmd, Framing::Crc, &mut line)
            .map_err(|e| DeviceError::Protocol(e.to_string()))?;
        write_all_within(self.link.as_mut(), &line, self.config.reply_timeout)
            .map_err(|e| DeviceError::Io(e.to_string()))?;
        let bytes = self.read_reply(self.config.reply_timeout)?;
        let reply = decode_reply(cmd, &bytes).map_err(|e| {
            self.faults.record(fault_kind(&e), e.to_string());
            DeviceError::Protocol(format!("reply to {}: {e}", cmd.kind().name()))
        })?;
        if let Reply::Error(code) = reply {
            self.faults.record(
                FaultKind::DeviceError,
                format!("{} -> ERROR{:02X}", cmd.kind().name(), code.0),
            );
            return Err(DeviceError::Refused(format!(
                "{}: ERROR{:02X} {}",
                cmd.kind().name(),
                code.0,
                code.meaning()
            )));
        }
        if let Transition::SwitchComm(s) = self.session.apply(cmd, &reply) {
            // The OKAY came at the old rate; now both ends change.
            self.link
                .set_baud(s.baud.bits_per_second())
                .map_err(|e| DeviceError::Io(format!("baud switch: {e}")))?;
        }
        Ok(reply)
    }

    fn transact(&mut self, cmd: &Command) -> Result<Reply, DeviceError> {
        self.transact_inner(cmd, true)
    }

    fn setup(&mut self) -> Result<(), DeviceError> {
        if self.serial {
            self.link
                .send_break()
                .map_err(|e| DeviceError::Io(format!("serial break: {e}")))?;
            // A real device answers RESET; a pty (or a device that ignores breaks) stays quiet.
            if let Ok(bytes) = self.read_reply(self.config.reset_timeout) {
                if decode_reply(&Command::Init, &bytes) == Ok(Reply::Reset) {
                    self.session.reset();
                }
            }
            self.inbuf.clear();
        }
        match self.transact(&Command::Init) {
            Ok(_) => {}
            Err(DeviceError::Refused(_)) => {
                // Left tracking by an earlier host (ERROR0C): stop it and initialise again.
                let _ = self.transact_inner(&Command::Tstop, false);
                self.transact(&Command::Init)?;
            }
            Err(e) => return Err(e),
        }
        if self.serial && self.config.baud != 9600 {
            let baud = baud_of(self.config.baud).ok_or_else(|| {
                DeviceError::Refused(format!("{} baud is not an NDI rate", self.config.baud))
            })?;
            self.transact(&Command::Comm(CommSettings {
                baud,
                ..CommSettings::DEFAULT
            }))?;
        }
        for rom in self.config.roms.clone() {
            self.upload_rom(&rom)?;
        }
        for _ in 0..16 {
            let Reply::Phsr(list) = self.transact(&Command::Phsr(PhsrFilter::ToInitialize))? else {
                return Err(DeviceError::Protocol("PHSR reply expected".into()));
            };
            if list.is_empty() {
                break;
            }
            for h in list {
                self.session.plug(h.handle);
                self.transact(&Command::Pinit(h.handle))?;
            }
        }
        let Reply::Phsr(list) = self.transact(&Command::Phsr(PhsrFilter::ToEnable))? else {
            return Err(DeviceError::Protocol("PHSR reply expected".into()));
        };
        for h in list {
            self.session.plug(h.handle);
            self.transact(&Command::Pena {
                handle: h.handle,
                priority: self.config.priority,
            })?;
        }
        self.transact(&Command::Tstart)?;
        self.inbuf.clear();
        Ok(())
    }

    fn upload_rom(&mut self, rom: &RomTool) -> Result<(), DeviceError> {
        let bytes = match &rom.image {
            Some(b) => b.clone(),
            None => std::fs::read(&rom.path)
                .map_err(|e| DeviceError::Io(format!("ROM file {}: {e}", rom.path.display())))?,
        };
        if bytes.is_empty() || bytes.len() > 0x10000 {
            return Err(DeviceError::Io(format!(
                "ROM file {}: {} bytes (expected 1..65536)",
                rom.path.display(),
                bytes.len()
            )));
        }
        let Reply::Handle(h) = self.transact(&Command::phrq_passive())? else {
            return Err(DeviceError::Protocol("PHRQ reply is not a handle".into()));
        };
        for (i, chunk) in bytes.chunks(64).enumerate() {
            let mut data = [0u8; 64];
            if let Some(dst) = data.get_mut(..chunk.len()) {
                dst.copy_from_slice(chunk);
            }
            self.transact(&Command::Pvwr {
                handle: h,
                address: (i * 64) as u16,
                data,
            })?;
        }
        if let Some(n) = &rom.name {
            self.names.push((h, MarkerId(n.clone())));
        }
        Ok(())
    }

    /// Stops tracking (`TSTOP`), waiting up to the reply timeout; the device returns to setup.
    pub fn stop(&mut self) -> Result<(), DeviceError> {
        if self.outstanding.take().is_some() {
            let _ = self.read_reply(self.config.reply_timeout);
        }
        self.inbuf.clear();
        self.transact(&Command::Tstop).map(|_| ())
    }

    // ---- polling ----

    fn resync(&mut self) {
        // Drop the bad reply: up to the next binary start sequence, or everything.
        let next = self
            .inbuf
            .windows(2)
            .skip(1)
            .position(|w| w == [0xC4, 0xA5])
            .map(|p| p + 1);
        match next {
            Some(p) => {
                self.inbuf.drain(..p);
            }
            None => self.inbuf.clear(),
        }
    }

    fn bad(&mut self, kind: FaultKind, message: String) -> DeviceError {
        self.faults.record(kind, message.clone());
        DeviceError::Protocol(message)
    }

    /// Moves one complete reply from the buffer into `scratch`; `false` if none is complete.
    fn take_reply(&mut self) -> Result<bool, DeviceError> {
        if let [0xC4, 0xA5, a, b, c, d, ..] = self.inbuf.as_slice() {
            let computed = crc16(&[0xC4, 0xA5, *a, *b]);
            let received = u16::from_le_bytes([*c, *d]);
            if computed != received {
                self.resync();
                return Err(self.bad(
                    FaultKind::BadCrc,
                    format!("BX header CRC {received:04X}, computed {computed:04X}"),
                ));
            }
        }
        match reply_len(&self.inbuf) {
            Ok(Some(n)) if n <= self.inbuf.len() => {
                self.scratch.clear();
                self.scratch.extend(self.inbuf.drain(..n));
                Ok(true)
            }
            Ok(_) => Ok(false),
            Err(e) => {
                self.inbuf.clear();
                Err(self.bad(fault_kind(&e), e.to_string()))
            }
        }
    }

    fn frame_from(&mut self, t: &TrackingReply, measured_at: TimeUs, now: TimeUs) -> TrackerFrame {
        let frame = t
            .tools
            .iter()
            .filter_map(|r| match r.record {
                HandleRecord::Valid { frame, .. } | HandleRecord::Missing { frame, .. } => {
                    Some(frame)
                }
                _ => None,
            })
            .max();
        let frame_number = match frame {
            Some(f) => u64::from(f),
            None => {
                self.synthetic_frame += 1;
                self.synthetic_frame
            }
        };
        let markers = t
            .tools
            .iter()
            .map(|r| {
                let id = self.name(r.handle);
                let (pose, quality) = match &r.record {
                    HandleRecord::Valid {
                        transform,
                        port_status,
                        ..
                    } if !port_status.out_of_volume() => (
                        Sample::valid(
                            Transform::from_isometry(transform.to_isometry()),
                            measured_at,
                            now,
                        ),
                        Some(transform.rms),
                    ),
                    HandleRecord::Valid { transform, .. } => (
                        Sample::unusable(Status::OutOfVolume, measured_at, now),
                        Some(transform.rms),
                    ),
                    HandleRecord::Missing { port_status, .. } if port_status.out_of_volume() => (
                        Sample::unusable(Status::OutOfVolume, measured_at, now),
                        None,
                    ),
                    _ => (Sample::missing(measured_at, now), None),
                };
                TrackedMarker { id, pose, quality }
            })
            .collect();
        TrackerFrame {
            frame_number,
            measured_at,
            received_at: now,
            markers,
        }
    }

    fn decode_one(&mut self, now: TimeUs) -> Result<Option<TrackerFrame>, DeviceError> {
        let sent_at = self.outstanding.take().unwrap_or(now);
        let reply = match decode_reply(&self.request_cmd, &self.scratch) {
            Ok(r) => r,
            Err(e) => {
                // The reply was framed (its length or CR was right): the next one follows.
                return Err(self.bad(fault_kind(&e), format!("tracking reply: {e}")));
            }
        };
        let t = match reply {
            Reply::Bx(t) | Reply::Tx(t) => t,
            Reply::Error(code) => {
                let msg = format!("ERROR{:02X} {}", code.0, code.meaning());
                self.faults.record(FaultKind::DeviceError, msg.clone());
                return Err(DeviceError::Refused(msg));
            }
            other => {
                return Err(self.bad(FaultKind::Garbage, format!("unexpected reply {other:?}")));
            }
        };
        // A quaternion far from unit length is not a rotation (and would normalise to NaN).
        for r in &t.tools {
            if let HandleRecord::Valid { transform, .. } = &r.record {
                let n = transform.q.iter().map(|v| v * v).sum::<f64>().sqrt();
                if !(0.9..=1.1).contains(&n) {
                    return Err(self.bad(
                        FaultKind::NonFinite,
                        format!("handle {:02X}: quaternion of norm {n:.3}", r.handle),
                    ));
                }
            }
        }
        let frame = self.frame_from(&t, TimeUs(sent_at.0 - self.config.latency_us), now);
        let frame_u32 = (frame.frame_number & 0xFFFF_FFFF) as u32;
        if self.last_frame == Some(frame_u32) {
            self.faults.record(FaultKind::RepeatedFrame, "");
            return Ok(None);
        }
        self.last_frame = Some(frame_u32);
        self.stall_since = None;
        self.progress_at = Some(now);
        self.lost = false;
        self.frames += 1;
        Ok(Some(frame))
    }

    fn send_request(&mut self, now: TimeUs) -> Result<(), DeviceError> {
        match self.link.write(&self.request) {
            Ok(n) if n == self.request.len() => {}
            Ok(0) => return Ok(()), // the line is full: try again next poll
            Ok(_) => {
                // A partial write would corrupt the command stream; finish it at once.
                return Err(DeviceError::Io("partial write of the poll command".into()));
            }
            Err(e) => {
                self.broken = true;
                self.faults.record(FaultKind::Io, e.to_string());
                return Err(DeviceError::Io(e.to_string()));
            }
        }
        self.outstanding = Some(now);
        self.last_request = Some(now);
        self.stall_since.get_or_insert(now);
        Ok(())
    }
}

impl Tracker for NdiTracker {
    fn poll(&mut self, now: TimeUs) -> Result<Option<TrackerFrame>, DeviceError> {
        let period = self.period_us();
        let lost_after = 3 * period;
        self.progress_at.get_or_insert(now);
        if !self.broken {
            if let Err(e) = self.link.read_available(&mut self.inbuf) {
                self.broken = true;
                self.faults.record(FaultKind::Io, e.to_string());
                return Err(DeviceError::Io(e.to_string()));
            }
        }
        let result = match self.take_reply() {
            Ok(true) => self.decode_one(now),
            Ok(false) => Ok(None),
            Err(e) => {
                self.outstanding = None; // the reply came, bad: ask again now
                Err(e)
            }
        };
        if let Some(sent) = self.outstanding {
            if now.since(sent) > lost_after {
                // The reply never (fully) came: drop what arrived and ask again.
                if !self.inbuf.is_empty() {
                    let n = self.inbuf.len();
                    self.inbuf.clear();
                    self.faults.record(
                        FaultKind::Truncated,
                        format!("reply cut off after {n} bytes"),
                    );
                }
                self.outstanding = None;
            }
        }
        let due = self.last_request.is_none_or(|t| now.since(t) >= period / 2);
        if !self.broken && self.outstanding.is_none() && due {
            self.send_request(now)?;
        }
        let since = if self.broken {
            self.stall_since.or(self.progress_at)
        } else {
            self.stall_since
        };
        if let Some(since) = since {
            let silent_us = now.since(since);
            if silent_us > lost_after && matches!(result, Ok(None)) {
                if !self.lost {
                    self.lost = true;
                    self.faults
                        .record(FaultKind::Lost, format!("no new frame for {silent_us} us"));
                }
                return Err(DeviceError::Lost { silent_us });
            }
        }
        if self.broken {
            return Err(DeviceError::NotConnected);
        }
        result
    }

    fn rate_hz(&self) -> f64 {
        self.config.rate_hz
    }
}

impl Drop for NdiTracker {
    fn drop(&mut self) {
        // Best effort, never waits: leave the device in setup mode for the next host.
        if !self.broken && self.session.mode() == otodrill_protocols::ndi::Mode::Tracking {
            let mut line = Vec::new();
            if encode_command(&Command::Tstop, Framing::Crc, &mut line).is_ok() {
                let _ = self.link.write(&line);
            }
        }
    }
}
