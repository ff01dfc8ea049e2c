//! The operator's real sources in virtual time: the terminal's keyboard through a
//! pseudo-terminal (keys written to the master, the operator reading the slave), and a
//! trackball through recorded `input_event` records in a FIFO (CI has no input devices).

use std::fs::File;
use std::io::Write;
use std::os::fd::OwnedFd;
use std::time::{Duration, Instant};

use otodrill_devices::TimeUs;
use otodrill_runtime::evdev::EvdevOperator;
use otodrill_runtime::hmi::{HmiInput, Insertion, KeyboardConfig, Operator};
use otodrill_runtime::terminal::TerminalOperator;
use rustix::fs::{Mode, OFlags};
use rustix::pty::{OpenptFlags, grantpt, openpt, ptsname, unlockpt};
use rustix::termios::{self, LocalModes};

const CYCLE_US: i64 = 12_000;
const DT_S: f64 = 0.012;

/// A pseudo-terminal: the master the test types into, a slave fd to inspect the terminal
/// with, and the slave's path for the operator.
struct Pty {
    master: File,
    slave: OwnedFd,
    path: String,
}

impl Pty {
    fn open() -> Self {
        let master =
            openpt(OpenptFlags::RDWR | OpenptFlags::NOCTTY | OpenptFlags::CLOEXEC).expect("openpt");
        grantpt(&master).expect("grantpt");
        unlockpt(&master).expect("unlockpt");
        let path = ptsname(&master, Vec::new())
            .expect("ptsname")
            .into_string()
            .expect("UTF-8 path");
        let slave = rustix::fs::open(
            path.as_str(),
            OFlags::RDWR | OFlags::NOCTTY | OFlags::CLOEXEC,
            Mode::empty(),
        )
        .expect("open slave");
        Self {
            master: File::from(master),
            slave,
            path,
        }
    }

    /// Types `bytes` and waits (wall clock, at most 2 s) until the slave can read them, so
    /// the next cycle sees them: the virtual time they are stamped with is then exact.
    fn type_keys(&mut self, bytes: &[u8]) {
        let before = rustix::io::ioctl_fionread(&self.slave).expect("FIONREAD");
        self.master.write_all(bytes).expect("write to the master");
        let start = Instant::now();
        while rustix::io::ioctl_fionread(&self.slave).expect("FIONREAD")
            < before + bytes.len() as u64
        {
            assert!(
                start.elapsed() < Duration::from_secs(2),
                "keys never arrived"
            );
            std::thread::sleep(Duration::from_millis(1));
        }
    }
}

fn operator(pty: &Pty) -> TerminalOperator {
    TerminalOperator::open(&pty.path, KeyboardConfig::default()).expect("raw mode on the pty")
}

/// The loop's insertion: 1 mm/s at most, from a 5 mm standoff to 37 mm.
fn insertion() -> Insertion {
    Insertion {
        depth_mm: 0.0,
        min_mm: -5.0,
        max_mm: 37.0,
        max_speed_mm_s: 1.0,
    }
}

/// Steps `op` at every cycle in `[from, until)`, typing `key` at each time of `keys` as the
/// cycle that reads it comes; returns the last time held (if any) and what `ins` advanced.
fn drive(
    pty: &mut Pty,
    op: &mut TerminalOperator,
    ins: &mut Insertion,
    (from, until): (i64, i64),
    key: &[u8],
    keys: &[i64],
) -> (Option<i64>, f64) {
    let start = ins.depth_mm;
    let mut last_held = None;
    let mut next = keys.iter().peekable();
    for now in (from..until).step_by(CYCLE_US as usize) {
        if next.next_if(|&&t| t <= now).is_some() {
            pty.type_keys(key);
        }
        let input = op.input(TimeUs(now), DT_S);
        assert!(
            input.held || input.advance_mm == 0.0,
            "not held, no motion: {input:?}"
        );
        if input.held {
            last_held = Some(now);
        }
        ins.step(&input, DT_S);
    }
    (last_held, ins.depth_mm - start)
}

/// A key held from 0: the first press, a 500 ms initial delay, then a repeat every 33 ms
/// until `release_us`.
fn auto_repeat(release_us: i64) -> Vec<i64> {
    std::iter::once(0)
        .chain((500_000..release_us).step_by(33_000))
        .collect()
}

#[test]
fn no_key_no_motion() {
    let mut pty = Pty::open();
    let mut op = operator(&pty);
    let mut ins = insertion();
    let (held, advanced) = drive(&mut pty, &mut op, &mut ins, (0, 2_000_000), b"", &[]);
    assert_eq!((held, advanced), (None, 0.0));
    assert!(!op.wants_to_quit());
}

