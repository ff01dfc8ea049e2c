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
    /// Whether the operator has asked to end the session (the loop then holds and stops).
    fn wants_to_stop(&self) -> bool {
        false
    }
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
const EV_SYN: u16 = 0;
const SYN_DROPPED: u16 = 3;
const EV_KEY: u16 = 1;
const EV_REL: u16 = 2;
const REL_Y: u16 = 1;
const BTN_LEFT: u16 = 0x110;

/// Decodes evdev records from a trackball: the left button enables (hold-to-run), rolling the
/// ball toward the operator (+REL_Y) advances by `mm_per_count` per count. A dropped-events
/// report (`SYN_DROPPED`) lets go until the button is pressed again.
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
                // The kernel's buffer overflowed: the button's state is unknown until its
                // next event, so let go (hold-to-run).
                (EV_SYN, SYN_DROPPED) => self.held = false,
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

/// Hold-to-run on a keyboard, which reports presses but never releases: a held key is seen
/// only through its auto-repeat, so a key counts as held for a while after each arrival.
///
/// Terminals repeat a held key after an initial delay of 250 ms (Linux console), 500 ms
/// (GNOME), 600 ms (KDE) or 660 ms (X server default), then at 25 to 33 Hz (30 to 40 ms).
/// After a first press the key is held for [`KeyboardConfig::press_hold_us`], 700 ms by
/// default, longer than the slowest of those delays plus a cycle, so holding a key moves
/// without a stutter; a tap therefore moves for up to that long (0.35 mm at the default
/// 0.5 mm/s), and a site with a shorter delay (`xset r rate 250 30`) may shorten it. After a
/// repeat it is held for [`KeyboardConfig::repeat_hold_us`], 100 ms by default: two and a half
/// periods at the slowest common rate (25 Hz), so one lost repeat plus a cycle's quantisation
/// (80 + 12 ms) does not drop the hold, while letting go stops the drill within 100 ms plus a
/// cycle (0.11 mm at the loop's 1 mm/s limit).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct KeyboardConfig {
    /// How long a first press holds, µs (covers the terminal's initial repeat delay).
    pub press_hold_us: i64,
    /// How long a repeat holds, µs (covers the gap between repeats).
    pub repeat_hold_us: i64,
    /// The set speed at start, mm/s.
    pub speed_mm_s: f64,
    /// What `+` and `-` add to or take from the set speed, mm/s.
    pub speed_step_mm_s: f64,
    /// The highest set speed, mm/s (the loop's [`Insertion`] limit applies on top).
    pub max_speed_mm_s: f64,
}

impl Default for KeyboardConfig {
    fn default() -> Self {
        Self {
            press_hold_us: 700_000,
            repeat_hold_us: 100_000,
            speed_mm_s: 0.5,
            speed_step_mm_s: 0.1,
            max_speed_mm_s: 1.0,
        }
    }
}

const ESC: u8 = 0x1b;
const CTRL_C: u8 = 0x03;
const CTRL_D: u8 = 0x04;

/// The last motion key: when it was read, its direction (+1 in, -1 back), whether a repeat.
#[derive(Debug, Clone, Copy, PartialEq)]
struct MotionKey {
    at: TimeUs,
    direction: f64,
    repeat: bool,
}

impl MotionKey {
    fn holds_at(&self, now: TimeUs, config: &KeyboardConfig) -> bool {
        let window = if self.repeat {
            config.repeat_hold_us
        } else {
            config.press_hold_us
        };
        now.since(self.at) <= window
    }
}

/// Decodes the terminal's keyboard (raw mode) into hold-to-run at a set speed: `j` or ↓
/// advances, `k` or ↑ comes back, while the key is held (see [`KeyboardConfig`] for how a
/// held key is recognised); `+` (or `=`) and `-` change the set speed by a step, from one
/// step to the maximum; space releases at once; Ctrl-C, Ctrl-D, `q` or `Q` release and ask
/// to quit, which latches. A control byte aborts an unfinished escape sequence and is then
/// decoded, so Ctrl-C after a lone Esc is never lost.
#[derive(Debug, Clone, PartialEq)]
pub struct KeyboardDecoder {
    pub config: KeyboardConfig,
    speed_mm_s: f64,
    last: Option<MotionKey>,
    quit: bool,
    escape: Vec<u8>,
}

