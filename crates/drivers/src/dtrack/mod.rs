//! ART DTrack2/DTRACK3 receiver on UDP, implementing [`Tracker`] (the format: ART's DTrackSDK;
//! see `docs/devices/art-dtrack.md`). The tracker simulator is `otodrill_sim::dtrack::DtrackSim`.
//!
//! The receiver binds `LISTEN:PORT` non-blocking; each poll drains the socket, decodes every
//! datagram with `otodrill_protocols::dtrack` and returns the newest new frame. Rules:
//!
//! - A repeated `fr` frame number is not a new sample (counted as `repeated_frame`).
//! - Bodies absent from `6d` are not tracked: every id below `6dcal`, and every body seen
//!   before, is reported `Missing` when not listed (never NaN). A listed body with quality < 0
//!   is missing too. Names: `Body3` for body 3 (0-based, as on the wire) unless named.
//! - Times: `received_at` is the poll's time. `measured_at` maps the device clock (`ts2` sec +
//!   usec, or `ts`, seconds since midnight) onto ours through the smallest observed offset
//!   (the fastest datagram), minus the latency (`ts2`'s latency field, or the configured one).
//!   Without a timestamp it is `received_at` minus the configured latency.
//!   One stamp far off that mapping does not move it ([`clock`]).
//! - Silent for more than three frame periods: `Lost`. Bad datagrams (garbage, not ASCII,
//!   oversize, truncated lines, NaN/inf, a matrix that is not a rotation) are typed errors,
//!   counted and logged; the next good datagram is used. A bad datagram changes nothing.
//! - One sender: `sender` (`dtrack://...?peer=IP`, the system file's `sender_ip`), else the
//!   first sender of a good frame. Datagrams from any other address are counted (`foreign`)
//!   and ignored: they cannot shift the clock, repeat a frame number or add bodies.
//! - At most [`MAX_BODIES`] bodies are known; ids beyond them are counted and ignored, and at
//!   most [`MAX_DATAGRAMS_PER_POLL`] datagrams are read per poll, so a flood costs a bounded
//!   amount of work.

pub mod clock;

use std::collections::BTreeSet;
use std::io;
use std::net::{IpAddr, SocketAddr, UdpSocket};

use otodrill_devices::{
    DeviceError, MarkerId, Sample, TimeUs, TrackedMarker, Tracker, TrackerFrame,
};
use otodrill_geometry::Transform;
use otodrill_protocols::dtrack::{self, BodyState, DtrackError, Frame, MAX_DATAGRAM};

use crate::faults::{FaultKind, FaultLog};
use crate::udp::recv_datagram;
use clock::{ClockMap, Mapped};

/// Bodies a receiver knows at most (DTrack systems track a few dozen).
pub const MAX_BODIES: usize = 64;
/// Datagrams read per poll at most; the rest wait for the next poll.
pub const MAX_DATAGRAMS_PER_POLL: usize = 64;

/// Receiver settings.
#[derive(Debug, Clone, PartialEq)]
pub struct DtrackConfig {
    /// The tracker's frame rate [Hz] (25, the paper's ARTrack2; DTrack systems run 60-300):
    /// sets when the tracker is `Lost` (three periods without a frame).
    pub rate_hz: f64,
    /// Latency assumed when the frame has no `ts2` [us] (0).
    pub latency_us: i64,
    /// Names for body ids, overriding `Body<id>`.
    pub names: Vec<(u32, String)>,
    /// The tracker computer's address: datagrams from any other are ignored (any source port).
    /// `None`: the first sender of a good frame is kept (and becomes this).
    pub sender: Option<IpAddr>,
}

impl Default for DtrackConfig {
    fn default() -> Self {
        Self {
            rate_hz: 25.0,
            latency_us: 0,
            names: Vec::new(),
            sender: None,
        }
    }
}

/// The default name of DTrack body `id`: `Body3`.
pub fn body_name(id: u32) -> String {
    format!("Body{id}")
}

const DAY_US: i64 = 86_400_000_000;

fn fault_kind(e: &DtrackError) -> FaultKind {
    match e {
        DtrackError::Oversize(_) => FaultKind::Oversize,
        DtrackError::Truncated(_) => FaultKind::Truncated,
        DtrackError::NonFinite(_) => FaultKind::NonFinite,
        _ => FaultKind::Garbage,
    }
}

/// A DTrack receiver.
pub struct DtrackTracker {
    socket: UdpSocket,
    config: DtrackConfig,
    buf: Vec<u8>,
    last_fr: Option<u32>,
    last_new_at: Option<TimeUs>,
    first_poll: Option<TimeUs>,
    seen: BTreeSet<u32>,
    clock: ClockMap,
    lost: bool,
    synthetic: u64,
    frames: u64,
    datagrams: u64,
    faults: FaultLog,
}