#[test]
fn a_held_key_advances_at_the_set_speed_and_stops_within_the_repeat_timeout() {
    let mut pty = Pty::open();
    let mut op = operator(&pty);
    let mut ins = insertion();
    let repeats = auto_repeat(2_000_000);
    let last_key = *repeats.last().expect("keys");
    let (held, advanced) = drive(&mut pty, &mut op, &mut ins, (0, 3_000_000), b"j", &repeats);
    let held = held.expect("held while the key repeats");
    // Held through the initial delay without a gap (the advance below), then let go within
    // 100 ms of the last repeat, give or take the cycle that reads it.
    let cycles_held = held / CYCLE_US + 1;
    let release = held - last_key;
    assert!(
        (100_000 - CYCLE_US..=100_000 + CYCLE_US).contains(&release),
        "released {release} µs after the last repeat"
    );
    let expected = cycles_held as f64 * 0.5 * DT_S;
    assert!(
        (advanced - expected).abs() < 1e-9,
        "{advanced} mm at 0.5 mm/s, expected {expected}"
    );
}

#[test]
fn the_speed_keys_and_the_loop_limit_the_speed() {
    let mut pty = Pty::open();
    let config = KeyboardConfig {
        max_speed_mm_s: 2.0,
        ..KeyboardConfig::default()
    };
    let mut op = TerminalOperator::open(&pty.path, config).expect("raw mode on the pty");
    let mut ins = insertion();
    pty.type_keys(&[b'+'; 30]);
    op.input(TimeUs(0), DT_S);
    assert_eq!(op.speed_mm_s(), 2.0, "the keyboard's own maximum");
    let keys = auto_repeat(1_200_000);
    let (_, advanced) = drive(
        &mut pty,
        &mut op,
        &mut ins,
        (0, 1_200_000),
        b"\x1b[B",
        &keys,
    );
    assert!(
        (advanced - 1.2).abs() < 1e-9,
        "2 mm/s asked, the loop's 1 mm/s for 1.2 s (arrow down): {advanced}"
    );
    pty.type_keys(&[b'-'; 30]);
    let span = (2_000_000, 2_600_000);
    let (_, back) = drive(&mut pty, &mut op, &mut ins, span, b"k", &[2_000_000]);
    let expected = -0.1 * (600_000 / CYCLE_US) as f64 * DT_S;
    assert!(
        (back - expected).abs() < 1e-9,
        "one step, 0.1 mm/s, back: {back}"
    );
}

#[test]
fn a_tap_holds_only_for_the_press_timeout() {
    let mut pty = Pty::open();
    let mut op = operator(&pty);
    let mut ins = insertion();
    let (held, _) = drive(&mut pty, &mut op, &mut ins, (0, 1_000_000), b"j", &[0]);
    let held = held.expect("held after the press");
    assert!(held <= 700_000 && held > 700_000 - CYCLE_US, "{held} µs");
}

#[test]
fn space_releases_at_once() {
    let mut pty = Pty::open();
    let mut op = operator(&pty);
    pty.type_keys(b"j");
    assert!(op.input(TimeUs(0), DT_S).held);
    pty.type_keys(b" ");
    assert_eq!(op.input(TimeUs(CYCLE_US), DT_S), HmiInput::default());
}

#[test]
fn ctrl_c_and_q_ask_to_quit_and_let_go() {
    for key in [&b"\x03"[..], b"q", b"\x1b\x03"] {
        let mut pty = Pty::open();
        let mut op = operator(&pty);
        pty.type_keys(b"j");
        assert!(op.input(TimeUs(0), DT_S).held);
        pty.type_keys(key);
        assert_eq!(op.input(TimeUs(CYCLE_US), DT_S), HmiInput::default());
        assert!(op.wants_to_quit(), "{key:?}");
    }
}

#[test]
fn a_closed_terminal_asks_to_quit() {
    let mut pty = Pty::open();
    let mut op = operator(&pty);
    pty.type_keys(b"j");
    assert!(op.input(TimeUs(0), DT_S).held);
    drop(pty.master);
    assert_eq!(op.input(TimeUs(CYCLE_US), DT_S), HmiInput::default());
    assert!(op.wants_to_quit());
}

