//! The DTrack receiver takes frames from its tracker only, over real UDP sockets on loopback
//! (a stranger sends from 127.0.0.2): a stranger's datagrams change nothing, one outlying
//! time stamp does not move the clock mapping, and the set of bodies stays bounded.

use std::net::{SocketAddr, UdpSocket};
use std::time::Duration;

use otodrill_devices::{TimeUs, Tracker, TrackerFrame};
use otodrill_drivers::dtrack::{DtrackConfig, DtrackTracker, MAX_BODIES};
use otodrill_drivers::faults::FaultKind;

/// A frame: number `fr`, `ts2` at `stamp_us` (time of day), body 0 at x = `x_mm`.
fn frame(fr: u32, stamp_us: i64, x_mm: f64) -> String {
    format!(
        "fr {fr}\r\nts2 {} {} 0\r\n6dcal 1\r\n6d 1 [0 1.000][{x_mm} 0 0][1 0 0 0 1 0 0 0 1]\r\n",
        stamp_us / 1_000_000,
        stamp_us % 1_000_000
    )
}

fn sender(ip: &str) -> UdpSocket {
    UdpSocket::bind(format!("{ip}:0")).unwrap()
}

/// Lets what was sent arrive, then polls at `now_us`.
fn poll(rx: &mut DtrackTracker, now_us: i64) -> Option<TrackerFrame> {
    let _ = rx.wait_readable(Duration::from_millis(200));
    std::thread::sleep(Duration::from_millis(5));
    rx.poll(TimeUs(now_us)).ok().flatten()
}

fn x_of(f: &TrackerFrame) -> Option<f64> {
    f.markers
        .first()
        .and_then(|m| m.pose.value())
        .map(|p| p.translation_mm().x)
}

fn bind(config: DtrackConfig) -> (DtrackTracker, SocketAddr) {
    let rx = DtrackTracker::bind("127.0.0.1:0", config).unwrap();
    let to = rx.local_addr().unwrap();
    (rx, to)
}

#[test]
fn the_first_tracker_is_kept_and_a_strangers_frames_change_nothing() {
    let (mut rx, to) = bind(DtrackConfig::default());
    let (tracker, stranger) = (sender("127.0.0.1"), sender("127.0.0.2"));
    tracker
        .send_to(frame(10, 1_000_000, 1.0).as_bytes(), to)
        .unwrap();
    let f = poll(&mut rx, 2_000_000).expect("the tracker's frame");
    assert_eq!(x_of(&f), Some(1.0));
    assert_eq!(rx.sender(), Some("127.0.0.1".parse().unwrap()));
    // The stranger repeats the next frame number with a stamp 0.9 s ahead and a new body.
    let spoof = frame(11, 1_940_000, 50.0) + "6d 1 [7 1.000][0 0 0][1 0 0 0 1 0 0 0 1]\r\n";
    stranger.send_to(spoof.as_bytes(), to).unwrap();
    assert!(
        poll(&mut rx, 2_040_000).is_none(),
        "nothing from a stranger"
    );
    assert_eq!(rx.faults().count(FaultKind::Foreign), 1);
    // The tracker's genuine frame 11 is new, timed on the old mapping, with one body.
    tracker
        .send_to(frame(11, 1_040_000, 2.0).as_bytes(), to)
        .unwrap();
    let f = poll(&mut rx, 2_041_000).expect("frame 11 is not a repeat");
    assert_eq!((f.frame_number, x_of(&f)), (11, Some(2.0)));
    assert_eq!(f.measured_at, TimeUs(2_000_001 + 40_000), "mapping unmoved");
    assert_eq!(f.markers.len(), 1, "the stranger's body is unknown");
}

#[test]
fn a_named_sender_is_the_only_one_even_when_another_is_heard_first() {
    let config = DtrackConfig {
        sender: Some("127.0.0.2".parse().unwrap()),
        ..DtrackConfig::default()
    };
    let (mut rx, to) = bind(config);
    sender("127.0.0.1")
        .send_to(frame(1, 0, 9.0).as_bytes(), to)
        .unwrap();
    assert!(poll(&mut rx, 1_000).is_none());
    sender("127.0.0.2")
        .send_to(frame(2, 0, 3.0).as_bytes(), to)
        .unwrap();
    let f = poll(&mut rx, 2_000).expect("the named tracker");
    assert_eq!(x_of(&f), Some(3.0));
}

#[test]
fn one_stamp_far_ahead_from_the_tracker_itself_moves_no_later_frame() {
    let (mut rx, to) = bind(DtrackConfig::default());
    let tracker = sender("127.0.0.1");
    let at = |fr: u32, stamp: i64, now: i64, rx: &mut DtrackTracker| {
        tracker
            .send_to(frame(fr, stamp, 0.0).as_bytes(), to)
            .unwrap();
        poll(rx, now).expect("a frame").measured_at
    };
    assert_eq!(at(1, 1_000_000, 5_000_000, &mut rx), TimeUs(5_000_000));
    // 0.9 s ahead: timed by its arrival, the mapping kept.
    assert_eq!(at(2, 1_940_000, 5_040_000, &mut rx), TimeUs(5_040_000));
    assert_eq!(rx.faults().count(FaultKind::ClockOutlier), 1);
    assert_eq!(at(3, 1_080_000, 5_080_500, &mut rx), TimeUs(5_080_001));
}

#[test]
fn a_flood_of_new_body_ids_is_bounded() {
    let (mut rx, to) = bind(DtrackConfig::default());
    let tracker = sender("127.0.0.1");
    for k in 0..20u32 {
        let mut d = format!("fr {k}\r\n6dcal 100000\r\n6d 200");
        for b in 0..200 {
            d += &format!(" [{} 1.000][0 0 0][1 0 0 0 1 0 0 0 1]", k * 200 + b);
        }
        tracker.send_to((d + "\r\n").as_bytes(), to).unwrap();
        let f = poll(&mut rx, i64::from(k) * 40_000).expect("a frame");
        assert!(f.markers.len() <= MAX_BODIES, "{} bodies", f.markers.len());
    }
    assert!(rx.faults().count(FaultKind::TooManyBodies) >= 19);
}

#[test]
fn a_bad_datagram_between_good_ones_changes_nothing() {
    let (mut rx, to) = bind(DtrackConfig::default());
    let tracker = sender("127.0.0.1");
    tracker
        .send_to(frame(5, 1_000_000, 1.0).as_bytes(), to)
        .unwrap();
    poll(&mut rx, 3_000_000).expect("a frame");
    // Frame 6 with a stamp far off and a matrix that is not a rotation: refused whole.
    let bad = "fr 6\r\nts2 9 0 0\r\n6d 1 [0 1.000][0 0 0][2 0 0 0 2 0 0 0 2]\r\n";
    tracker.send_to(bad.as_bytes(), to).unwrap();
    assert!(poll(&mut rx, 3_040_000).is_none());
    tracker
        .send_to(frame(6, 1_040_000, 2.0).as_bytes(), to)
        .unwrap();
    let f = poll(&mut rx, 3_040_100).expect("frame 6 is still new");
    assert_eq!(f.measured_at, TimeUs(3_040_000 + 1), "the clock unmoved");
    assert_eq!(rx.faults().count(FaultKind::ClockOutlier), 0);
}