impl KeyboardDecoder {
    pub fn new(config: KeyboardConfig) -> Self {
        Self {
            speed_mm_s: config.speed_mm_s.min(config.max_speed_mm_s).max(0.0),
            config,
            last: None,
            quit: false,
            escape: Vec::new(),
        }
    }

    /// The set speed, mm/s.
    pub fn speed_mm_s(&self) -> f64 {
        self.speed_mm_s
    }

    /// Whether the operator asked to quit (Ctrl-C, Ctrl-D, `q`).
    pub fn wants_to_quit(&self) -> bool {
        self.quit
    }

    /// Feeds bytes read from the terminal at `now` (any chunking).
    pub fn feed(&mut self, now: TimeUs, bytes: &[u8]) {
        for &b in bytes {
            if !self.escaped(now, b) {
                self.key(now, b);
            }
        }
    }

    /// This cycle's input at `now` for a cycle of `dt_s`: the set speed while a key is held.
    pub fn input(&self, now: TimeUs, dt_s: f64) -> HmiInput {
        match self
            .last
            .filter(|k| !self.quit && k.holds_at(now, &self.config))
        {
            Some(k) => HmiInput {
                held: true,
                advance_mm: k.direction * self.speed_mm_s * dt_s,
            },
            None => HmiInput::default(),
        }
    }

    /// Decodes a plain key.
    fn key(&mut self, now: TimeUs, b: u8) {
        match b {
            b'j' => self.motion(now, 1.0),
            b'k' => self.motion(now, -1.0),
            b'+' | b'=' => self.change_speed(1.0),
            b'-' => self.change_speed(-1.0),
            b' ' => self.last = None,
            CTRL_C | CTRL_D | b'q' | b'Q' => {
                self.quit = true;
                self.last = None;
            }
            _ => {}
        }
    }

    /// Consumes `b` if it starts or continues an escape sequence (CSI `ESC [` or SS3 `ESC O`;
    /// ↓ and ↑ end in `B` and `A`); `false` leaves `b` to be decoded as a plain key.
    fn escaped(&mut self, now: TimeUs, b: u8) -> bool {
        if b == ESC {
            self.escape.clear();
            self.escape.push(b);
            return true;
        }
        match self.escape.as_slice() {
            [] => false,
            [ESC] if b == b'[' || b == b'O' => {
                self.escape.push(b);
                true
            }
            // Alt+key or a control byte after Esc, a control byte within a sequence: the key.
            _ if b < 0x20 || self.escape.len() == 1 => {
                self.escape.clear();
                false
            }
            [ESC, b'[', ..] if (0x20..0x40).contains(&b) => {
                self.escape.push(b);
                true
            }
            [ESC, _] if b == b'B' || b == b'A' => {
                self.escape.clear();
                self.motion(now, if b == b'B' { 1.0 } else { -1.0 });
                true
            }
            // The final byte of another sequence (a modified arrow, a function key): ignored.
            _ => {
                self.escape.clear();
                true
            }
        }
    }

    /// A motion key in `direction`: a repeat if the same key still holds.
    fn motion(&mut self, now: TimeUs, direction: f64) {
        let repeat = self
            .last
            .is_some_and(|k| k.direction == direction && k.holds_at(now, &self.config));
        self.last = Some(MotionKey {
            at: now,
            direction,
            repeat,
        });
    }

    /// Steps the set speed up (`sign` +1) or down (-1), within one step and the maximum.
    fn change_speed(&mut self, sign: f64) {
        let c = &self.config;
        let speed = self.speed_mm_s + sign * c.speed_step_mm_s;
        // min/max rather than clamp: a misconfigured bound must not panic in the loop.
        self.speed_mm_s = speed
            .min(c.max_speed_mm_s)
            .max(c.speed_step_mm_s.min(c.max_speed_mm_s));
    }
}

#[cfg(test)]
mod tests;
