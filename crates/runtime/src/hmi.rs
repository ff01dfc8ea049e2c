//! The operator's control of insertion (sec. 4.1): hold-to-run (no input, no motion) with a
//! speed limit. Sources: a Linux input device such as the paper's Logitech Marble Mouse (evdev
//! `input_event` records), the terminal's keyboard, and a script for experiments. Each source
//! is decoded sans-IO into the same [`HmiInput`]; [`Insertion`] turns it into a depth.

use otodrill_devices::TimeUs;

/// What the operator asks for in one control cycle.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct HmiInput {
    /// The enabling control is held (trackball button, a key being repeated, the script).
    pub held: bool,
    /// Requested advance this cycle, mm (negative: come back).
    pub advance_mm: f64,
}

/// The insertion depth along the planned channel, driven by the operator.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Insertion {
    pub depth_mm: f64,
    /// Allowed depth range: from the standoff (negative) to the target's depth.
    pub min_mm: f64,
    pub max_mm: f64,
    pub max_speed_mm_s: f64,
}

impl Insertion {
    /// Applies one cycle's input of `dt_s`: nothing unless held; at most the speed limit.
    pub fn step(&mut self, input: &HmiInput, dt_s: f64) -> f64 {
        if input.held && input.advance_mm.is_finite() && dt_s.is_finite() && dt_s > 0.0 {
            let max = self.max_speed_mm_s * dt_s;
            self.depth_mm =
                (self.depth_mm + input.advance_mm.clamp(-max, max)).clamp(self.min_mm, self.max_mm);
        }
        self.depth_mm
    }
}

/// A scripted operator: hold and advance at `speed_mm_s` between `from` and `until`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScriptSegment {
    pub from: TimeUs,
    pub until: TimeUs,
    pub speed_mm_s: f64,
}

/// A source of the operator's input, asked once per control cycle of `dt_s`.
pub trait Operator {
    fn input(&mut self, now: TimeUs, dt_s: f64) -> HmiInput;
}

/// A scripted operator (experiments): the segments in time order.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Script(pub Vec<ScriptSegment>);

impl Operator for Script {
    fn input(&mut self, now: TimeUs, dt_s: f64) -> HmiInput {
        scripted(&self.0, now, dt_s)
    }
}

/// The input of a script at `now` for a cycle of `dt_s`.
pub fn scripted(script: &[ScriptSegment], now: TimeUs, dt_s: f64) -> HmiInput {
    match script.iter().find(|s| (s.from..s.until).contains(&now)) {
        Some(s) => HmiInput {
            held: true,
            advance_mm: s.speed_mm_s * dt_s,
        },
        None => HmiInput::default(),
    }
}

/// Linux `struct input_event` on 64-bit: timeval (16 bytes), type u16, code u16, value i32.
pub const INPUT_EVENT_BYTES: usize = 24;
const EV_KEY: u16 = 1;
const EV_REL: u16 = 2;
const REL_Y: u16 = 1;
const BTN_LEFT: u16 = 0x110;

/// Decodes evdev records from a trackball: the left button enables (hold-to-run), rolling the
/// ball toward the operator (+REL_Y) advances by `mm_per_count` per count.
#[derive(Debug, Clone, PartialEq)]
pub struct EvdevDecoder {
    pub mm_per_count: f64,
    held: bool,
    counts: i64,
    partial: Vec<u8>,
}

impl EvdevDecoder {
    pub fn new(mm_per_count: f64) -> Self {
        Self {
            mm_per_count,
            held: false,
            counts: 0,
            partial: Vec::new(),
        }
    }

    /// Feeds bytes read from `/dev/input/eventN` (any chunking).
    pub fn feed(&mut self, bytes: &[u8]) {
        self.partial.extend_from_slice(bytes);
        let whole = self.partial.len() / INPUT_EVENT_BYTES * INPUT_EVENT_BYTES;
        let records: Vec<u8> = self.partial.drain(..whole).collect();
        for r in records.chunks_exact(INPUT_EVENT_BYTES) {
            let kind = u16::from_le_bytes([r[16], r[17]]);
            let code = u16::from_le_bytes([r[18], r[19]]);
            let value = i32::from_le_bytes([r[20], r[21], r[22], r[23]]);
            match (kind, code) {
                (EV_KEY, BTN_LEFT) => self.held = value != 0,
                (EV_REL, REL_Y) => self.counts += i64::from(value),
                _ => {}
            }
        }
    }

    /// This cycle's input: the motion since the last call, only while the button is held.
    pub fn take(&mut self) -> HmiInput {
        let counts = std::mem::take(&mut self.counts);
        HmiInput {
            held: self.held,
            advance_mm: if self.held {
                counts as f64 * self.mm_per_count
            } else {
                0.0
            },
        }
    }
}

/// Decodes the terminal's keyboard (raw mode): `j` or ↓ advances, `k` or ↑ comes back, at
/// `mm_per_key` per key event; holding a key repeats it, and without a key for `release_us`
/// the operator is taken to have let go. Space releases at once.
#[derive(Debug, Clone, PartialEq)]
pub struct KeyboardDecoder {
    pub mm_per_key: f64,
    pub release_us: i64,
    last_key: Option<TimeUs>,
    pending_mm: f64,
    escape: Vec<u8>,
}

impl KeyboardDecoder {
    pub fn new(mm_per_key: f64, release_us: i64) -> Self {
        Self {
            mm_per_key,
            release_us,
            last_key: None,
            pending_mm: 0.0,
            escape: Vec::new(),
        }
    }

    fn key(&mut self, now: TimeUs, direction: f64) {
        self.last_key = Some(now);
        self.pending_mm += direction * self.mm_per_key;
    }

    /// Feeds bytes read from the terminal at `now`.
    pub fn feed(&mut self, now: TimeUs, bytes: &[u8]) {
        for &b in bytes {
            if !self.escape.is_empty() || b == 0x1b {
                self.escape.push(b);
                match self.escape.as_slice() {
                    [0x1b, b'[', b'B'] => self.key(now, 1.0),
                    [0x1b, b'[', b'A'] => self.key(now, -1.0),
                    [0x1b] | [0x1b, b'['] => continue,
                    _ => {}
                }
                self.escape.clear();
                continue;
            }
            match b {
                b'j' => self.key(now, 1.0),
                b'k' => self.key(now, -1.0),
                b' ' => {
                    self.last_key = None;
                    self.pending_mm = 0.0;
                }
                _ => {}
            }
        }
    }

    /// This cycle's input at `now`.
    pub fn take(&mut self, now: TimeUs) -> HmiInput {
        let held = self
            .last_key
            .is_some_and(|t| now.since(t) <= self.release_us);
        let mm = std::mem::take(&mut self.pending_mm);
        HmiInput {
            held,
            advance_mm: if held { mm } else { 0.0 },
        }
    }
}

#[cfg(test)]
mod tests;
