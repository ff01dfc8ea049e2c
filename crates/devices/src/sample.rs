//! Timed samples. Every measurement says when it was true (tracker lag accounted for), when it
//! arrived, and whether it may be used. "Missing" is a status, never a NaN.

use std::fmt;

/// A time in integer microseconds on the runtime's clock (virtual or monotonic real time).
/// Integers keep 7.1 ms, 12 ms, 20 ms and 40 ms cycles on one exact grid.
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    PartialOrd,
    Ord,
    Hash,
    Default,
    serde::Serialize,
    serde::Deserialize,
)]
pub struct TimeUs(pub i64);

impl TimeUs {
    pub fn from_secs_f64(s: f64) -> Self {
        Self((s * 1e6).round() as i64)
    }
    pub fn as_secs_f64(self) -> f64 {
        self.0 as f64 * 1e-6
    }
    pub fn from_millis(ms: i64) -> Self {
        Self(ms * 1000)
    }
    /// `self - earlier` in microseconds (negative when `earlier` is later).
    pub fn since(self, earlier: TimeUs) -> i64 {
        self.0 - earlier.0
    }
}

impl fmt::Display for TimeUs {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{:.6} s", self.as_secs_f64())
    }
}

/// Whether a sample may be used.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum Status {
    /// Measured and usable.
    Valid,
    /// The device reported no measurement (occluded marker, tool not seen, NDI "missing").
    Missing,
    /// Measured outside the device's characterised volume (NDI port status bit): not usable.
    OutOfVolume,
    /// Older than its validity window when it was asked for.
    Stale,
}

/// One measurement of a `T` with its times and status. The value exists only when the status
/// is [`Status::Valid`]; the constructors make any other combination impossible.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Sample<T> {
    measured_at: TimeUs,
    received_at: TimeUs,
    status: Status,
    value: Option<T>,
}

impl<T> Sample<T> {
    /// A usable measurement, true at `measured_at`, received at `received_at`.
    pub fn valid(value: T, measured_at: TimeUs, received_at: TimeUs) -> Self {
        Self {
            measured_at,
            received_at,
            status: Status::Valid,
            value: Some(value),
        }
    }

    /// A report without a usable value (`status` must not be `Valid`; `Valid` becomes `Missing`).
    pub fn unusable(status: Status, measured_at: TimeUs, received_at: TimeUs) -> Self {
        let status = if status == Status::Valid {
            Status::Missing
        } else {
            status
        };
        Self {
            measured_at,
            received_at,
            status,
            value: None,
        }
    }

    pub fn missing(measured_at: TimeUs, received_at: TimeUs) -> Self {
        Self::unusable(Status::Missing, measured_at, received_at)
    }

    pub fn measured_at(&self) -> TimeUs {
        self.measured_at
    }
    pub fn received_at(&self) -> TimeUs {
        self.received_at
    }
    pub fn status(&self) -> Status {
        self.status
    }

    /// Age at `now` of the instant the sample describes, in microseconds.
    pub fn age_us(&self, now: TimeUs) -> i64 {
        now.since(self.measured_at)
    }

    /// The sample as seen at `now`: a valid sample older than `max_age_us` becomes
    /// [`Status::Stale`] and loses its value. A pose older than its window is never used.
    pub fn at(self, now: TimeUs, max_age_us: i64) -> Self {
        if self.status == Status::Valid && self.age_us(now) > max_age_us {
            return Self::unusable(Status::Stale, self.measured_at, self.received_at);
        }
        self
    }

    /// The value, only if the sample is valid.
    pub fn value(&self) -> Option<&T> {
        self.value.as_ref()
    }

    /// The same sample on a clock whose zero is `by_us` later: both times move `by_us` earlier.
    pub fn shifted(self, by_us: i64) -> Self {
        Self {
            measured_at: TimeUs(self.measured_at.0 - by_us),
            received_at: TimeUs(self.received_at.0 - by_us),
            ..self
        }
    }

    pub fn map<U>(self, f: impl FnOnce(T) -> U) -> Sample<U> {
        Sample {
            measured_at: self.measured_at,
            received_at: self.received_at,
            status: self.status,
            value: self.value.map(f),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_valid_samples_have_values() {
        let s = Sample::valid(3.0, TimeUs(1000), TimeUs(41_000));
        assert_eq!(s.value(), Some(&3.0));
        let m: Sample<f64> = Sample::unusable(Status::Valid, TimeUs(0), TimeUs(0));
        assert_eq!(m.status(), Status::Missing);
        assert_eq!(m.value(), None);
        let o: Sample<f64> = Sample::unusable(Status::OutOfVolume, TimeUs(0), TimeUs(0));
        assert_eq!((o.status(), o.value()), (Status::OutOfVolume, None));
    }

    #[test]
    fn a_sample_past_its_window_is_stale_and_unusable() {
        let s = Sample::valid(
            [1.0, 2.0],
            TimeUs::from_millis(100),
            TimeUs::from_millis(140),
        );
        assert_eq!(s.age_us(TimeUs::from_millis(160)), 60_000);
        assert_eq!(
            s.at(TimeUs::from_millis(160), 60_000).status(),
            Status::Valid
        );
        let late = s.at(TimeUs::from_millis(161), 60_000);
        assert_eq!((late.status(), late.value()), (Status::Stale, None));
        // A missing sample stays missing, it does not become stale.
        let m: Sample<u8> = Sample::missing(TimeUs(0), TimeUs(0));
        assert_eq!(m.at(TimeUs(10_000_000), 1).status(), Status::Missing);
    }

    #[test]
    fn time_grid_is_exact() {
        assert_eq!(TimeUs::from_secs_f64(0.0071).0, 7100);
        assert_eq!(
            TimeUs::from_millis(12).since(TimeUs::from_millis(40)),
            -28_000
        );
        assert_eq!(TimeUs(1_500_000).to_string(), "1.500000 s");
    }
}
