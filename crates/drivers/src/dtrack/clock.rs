//! The mapping of the tracker's clock (`ts2`, or `ts`: time of day) onto the workstation's.
//!
//! Each frame gives a candidate offset: its arrival on our clock minus its stamp. Network delay
//! only adds to a candidate, so the smallest one seen is the best estimate (the fastest
//! datagram); the estimate creeps up 1 µs a frame to follow the two clocks' drift. One stamp
//! far off that estimate (a tracker restarted, midnight, or a datagram that lies) does not move
//! it: only [`CONFIRM`] frames in a row that agree with each other do. Until then such a frame
//! is timed as if it had no stamp.

/// How far below the estimate a candidate may fall and still be a faster datagram, µs.
pub const TOLERANCE_US: i64 = 2_000;
/// How far above the estimate a candidate may rise and still be a slow datagram, µs.
pub const SLOW_US: i64 = 1_000_000;
/// Frames in a row that agree on a new offset before the mapping moves to it.
pub const CONFIRM: u32 = 3;

/// What a frame's stamp means for the mapping.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mapped {
    /// The frame's offset: its stamp is consistent with the mapping (or confirms a new one).
    Offset(i64),
    /// The stamp is off the mapping: time the frame by its arrival.
    Outlier,
}

/// The offset estimate, and a new one that is being confirmed.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ClockMap {
    offset: Option<i64>,
    pending: Option<(i64, u32)>,
}

impl ClockMap {
    /// The mapping after a frame with candidate offset `candidate` (arrival minus stamp, µs),
    /// and what it means for that frame. Sans-IO: the caller commits the returned map only
    /// when the frame is accepted.
    pub fn next(&self, candidate: i64) -> (Self, Mapped) {
        let Some(o) = self.offset else {
            return (Self::at(candidate), Mapped::Offset(candidate));
        };
        let d = candidate.saturating_sub(o);
        if (-TOLERANCE_US..SLOW_US).contains(&d) {
            // A faster datagram is taken at once; otherwise follow the drift by 1 µs.
            let offset = candidate.min(o.saturating_add(1));
            return (Self::at(offset), Mapped::Offset(offset));
        }
        let pending = match self.pending {
            Some((p, n)) if candidate.saturating_sub(p).abs() <= TOLERANCE_US => {
                (p.min(candidate), n + 1)
            }
            _ => (candidate, 1),
        };
        if pending.1 >= CONFIRM {
            return (Self::at(pending.0), Mapped::Offset(pending.0));
        }
        let map = Self {
            offset: self.offset,
            pending: Some(pending),
        };
        (map, Mapped::Outlier)
    }

    fn at(offset: i64) -> Self {
        Self {
            offset: Some(offset),
            pending: None,
        }
    }

    /// The current estimate, µs.
    pub fn offset(&self) -> Option<i64> {
        self.offset
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn feed(map: &mut ClockMap, candidate: i64) -> Mapped {
        let (next, m) = map.next(candidate);
        *map = next;
        m
    }

    #[test]
    fn the_fastest_datagram_sets_the_offset_and_slower_ones_only_creep_it() {
        let mut m = ClockMap::default();
        assert_eq!(feed(&mut m, 5_000), Mapped::Offset(5_000));
        assert_eq!(feed(&mut m, 5_900), Mapped::Offset(5_001));
        assert_eq!(feed(&mut m, 4_200), Mapped::Offset(4_200));
        assert_eq!(m.offset(), Some(4_200));
    }

    #[test]
    fn one_stamp_far_ahead_does_not_move_the_mapping() {
        let mut m = ClockMap::default();
        feed(&mut m, 1_000_000);
        // A stamp 0.9 s ahead gives a candidate 0.9 s smaller.
        assert_eq!(feed(&mut m, 100_000), Mapped::Outlier);
        assert_eq!(m.offset(), Some(1_000_000));
        assert_eq!(feed(&mut m, 1_000_300), Mapped::Offset(1_000_001));
        // Nor does a stamp far behind.
        assert_eq!(feed(&mut m, 9_000_000), Mapped::Outlier);
        assert_eq!(feed(&mut m, 1_000_500), Mapped::Offset(1_000_002));
    }

    #[test]
    fn a_jump_confirmed_by_consecutive_frames_is_followed() {
        let mut m = ClockMap::default();
        feed(&mut m, 1_000_000);
        let jumped = 1_000_000 - 86_400_000_000; // midnight: the stamps start again at 0
        assert_eq!(feed(&mut m, jumped + 300), Mapped::Outlier);
        assert_eq!(feed(&mut m, jumped + 100), Mapped::Outlier);
        assert_eq!(feed(&mut m, jumped + 600), Mapped::Offset(jumped + 100));
        assert_eq!(m.offset(), Some(jumped + 100));
    }

    #[test]
    fn outliers_that_disagree_with_each_other_never_move_it() {
        let mut m = ClockMap::default();
        feed(&mut m, 0);
        for k in 1..100i64 {
            assert_eq!(feed(&mut m, -k * 10_000_000), Mapped::Outlier);
        }
        assert_eq!(m.offset(), Some(0));
    }
}
