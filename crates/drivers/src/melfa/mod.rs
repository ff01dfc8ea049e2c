//! Mitsubishi MELFA real-time external control (`Mxt`) driver: a UDP *client* of the controller
//! (see `docs/devices/melfa-mxt.md`).
//!
//! Sequence (as in the ROS drivers `tork-a/melfa_robot` and Mitsubishi's `melfa_ros2_driver`):
//! the first packet (`Command` 0, `SendType` 0, asking for a POSE in `dat` and the JOINTs in
//! `dat1`); from then on the controller sends one monitor packet per link cycle
//! (7.1 ms on CR750/CR751, 3.5 ms on CR800-R/D) and the driver answers each with a `MOVE` to
//! the current target pose. The runtime sets a new target with [`Robot::servo`] at its own rate
//! (the paper: every 40 ms); the driver repeats the current target in between. **Holding still**
//! sets the target to the current measured pose. [`Robot::stop`] sends `END` (255), which ends
//! `Mxt` on the controller.
//!
//! Never blocks: [`MelfaDriver::service`] reads and answers what has arrived; `poll` calls it. In
//! real time a loop calls [`MelfaDriver::wait_readable`] then `poll`, so each answer leaves
//! within the link cycle. Faults are values ([`MelfaDriverError`]), counted in [`MelfaStats`]; a
//! refused packet gets no answer and the next good one is answered normally. Silence for more
//! than three link cycles (after the first answer) is [`DeviceError::Lost`]; before the first
//! answer the first packet is re-sent every three link cycles.

use std::net::{SocketAddr, ToSocketAddrs, UdpSocket};
use std::time::Duration;

use nalgebra::Isometry3;
use otodrill_devices::{DeviceError, Robot, RobotCommand, RobotState, Sample, TimeUs};
use otodrill_geometry::Transform;
use otodrill_protocols::mxt::{
    Command, DataType, IoType, Layout, MelfaPose, MxtError, PACKET_LEN, Packet, Slot, SlotData,
    decode, encode,
};

use crate::robot_poll::outcome;
use crate::rsi::motion::apply_increment;
use crate::udp::recv_datagram;

/// Link settings (docs/devices/melfa-mxt.md).
#[derive(Debug, Clone, PartialEq)]
pub struct MelfaConfig {
    /// The MXT link cycle: 7 100 µs (CR750/CR751, CR800-Q) or 3 500 µs (CR800-R/D).
    pub link_cycle_us: i64,
    /// Monitor data asked for in `dat` (`RecvType`): a Cartesian type (POSE, the filtered
    /// FPOSE or the encoder FB_POSE).
    pub pose_type: DataType,
    /// Monitor data asked for in `dat1` (`RecvType1`): the joints (JOINT or FB_JOINT).
    pub joint_type: DataType,
}

impl Default for MelfaConfig {
    fn default() -> Self {
        Self {
            link_cycle_us: 7_100,
            pose_type: DataType::Pose,
            joint_type: DataType::Joint,
        }
    }
}

/// Why one packet was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MelfaDriverError {
    #[error("bad monitor packet: {0}")]
    Decode(#[from] MxtError),
    #[error("packet from {0}, not the controller")]
    Foreign(SocketAddr),
    #[error("monitor packet without a Cartesian pose")]
    NoPose,
    #[error("command could not be encoded: {0}")]
    Encode(MxtError),
    #[error("socket error: {0}")]
    Io(String),
}

/// Counters since the driver was created.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct MelfaStats {
    /// Monitor packets read (good or not).
    pub received: u64,
    /// Command packets sent (first packet, MOVEs, END).
    pub sent: u64,
    /// Packets refused: wrong size, unknown types, NaN/inf, no pose, foreign sender.
    pub malformed: u64,
    /// Monitor packets already superseded by a newer one when read.
    pub late: u64,
    /// Times the first packet was sent (more than one: the controller did not answer).
    pub first_packets: u64,
    /// The controller's `TCount` as last reported (communication failures it counted).
    pub robot_t_count: u16,
    pub io_errors: u64,
    pub lost: u64,
}

/// The MXT driver; see the module documentation.
#[derive(Debug)]
pub struct MelfaDriver {
    socket: UdpSocket,
    robot: SocketAddr,
    config: MelfaConfig,
    first_sent_at: Option<TimeUs>,
    target: Option<Isometry3<f64>>,
    measured: Option<Isometry3<f64>>,
    flags: [u32; 2],
    l1_l2: [f64; 2],
    latest: Option<Sample<RobotState>>,
    joints: [f64; 6],
    last_rx: Option<TimeUs>,
    c_count: u32,
    ended: bool,
    stats: MelfaStats,
    last_error: Option<MelfaDriverError>,
    malformed_since_poll: bool,
    buf: [u8; 512],
}

