//! The terminal's keyboard as the operator's control (sec. 4.1): a [`TerminalOperator`] puts a
//! terminal (standard input, or any tty such as a pty's slave) in raw mode, reads whatever
//! keys arrived in each cycle without waiting, and decodes them with [`KeyboardDecoder`]:
//! hold-to-run through the key's auto-repeat, at a set speed (see [`KeyboardConfig`] for
//! the keys and the release timeouts).
//!
//! Raw mode turns off echo, line editing, signals (so Ctrl-C arrives as a byte and becomes
//! [`TerminalOperator::wants_to_quit`] instead of killing the process with the terminal left
//! raw) and flow control (Ctrl-S would otherwise freeze the terminal). Output processing is
//! left as it was, so the caller's lines still start at the left margin. Reads never wait:
//! the operator's file is non-blocking, which tells "nothing typed" (`EAGAIN`) from a terminal
//! that went away (end of file once hung up, `EIO`). Standard input is reopened rather than
//! borrowed, so that flag stays private: the file status flags of the shell's standard input
//! are shared with every process on the terminal, and would stay non-blocking if this process
//! died. The terminal's settings (and the flags of a file handed in) are restored on drop, so
//! on a panic that unwinds too, but not on a fatal signal.

use std::fs::File;
use std::io::{self, Read};
use std::os::fd::OwnedFd;
use std::path::Path;

use otodrill_devices::TimeUs;
use rustix::fs::{Mode, OFlags};
use rustix::termios::{self, OptionalActions, Termios};

use crate::hmi::{HmiInput, KeyboardConfig, KeyboardDecoder, Operator};

/// The operator at a terminal's keyboard. Its timing uses only the `now` it is given.
#[derive(Debug)]
pub struct TerminalOperator {
    tty: File,
    saved: Termios,
    saved_flags: OFlags,
    decoder: KeyboardDecoder,
    closed: bool,
}

impl TerminalOperator {
    /// On the process's standard input (which must be a terminal), reopened.
    pub fn stdin(config: KeyboardConfig) -> io::Result<Self> {
        Self::open("/proc/self/fd/0", config)
    }

    /// On the terminal at `path`, e.g. `/dev/tty` or a pty's slave `/dev/pts/N`.
    pub fn open(path: impl AsRef<Path>, config: KeyboardConfig) -> io::Result<Self> {
        let fd = rustix::fs::open(
            path.as_ref(),
            OFlags::RDWR | OFlags::NOCTTY | OFlags::CLOEXEC,
            Mode::empty(),
        )?;
        Self::from_fd(fd, config)
    }

    /// On the terminal open as `fd`: saves its settings and file status flags, switches it to
    /// raw mode and non-blocking reads, discarding keys typed before (they must not start a
    /// motion). Fails if `fd` is not a terminal.
    pub fn from_fd(fd: OwnedFd, config: KeyboardConfig) -> io::Result<Self> {
        let saved = termios::tcgetattr(&fd)?;
        let saved_flags = rustix::fs::fcntl_getfl(&fd)?;
        rustix::fs::fcntl_setfl(&fd, saved_flags | OFlags::NONBLOCK)?;
        let mut raw = saved.clone();
        raw.make_raw();
        raw.output_modes = saved.output_modes;
        termios::tcsetattr(&fd, OptionalActions::Flush, &raw)?;
        Ok(Self {
            tty: File::from(fd),
            saved,
            saved_flags,
            decoder: KeyboardDecoder::new(config),
            closed: false,
        })
    }

    /// Whether the operator asked to stop (Ctrl-C, Ctrl-D, `q`) or the terminal went away
    /// (hung up, e.g. a pty whose master closed, or a read error). Latches; the input is then
    /// none.
    pub fn wants_to_quit(&self) -> bool {
        self.closed || self.decoder.wants_to_quit()
    }

    /// The set speed, mm/s (changed with `+` and `-`).
    pub fn speed_mm_s(&self) -> f64 {
        self.decoder.speed_mm_s()
    }

    /// Feeds every byte available now to the decoder, stamped `now`; never waits.
    fn read_keys(&mut self, now: TimeUs) {
        let mut chunk = [0u8; 256];
        while !self.closed {
            match self.tty.read(&mut chunk) {
                Ok(0) => self.closed = true,
                Ok(n) => self.decoder.feed(now, chunk.get(..n).unwrap_or(&[])),
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => return,
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(_) => self.closed = true,
            }
        }
    }
}

impl Operator for TerminalOperator {
    fn input(&mut self, now: TimeUs, dt_s: f64) -> HmiInput {
        self.read_keys(now);
        if self.closed {
            return HmiInput::default();
        }
        self.decoder.input(now, dt_s)
    }
}

impl Drop for TerminalOperator {
    fn drop(&mut self) {
        // Nothing more can be done about a failure here; the terminal may already be gone.
        let _ = termios::tcsetattr(&self.tty, OptionalActions::Now, &self.saved);
        let _ = rustix::fs::fcntl_setfl(&self.tty, self.saved_flags);
    }
}
