//! How long the workstation took to answer the simulated controller, measured where the real
//! controller would judge it: from the controller's message leaving to the workstation's reply
//! arriving on the controller's socket. A histogram at 1 µs resolution up to 20 ms (about
//! 80 KB, whatever the run's length); a reply later than that counts as over the range.

use std::net::UdpSocket;
use std::time::{Duration, Instant};

use otodrill_drivers::udp::wait_readable;

/// The range the histogram resolves, µs; a KUKA RSI cycle is 4 or 12 ms, MXT's 7.1 ms.
const RANGE_US: usize = 20_000;

/// Reply latencies; see the [module documentation](self).
#[derive(Debug, Clone)]
pub struct ReplyLatency {
    counts: Vec<u32>,
    over: u64,
    n: u64,
    max_us: u64,
}

/// Quantiles of the replies, µs (`None` with no reply; over the range: `RANGE_US`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
pub struct LatencySummary {
    pub replies: u64,
    pub median_us: Option<u64>,
    pub p99_us: Option<u64>,
    pub p999_us: Option<u64>,
    pub max_us: Option<u64>,
}

impl Default for ReplyLatency {
    fn default() -> Self {
        Self {
            counts: vec![0; RANGE_US + 1],
            over: 0,
            n: 0,
            max_us: 0,
        }
    }
}

impl ReplyLatency {
    /// One reply that took `d`.
    pub fn record(&mut self, d: Duration) {
        let us = d.as_micros().min(u128::from(u64::MAX)) as u64;
        match self.counts.get_mut(us as usize) {
            Some(c) => *c = c.saturating_add(1),
            None => self.over += 1,
        }
        self.n += 1;
        self.max_us = self.max_us.max(us);
    }

    /// The replies recorded.
    pub fn replies(&self) -> u64 {
        self.n
    }

    /// The smallest latency at or above which a share `1 - q` of the replies lie, µs.
    pub fn quantile_us(&self, q: f64) -> Option<u64> {
        if self.n == 0 {
            return None;
        }
        let rank = ((self.n as f64 - 1.0) * q.clamp(0.0, 1.0)).round() as u64;
        let mut seen = 0u64;
        for (us, c) in self.counts.iter().enumerate() {
            seen += u64::from(*c);
            if seen > rank {
                return Some(us as u64);
            }
        }
        Some(RANGE_US as u64)
    }

    pub fn summary(&self) -> LatencySummary {
        LatencySummary {
            replies: self.n,
            median_us: self.quantile_us(0.5),
            p99_us: self.quantile_us(0.99),
            p999_us: self.quantile_us(0.999),
            max_us: (self.n > 0).then_some(self.max_us),
        }
    }
}

/// Waits on `socket` until something is readable (true) or `deadline` passes (false): a
/// simulated controller waits so until its next cycle, reading each reply the moment it arrives.
pub fn readable_before(socket: &UdpSocket, deadline: Instant) -> bool {
    let Some(left) = deadline.checked_duration_since(Instant::now()) else {
        return false;
    };
    match wait_readable(socket, left) {
        Ok(ready) => ready,
        Err(_) => {
            std::thread::sleep(left);
            false
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_of_a_known_spread() {
        let mut l = ReplyLatency::default();
        assert_eq!(l.summary().median_us, None);
        for us in 1..=1000u64 {
            l.record(Duration::from_micros(us));
        }
        // Ranks 0..999: the median's rank rounds to 500 (the 501st value), p99's to 989.
        assert_eq!(l.quantile_us(0.5), Some(501));
        assert_eq!(l.quantile_us(0.99), Some(990));
        assert_eq!(l.quantile_us(1.0), Some(1000));
        assert_eq!(l.summary().max_us, Some(1000));
    }

    #[test]
    fn a_reply_beyond_the_range_counts_at_its_end() {
        let mut l = ReplyLatency::default();
        l.record(Duration::from_micros(10));
        l.record(Duration::from_secs(1));
        assert_eq!(l.quantile_us(1.0), Some(RANGE_US as u64));
        assert_eq!(l.summary().max_us, Some(1_000_000));
        assert_eq!(l.replies(), 2);
    }
}
