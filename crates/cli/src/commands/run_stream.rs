//! `otodrill run`'s OpenIGTLink stream to 3D Slicer (docs/run.md): every tool the tracker sees
//! during the set-up ([`Watched`]), then during the loop ([`Streamed`]) the drill's, the robot
//! base's and the patient's markers, the drill's tip in the tracker and on the image, and the
//! plan ([`Stream`]).

use std::time::{SystemTime, UNIX_EPOCH};

use nalgebra::{Isometry3, Point3, Vector3};
use otodrill_devices::{MarkerId, RobotCommand, TimeUs, TrackerFrame};
use otodrill_drivers::igtl::{IgtlServer, ServerConfig, ServerEvent};
use otodrill_formats::markups::Trajectory;
use otodrill_formats::system::SystemConfig;
use otodrill_geometry::Transform;
use otodrill_geometry::frames::{Cam, Img, Pat, Tcp, Tool};
use otodrill_protocols::igtl::{Body, Message, PointRecord, Timestamp, TransformBody};
use otodrill_runtime::cycle::LoopMarkers;
use otodrill_runtime::link::{Link, Tap};
use otodrill_runtime::realtime::Realtime;

use super::track::plus_name;

/// How often the plan is sent again to OpenIGTLink clients, µs.
const PLAN_PERIOD_US: i64 = 1_000_000;

/// The loop's poses and the plan over OpenIGTLink (TRANSFORM and POINT messages).
pub(super) struct Stream {
    pub(super) server: IgtlServer,
    /// Unix time of the loop's time zero, s.
    unix_zero_s: f64,
    markers: LoopMarkers,
    /// `<Tool>ToTracker` for the drill, the robot base and the patient.
    devices: [String; 3],
    tool_t_tcp: Isometry3<f64>,
    /// `ras_T_pat`: the patient's marker into the image's RAS coordinates (Slicer's).
    ras_t_pat: Isometry3<f64>,
    plan: Message,
    next_plan: TimeUs,
}

/// LPS to RAS (and back): a half turn about z.
fn ras_t_lps() -> Isometry3<f64> {
    Isometry3::rotation(Vector3::z() * std::f64::consts::PI)
}

/// The plan's entry and target as Slicer points (RAS), group = the trajectory's label.
fn plan_message(t: &Trajectory) -> Message {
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

/// A TRANSFORM of `pose` called `device`, stamped `unix_s`, to every client.
fn send_pose(server: &mut IgtlServer, unix_s: f64, device: &str, pose: &Isometry3<f64>) {
    let m = Message::new(
        device,
        Timestamp::from_secs_f64(unix_s),
        Body::Transform(TransformBody::from_isometry(pose)),
    );
    let _ = server.broadcast(&m);
}

fn unix_now_s() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

/// The link during the set-up: every tool of the system file the tracker sees (the pointer
/// and the detent among them) goes to the OpenIGTLink clients as `<Tool>ToTracker` with each
/// frame, so that 3D Slicer shows the pointer during the registration.
pub(super) struct Watched<'a> {
    link: &'a mut Realtime,
    server: Option<&'a mut IgtlServer>,
    devices: Vec<(MarkerId, String)>,
    /// Unix time of the link's time zero, s.
    unix_zero_s: f64,
}

impl<'a> Watched<'a> {
    pub(super) fn new(
        link: &'a mut Realtime,
        server: Option<&'a mut IgtlServer>,
        cfg: &SystemConfig,
    ) -> Self {
        let devices = cfg
            .tools
            .iter()
            .map(|t| {
                (
                    MarkerId(t.name.clone()),
                    format!("{}ToTracker", plus_name(&t.name)),
                )
            })
            .collect();
        let unix_zero_s = unix_now_s() - link.now().as_secs_f64();
        Self {
            link,
            server,
            devices,
            unix_zero_s,
        }
    }
}

impl Watched<'_> {
    fn stream(&mut self, frame: &TrackerFrame) {
        let Some(server) = self.server.as_deref_mut() else {
            return;
        };
        server.poll();
        let unix_s = self.unix_zero_s + frame.measured_at.as_secs_f64();
        for (id, device) in &self.devices {
            if let Some(p) = frame.pose::<Cam>(id) {
                send_pose(server, unix_s, device, p.isometry());
            }
        }
    }
}

