//! The session's OpenIGTLink stream to 3D Slicer, on its own thread.
//!
//! The loop's side only computes poses (no allocation, no encoding) and hands them to a bounded
//! channel; the stream's thread encodes them as TRANSFORM messages, accepts clients, sends them
//! the plan (POINT) when they join and every second, and writes to their sockets. A full channel
//! (the thread fell behind, a client reads slowly) drops the cycle's poses and counts them: a
//! display may skip a frame, the robot's reply never waits for one.
//!
//! During the set-up ([`Watched`]) every tool of the system file the tracker sees goes out as
//! `<Tool>ToTracker` with each frame, so that Slicer shows the pointer during the registration;
//! during the loop ([`Streamed`]) the drill's, the robot base's and the patient's markers, the
//! drill's tip in the tracker (`TcpToTracker`) and on the image (`TcpToRAS`). Names follow PLUS
//! (`robot-base` is `RobotBaseToTracker`).

use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender, TrySendError, sync_channel};
use std::thread::JoinHandle;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use nalgebra::{Isometry3, Point3, Vector3};
use otodrill_devices::{MarkerId, RobotCommand, TimeUs, TrackerFrame};
use otodrill_drivers::igtl::{IgtlServer, ServerEvent, plus_name};
use otodrill_formats::markups::Trajectory;
use otodrill_formats::system::SystemConfig;
use otodrill_geometry::Transform;
use otodrill_geometry::frames::{Cam, Img, Pat, Tcp, Tool};
use otodrill_protocols::igtl::{Body, Message, PointRecord, Timestamp, TransformBody};

use crate::cycle::LoopMarkers;
use crate::link::{Link, Tap};

/// Poses one message carries at most; a system file's further tools are not streamed.
pub const MAX_POSES: usize = 16;

/// Messages the channel holds: over a second of the loop's cycles.
pub const DEFAULT_CAPACITY: usize = 128;

/// How often the plan is sent again to every client.
const PLAN_PERIOD: Duration = Duration::from_secs(1);

/// How long the thread waits for poses before it looks for new clients.
const IDLE: Duration = Duration::from_millis(20);

/// One frame's poses, in the order of the names the stream was given; `None` for a tool not
/// seen. Plain data: handing it over allocates nothing.
#[derive(Debug, Clone, Copy)]
pub struct Poses {
    /// When the frame was measured, Unix time, s.
    pub unix_s: f64,
    pub poses: [Option<Isometry3<f64>>; MAX_POSES],
}

impl Poses {
    fn at(unix_s: f64) -> Self {
        Self {
            unix_s,
            poses: [None; MAX_POSES],
        }
    }
}

// The per-cycle variant is the large one, and stays inline: boxing it would allocate per cycle.
#[allow(clippy::large_enum_variant)]
enum ToStream {
    /// The device names of the poses that follow (at a phase change, not per cycle).
    Names(Vec<String>),
    /// The plan, sent now and to every client that joins.
    Plan(Message),
    Poses(Poses),
}

/// What the stream's thread did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct StreamStats {
    /// Messages sent, counted per client.
    pub sent: u64,
    /// Frames the loop's side dropped because the channel was full.
    pub dropped: u64,
    /// Clients connected at the end.
    pub clients: usize,
}

/// The OpenIGTLink server on its own thread; see the [module documentation](self).
pub struct IgtlThread {
    tx: Option<SyncSender<ToStream>>,
    join: Option<JoinHandle<IgtlServer>>,
    dropped: u64,
    /// Unix time of the link's time zero, s.
    unix_zero_s: f64,
}

fn unix_now_s() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

fn transform(device: &str, unix_s: f64, pose: &Isometry3<f64>) -> Message {
    Message::new(
        device,
        Timestamp::from_secs_f64(unix_s),
        Body::Transform(TransformBody::from_isometry(pose)),
    )
}

