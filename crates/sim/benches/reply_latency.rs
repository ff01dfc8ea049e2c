//! The workstation's reply latency to the robot controller, telemetry off and on:
//! `cargo bench -p otodrill-sim --bench reply_latency`.
//!
//! For each system the simulated controller (KUKA RSI or MELFA MXT) and tracker (DTrack or NDI)
//! run in real time on loopback on one world; the workstation connects through the device
//! factory as `otodrill run` does and runs the control loop (`virtual_time::run` over the
//! real-time link) drilling the lateral block. The controller measures each reply from its
//! message leaving to the workstation's answer arriving, as the real one judges it (RSI: the
//! `<Sen>` for the `<Rob>`; MXT: the first command after a monitor packet). "Off": no recording,
//! no stream. "On": the loop recorded to MCAP through the recorder's thread and streamed over
//! OpenIGTLink to a connected client that reads everything. The robot's thread answers the
//! controller whatever the loop and telemetry do, so both should match.
//!
//! `REPLY_BENCH_S` sets the seconds per run (default 20; 2 under `cargo test --benches`).
//! Nothing is gated on the numbers: this machine's kernel is not real-time.

use std::net::UdpSocket;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use otodrill_devices::TimeUs;
use otodrill_drivers::igtl::{IgtlClient, IgtlServer, ServerConfig};
use otodrill_formats::markups::Trajectory;
use otodrill_formats::system::{RobotKind, SystemConfig, TrackerKind};
use otodrill_protocols::igtl::DecoderConfig;
use otodrill_runtime::connect;
use otodrill_runtime::cycle::ControlLoop;
use otodrill_runtime::igtl_stream::{self, IgtlThread, LoopView, Streamed};
use otodrill_runtime::realtime::{Realtime, Spindle};
use otodrill_runtime::record::{CycleRecorder, Recorder};
use otodrill_runtime::recorder_thread::{self, RecorderThread};
use otodrill_runtime::virtual_time::{run, steady_operator};
use otodrill_sim::link::SPINDLE_RPM;
use otodrill_sim::serve::{self, RobotEnd};
use otodrill_world::phantom::lateral_block;
use otodrill_world::seam::SharedWorld;
use otodrill_world::world::World;

#[path = "../tests/common/mod.rs"]
mod common;

fn free_udp_port() -> u16 {
    UdpSocket::bind("127.0.0.1:0")
        .and_then(|s| s.local_addr())
        .map(|a| a.port())
        .expect("a free port")
}

/// The devices of `cfg` simulated on `world`, and the workstation's link to them.
fn connect_devices(
    cfg: &SystemConfig,
    world: &SharedWorld,
    stop: &Arc<AtomicBool>,
) -> (Realtime, std::thread::JoinHandle<RobotEnd>) {
    let served = |at: &str| serve::robot(cfg, world.clone(), at, stop.clone(), None).unwrap();
    let (robot, sim_robot) = match cfg.robot.kind {
        RobotKind::KukaRsi => {
            let port = free_udp_port();
            let r = connect::robot(&format!("kuka-rsi://127.0.0.1:{port}"), cfg).unwrap();
            (r, served(&format!("127.0.0.1:{port}")))
        }
        RobotKind::MelfaMxt => {
            let s = served("127.0.0.1:0");
            (
                connect::robot(&format!("melfa://{}", s.address), cfg).unwrap(),
                s,
            )
        }
    };
    let track = |at: &str| serve::tracker(cfg, world.clone(), at, stop.clone(), None).unwrap();
    let tracker = match cfg.tracker.kind {
        TrackerKind::Dtrack => {
            let port = free_udp_port();
            let t = connect::tracker(&format!("dtrack://127.0.0.1:{port}"), cfg).unwrap();
            let _ = track(&format!("127.0.0.1:{port}"));
            t
        }
        TrackerKind::Ndi => {
            let s = track("127.0.0.1:0");
            connect::tracker(&format!("ndi-tcp://{}", s.address), cfg).unwrap()
        }
    };
    let mut link = Realtime::new(robot, tracker, Spindle::new(0));
    link.handshake(Duration::from_secs(5))
        .expect("the controller answers");
    (link, sim_robot.thread)
}

