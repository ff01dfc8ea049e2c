//! RSI round trip on loopback: from a `<Rob>` datagram's arrival at the server to its `<Sen>`
//! reply leaving, over at least 100 000 unpaced cycles, median and p99.9.
//!
//! The server runs on its own thread as a real-time loop would: `wait_readable`, then `poll`
//! (read, decode, encode, `send_to`) and `servo`. "Server" time is measured from the moment
//! `wait_readable` returns (the datagram is in the socket) to `poll` returning (the reply has
//! been handed to the kernel). "Round trip" is the robot side's send-to-reply time, which adds
//! both loopback traversals and the thread wake-ups. Set `RSI_BENCH_BUSY=1` to keep one more
//! thread spinning (the other core busy); `RSI_BENCH_CYCLES` overrides the count.
//! Nothing is gated on the numbers: this machine's kernel is not real-time.

use std::net::UdpSocket;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use nalgebra::Vector3;
use otodrill_devices::{Robot, RobotCommand, TimeUs};
use otodrill_drivers::rsi::{RsiConfig, RsiServer};
use otodrill_protocols::rsi::{Ipoc, KukaPose, Rob, encode_rob};

fn summary(name: &str, mut ns: Vec<u64>) {
    ns.sort_unstable();
    let q = |p: f64| ns[((ns.len() as f64 - 1.0) * p).round() as usize] as f64 / 1000.0;
    println!(
        "{name:<34} n={:>7}  median {:>7.1} us  p99 {:>7.1} us  p99.9 {:>7.1} us  max {:>8.1} us",
        ns.len(),
        q(0.5),
        q(0.99),
        q(0.999),
        q(1.0)
    );
}

fn main() {
    // `cargo bench` passes --bench; `cargo test --benches` runs this too: keep that short.
    let quick = !std::env::args().any(|a| a == "--bench");
    let cycles: usize = std::env::var("RSI_BENCH_CYCLES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(if quick { 1_000 } else { 100_000 });
    let busy = std::env::var("RSI_BENCH_BUSY").is_ok_and(|v| v == "1");
    let done = Arc::new(AtomicBool::new(false));
    let spinner = busy.then(|| {
        let done = done.clone();
        std::thread::spawn(move || {
            let mut x = 0u64;
            while !done.load(Ordering::Relaxed) {
                x = x.wrapping_mul(6364136223846793005).wrapping_add(1);
                std::hint::black_box(x);
            }
        })
    });

    let mut server = RsiServer::bind("127.0.0.1:0", RsiConfig::default()).expect("bind server");
    let to = server.local_addr().expect("server address");
    let t0 = Instant::now();
    let server_thread = std::thread::spawn(move || {
        let mut ns = Vec::with_capacity(cycles);
        let step = RobotCommand::Step {
            translation_mm: Vector3::new(0.01, 0.0, 0.0),
            rotation_rad: Vector3::new(0.0, 0.0, 1e-5),
        };
        while ns.len() < cycles {
            match server.wait_readable(Duration::from_secs(2)) {
                Ok(true) => {}
                _ => break,
            }
            let arrived = Instant::now();
            let now = TimeUs(t0.elapsed().as_micros() as i64);
            let _ = server.poll(now);
            ns.push(arrived.elapsed().as_nanos() as u64);
            let _ = server.servo(now, step);
        }
        (ns, server.stats())
    });

    let robot = UdpSocket::bind("127.0.0.1:0").expect("bind robot");
    robot
        .set_read_timeout(Some(Duration::from_secs(2)))
        .expect("timeout");
    let mut rob = Rob {
        actual_pose: Some(KukaPose {
            xyz_mm: [540.4, 0.0, 915.0],
            abc_rad: [std::f64::consts::PI, 0.0, std::f64::consts::PI],
        }),
        setpoint_pose: Some(KukaPose::default()),
        actual_axes_rad: Some([0.0, -1.57, 1.57, 0.0, 1.57, 0.0]),
        setpoint_axes_rad: Some([0.0, -1.57, 1.57, 0.0, 1.57, 0.0]),
        delay: Some(0),
        ..Rob::default()
    };
    let mut out = [0u8; 1024];
    let mut inb = [0u8; 1024];
    let mut rtt = Vec::with_capacity(cycles);
    for i in 0..cycles {
        rob.ipoc = Ipoc::from_value(1_000_000 + i as u64);
        let n = encode_rob(&rob, 4, &mut out).expect("encode");
        let sent = Instant::now();
        robot.send_to(&out[..n], to).expect("send");
        if robot.recv_from(&mut inb).is_err() {
            eprintln!("no reply at cycle {i}");
            break;
        }
        rtt.push(sent.elapsed().as_nanos() as u64);
    }
    let (server_ns, stats) = server_thread.join().expect("server thread");
    done.store(true, Ordering::Relaxed);
    if let Some(s) = spinner {
        let _ = s.join();
    }
    println!(
        "RSI loopback, {} cycles, unpaced, busy spinner: {busy}; server stats: received {} replied {} late {} malformed {}",
        cycles, stats.received, stats.replied, stats.late, stats.malformed
    );
    summary("arrival -> reply sent (server)", server_ns);
    summary("robot send -> reply received (RTT)", rtt);
}