/// The thread: sends what the loop hands over until the sending side is dropped.
fn serve(mut server: IgtlServer, rx: Receiver<ToStream>) -> IgtlServer {
    let mut names: Vec<String> = Vec::new();
    let mut plan: Option<Message> = None;
    let mut plan_sent = Instant::now();
    loop {
        let joined = server
            .poll()
            .iter()
            .any(|e| matches!(e, ServerEvent::Connected(_)));
        if let Some(p) = &plan
            && (joined || plan_sent.elapsed() >= PLAN_PERIOD)
        {
            let _ = server.broadcast(p);
            plan_sent = Instant::now();
        }
        match rx.recv_timeout(IDLE) {
            Ok(ToStream::Names(n)) => names = n,
            Ok(ToStream::Plan(p)) => {
                let _ = server.broadcast(&p);
                plan_sent = Instant::now();
                plan = Some(p);
            }
            Ok(ToStream::Poses(p)) => {
                for (name, pose) in names.iter().zip(&p.poses) {
                    if let Some(pose) = pose {
                        let _ = server.broadcast(&transform(name, p.unix_s, pose));
                    }
                }
            }
            Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => {
                server.poll();
                return server;
            }
        }
    }
}

impl IgtlThread {
    /// Starts serving `server` with room for `capacity` frames. The link's time zero is now
    /// (see [`Self::set_zero`]).
    pub fn spawn(server: IgtlServer, capacity: usize) -> Self {
        let (tx, rx) = sync_channel(capacity);
        let join = std::thread::Builder::new()
            .name("otodrill-igtl".into())
            .spawn(move || serve(server, rx))
            .ok();
        Self {
            tx: Some(tx),
            join,
            dropped: 0,
            unix_zero_s: unix_now_s(),
        }
    }

    /// The link's clock reads `now` at present: frames stamped on it are sent in Unix time.
    pub fn set_zero(&mut self, now: TimeUs) {
        self.unix_zero_s = unix_now_s() - now.as_secs_f64();
    }

    /// Unix time of `t` on the link's clock, s.
    fn unix_s(&self, t: TimeUs) -> f64 {
        self.unix_zero_s + t.as_secs_f64()
    }

    /// Waits for room: names and plans are rare and must not be lost.
    fn send_blocking(&mut self, m: ToStream) {
        if let Some(tx) = &self.tx {
            let _ = tx.send(m);
        }
    }

    fn names(&mut self, names: Vec<String>) {
        self.send_blocking(ToStream::Names(names));
    }

    fn plan(&mut self, plan: Message) {
        self.send_blocking(ToStream::Plan(plan));
    }

    /// Hands a frame's poses over, or drops and counts them when the channel is full.
    fn poses(&mut self, p: Poses) {
        let Some(tx) = &self.tx else { return };
        if let Err(TrySendError::Full(_)) = tx.try_send(ToStream::Poses(p)) {
            self.dropped += 1;
        }
    }

    /// Frames dropped so far.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    /// Sends what is queued and ends the thread; what it did.
    pub fn finish(mut self) -> StreamStats {
        drop(self.tx.take());
        let server = self.join.take().and_then(|j| j.join().ok());
        StreamStats {
            sent: server.as_ref().map_or(0, IgtlServer::sent),
            dropped: self.dropped,
            clients: server.as_ref().map_or(0, IgtlServer::clients),
        }
    }
}

/// `<Tool>ToTracker`, the PLUS name of a tool's pose.
fn to_tracker(tool: &str) -> String {
    format!("{}ToTracker", plus_name(tool))
}

/// The link during the set-up: every tool of the system file the tracker sees goes to the
/// clients with each frame.
pub struct Watched<'a, L: Link + ?Sized> {
    link: &'a mut L,
    stream: Option<&'a mut IgtlThread>,
    tools: Vec<MarkerId>,
}

impl<'a, L: Link + ?Sized> Watched<'a, L> {
    pub fn new(
        link: &'a mut L,
        mut stream: Option<&'a mut IgtlThread>,
        cfg: &SystemConfig,
    ) -> Self {
        let tools: Vec<MarkerId> = cfg
            .tools
            .iter()
            .take(MAX_POSES)
            .map(|t| MarkerId(t.name.clone()))
            .collect();
        if let Some(s) = stream.as_deref_mut() {
            s.set_zero(link.now());
            s.names(tools.iter().map(|m| to_tracker(&m.0)).collect());
        }
        Self {
            link,
            stream,
            tools,
        }
    }
}