/// A client that reads the stream until `stop`; the messages it received.
fn reading_client(addr: String, stop: Arc<AtomicBool>) -> std::thread::JoinHandle<u64> {
    std::thread::spawn(move || {
        let mut c = IgtlClient::connect(&addr, Duration::from_secs(2), DecoderConfig::default())
            .expect("the stream accepts a client");
        while !stop.load(Ordering::Relaxed) {
            let _ = c.poll();
            std::thread::sleep(Duration::from_millis(5));
        }
        c.received()
    })
}

fn bench(system: &str, telemetry: bool, seconds: f64) {
    let cfg = SystemConfig::from_embedded(system)
        .and_then(Result::ok)
        .expect("an embedded system");
    let ready = common::ready(system, 1);
    let mut world = World::from_system(&cfg, 1).expect("a world");
    world.mount(lateral_block());
    world.spindle_mut().set(SPINDLE_RPM);
    let world = SharedWorld::new(world);
    let stop = Arc::new(AtomicBool::new(false));
    let (link, sim_robot) = connect_devices(&cfg, &world, &stop);

    let mut lp = ControlLoop::new(ready.config, ready.setup.clone(), common::prepared()).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let mut recorder = telemetry.then(|| {
        let path = dir.path().join("bench.mcap");
        let r = Recorder::create(&path, lp.config(), lp.setup(), lp.procedure()).unwrap();
        RecorderThread::spawn(r, recorder_thread::DEFAULT_CAPACITY)
    });
    let client_stop = Arc::new(AtomicBool::new(false));
    let (stream, client) = if telemetry {
        let server = IgtlServer::bind("127.0.0.1:0", ServerConfig::default()).unwrap();
        let addr = server.local_addr().unwrap().to_string();
        let thread = IgtlThread::spawn(server, igtl_stream::DEFAULT_CAPACITY);
        (
            Some(thread),
            Some(reading_client(addr, client_stop.clone())),
        )
    } else {
        (None, None)
    };
    let view = LoopView {
        markers: ready.setup.markers.clone(),
        tool_t_tcp: ready.setup.tool_t_tcp,
        pat_t_img: ready.setup.pat_t_img,
    };
    let plan = Trajectory {
        label: "bench".into(),
        entry_lps_mm: ready.line.0,
        target_lps_mm: ready.line.1,
    };
    let mut streamed = Streamed::new(link, stream, view, &plan);
    streamed.link.begin();
    streamed.rezero();
    let s = run(
        &mut streamed,
        &mut lp,
        &mut steady_operator(TimeUs(0), 0.5),
        TimeUs::from_secs_f64(seconds),
        recorder.as_mut().map(|r| r as &mut dyn CycleRecorder),
        &mut (),
    );
    let (mut link, stream) = streamed.finish();
    let stats = link.stats();
    link.finish();
    stop.store(true, Ordering::Relaxed);
    client_stop.store(true, Ordering::Relaxed);
    let end = sim_robot.join().expect("the controller's thread");
    let recorded = recorder.map(|r| r.finish().expect("the recording"));
    let read = client.map(|c| c.join().unwrap_or(0));
    let l = end.latency;
    let us = |v: Option<u64>| v.map_or("-".into(), |v| v.to_string());
    println!(
        "{system:<10} telemetry {:<3}  replies {:>5}  median {:>4} us  p99 {:>5} us  \
         p99.9 {:>5} us  max {:>5} us  | loop {} cycles, {}, missed handshakes {}",
        if telemetry { "on" } else { "off" },
        l.replies,
        us(l.median_us),
        us(l.p99_us),
        us(l.p999_us),
        us(l.max_us),
        s.cycles,
        s.final_state.name(),
        stats.missed_handshakes,
    );
    if let (Some(r), Some(st), Some(read)) = (recorded, stream, read) {
        println!(
            "{:<10} recorded {} cycles (dropped {}), OpenIGTLink sent {} messages (dropped {} \
             frames), the client read {read}",
            "", r.written, r.dropped, st.sent, st.dropped
        );
    }
}

fn main() {
    // `cargo bench` passes --bench; `cargo test --benches` runs this too: keep that short.
    let quick = !std::env::args().any(|a| a == "--bench");
    let seconds: f64 = std::env::var("REPLY_BENCH_S")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(if quick { 2.0 } else { 20.0 });
    for system in ["hannover", "vanderbilt"] {
        for telemetry in [false, true] {
            bench(system, telemetry, seconds);
        }
    }
}
