//! The OpenIGTLink server under load, over real sockets on loopback: a client's burst costs
//! the others nothing, idle connections cannot lock a new client out, and a client that reads
//! nothing is closed.

use std::io::Write;
use std::net::TcpStream;
use std::time::{Duration, Instant};

use nalgebra::Isometry3;
use otodrill_drivers::igtl::{IgtlClient, IgtlServer, ServerConfig, ServerEvent};
use otodrill_protocols::igtl::{
    self, Body, DecoderConfig, Message, StringBody, Timestamp, TransformBody,
};

const DEADLINE: Duration = Duration::from_secs(20);

fn transform() -> Message {
    let pose = Isometry3::translation(1.0, 2.0, 3.0);
    Message::new(
        "StylusToTracker",
        Timestamp(0),
        Body::Transform(TransformBody::from_isometry(&pose)),
    )
}

fn string(text: &str) -> Vec<u8> {
    let m = Message::new(
        "Note",
        Timestamp(0),
        Body::String(StringBody {
            encoding: 3,
            text: text.into(),
        }),
    );
    let mut out = Vec::new();
    igtl::encode(&m, &mut out).unwrap();
    out
}

fn bind(config: ServerConfig) -> (IgtlServer, String) {
    let s = IgtlServer::bind("127.0.0.1:0", config).unwrap();
    let a = s.local_addr().unwrap().to_string();
    (s, a)
}

fn wait_clients(s: &mut IgtlServer, n: usize) {
    let start = Instant::now();
    while s.clients() != n && start.elapsed() < DEADLINE {
        s.poll();
        std::thread::sleep(Duration::from_millis(2));
    }
    assert_eq!(s.clients(), n);
}

#[test]
fn a_burst_of_8_mb_from_one_client_holds_up_no_other_clients_transforms() {
    let (mut s, addr) = bind(ServerConfig::default());
    let mut viewer = IgtlClient::connect(&addr, DEADLINE, DecoderConfig::default()).unwrap();
    let mut flood = TcpStream::connect(&addr).unwrap();
    wait_clients(&mut s, 2);
    let n = (8 << 20) / string("x").len();
    let burst = string("x").repeat(n);
    // The flooding client stays connected (closing with unread bytes would reset the stream).
    let writer = std::thread::spawn(move || flood.write_all(&burst).map(|()| flood));
    let (mut slowest, mut received, mut events) = (Duration::ZERO, 0, 0);
    let start = Instant::now();
    while start.elapsed() < Duration::from_secs(3) {
        let t = Instant::now();
        let received_by_server = s.poll().into_iter();
        events += received_by_server
            .filter(|e| matches!(e, ServerEvent::Received(..)))
            .count();
        s.broadcast(&transform()).unwrap();
        slowest = slowest.max(t.elapsed());
        received += viewer.poll().map_or(0, |m| m.len());
        std::thread::sleep(Duration::from_millis(1));
    }
    let _flood = writer.join().unwrap().expect("the burst was read");
    assert_eq!(events, n, "every message of the burst was decoded");
    // A poll reads at most 64 KiB of one client: a few ms, where it once stalled for 13 s.
    assert!(
        slowest < Duration::from_millis(200),
        "slowest poll {slowest:?}"
    );
    assert!(
        received > 500,
        "the viewer's transforms kept coming: {received}"
    );
}

#[test]
fn sixteen_idle_connections_do_not_lock_a_new_client_out() {
    let (mut s, addr) = bind(ServerConfig::default());
    let idle: Vec<TcpStream> = (0..16)
        .map(|_| TcpStream::connect(&addr).unwrap())
        .collect();
    wait_clients(&mut s, 16);
    std::thread::sleep(Duration::from_millis(20));
    let mut viewer = IgtlClient::connect(&addr, DEADLINE, DecoderConfig::default()).unwrap();
    let start = Instant::now();
    let mut got = Vec::new();
    while got.is_empty() && start.elapsed() < DEADLINE {
        s.poll();
        s.broadcast(&transform()).unwrap();
        got.extend(viewer.poll().unwrap_or_default());
        std::thread::sleep(Duration::from_millis(2));
    }
    assert!(!got.is_empty(), "the new client is served");
    assert_eq!(s.clients(), 16, "the idlest connection made room");
    drop(idle);
}

#[test]
fn a_client_that_reads_nothing_is_closed_after_the_stall_limit() {
    let config = ServerConfig {
        max_pending_bytes: 256 << 20,
        max_stall: Duration::from_millis(200),
        ..ServerConfig::default()
    };
    let (mut s, addr) = bind(config);
    let _deaf = TcpStream::connect(&addr).unwrap();
    wait_clients(&mut s, 1);
    let big = Message::new(
        "Note",
        Timestamp(0),
        Body::String(StringBody {
            encoding: 3,
            text: "y".repeat(60_000),
        }),
    );
    let start = Instant::now();
    while s.clients() > 0 && start.elapsed() < DEADLINE {
        s.broadcast(&big).unwrap();
        s.poll();
        std::thread::sleep(Duration::from_millis(1));
    }
    assert_eq!(
        s.clients(),
        0,
        "closed once its socket buffers filled and it stalled"
    );
    assert!(start.elapsed() < Duration::from_secs(10));
}
