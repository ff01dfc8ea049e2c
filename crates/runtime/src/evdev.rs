//! A Linux input device as the operator's control (sec. 4.1): an [`EvdevOperator`] reads a
//! trackball such as the paper's Logitech Marble Mouse from `/dev/input/eventN`,
//! non-blocking, and decodes its `input_event` records with [`EvdevDecoder`]: the left
//! button enables (hold-to-run), rolling the ball advances. Unlike a keyboard the device
//! reports the button's release, so no timeout is needed.
//!
//! It reads any file of such records: a FIFO or a regular file stands in for the device in
//! tests (end of file is "nothing now"). The device is not grabbed (`EVIOCGRAB`), so the
//! trackball also moves the desktop's pointer unless the display server is told to ignore it.

use std::fs::File;
use std::io::{self, Read};
use std::path::Path;

use otodrill_devices::TimeUs;
use rustix::fs::{Mode, OFlags};

use crate::hmi::{EvdevDecoder, HmiInput, Operator};

/// The operator at a trackball.
#[derive(Debug)]
pub struct EvdevOperator {
    device: File,
    decoder: EvdevDecoder,
    lost: bool,
}

impl EvdevOperator {
    /// Opens the input device (or recorded events) at `path`, read-only and non-blocking;
    /// rolling one count advances `mm_per_count`.
    pub fn open(path: impl AsRef<Path>, mm_per_count: f64) -> io::Result<Self> {
        let fd = rustix::fs::open(
            path.as_ref(),
            OFlags::RDONLY | OFlags::NONBLOCK | OFlags::CLOEXEC,
            Mode::empty(),
        )?;
        Ok(Self {
            device: File::from(fd),
            decoder: EvdevDecoder::new(mm_per_count),
            lost: false,
        })
    }

    /// Whether a read failed (the device was unplugged: `ENODEV`). Latches; the input is then
    /// none, even if the button was down when the device went.
    pub fn is_lost(&self) -> bool {
        self.lost
    }

    /// Feeds every record available now to the decoder; never waits.
    fn read_events(&mut self) {
        let mut chunk = [0u8; 64 * crate::hmi::INPUT_EVENT_BYTES];
        while !self.lost {
            match self.device.read(&mut chunk) {
                Ok(0) => return,
                Ok(n) => self.decoder.feed(chunk.get(..n).unwrap_or(&[])),
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => return,
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(_) => self.lost = true,
            }
        }
    }
}

impl Operator for EvdevOperator {
    fn input(&mut self, _now: TimeUs, _dt_s: f64) -> HmiInput {
        self.read_events();
        if self.lost {
            return HmiInput::default();
        }
        self.decoder.take()
    }
}