impl DtrackTracker {
    /// Binds `listen` (`HOST:PORT`; port 0 picks one, see [`DtrackTracker::local_addr`]).
    pub fn bind(listen: &str, config: DtrackConfig) -> Result<Self, DeviceError> {
        let socket =
            UdpSocket::bind(listen).map_err(|e| DeviceError::Io(format!("{listen}: {e}")))?;
        socket
            .set_nonblocking(true)
            .map_err(|e| DeviceError::Io(e.to_string()))?;
        Ok(Self {
            socket,
            config,
            buf: vec![0; MAX_DATAGRAM + 1],
            last_fr: None,
            last_new_at: None,
            first_poll: None,
            seen: BTreeSet::new(),
            clock: ClockMap::default(),
            lost: false,
            synthetic: 0,
            frames: 0,
            datagrams: 0,
            faults: FaultLog::new(),
        })
    }

    pub fn local_addr(&self) -> io::Result<SocketAddr> {
        self.socket.local_addr()
    }

    /// Blocks up to `timeout` until a datagram is waiting, without consuming it.
    pub fn wait_readable(&self, timeout: std::time::Duration) -> Result<bool, DeviceError> {
        crate::udp::wait_readable(&self.socket, timeout)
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

    /// Datagrams received so far (good or bad).
    pub fn datagrams(&self) -> u64 {
        self.datagrams
    }

    /// The tracker's address frames are taken from: the configured one, or the first good
    /// sender's once known.
    pub fn sender(&self) -> Option<IpAddr> {
        self.config.sender
    }

    fn name(&self, id: u32) -> MarkerId {
        self.config
            .names
            .iter()
            .find(|(i, _)| *i == id)
            .map(|(_, n)| MarkerId(n.clone()))
            .unwrap_or_else(|| MarkerId(body_name(id)))
    }

    fn period_us(&self) -> i64 {
        if self.config.rate_hz > 0.0 {
            (1e6 / self.config.rate_hz) as i64
        } else {
            16_667
        }
    }

    /// The device's time of day in us, if the frame carries one.
    fn device_time_us(f: &Frame) -> Option<i64> {
        if let Some(t) = f.ts2 {
            let sec = (t.sec % 86_400) as i64;
            return Some(sec * 1_000_000 + i64::from(t.usec));
        }
        f.timestamp_s
            .filter(|t| t.is_finite() && *t >= 0.0)
            .map(|t| ((t * 1e6).round() as i64).rem_euclid(DAY_US))
    }

    /// When `f` was measured, and the clock mapping after it (committed with the frame).
    fn measured_at(&self, f: &Frame, now: TimeUs) -> (TimeUs, ClockMap, bool) {
        let latency = f
            .ts2
            .map_or(self.config.latency_us, |t| i64::from(t.latency_us));
        let by_arrival = TimeUs(now.0 - latency);
        let Some(d) = Self::device_time_us(f) else {
            return (by_arrival, self.clock, false);
        };
        match self.clock.next(now.0 - d) {
            // Never later than its arrival, whatever the stamp says.
            (map, Mapped::Offset(o)) => (TimeUs((d + o - latency).min(now.0)), map, false),
            (map, Mapped::Outlier) => (by_arrival, map, true),
        }
    }

    /// The bodies of `f` to report: those known before, those below `6dcal` and those listed,
    /// at most [`MAX_BODIES`]; the number of listed ones left out.
    fn body_ids(&self, f: &Frame) -> (BTreeSet<u32>, usize) {
        let mut ids = self.seen.clone();
        if let Some(n) = f.calibrated_bodies {
            let room = MAX_BODIES.saturating_sub(ids.len());
            let below = (0..n)
                .filter(|id| !ids.contains(id))
                .take(room)
                .collect::<Vec<_>>();
            ids.extend(below);
        }
        let mut left_out = 0;
        for b in &f.bodies {
            if ids.len() < MAX_BODIES || ids.contains(&b.id) {
                ids.insert(b.id);
            } else {
                left_out += 1;
            }
        }
        (ids, left_out)
    }

    /// The frame `f` as reported; the receiver's state changes only if it is good.
    fn build_frame(&mut self, f: &Frame, now: TimeUs) -> Result<TrackerFrame, (FaultKind, String)> {
        let (ids, left_out) = self.body_ids(f);
        let (measured_at, clock, outlier) = self.measured_at(f, now);
        let mut markers = Vec::with_capacity(ids.len());
        for id in ids.iter().copied() {
            let listed = f.bodies.iter().find(|b| b.id == id);
            let (pose, quality) = match (f.body(id), listed) {
                (Some(BodyState::Tracked(b)), _) | (None, Some(b)) if b.quality >= 0.0 => {
                    let iso = b
                        .to_isometry()
                        .map_err(|e| (FaultKind::NonFinite, format!("body {id}: rotation: {e}")))?;
                    (
                        Sample::valid(Transform::from_isometry(iso), measured_at, now),
                        Some(b.quality),
                    )
                }
                _ => (Sample::missing(measured_at, now), None),
            };
            markers.push(TrackedMarker {
                id: self.name(id),
                pose,
                quality,
            });
        }
        if left_out > 0 {
            self.faults.record_with(FaultKind::TooManyBodies, || {
                format!("{left_out} bodies beyond the {MAX_BODIES} known ignored")
            });
        }
        if outlier {
            self.faults.record(
                FaultKind::ClockOutlier,
                "a stamp far off the tracker's clock: frame timed by its arrival",
            );
        }
        self.seen = ids;
        self.clock = clock;
        let frame_number = match f.frame_counter {
            Some(n) => u64::from(n),
            None => {
                self.synthetic += 1;
                self.synthetic
            }
        };
        Ok(TrackerFrame {
            frame_number,
            measured_at,
            received_at: now,
            markers,
        })
    }

    /// Whether a datagram from `from` may be read: the known sender's, or any while none is.
    fn is_from_sender(&mut self, from: SocketAddr) -> bool {
        let Some(sender) = self.config.sender.filter(|ip| *ip != from.ip()) else {
            return true;
        };
        self.faults.record_with(FaultKind::Foreign, || {
            format!("datagrams from {from} ignored: frames come from the tracker at {sender}")
        });
        false
    }

    /// Keeps `from` as the sender after its first good frame, when none was named.
    fn keep_sender(&mut self, from: SocketAddr) {
        if self.config.sender.is_none() {
            self.config.sender = Some(from.ip());
            self.faults.note(format!(
                "frames are taken from {} only (the first sender; name it with ?peer=IP)",
                from.ip()
            ));
        }
    }
}

impl Tracker for DtrackTracker {
    fn poll(&mut self, now: TimeUs) -> Result<Option<TrackerFrame>, DeviceError> {
        self.first_poll.get_or_insert(now);
        let mut newest = None;
        let mut last_error = None;
        for _ in 0..MAX_DATAGRAMS_PER_POLL {
            let (n, from) = match recv_datagram(&self.socket, &mut self.buf) {
                Ok(Some(r)) => r,
                Ok(None) => break,
                Err(e) => {
                    self.faults.record(FaultKind::Io, e.to_string());
                    last_error = Some(DeviceError::Io(e.to_string()));
                    break;
                }
            };
            self.datagrams += 1;
            if !self.is_from_sender(from) {
                continue;
            }
            if n > MAX_DATAGRAM {
                let e = DtrackError::Oversize(n);
                self.faults.record(FaultKind::Oversize, e.to_string());
                last_error = Some(DeviceError::Protocol(e.to_string()));
                continue;
            }
            let decoded = dtrack::decode(self.buf.get(..n).unwrap_or(&[]));
            let frame = match decoded {
                Ok(f) => f,
                Err(e) => {
                    self.faults.record(fault_kind(&e), e.to_string());
                    last_error = Some(DeviceError::Protocol(e.to_string()));
                    continue;
                }
            };
            if let (Some(fr), Some(last)) = (frame.frame_counter, self.last_fr) {
                if fr == last {
                    self.faults.record(FaultKind::RepeatedFrame, "");
                    continue;
                }
            }
            match self.build_frame(&frame, now) {
                Ok(t) => {
                    self.keep_sender(from);
                    self.last_fr = frame.frame_counter;
                    newest = Some(t);
                }
                Err((kind, msg)) => {
                    self.faults.record(kind, msg.clone());
                    last_error = Some(DeviceError::Protocol(msg));
                }
            }
        }
        if let Some(f) = newest {
            self.frames += 1;
            self.last_new_at = Some(now);
            self.lost = false;
            return Ok(Some(f));
        }
        if let Some(e) = last_error {
            return Err(e);
        }
        let since = self.last_new_at.or(self.first_poll).unwrap_or(now);
        let silent_us = now.since(since);
        if silent_us > 3 * self.period_us() {
            if !self.lost {
                self.lost = true;
                self.faults
                    .record(FaultKind::Lost, format!("no frame for {silent_us} us"));
            }
            return Err(DeviceError::Lost { silent_us });
        }
        Ok(None)
    }

    fn rate_hz(&self) -> f64 {
        self.config.rate_hz
    }
}