impl Link for Watched<'_> {
    fn now(&self) -> TimeUs {
        self.link.now()
    }

    fn exchange(&mut self, t: TimeUs) -> Tap {
        let tap = self.link.exchange(t);
        if let Some(f) = &tap.frame {
            self.stream(f);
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

/// The OpenIGTLink server, bound before the devices connect (a port in use fails early).
pub(super) fn bind_igtl(listen: &str) -> anyhow::Result<IgtlServer> {
    let server = IgtlServer::bind(listen, ServerConfig::default())
        .map_err(|e| anyhow::anyhow!("OpenIGTLink server: {e}"))?;
    eprintln!("run: OpenIGTLink on {}", server.local_addr()?);
    Ok(server)
}

impl Stream {
    /// The stream of the loop once the registration and the drill are known.
    pub(super) fn new(
        server: IgtlServer,
        markers: &LoopMarkers,
        pat_t_img: &Transform<Pat, Img>,
        tool_t_tcp: &Transform<Tool, Tcp>,
        t: &Trajectory,
    ) -> Self {
        Self {
            server,
            unix_zero_s: 0.0,
            devices: markers
                .in_order()
                .map(|m| format!("{}ToTracker", plus_name(&m.0))),
            markers: markers.clone(),
            tool_t_tcp: *tool_t_tcp.isometry(),
            ras_t_pat: ras_t_lps() * pat_t_img.inverse().isometry(),
            plan: plan_message(t),
            next_plan: TimeUs(i64::MIN),
        }
    }

    /// The loop's time zero is now.
    pub(super) fn begin(&mut self) {
        self.unix_zero_s = unix_now_s();
    }

    fn send(&mut self, device: &str, t: TimeUs, pose: &Isometry3<f64>) {
        send_pose(
            &mut self.server,
            self.unix_zero_s + t.as_secs_f64(),
            device,
            pose,
        );
    }

    /// Accepts clients, sends the plan to new ones (and every second), and streams a frame:
    /// the three markers, `TcpToTracker` and `TcpToRAS` (the drill tip on the image).
    pub(super) fn cycle(&mut self, t: TimeUs, frame: Option<&TrackerFrame>) {
        let joined = self
            .server
            .poll()
            .iter()
            .any(|e| matches!(e, ServerEvent::Connected(_)));
        if joined || t >= self.next_plan {
            let _ = self.server.broadcast(&self.plan);
            self.next_plan = TimeUs(t.0 + PLAN_PERIOD_US);
        }
        let Some(f) = frame else { return };
        let poses: [Option<Isometry3<f64>>; 3] = self
            .markers
            .in_order()
            .map(|m| f.pose::<Cam>(m).map(|p| *p.isometry()));
        for (k, p) in poses.iter().enumerate() {
            if let Some(p) = p {
                let device = self.devices[k].clone();
                self.send(&device, f.measured_at, p);
            }
        }
        if let Some(tool) = poses[0] {
            let cam_t_tcp = tool * self.tool_t_tcp;
            self.send("TcpToTracker", f.measured_at, &cam_t_tcp);
            if let Some(pat) = poses[2] {
                let ras_t_tcp = self.ras_t_pat * pat.inverse() * cam_t_tcp;
                self.send("TcpToRAS", f.measured_at, &ras_t_tcp);
            }
        }
    }
}

/// The real-time link as the loop drives it, with the loop's stream.
pub(super) struct Streamed {
    pub(super) link: Realtime,
    pub(super) stream: Option<Stream>,
}

impl Streamed {
    /// The loop's stream over `server`, if there is one, once the registration and the drill
    /// are known.
    pub(super) fn new(
        link: Realtime,
        server: Option<IgtlServer>,
        roles: &otodrill_session::roles::Roles,
        pat_t_img: &Transform<Pat, Img>,
        result: &otodrill_session::setup::SetupResult,
        t: &Trajectory,
    ) -> Self {
        let markers = roles.loop_markers();
        let stream =
            server.map(|s| Stream::new(s, &markers, pat_t_img, &result.drill.tool_t_tcp, t));
        Self { link, stream }
    }

    /// The loop's time zero is now.
    pub(super) fn begin(&mut self) {
        self.link.begin();
        if let Some(s) = &mut self.stream {
            s.begin();
        }
    }
}

impl Link for Streamed {
    fn now(&self) -> TimeUs {
        self.link.now()
    }

    fn exchange(&mut self, t: TimeUs) -> Tap {
        let tap = self.link.exchange(t);
        if let Some(s) = &mut self.stream {
            s.cycle(t, tap.frame.as_ref());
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