#[test]
fn raw_mode_while_held_and_the_settings_restored_on_drop() {
    let pty = Pty::open();
    let before = termios::tcgetattr(&pty.slave).expect("tcgetattr");
    let flags = rustix::fs::fcntl_getfl(&pty.slave).expect("flags");
    assert!(
        before
            .local_modes
            .contains(LocalModes::ICANON | LocalModes::ECHO)
    );
    // Handed a duplicate of the test's own slave fd: the same open file, the same flags.
    let fd = rustix::io::dup(&pty.slave).expect("dup");
    let op = TerminalOperator::from_fd(fd, KeyboardConfig::default()).expect("raw mode");
    let raw = termios::tcgetattr(&pty.slave).expect("tcgetattr");
    assert!(
        !raw.local_modes
            .intersects(LocalModes::ICANON | LocalModes::ECHO | LocalModes::ISIG)
    );
    assert_eq!(raw.output_modes, before.output_modes, "output untouched");
    let nonblocking = rustix::fs::fcntl_getfl(&pty.slave).expect("flags");
    assert!(nonblocking.contains(OFlags::NONBLOCK) && !flags.contains(OFlags::NONBLOCK));
    drop(op);
    let after = termios::tcgetattr(&pty.slave).expect("tcgetattr");
    assert_eq!(format!("{after:?}"), format!("{before:?}"));
    assert_eq!(rustix::fs::fcntl_getfl(&pty.slave).expect("flags"), flags);
}

#[test]
fn a_file_that_is_not_a_terminal_is_refused() {
    let file = tempfile::NamedTempFile::new().expect("temp file");
    assert!(TerminalOperator::open(file.path(), KeyboardConfig::default()).is_err());
}

/// One `input_event` as a Marble Mouse reports it (64-bit: timeval, type, code, value).
fn event(t_us: i64, kind: u16, code: u16, value: i32) -> Vec<u8> {
    let mut r = (t_us / 1_000_000).to_le_bytes().to_vec();
    r.extend_from_slice(&(t_us % 1_000_000).to_le_bytes());
    r.extend_from_slice(&kind.to_le_bytes());
    r.extend_from_slice(&code.to_le_bytes());
    r.extend_from_slice(&value.to_le_bytes());
    r
}

/// A report: `events` then SYN_REPORT, all at `t_us`.
fn report(t_us: i64, events: &[(u16, u16, i32)]) -> Vec<u8> {
    let mut bytes: Vec<u8> = events
        .iter()
        .flat_map(|&(k, c, v)| event(t_us, k, c, v))
        .collect();
    bytes.extend(event(t_us, 0, 0, 0));
    bytes
}

const EV_KEY: u16 = 1;
const EV_REL: u16 = 2;
const REL_X: u16 = 0;
const REL_Y: u16 = 1;
const BTN_LEFT: u16 = 0x110;

#[test]
fn the_trackball_holds_to_run_from_recorded_events_in_a_fifo() {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("event0");
    rustix::fs::mkfifoat(rustix::fs::CWD, path.as_path(), Mode::RUSR | Mode::WUSR).expect("mkfifo");
    let mut op = EvdevOperator::open(&path, 0.01).expect("open the FIFO");
    let mut ins = insertion();
    let mut step = |op: &mut EvdevOperator, now: i64| {
        let input = op.input(TimeUs(now), DT_S);
        ins.step(&input, DT_S);
        (input, ins.depth_mm)
    };
    assert_eq!(
        step(&mut op, 0),
        (HmiInput::default(), 0.0),
        "no writer yet"
    );
    let mut device = std::fs::OpenOptions::new()
        .write(true)
        .open(&path)
        .expect("open the FIFO's writing end");
    device
        .write_all(&report(10_000, &[(EV_REL, REL_Y, 3), (EV_REL, REL_X, -2)]))
        .expect("write");
    let (input, depth) = step(&mut op, CYCLE_US);
    assert_eq!(
        (input.held, depth),
        (false, 0.0),
        "rolling without the button"
    );
    device
        .write_all(&report(20_000, &[(EV_KEY, BTN_LEFT, 1)]))
        .expect("write");
    device
        .write_all(&report(22_000, &[(EV_REL, REL_Y, 1)]))
        .expect("write");
    let (input, depth) = step(&mut op, 2 * CYCLE_US);
    assert!(
        input.held && (depth - 0.01).abs() < 1e-12,
        "{input:?} {depth}"
    );
    let (input, _) = step(&mut op, 3 * CYCLE_US);
    assert!(input.held && input.advance_mm == 0.0, "held, not rolled");
    device
        .write_all(&report(40_000, &[(EV_REL, REL_Y, 100)]))
        .expect("write");
    let (_, depth) = step(&mut op, 4 * CYCLE_US);
    assert!(
        (depth - 0.01 - DT_S).abs() < 1e-12,
        "1 mm rolled, 1 mm/s for 12 ms: {depth}"
    );
    device
        .write_all(&report(
            50_000,
            &[(EV_KEY, BTN_LEFT, 0), (EV_REL, REL_Y, 5)],
        ))
        .expect("write");
    let (input, after) = step(&mut op, 5 * CYCLE_US);
    assert_eq!((input, after), (HmiInput::default(), depth), "let go");
    drop(device);
    assert!(!step(&mut op, 6 * CYCLE_US).0.held);
    assert!(!op.is_lost(), "a closed FIFO is only silence");
}
