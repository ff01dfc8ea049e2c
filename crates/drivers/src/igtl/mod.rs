//! OpenIGTLink over TCP, default port 18944 (see `docs/devices/openigtlink.md`): a server that
//! accepts any number of clients and sends them TRANSFORM and STATUS messages (as PLUS does),
//! and a client that connects and receives. Both are non-blocking: `poll` reads what arrived
//! and returns.
//!
//! The server answers queries (`query.md` of the OpenIGTLink specification):
//! `GET_TRANS`/`GET_TRANSFOR`/`GET_TRANSFORM` with the newest TRANSFORM of the device name
//! asked for (every device when the name is empty, a
//! STATUS "not found" when there is none); `GET_STATUS` with the newest STATUS; `STT_<type>`
//! and `STP_<type>` with `RTS_<type>` status 0, and they start and stop the broadcast to that
//! client; any other `GET_` with a STATUS "unknown instruction".
//!
//! Faults: a bad CRC, a wrong-size or NaN body, an oversize body are typed errors, counted and
//! logged, and the stream continues with the next message. A header that does not parse leaves
//! no way to find the next message, so that connection is closed (the client reconnects). A
//! client whose socket stops taking data (over `max_pending_bytes` queued) is dropped.

use std::collections::BTreeMap;
use std::io::{self, Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream, ToSocketAddrs};
use std::time::{Duration, Instant};

use otodrill_devices::DeviceError;
use otodrill_protocols::igtl::{
    self, Body, DecoderConfig, IgtlError, Message, Query, QueryKind, StatusBody, StatusCode,
    StreamDecoder, Timestamp,
};

use crate::faults::{FaultKind, FaultLog};

/// The OpenIGTLink default port (Slicer, PLUS).
pub const DEFAULT_PORT: u16 = 18944;

fn fault_kind(e: &IgtlError) -> FaultKind {
    match e {
        IgtlError::Truncated { .. } => FaultKind::Truncated,
        IgtlError::Oversize { .. } => FaultKind::Oversize,
        IgtlError::BadCrc { .. } => FaultKind::BadCrc,
        IgtlError::NonFinite(_) => FaultKind::NonFinite,
        _ => FaultKind::Garbage,
    }
}

/// Errors after which the stream cannot find the next message.
fn fatal(e: &IgtlError) -> bool {
    matches!(
        e,
        IgtlError::UnknownVersion(_) | IgtlError::Garbage("type name" | "device name")
    )
}

/// What a read of a client's socket found.
struct ReadOutcome {
    /// The peer is still connected.
    open: bool,
    /// Bytes read.
    bytes: usize,
}

