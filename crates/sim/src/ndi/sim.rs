//! The NDI tracker simulator: [`NdiDevice`] behind a TCP listener (Vega, one host at a time) or
//! a pseudo-terminal standing in for the serial port.
//!
//! Two ways to run it: [`NdiSim::step`] processes what arrived by a given (virtual) time and
//! returns, so the world can drive it in lockstep; [`NdiSim::run`] loops `step` on a monotonic
//! clock until stopped (the CLI), and [`NdiSim::spawn`] does that on its own thread (tests).

use std::io;
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use otodrill_devices::TimeUs;

use super::device::NdiDevice;
use otodrill_drivers::ndi::link::{self, Pty};

enum Transport {
    Tcp {
        listener: TcpListener,
        client: Option<TcpStream>,
    },
    Pty(Pty),
}

/// The simulator: a device and its transport.
pub struct NdiSim {
    device: NdiDevice,
    transport: Transport,
    inbuf: Vec<u8>,
    outbuf: Vec<u8>,
    connections: u64,
}

impl NdiSim {
    /// Listens on `addr` (e.g. `127.0.0.1:8765`; port 0 picks one).
    pub fn tcp(addr: &str, device: NdiDevice) -> io::Result<Self> {
        let listener = TcpListener::bind(addr)?;
        listener.set_nonblocking(true)?;
        Ok(Self::with(
            device,
            Transport::Tcp {
                listener,
                client: None,
            },
        ))
    }

    /// Opens a pseudo-terminal; the host opens [`NdiSim::pty_path`] as its serial port.
    pub fn pty(device: NdiDevice) -> io::Result<Self> {
        Ok(Self::with(device, Transport::Pty(Pty::open()?)))
    }

    fn with(device: NdiDevice, transport: Transport) -> Self {
        Self {
            device,
            transport,
            inbuf: Vec::with_capacity(4096),
            outbuf: Vec::with_capacity(4096),
            connections: 0,
        }
    }

    pub fn local_addr(&self) -> Option<SocketAddr> {
        match &self.transport {
            Transport::Tcp { listener, .. } => listener.local_addr().ok(),
            Transport::Pty(_) => None,
        }
    }

    pub fn pty_path(&self) -> Option<&str> {
        match &self.transport {
            Transport::Pty(p) => Some(p.path()),
            Transport::Tcp { .. } => None,
        }
    }

    /// Where a host finds it: `HOST:PORT` or the pty path (the line the CLI prints).
    pub fn address(&self) -> String {
        match (&self.transport, self.local_addr()) {
            (Transport::Pty(p), _) => p.path().to_string(),
            (_, Some(a)) => a.to_string(),
            _ => String::new(),
        }
    }

    pub fn device(&self) -> &NdiDevice {
        &self.device
    }

    pub fn device_mut(&mut self) -> &mut NdiDevice {
        &mut self.device
    }

    /// Hosts that connected so far (TCP).
    pub fn connections(&self) -> u64 {
        self.connections
    }

    /// Accepts a host, reads what it sent, answers at `now`, sends what the link takes.
    pub fn step(&mut self, now: TimeUs) -> io::Result<()> {
        self.inbuf.clear();
        match &mut self.transport {
            Transport::Tcp { listener, client } => {
                if client.is_none() {
                    match listener.accept() {
                        Ok((s, _)) => {
                            s.set_nonblocking(true)?;
                            s.set_nodelay(true)?;
                            *client = Some(s);
                            self.connections += 1;
                            self.outbuf.clear();
                        }
                        Err(e) if e.kind() == io::ErrorKind::WouldBlock => {}
                        Err(e) => return Err(e),
                    }
                }
                let gone = match client.as_mut() {
                    Some(s) => link::read_nonblocking(s, &mut self.inbuf).is_err(),
                    None => false,
                };
                if gone {
                    *client = None; // host went away; wait for the next one
                    return Ok(());
                }
            }
            Transport::Pty(p) => {
                // EIO while no host has the slave open is normal on a pty.
                let _ = p.read_available(&mut self.inbuf);
            }
        }
        if !self.inbuf.is_empty() {
            self.device.receive(now, &self.inbuf, &mut self.outbuf);
        }
        self.flush()
    }

    fn flush(&mut self) -> io::Result<()> {
        if self.outbuf.is_empty() {
            return Ok(());
        }
        let n = match &mut self.transport {
            Transport::Tcp {
                client: Some(s), ..
            } => {
                use std::io::Write;
                match s.write(&self.outbuf) {
                    Ok(n) => n,
                    Err(e) if e.kind() == io::ErrorKind::WouldBlock => 0,
                    Err(_) => {
                        self.outbuf.clear();
                        if let Transport::Tcp { client, .. } = &mut self.transport {
                            *client = None;
                        }
                        return Ok(());
                    }
                }
            }
            Transport::Tcp { client: None, .. } => self.outbuf.len(),
            Transport::Pty(p) => p.write(&self.outbuf).unwrap_or(0),
        };
        self.outbuf.drain(..n.min(self.outbuf.len()));
        Ok(())
    }

    /// Runs in real time until `stop` is set or `duration` has passed; the device's clock
    /// starts at zero now.
    pub fn run(&mut self, stop: &AtomicBool, duration: Option<Duration>) -> io::Result<()> {
        let start = Instant::now();
        while !stop.load(Ordering::Relaxed) && duration.is_none_or(|d| start.elapsed() < d) {
            self.step(TimeUs(start.elapsed().as_micros() as i64))?;
            std::thread::sleep(Duration::from_micros(500));
        }
        Ok(())
    }

    /// Runs on its own thread until the handle is stopped or dropped.
    pub fn spawn(mut self) -> SimHandle<NdiSim> {
        let stop = Arc::new(AtomicBool::new(false));
        let flag = stop.clone();
        let join = std::thread::spawn(move || {
            let _ = self.run(&flag, None);
            self
        });
        SimHandle {
            stop,
            join: Some(join),
        }
    }
}

/// A simulator running on its own thread.
pub struct SimHandle<S> {
    stop: Arc<AtomicBool>,
    join: Option<JoinHandle<S>>,
}

impl<S> SimHandle<S> {
    /// Stops the thread and returns the simulator (for its counters).
    pub fn stop(mut self) -> Option<S> {
        self.stop.store(true, Ordering::Relaxed);
        self.join.take().and_then(|j| j.join().ok())
    }
}

impl<S> Drop for SimHandle<S> {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(j) = self.join.take() {
            let _ = j.join();
        }
    }
}

impl<S: Send + 'static> SimHandle<S> {
    /// Runs `body(&stop)` on a thread; `body` returns the simulator when `stop` is set.
    pub fn spawn_with(body: impl FnOnce(&AtomicBool) -> S + Send + 'static) -> Self {
        let stop = Arc::new(AtomicBool::new(false));
        let flag = stop.clone();
        let join = std::thread::spawn(move || body(&flag));
        Self {
            stop,
            join: Some(join),
        }
    }
}
