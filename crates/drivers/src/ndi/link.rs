//! Byte links to an NDI tracker: TCP (Vega, port 8765) and a serial line (termios through
//! `rustix`), both non-blocking, and the pseudo-terminal the simulator stands behind.
//!
//! Serial is done with `rustix`'s termios rather than the `serialport` crate: `rustix` is
//! already in the dependency tree (no `nix`, no `libudev`), gives raw mode, any baud rate
//! (Linux `BOTHER`, so NDI's 1228739 too), `tcsendbreak` and `openpt` for the simulator's
//! pseudo-terminal from one crate, and leaves the file descriptor non-blocking so the
//! driver's poll never waits. Over a pty the baud rate and the break are only stored settings
//! (a pseudo-terminal has no line to clock), which is why the baud switch is tested at the
//! session level with an in-process line that garbles bytes when the two ends' rates differ
//! (see `driver` tests).

use std::fs::File;
use std::io::{self, Read, Write};
use std::net::{TcpStream, ToSocketAddrs};
use std::os::fd::{AsFd, OwnedFd};
use std::time::Duration;

use rustix::fs::{Mode, OFlags};
use rustix::termios::{self, ControlModes, OptionalActions};

/// A non-blocking byte link to a tracker.
pub trait NdiLink: Send {
    /// Writes what the link takes now; `Ok(0)` when it would block.
    fn write(&mut self, bytes: &[u8]) -> io::Result<usize>;
    /// Appends every byte available now to `buf`; never waits. `Ok(0)` when none.
    fn read_available(&mut self, buf: &mut Vec<u8>) -> io::Result<usize>;
    /// Switches the line's baud rate (serial only; a no-op on TCP).
    fn set_baud(&mut self, baud: u32) -> io::Result<()>;
    /// Sends a serial break, which resets the device to 9600 baud (a no-op on TCP).
    fn send_break(&mut self) -> io::Result<()>;
    /// The baud rate now in force (`None` on TCP).
    fn baud(&self) -> Option<u32>;
}