/// Reads what is available into the decoder, at most `limit` bytes (the rest waits for the
/// next poll, so one client's burst cannot hold up the others).
fn read_into(
    stream: &mut TcpStream,
    decoder: &mut StreamDecoder,
    limit: usize,
) -> io::Result<ReadOutcome> {
    let mut chunk = [0u8; 16 * 1024];
    let mut bytes = 0;
    while bytes < limit {
        let room = chunk.len().min(limit - bytes);
        match stream.read(chunk.get_mut(..room).unwrap_or(&mut [])) {
            Ok(0) => return Ok(ReadOutcome { open: false, bytes }),
            Ok(n) => {
                decoder.push(chunk.get(..n).unwrap_or(&[]));
                bytes += n;
            }
            Err(e) if e.kind() == io::ErrorKind::WouldBlock => break,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(ReadOutcome { open: true, bytes })
}

/// Writes as much of `pending` as the socket takes now; the bytes written.
fn flush(stream: &mut TcpStream, pending: &mut Vec<u8>) -> io::Result<usize> {
    let mut written = 0;
    while written < pending.len() {
        match stream.write(pending.get(written..).unwrap_or(&[])) {
            Ok(0) => return Err(io::Error::new(io::ErrorKind::WriteZero, "peer closed")),
            Ok(n) => written += n,
            Err(e) if e.kind() == io::ErrorKind::WouldBlock => break,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
            Err(e) => {
                pending.drain(..written);
                return Err(e);
            }
        }
    }
    pending.drain(..written);
    Ok(written)
}

/// A STATUS message.
pub fn status_message(
    device: &str,
    timestamp: Timestamp,
    code: StatusCode,
    error_name: &str,
    text: &str,
) -> Message {
    Message::new(
        device,
        timestamp,
        Body::Status(StatusBody {
            code,
            subcode: 0,
            error_name: error_name.chars().take(20).collect(),
            message: text.into(),
        }),
    )
}

/// A system-file tool name as a PLUS frame name: `robot-base` -> `RobotBase`.
pub fn plus_name(name: &str) -> String {
    name.split(|c: char| !c.is_ascii_alphanumeric())
        .filter(|p| !p.is_empty())
        .map(|p| {
            let mut c = p.chars();
            c.next().map_or(String::new(), |f| {
                f.to_ascii_uppercase().to_string() + c.as_str()
            })
        })
        .collect()
}

/// Server settings.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ServerConfig {
    pub decoder: DecoderConfig,
    /// Bytes queued for one client before it is dropped (1 MiB).
    pub max_pending_bytes: usize,
    /// Clients served at once (16). A client beyond them takes the place of the one that has
    /// been idle longest, so a new one always gets in.
    pub max_clients: usize,
    /// Bytes read from one client per poll (64 KiB); the rest waits for the next poll.
    pub max_read_per_poll: usize,
    /// How long a client may leave queued bytes unread before it is closed (2 s).
    pub max_stall: Duration,
}

impl Default for ServerConfig {
    fn default() -> Self {
        Self {
            // Clients send queries and short commands; a body over 1 MiB is skipped unread.
            decoder: DecoderConfig {
                max_body_size: 1 << 20,
                ..DecoderConfig::default()
            },
            max_pending_bytes: 1 << 20,
            max_clients: 16,
            max_read_per_poll: 64 << 10,
            max_stall: Duration::from_secs(2),
        }
    }
}

struct Peer {
    stream: TcpStream,
    addr: SocketAddr,
    decoder: StreamDecoder,
    pending: Vec<u8>,
    streaming: bool,
    /// When bytes last went either way.
    last_active: Instant,
    /// Since when queued bytes wait without the client reading any.
    stalled_since: Option<Instant>,
}

/// What a server poll saw.
#[derive(Debug, Clone, PartialEq)]
pub enum ServerEvent {
    Connected(SocketAddr),
    Disconnected(SocketAddr),
    /// A message that is not a query the server answered itself.
    Received(SocketAddr, Message),
}

/// An OpenIGTLink server.
pub struct IgtlServer {
    listener: TcpListener,
    config: ServerConfig,
    peers: Vec<Peer>,
    /// Newest message per (type, device name), for GET_ queries.
    latest: BTreeMap<(String, String), Message>,
    faults: FaultLog,
    sent: u64,
}

impl IgtlServer {
    /// Listens on `addr` (`127.0.0.1:18944`; loopback unless told otherwise).
    pub fn bind(addr: &str, config: ServerConfig) -> Result<Self, DeviceError> {
        let listener =
            TcpListener::bind(addr).map_err(|e| DeviceError::Io(format!("{addr}: {e}")))?;
        listener
            .set_nonblocking(true)
            .map_err(|e| DeviceError::Io(e.to_string()))?;
        Ok(Self {
            listener,
            config,
            peers: Vec::new(),
            latest: BTreeMap::new(),
            faults: FaultLog::new(),
            sent: 0,
        })
    }

    pub fn local_addr(&self) -> io::Result<SocketAddr> {
        self.listener.local_addr()
    }

    pub fn clients(&self) -> usize {
        self.peers.len()
    }

    /// Messages sent (per client).
    pub fn sent(&self) -> u64 {
        self.sent
    }

    pub fn faults(&self) -> &FaultLog {
        &self.faults
    }

    pub fn faults_mut(&mut self) -> &mut FaultLog {
        &mut self.faults
    }

    /// Accepts clients, reads and answers their messages, sends what is queued.
    pub fn poll(&mut self) -> Vec<ServerEvent> {
        let mut events = Vec::new();
        // Bounded, like the reads: a flood of connections waits in the listen queue.
        for _ in 0..self.config.max_clients.max(1) {
            match self.listener.accept() {
                Ok((stream, addr)) => self.admit(stream, addr, &mut events),
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => break,
                Err(e) => {
                    self.faults.record(FaultKind::Io, e.to_string());
                    break;
                }
            }
        }
        let mut i = 0;
        while i < self.peers.len() {
            let keep = self.serve(i, &mut events);
            if keep {
                i += 1;
            } else {
                let p = self.peers.swap_remove(i);
                events.push(ServerEvent::Disconnected(p.addr));
            }
        }
        events
    }

    /// Serves a new client; when full, the client idle longest makes room for it.
    fn admit(&mut self, stream: TcpStream, addr: SocketAddr, events: &mut Vec<ServerEvent>) {
        if stream.set_nonblocking(true).is_err() {
            return;
        }
        if self.peers.len() >= self.config.max_clients {
            let idlest = (0..self.peers.len()).min_by_key(|&i| self.peers[i].last_active);
            let Some(old) = idlest.map(|i| self.peers.swap_remove(i)) else {
                return; // max_clients is 0
            };
            self.faults.record(
                FaultKind::Io,
                format!("{}: closed, idle longest, for {addr}", old.addr),
            );
            let _ = old.stream.shutdown(std::net::Shutdown::Both);
            events.push(ServerEvent::Disconnected(old.addr));
        }
        let _ = stream.set_nodelay(true);
        self.peers.push(Peer {
            stream,
            addr,
            decoder: StreamDecoder::new(self.config.decoder),
            pending: Vec::new(),
            streaming: true,
            last_active: Instant::now(),
            stalled_since: None,
        });
        events.push(ServerEvent::Connected(addr));
    }

    /// Writes what is queued for client `i`; whether it stays (it fails, or it has left bytes
    /// unread for longer than `max_stall`: closed).
    fn send_pending(&mut self, i: usize, now: Instant) -> bool {
        let max_stall = self.config.max_stall;
        let Some(p) = self.peers.get_mut(i) else {
            return false;
        };
        match flush(&mut p.stream, &mut p.pending) {
            Ok(n) => {
                if n > 0 {
                    p.last_active = now;
                }
                p.stalled_since = match (p.pending.is_empty(), n) {
                    (true, _) => None,
                    (false, 0) => Some(p.stalled_since.unwrap_or(now)),
                    (false, _) => Some(now),
                };
                if p.stalled_since
                    .is_some_and(|t| now.duration_since(t) > max_stall)
                {
                    let m = format!("{}: reads nothing for {max_stall:?}, closed", p.addr);
                    self.faults.record(FaultKind::Io, m);
                    return false;
                }
                true
            }
            Err(e) => {
                let m = format!("{}: {e}", p.addr);
                self.faults.record(FaultKind::Io, m);
                false
            }
        }
    }

    fn serve(&mut self, i: usize, events: &mut Vec<ServerEvent>) -> bool {
        let limit = self.config.max_read_per_poll;
        let now = Instant::now();
        let Some(p) = self.peers.get_mut(i) else {
            return false;
        };
        let open = match read_into(&mut p.stream, &mut p.decoder, limit) {
            Ok(r) => {
                if r.bytes > 0 {
                    p.last_active = now;
                }
                r.open
            }
            Err(e) => {
                self.faults
                    .record(FaultKind::Io, format!("{}: {e}", p.addr));
                false
            }
        };
        let addr = p.addr;
        let mut incoming = Vec::new();
        let mut close = !open;
        while let Some(r) = p.decoder.next_message() {
            match r {
                Ok(m) => incoming.push(m),
                Err(e) => {
                    self.faults.record(fault_kind(&e), format!("{addr}: {e}"));
                    if fatal(&e) {
                        close = true;
                        break;
                    }
                }
            }
        }
        for m in incoming {
            if let Some(replies) = self.answer(i, &m) {
                for r in replies {
                    self.queue(i, &r);
                }
            } else {
                events.push(ServerEvent::Received(addr, m));
            }
        }
        !close && self.send_pending(i, now)
    }

    /// The server's own answer to a query, or `None` for other messages.
    fn answer(&mut self, i: usize, m: &Message) -> Option<Vec<Message>> {
        let Body::Query(q) = &m.body else {
            return None;
        };
        let ts = m.timestamp;
        let target = q.target_type().to_string();
        let target = if target == "TRANSFORM" || target.starts_with("TRANSF") {
            "TRANSFORM".to_string()
        } else {
            target
        };
        Some(match q.kind {
            QueryKind::Get => {
                let found: Vec<Message> = self
                    .latest
                    .iter()
                    .filter(|((t, name), _)| {
                        *t == target && (m.device_name.is_empty() || *name == m.device_name)
                    })
                    .map(|(_, msg)| msg.clone())
                    .collect();
                if !found.is_empty() {
                    found
                } else if target == "TRANSFORM" || target == "STATUS" {
                    vec![status_message(
                        &m.device_name,
                        ts,
                        StatusCode::NOT_FOUND,
                        "NOT_FOUND",
                        &format!("no {target} for {:?}", m.device_name),
                    )]
                } else {
                    vec![status_message(
                        &m.device_name,
                        ts,
                        StatusCode(12),
                        "UNKNOWN_INSTRUCTION",
                        &format!("GET_{} is not served here", q.target),
                    )]
                }
            }
            QueryKind::Start | QueryKind::Stop => {
                if let Some(p) = self.peers.get_mut(i) {
                    p.streaming = q.kind == QueryKind::Start;
                }
                vec![Message::new(
                    &m.device_name,
                    ts,
                    Body::Query(Query {
                        kind: QueryKind::Ready,
                        target: q.target.clone(),
                        content: vec![0],
                    }),
                )]
            }
            QueryKind::Ready => Vec::new(),
        })
    }

    fn queue(&mut self, i: usize, m: &Message) {
        let mut bytes = Vec::new();
        if let Err(e) = igtl::encode(m, &mut bytes) {
            self.faults
                .record(FaultKind::Garbage, format!("encode: {e}"));
            return;
        }
        self.queue_bytes(i, &bytes);
    }

    fn queue_bytes(&mut self, i: usize, bytes: &[u8]) {
        let max = self.config.max_pending_bytes;
        if let Some(p) = self.peers.get_mut(i) {
            if p.pending.len() + bytes.len() > max {
                // A client that does not read is not allowed to hold memory forever.
                self.faults.record(
                    FaultKind::Io,
                    format!("{}: over {max} bytes queued, dropping it", p.addr),
                );
                let _ = p.stream.shutdown(std::net::Shutdown::Both);
                return;
            }
            p.pending.extend_from_slice(bytes);
            self.sent += 1;
        }
    }

    /// Sends `m` to every streaming client and keeps it as the newest of its type and name.
    pub fn broadcast(&mut self, m: &Message) -> Result<(), IgtlError> {
        let mut bytes = Vec::new();
        igtl::encode(m, &mut bytes)?;
        let type_name = match &m.body {
            Body::Transform(_) => "TRANSFORM",
            Body::Status(_) => "STATUS",
            Body::Position(_) => "POSITION",
            Body::String(_) => "STRING",
            Body::Point(_) => "POINT",
            _ => "",
        };
        if !type_name.is_empty() {
            self.latest
                .insert((type_name.to_string(), m.device_name.clone()), m.clone());
        }
        for i in 0..self.peers.len() {
            if self.peers.get(i).is_some_and(|p| p.streaming) {
                self.queue_bytes(i, &bytes);
            }
        }
        let now = Instant::now();
        for p in self.peers.iter_mut() {
            if flush(&mut p.stream, &mut p.pending).is_ok_and(|n| n > 0) {
                p.last_active = now;
            }
        }
        Ok(())
    }

    /// Forgets the newest TRANSFORM of `device` (a tool that went missing is not served by
    /// GET_TRANS any more).
    pub fn forget(&mut self, type_name: &str, device: &str) {
        self.latest
            .remove(&(type_name.to_string(), device.to_string()));
    }
}

/// Bytes a client reads per poll at most.
const CLIENT_READ_PER_POLL: usize = 4 << 20;

/// An OpenIGTLink client: connects, receives, sends; reconnects after the server closes.
pub struct IgtlClient {
    addr: SocketAddr,
    stream: Option<TcpStream>,
    decoder: StreamDecoder,
    config: DecoderConfig,
    pending: Vec<u8>,
    faults: FaultLog,
    latest: BTreeMap<String, Message>,
    last_attempt: Option<Instant>,
    received: u64,
}

impl IgtlClient {
    /// Connects to `addr` (`HOST:PORT`), waiting up to `timeout`.
    pub fn connect(
        addr: &str,
        timeout: Duration,
        config: DecoderConfig,
    ) -> Result<Self, DeviceError> {
        let addr = addr
            .to_socket_addrs()
            .map_err(|e| DeviceError::Io(format!("{addr}: {e}")))?
            .next()
            .ok_or_else(|| DeviceError::Io(format!("{addr}: no address")))?;
        let mut c = Self {
            addr,
            stream: None,
            decoder: StreamDecoder::new(config),
            config,
            pending: Vec::new(),
            faults: FaultLog::new(),
            latest: BTreeMap::new(),
            last_attempt: None,
            received: 0,
        };
        c.open(timeout)?;
        Ok(c)
    }

    fn open(&mut self, timeout: Duration) -> Result<(), DeviceError> {
        self.last_attempt = Some(Instant::now());
        let s = TcpStream::connect_timeout(&self.addr, timeout)
            .map_err(|e| DeviceError::Io(format!("{}: {e}", self.addr)))?;
        s.set_nonblocking(true)
            .map_err(|e| DeviceError::Io(e.to_string()))?;
        let _ = s.set_nodelay(true);
        self.stream = Some(s);
        self.decoder = StreamDecoder::new(self.config);
        Ok(())
    }

    pub fn connected(&self) -> bool {
        self.stream.is_some()
    }

    pub fn faults(&self) -> &FaultLog {
        &self.faults
    }

    pub fn received(&self) -> u64 {
        self.received
    }

    /// The newest message received for `device`.
    pub fn latest(&self, device: &str) -> Option<&Message> {
        self.latest.get(device)
    }

    fn drop_link(&mut self, why: String) {
        self.faults.record(FaultKind::Io, why);
        self.stream = None;
        self.pending.clear();
    }

    /// The messages that arrived since the last poll. A bad message is counted and logged in
    /// [`IgtlClient::faults`] and skipped; after the server closed the connection, one
    /// reconnect is tried per second (each try waits at most 100 ms).
    pub fn poll(&mut self) -> Result<Vec<Message>, DeviceError> {
        if self.stream.is_none() {
            let due = self
                .last_attempt
                .is_none_or(|t| t.elapsed() >= Duration::from_secs(1));
            if !due || self.open(Duration::from_millis(100)).is_err() {
                return Err(DeviceError::NotConnected);
            }
        }
        let mut out = Vec::new();
        let Some(s) = self.stream.as_mut() else {
            return Err(DeviceError::NotConnected);
        };
        let open = read_into(s, &mut self.decoder, CLIENT_READ_PER_POLL).map(|r| r.open);
        let flushed = flush(s, &mut self.pending);
        let mut close = None;
        while let Some(r) = self.decoder.next_message() {
            match r {
                Ok(m) => {
                    self.received += 1;
                    self.latest.insert(m.device_name.clone(), m.clone());
                    out.push(m);
                }
                Err(e) => {
                    self.faults.record(fault_kind(&e), e.to_string());
                    if fatal(&e) {
                        close = Some(format!("unparseable header ({e}): closing"));
                        break;
                    }
                }
            }
        }
        match (open, flushed) {
            (Ok(true), Ok(_)) => {}
            (Ok(false), _) => close = Some("server closed the connection".into()),
            (Err(e), _) | (_, Err(e)) => close = Some(e.to_string()),
        }
        if let Some(why) = close {
            self.drop_link(why);
        }
        Ok(out)
    }

    /// Queues `m` and sends what the socket takes now.
    pub fn send(&mut self, m: &Message) -> Result<(), DeviceError> {
        igtl::encode(m, &mut self.pending).map_err(|e| DeviceError::Protocol(e.to_string()))?;
        let Some(s) = self.stream.as_mut() else {
            return Err(DeviceError::NotConnected);
        };
        if let Err(e) = flush(s, &mut self.pending) {
            self.drop_link(e.to_string());
            return Err(DeviceError::Io("send failed".into()));
        }
        Ok(())
    }
}