fn io_err(e: std::io::Error) -> DeviceError {
    DeviceError::Io(e.to_string())
}

impl MelfaDriver {
    /// A client of the controller at `robot` (e.g. `192.168.0.20:10000`), sending from `bind`
    /// (e.g. `0.0.0.0:0`). Nothing is sent until the first `poll`/`service`.
    pub fn connect(
        bind: impl ToSocketAddrs,
        robot: impl ToSocketAddrs,
        config: MelfaConfig,
    ) -> Result<Self, DeviceError> {
        let robot = robot
            .to_socket_addrs()
            .map_err(io_err)?
            .next()
            .ok_or_else(|| DeviceError::Io("robot address resolves to nothing".into()))?;
        let socket = UdpSocket::bind(bind).map_err(io_err)?;
        socket.set_nonblocking(true).map_err(io_err)?;
        Ok(Self {
            socket,
            robot,
            config,
            first_sent_at: None,
            target: None,
            measured: None,
            flags: [0; 2],
            l1_l2: [0.0; 2],
            latest: None,
            joints: [0.0; 6],
            last_rx: None,
            c_count: 0,
            ended: false,
            stats: MelfaStats::default(),
            last_error: None,
            malformed_since_poll: false,
            buf: [0; 512],
        })
    }

    pub fn local_addr(&self) -> Result<SocketAddr, DeviceError> {
        self.socket.local_addr().map_err(io_err)
    }

    pub fn stats(&self) -> MelfaStats {
        self.stats
    }

    pub fn last_error(&self) -> Option<&MelfaDriverError> {
        self.last_error.as_ref()
    }

    /// The target pose the driver is sending (BASE to TCP).
    pub fn target(&self) -> Option<Isometry3<f64>> {
        self.target
    }

    /// Whether END was sent.
    pub fn is_ended(&self) -> bool {
        self.ended
    }

    pub fn wait_readable(&self, timeout: Duration) -> Result<bool, DeviceError> {
        crate::udp::wait_readable(&self.socket, timeout)
    }

    /// Sends the first packet if due, then reads and answers every monitor packet that arrived.
    /// Returns the number of good monitor packets answered.
    pub fn service(&mut self, now: TimeUs) -> usize {
        let resend = 3 * self.config.link_cycle_us;
        let due = match self.first_sent_at {
            None => true,
            Some(t) => self.last_rx.is_none() && now.since(t) > resend,
        };
        if due && !self.ended {
            self.first_sent_at = Some(now);
            self.stats.first_packets += 1;
            let mut first = Packet::first(self.config.pose_type);
            first.extra[0] = Slot::zero(self.config.joint_type);
            self.send(&first);
        }
        let mut good = 0;
        let mut newer = false;
        loop {
            let (n, from) = match recv_datagram(&self.socket, &mut self.buf) {
                Ok(Some(r)) => r,
                Ok(None) => break,
                Err(e) => {
                    self.stats.io_errors += 1;
                    self.last_error = Some(MelfaDriverError::Io(e.to_string()));
                    break;
                }
            };
            self.stats.received += 1;
            if newer {
                self.stats.late += 1;
            }
            match self.accept(n, from, now) {
                Ok(()) => {
                    good += 1;
                    newer = true;
                    self.answer();
                }
                Err(e) => {
                    self.stats.malformed += 1;
                    self.malformed_since_poll = true;
                    self.last_error = Some(e);
                }
            }
        }
        good
    }

