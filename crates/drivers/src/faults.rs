//! Counting and logging of bad input, shared by the tracker drivers and the OpenIGTLink link.
//!
//! Every bad message a driver sees is an error value: it is counted by kind here and its text is
//! kept in a short log of the most recent faults, which the CLI prints. The log is bounded, so
//! a peer that sends garbage forever costs a fixed amount of memory.

use std::collections::VecDeque;

/// Kinds of fault a driver counts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum FaultKind {
    /// A message that ends early (or a stream that closed mid-message).
    Truncated,
    /// A message over its size limit.
    Oversize,
    /// A CRC that does not match.
    BadCrc,
    /// Bytes that do not parse.
    Garbage,
    /// A NaN or infinite number, or a rotation that is not one.
    NonFinite,
    /// The device answered `ERRORxx`.
    DeviceError,
    /// A frame number seen before (not a new sample).
    RepeatedFrame,
    /// The device went silent for more than three frame periods.
    Lost,
    /// A socket or serial-line error.
    Io,
    /// A datagram from another address than the device's: ignored.
    Foreign,
    /// A time stamp far off the device's clock mapping: the frame is timed by its arrival.
    ClockOutlier,
    /// A body beyond the bounded set of known bodies: ignored.
    TooManyBodies,
}

const KINDS: [FaultKind; 12] = [
    FaultKind::Truncated,
    FaultKind::Oversize,
    FaultKind::BadCrc,
    FaultKind::Garbage,
    FaultKind::NonFinite,
    FaultKind::DeviceError,
    FaultKind::RepeatedFrame,
    FaultKind::Lost,
    FaultKind::Io,
    FaultKind::Foreign,
    FaultKind::ClockOutlier,
    FaultKind::TooManyBodies,
];

/// Kinds a flood of datagrams repeats: counted every time, logged the first.
const LOGGED_ONCE: [FaultKind; 2] = [FaultKind::Foreign, FaultKind::TooManyBodies];

impl FaultKind {
    pub fn name(self) -> &'static str {
        match self {
            FaultKind::Truncated => "truncated",
            FaultKind::Oversize => "oversize",
            FaultKind::BadCrc => "bad_crc",
            FaultKind::Garbage => "garbage",
            FaultKind::NonFinite => "non_finite",
            FaultKind::DeviceError => "device_error",
            FaultKind::RepeatedFrame => "repeated_frame",
            FaultKind::Lost => "lost",
            FaultKind::Io => "io",
            FaultKind::Foreign => "foreign",
            FaultKind::ClockOutlier => "clock_outlier",
            FaultKind::TooManyBodies => "too_many_bodies",
        }
    }

    fn index(self) -> usize {
        KINDS.iter().position(|k| *k == self).unwrap_or(0)
    }
}

/// How many of the newest fault messages are kept.
pub const FAULT_LOG_LEN: usize = 32;

/// Fault counters and a bounded log of the newest fault messages.
#[derive(Debug, Clone, Default)]
pub struct FaultLog {
    counts: [u64; KINDS.len()],
    recent: VecDeque<String>,
}

impl FaultLog {
    pub fn new() -> Self {
        Self::default()
    }

    /// Counts one fault of `kind` and logs `message` (the oldest entry goes when full).
    pub fn record(&mut self, kind: FaultKind, message: impl Into<String>) {
        self.record_with(kind, || message.into());
    }

    /// As [`FaultLog::record`], the message made only when it is logged: a flood of a kind
    /// logged once costs no formatting after the first.
    pub fn record_with(&mut self, kind: FaultKind, message: impl FnOnce() -> String) {
        if let Some(c) = self.counts.get_mut(kind.index()) {
            *c = c.saturating_add(1);
        }
        if kind == FaultKind::RepeatedFrame {
            return; // counted, not worth a log line each
        }
        if LOGGED_ONCE.contains(&kind) && self.count(kind) > 1 {
            return; // what a flood repeats is logged the first time only
        }
        self.log(format!("{}: {}", kind.name(), message()));
    }

    /// Keeps `line`, the oldest going when the log is full.
    fn log(&mut self, line: String) {
        if self.recent.len() >= FAULT_LOG_LEN {
            self.recent.pop_front();
        }
        self.recent.push_back(line);
    }

    pub fn count(&self, kind: FaultKind) -> u64 {
        self.counts.get(kind.index()).copied().unwrap_or(0)
    }

    /// All faults except repeated frames (which are normal when polled faster than the rate).
    pub fn errors(&self) -> u64 {
        KINDS
            .iter()
            .filter(|k| **k != FaultKind::RepeatedFrame)
            .map(|k| self.count(*k))
            .sum()
    }

    /// `(name, count)` for every kind with a non-zero count.
    pub fn counts(&self) -> Vec<(&'static str, u64)> {
        KINDS
            .iter()
            .map(|k| (k.name(), self.count(*k)))
            .filter(|(_, n)| *n > 0)
            .collect()
    }

    /// The newest fault messages, oldest first.
    pub fn recent(&self) -> impl Iterator<Item = &str> {
        self.recent.iter().map(String::as_str)
    }

    /// Logs `message` without counting a fault (a notice, e.g. which sender was kept).
    pub fn note(&mut self, message: impl Into<String>) {
        self.log(message.into());
    }

    /// Removes and returns the logged messages (the counts stay).
    pub fn drain_recent(&mut self) -> Vec<String> {
        self.recent.drain(..).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_and_bounded_log() {
        let mut f = FaultLog::new();
        for i in 0..100 {
            f.record(FaultKind::Garbage, format!("junk {i}"));
        }
        f.record(FaultKind::RepeatedFrame, "x");
        assert_eq!(f.count(FaultKind::Garbage), 100);
        assert_eq!(f.errors(), 100);
        assert_eq!(f.recent().count(), FAULT_LOG_LEN);
        assert_eq!(f.recent().last(), Some("garbage: junk 99"));
        assert_eq!(f.counts(), vec![("garbage", 100), ("repeated_frame", 1)]);
    }
}