impl<L: Link + ?Sized> Link for Watched<'_, L> {
    fn now(&self) -> TimeUs {
        self.link.now()
    }

    fn exchange(&mut self, t: TimeUs) -> Tap {
        let tap = self.link.exchange(t);
        if let (Some(s), Some(f)) = (self.stream.as_deref_mut(), &tap.frame) {
            let mut p = Poses::at(s.unix_s(f.measured_at));
            for (slot, id) in p.poses.iter_mut().zip(&self.tools) {
                *slot = f.pose::<Cam>(id).map(|x| *x.isometry());
            }
            s.poses(p);
        }
        tap
    }

    fn send(&mut self, t: TimeUs, command: &RobotCommand, spindle_on: bool) {
        self.link.send(t, command, spindle_on);
    }

    fn spindle_at_speed(&mut self) -> bool {
        self.link.spindle_at_speed()
    }
}

/// LPS to RAS (and back): a half turn about z.
fn ras_t_lps() -> Isometry3<f64> {
    Isometry3::rotation(Vector3::z() * std::f64::consts::PI)
}

/// The plan's entry and target as Slicer points (RAS), group = the trajectory's label.
pub fn plan_message(t: &Trajectory) -> Message {
    let ras = ras_t_lps();
    let point = |name: &str, p: &Point3<f64>| {
        let r = ras * p;
        PointRecord {
            name: name.into(),
            group: t.label.clone(),
            rgba: [255, 200, 0, 255],
            position_mm: [r.x, r.y, r.z],
            diameter_mm: 2.0,
            owner: String::new(),
        }
    };
    Message::new(
        "Plan",
        Timestamp::from_secs_f64(0.0),
        Body::Point(vec![
            point("entry", &t.entry_lps_mm),
            point("target", &t.target_lps_mm),
        ]),
    )
}

/// What the loop's stream needs besides the frames.
pub struct LoopView {
    pub markers: LoopMarkers,
    pub tool_t_tcp: Transform<Tool, Tcp>,
    pub pat_t_img: Transform<Pat, Img>,
}

/// The loop's stream: the three markers, the drill's tip in the tracker and on the image.
struct LoopStream {
    thread: IgtlThread,
    markers: LoopMarkers,
    tool_t_tcp: Isometry3<f64>,
    /// `ras_T_pat`: the patient's marker into the image's RAS coordinates (Slicer's).
    ras_t_pat: Isometry3<f64>,
}

impl LoopStream {
    fn cycle(&mut self, f: &TrackerFrame) {
        let mut p = Poses::at(self.thread.unix_s(f.measured_at));
        let [drill, base, patient] = self
            .markers
            .in_order()
            .map(|m| f.pose::<Cam>(m).map(|x| *x.isometry()));
        let tcp = drill.map(|d| d * self.tool_t_tcp);
        let on_image = tcp
            .zip(patient)
            .map(|(c, pat)| self.ras_t_pat * pat.inverse() * c);
        p.poses[..5].copy_from_slice(&[drill, base, patient, tcp, on_image]);
        self.thread.poses(p);
    }
}

/// A link as the loop drives it, with the loop's stream.
pub struct Streamed<L: Link> {
    pub link: L,
    stream: Option<LoopStream>,
}

impl<L: Link> Streamed<L> {
    /// The loop's stream over `thread`, if there is one; the plan `t` goes to its clients.
    pub fn new(link: L, thread: Option<IgtlThread>, view: LoopView, t: &Trajectory) -> Self {
        let stream = thread.map(|mut thread| {
            let mut names = Vec::from(view.markers.in_order().map(|m| to_tracker(&m.0)));
            names.extend(["TcpToTracker".into(), "TcpToRAS".into()]);
            thread.names(names);
            thread.plan(plan_message(t));
            LoopStream {
                thread,
                tool_t_tcp: *view.tool_t_tcp.isometry(),
                ras_t_pat: ras_t_lps() * view.pat_t_img.inverse().isometry(),
                markers: view.markers,
            }
        });
        Self { link, stream }
    }

    /// The link's time zero moved to now (the loop begins): frames are stamped from here.
    pub fn rezero(&mut self) {
        let now = self.link.now();
        if let Some(s) = &mut self.stream {
            s.thread.set_zero(now);
        }
    }