pub fn read_nonblocking(r: &mut impl Read, buf: &mut Vec<u8>) -> io::Result<usize> {
    let mut chunk = [0u8; 4096];
    let mut total = 0;
    loop {
        match r.read(&mut chunk) {
            Ok(0) => {
                return if total > 0 {
                    Ok(total)
                } else {
                    Err(io::Error::new(
                        io::ErrorKind::UnexpectedEof,
                        "peer closed the link",
                    ))
                };
            }
            Ok(n) => {
                buf.extend_from_slice(chunk.get(..n).unwrap_or(&[]));
                total += n;
            }
            Err(e) if e.kind() == io::ErrorKind::WouldBlock => return Ok(total),
            Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
}

pub(crate) fn write_nonblocking(w: &mut impl Write, bytes: &[u8]) -> io::Result<usize> {
    match w.write(bytes) {
        Ok(n) => Ok(n),
        Err(e)
            if matches!(
                e.kind(),
                io::ErrorKind::WouldBlock | io::ErrorKind::Interrupted
            ) =>
        {
            Ok(0)
        }
        Err(e) => Err(e),
    }
}

/// NDI over TCP (Vega, port 8765): the same framing, no COMM, no break.
pub struct TcpLink {
    stream: TcpStream,
}

impl TcpLink {
    pub fn connect(addr: &str, timeout: Duration) -> io::Result<Self> {
        let mut last = io::Error::new(io::ErrorKind::InvalidInput, "address resolves to nothing");
        for a in addr.to_socket_addrs()? {
            match TcpStream::connect_timeout(&a, timeout) {
                Ok(stream) => {
                    stream.set_nodelay(true)?;
                    stream.set_nonblocking(true)?;
                    return Ok(Self { stream });
                }
                Err(e) => last = e,
            }
        }
        Err(last)
    }

    pub fn from_stream(stream: TcpStream) -> io::Result<Self> {
        stream.set_nodelay(true)?;
        stream.set_nonblocking(true)?;
        Ok(Self { stream })
    }
}

impl NdiLink for TcpLink {
    fn write(&mut self, bytes: &[u8]) -> io::Result<usize> {
        write_nonblocking(&mut self.stream, bytes)
    }
    fn read_available(&mut self, buf: &mut Vec<u8>) -> io::Result<usize> {
        read_nonblocking(&mut self.stream, buf)
    }
    fn set_baud(&mut self, _baud: u32) -> io::Result<()> {
        Ok(())
    }
    fn send_break(&mut self) -> io::Result<()> {
        Ok(())
    }
    fn baud(&self) -> Option<u32> {
        None
    }
}

/// Puts a terminal in raw 8N1 mode, no flow control, at `baud`.
fn configure_raw(fd: impl AsFd, baud: u32) -> io::Result<()> {
    let mut t = termios::tcgetattr(&fd)?;
    t.make_raw();
    t.control_modes |= ControlModes::CLOCAL | ControlModes::CREAD | ControlModes::CS8;
    t.control_modes &= !(ControlModes::PARENB | ControlModes::CSTOPB | ControlModes::CRTSCTS);
    t.set_speed(baud)?;
    termios::tcsetattr(&fd, OptionalActions::Now, &t)?;
    Ok(())
}

/// NDI over a serial line (or a pty standing in for one), non-blocking.
pub struct SerialLink {
    file: File,
    baud: u32,
}

impl SerialLink {
    /// Opens `path` raw 8N1 at `baud` (9600 for a device after power-up or break).
    pub fn open(path: &str, baud: u32) -> io::Result<Self> {
        let fd = rustix::fs::open(
            path,
            OFlags::RDWR | OFlags::NOCTTY | OFlags::NONBLOCK | OFlags::CLOEXEC,
            Mode::empty(),
        )?;
        configure_raw(&fd, baud)?;
        Ok(Self {
            file: File::from(fd),
            baud,
        })
    }
}

impl NdiLink for SerialLink {
    fn write(&mut self, bytes: &[u8]) -> io::Result<usize> {
        write_nonblocking(&mut self.file, bytes)
    }
    fn read_available(&mut self, buf: &mut Vec<u8>) -> io::Result<usize> {
        read_nonblocking(&mut self.file, buf)
    }
    fn set_baud(&mut self, baud: u32) -> io::Result<()> {
        let mut t = termios::tcgetattr(&self.file)?;
        t.set_speed(baud)?;
        // Drain: the OKAY has been read, but our own output must leave at the old rate.
        termios::tcsetattr(&self.file, OptionalActions::Drain, &t)?;
        self.baud = baud;
        Ok(())
    }
    fn send_break(&mut self) -> io::Result<()> {
        termios::tcsendbreak(&self.file)?;
        self.baud = 9600;
        self.set_baud(9600)
    }
    fn baud(&self) -> Option<u32> {
        Some(self.baud)
    }
}

/// The master side of a pseudo-terminal, for the simulator: the host opens [`Pty::path`] as
/// its serial port. The slave stays open here too, so the master does not read EIO between
/// hosts.
pub struct Pty {
    master: File,
    _slave: OwnedFd,
    path: String,
}

impl Pty {
    pub fn open() -> io::Result<Self> {
        use rustix::pty::{OpenptFlags, grantpt, openpt, ptsname, unlockpt};
        let master = openpt(OpenptFlags::RDWR | OpenptFlags::NOCTTY | OpenptFlags::CLOEXEC)?;
        grantpt(&master)?;
        unlockpt(&master)?;
        let path = ptsname(&master, Vec::new())?
            .into_string()
            .map_err(|_| io::Error::other("pty path is not UTF-8"))?;
        let slave = rustix::fs::open(
            path.as_str(),
            OFlags::RDWR | OFlags::NOCTTY | OFlags::CLOEXEC,
            Mode::empty(),
        )?;
        configure_raw(&slave, 9600)?;
        let flags = rustix::fs::fcntl_getfl(&master)?;
        rustix::fs::fcntl_setfl(&master, flags | OFlags::NONBLOCK)?;
        Ok(Self {
            master: File::from(master),
            _slave: slave,
            path,
        })
    }

    /// The slave's path, e.g. `/dev/pts/3`.
    pub fn path(&self) -> &str {
        &self.path
    }

    pub fn write(&mut self, bytes: &[u8]) -> io::Result<usize> {
        write_nonblocking(&mut self.master, bytes)
    }

    pub fn read_available(&mut self, buf: &mut Vec<u8>) -> io::Result<usize> {
        read_nonblocking(&mut self.master, buf)
    }
}

/// Writes all of `bytes`, waiting up to `timeout` for the link to take them (setup only).
pub fn write_all_within(
    link: &mut dyn NdiLink,
    mut bytes: &[u8],
    timeout: Duration,
) -> io::Result<()> {
    let start = std::time::Instant::now();
    while !bytes.is_empty() {
        let n = link.write(bytes)?;
        bytes = bytes.get(n..).unwrap_or(&[]);
        if n == 0 {
            if start.elapsed() > timeout {
                return Err(io::Error::new(
                    io::ErrorKind::TimedOut,
                    "link does not drain",
                ));
            }
            std::thread::sleep(Duration::from_millis(1));
        }
    }
    Ok(())
}