    fn accept(&mut self, n: usize, from: SocketAddr, now: TimeUs) -> Result<(), MelfaDriverError> {
        if from != self.robot {
            return Err(MelfaDriverError::Foreign(from));
        }
        let bytes = if n >= self.buf.len() {
            return Err(MxtError::Oversize(n).into());
        } else {
            self.buf.get(..n).unwrap_or(&[])
        };
        let p = decode(bytes)?;
        let slots = std::iter::once(&p.dat).chain(p.extra.iter());
        let mut pose = None;
        let mut joints = None;
        for s in slots {
            match s.data {
                SlotData::Pose(mp) if pose.is_none() => pose = Some(mp),
                SlotData::Joint(j) if joints.is_none() => joints = Some(j),
                _ => {}
            }
        }
        let pose = pose.ok_or(MelfaDriverError::NoPose)?;
        let iso = pose.to_isometry();
        if self.target.is_none() {
            self.target = Some(iso);
            self.flags = pose.flags;
            self.l1_l2 = pose.l1_l2;
        }
        if let Some(j) = joints {
            self.joints = [j[0], j[1], j[2], j[3], j[4], j[5]];
        }
        self.stats.robot_t_count = p.t_count;
        self.measured = Some(iso);
        self.last_rx = Some(now);
        self.latest = Some(Sample::valid(
            RobotState {
                measured_cp: Transform::from_isometry(iso),
                joints_rad: self.joints,
                cycle: u64::from(p.c_count),
            },
            now,
            now,
        ));
        Ok(())
    }

    /// The answer to one monitor packet: MOVE to the current target, or END once stopped.
    fn answer(&mut self) {
        let Some(target) = self.target else {
            return;
        };
        let command = if self.ended {
            Command::End
        } else {
            Command::Move
        };
        let mut p = Packet::first(self.config.pose_type);
        p.command = command;
        p.dat = Slot {
            data_type: DataType::Pose,
            data: SlotData::Pose(MelfaPose::from_isometry(&target, self.l1_l2, self.flags)),
        };
        p.extra[0] = Slot::zero(self.config.joint_type);
        self.send(&p);
    }

    fn send(&mut self, p: &Packet) {
        let mut p = *p;
        p.send_io_type = IoType::None;
        p.recv_io_type = IoType::None;
        p.c_count = self.c_count;
        match encode(&p) {
            Ok(bytes) => match self.socket.send_to(&bytes[..PACKET_LEN], self.robot) {
                Ok(_) => {
                    self.c_count = self.c_count.wrapping_add(1);
                    self.stats.sent += 1;
                }
                Err(e) => {
                    self.stats.io_errors += 1;
                    self.last_error = Some(MelfaDriverError::Io(e.to_string()));
                }
            },
            Err(e) => {
                self.stats.malformed += 1;
                self.last_error = Some(MelfaDriverError::Encode(e));
            }
        }
    }
}

/// Whether a data type carries a Cartesian pose.
pub fn is_pose_type(t: DataType) -> bool {
    t.layout() == Layout::Pose
}

impl Robot for MelfaDriver {
    fn poll(&mut self, now: TimeUs) -> Result<Option<Sample<RobotState>>, DeviceError> {
        self.malformed_since_poll = false;
        self.service(now);
        let malformed = (self.last_error.as_ref())
            .filter(|_| self.malformed_since_poll)
            .map(ToString::to_string);
        // After END the controller's silence is expected, not a lost link.
        let heard = self.last_rx.filter(|_| !self.ended);
        let latest = self.latest.take();
        let r = outcome(latest, malformed, heard, now, 3 * self.config.link_cycle_us);
        if matches!(r, Err(DeviceError::Lost { .. })) {
            self.stats.lost += 1;
        }
        r
    }

    fn servo(&mut self, _now: TimeUs, command: RobotCommand) -> Result<(), DeviceError> {
        if self.ended {
            return Err(DeviceError::Refused("Mxt ended (END sent)".into()));
        }
        match command {
            RobotCommand::Hold => {
                if let Some(m) = self.measured {
                    self.target = Some(m);
                }
            }
            RobotCommand::Step {
                translation_mm,
                rotation_rad,
            } => {
                if translation_mm
                    .iter()
                    .chain(rotation_rad.iter())
                    .any(|v| !v.is_finite())
                {
                    return Err(DeviceError::Refused("non-finite step".into()));
                }
                let Some(t) = self.target else {
                    return Err(DeviceError::NotConnected);
                };
                self.target = Some(apply_increment(&t, &translation_mm, &rotation_rad));
            }
        }
        Ok(())
    }

    fn stop(&mut self, _now: TimeUs) -> Result<(), DeviceError> {
        if !self.ended {
            self.ended = true;
            if let Some(m) = self.measured {
                self.target = Some(m);
            }
            if self.target.is_some() {
                self.answer();
            } else {
                let mut end = Packet::first(self.config.pose_type);
                end.command = Command::End;
                self.send(&end);
            }
        }
        Ok(())
    }

    fn cycle_us(&self) -> i64 {
        self.config.link_cycle_us
    }
}