    /// Ends the stream; the link and what the stream did, if there was one.
    pub fn finish(self) -> (L, Option<StreamStats>) {
        (self.link, self.stream.map(|s| s.thread.finish()))
    }
}

impl<L: Link> Link for Streamed<L> {
    fn now(&self) -> TimeUs {
        self.link.now()
    }

    fn exchange(&mut self, t: TimeUs) -> Tap {
        let tap = self.link.exchange(t);
        if let (Some(s), Some(f)) = (&mut self.stream, &tap.frame) {
            s.cycle(f);
        }
        tap
    }

    fn send(&mut self, t: TimeUs, command: &RobotCommand, spindle_on: bool) {
        self.link.send(t, command, spindle_on);
    }

    fn spindle_at_speed(&mut self) -> bool {
        self.link.spindle_at_speed()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use otodrill_devices::{Sample, TrackedMarker};
    use otodrill_drivers::igtl::IgtlClient;
    use otodrill_drivers::igtl::ServerConfig;
    use otodrill_protocols::igtl::DecoderConfig;

    /// A link whose tracker sees the drill and the patient in every frame.
    struct Seen(TrackerFrame);

    impl Link for Seen {
        fn now(&self) -> TimeUs {
            TimeUs(0)
        }
        fn exchange(&mut self, t: TimeUs) -> Tap {
            let mut f = self.0.clone();
            f.measured_at = t;
            Tap {
                frame: Some(f),
                robot: None,
                malformed: 0,
            }
        }
        fn send(&mut self, _: TimeUs, _: &RobotCommand, _: bool) {}
        fn spindle_at_speed(&mut self) -> bool {
            false
        }
    }

    fn marker(name: &str, x: f64) -> TrackedMarker {
        TrackedMarker {
            id: MarkerId(name.into()),
            pose: Sample::valid(
                Transform::from_isometry(Isometry3::translation(x, 0.0, 0.0)),
                TimeUs(0),
                TimeUs(0),
            ),
            quality: None,
        }
    }

    #[test]
    fn the_loops_poses_and_the_plan_reach_a_client_from_the_streams_thread() {
        let server = IgtlServer::bind("127.0.0.1:0", ServerConfig::default()).unwrap();
        let addr = server.local_addr().unwrap().to_string();
        let thread = IgtlThread::spawn(server, DEFAULT_CAPACITY);
        let mut client =
            IgtlClient::connect(&addr, Duration::from_secs(2), DecoderConfig::default()).unwrap();
        let frame = TrackerFrame {
            frame_number: 1,
            measured_at: TimeUs(0),
            received_at: TimeUs(0),
            markers: vec![marker("drill", 10.0), marker("patient", 20.0)],
        };
        let view = LoopView {
            markers: LoopMarkers {
                drill: MarkerId("drill".into()),
                robot_base: MarkerId("robot-base".into()),
                patient: MarkerId("patient".into()),
            },
            tool_t_tcp: Transform::from_isometry(Isometry3::translation(0.0, 0.0, 5.0)),
            pat_t_img: Transform::from_isometry(Isometry3::identity()),
        };
        let plan = Trajectory {
            label: "RW".into(),
            entry_lps_mm: Point3::new(0.0, 0.0, 0.0),
            target_lps_mm: Point3::new(0.0, 0.0, 30.0),
        };
        let mut streamed = Streamed::new(Seen(frame), Some(thread), view, &plan);
        let start = Instant::now();
        let mut t = 0;
        while client.latest("TcpToRAS").is_none() || client.latest("Plan").is_none() {
            assert!(start.elapsed() < Duration::from_secs(5), "nothing arrived");
            t += 12_000;
            let _ = streamed.exchange(TimeUs(t));
            let _ = client.poll();
            std::thread::sleep(Duration::from_millis(2));
        }
        assert!(client.latest("DrillToTracker").is_some());
        assert!(
            client.latest("RobotBaseToTracker").is_none(),
            "not seen, not sent"
        );
        let (_, stats) = streamed.finish();
        let stats = stats.expect("a stream");
        assert!(stats.sent >= 4, "{stats:?}");
        assert_eq!(stats.clients, 1);
    }
}
