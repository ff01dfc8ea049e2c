//! The non-blocking UDP receive and the wait for a datagram the drivers and simulators share.

use std::io::{self, ErrorKind};
use std::net::{SocketAddr, UdpSocket};
use std::time::Duration;

use otodrill_devices::DeviceError;
use rustix::event::{PollFd, PollFlags, Timespec};

/// The next datagram waiting on a non-blocking `socket`, if any: `Ok(None)` when nothing is
/// waiting, retried when a signal interrupts the call, and any other error returned (e.g. an
/// ICMP error queued on the socket) for the caller to count.
pub fn recv_datagram(
    socket: &UdpSocket,
    buf: &mut [u8],
) -> io::Result<Option<(usize, SocketAddr)>> {
    loop {
        match socket.recv_from(buf) {
            Ok(r) => return Ok(Some(r)),
            Err(e) if e.kind() == ErrorKind::WouldBlock => return Ok(None),
            Err(e) if e.kind() == ErrorKind::Interrupted => continue,
            Err(e) => return Err(e),
        }
    }
}

/// Blocks up to `timeout` until `socket` has a datagram (or a pending error, which the next
/// read reports), without consuming it. `poll(2)` with a nanosecond timeout: a socket read
/// timeout would round to the kernel's tick (up to 4 ms), a whole cycle's jitter to a
/// controller that paces itself by this wait.
pub fn wait_readable(socket: &UdpSocket, timeout: Duration) -> Result<bool, DeviceError> {
    let timeout = Timespec::try_from(timeout).unwrap_or(Timespec {
        tv_sec: i64::MAX,
        tv_nsec: 0,
    });
    let mut fds = [PollFd::new(socket, PollFlags::IN)];
    match rustix::event::poll(&mut fds, Some(&timeout)) {
        Ok(n) => Ok(n > 0),
        Err(rustix::io::Errno::INTR) => Ok(false),
        Err(e) => Err(DeviceError::Io(e.to_string())),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nothing_waiting_then_a_datagram() {
        let rx = UdpSocket::bind("127.0.0.1:0").unwrap();
        rx.set_nonblocking(true).unwrap();
        let mut buf = [0u8; 16];
        assert!(recv_datagram(&rx, &mut buf).unwrap().is_none());
        let tx = UdpSocket::bind("127.0.0.1:0").unwrap();
        tx.send_to(b"abc", rx.local_addr().unwrap()).unwrap();
        let start = std::time::Instant::now();
        let got = loop {
            if let Some(r) = recv_datagram(&rx, &mut buf).unwrap() {
                break r;
            }
            assert!(
                start.elapsed().as_secs() < 2,
                "loopback datagram never arrived"
            );
        };
        assert_eq!((got.0, got.1), (3, tx.local_addr().unwrap()));
        assert_eq!(&buf[..3], b"abc");
    }
}
