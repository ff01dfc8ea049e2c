//! Tool reports and status bits of BX/TX replies (ndicapi's `NDI_HANDLE_*`, port-status and
//! system-status defines).

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};

/// Port status (u32 in BX, 8 hex in TX).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct PortStatus(pub u32);

impl PortStatus {
    pub const OCCUPIED: u32 = 0x01;
    pub const SWITCHES: u32 = 0x0E;
    pub const INITIALIZED: u32 = 0x10;
    pub const ENABLED: u32 = 0x20;
    pub const OUT_OF_VOLUME: u32 = 0x40;
    pub const PARTIALLY_IN_VOLUME: u32 = 0x80;

    pub fn occupied(self) -> bool {
        self.0 & Self::OCCUPIED != 0
    }
    pub fn initialized(self) -> bool {
        self.0 & Self::INITIALIZED != 0
    }
    pub fn enabled(self) -> bool {
        self.0 & Self::ENABLED != 0
    }
    /// Bit 0x40: the transform (reported only with option 0x0800) is outside the volume.
    pub fn out_of_volume(self) -> bool {
        self.0 & Self::OUT_OF_VOLUME != 0
    }
    /// Bit 0x80.
    pub fn partially_in_volume(self) -> bool {
        self.0 & Self::PARTIALLY_IN_VOLUME != 0
    }
}

/// System status (u16 at the end of BX, 4 hex at the end of TX).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct SystemStatus(pub u16);

impl SystemStatus {
    pub const COMM_SYNC_ERROR: u16 = 0x0001;
    pub const TOO_MUCH_IR: u16 = 0x0002;
    pub const COMM_CRC_ERROR: u16 = 0x0004;
    pub const RECOVERABLE_COMM_ERROR: u16 = 0x0008;
    pub const HARDWARE_FAILURE: u16 = 0x0010;
    pub const HARDWARE_CHANGE: u16 = 0x0020;
    pub const PORT_OCCUPIED: u16 = 0x0040;
    pub const PORT_UNOCCUPIED: u16 = 0x0080;

    pub fn has(self, bit: u16) -> bool {
        self.0 & bit != 0
    }
}

/// A reported tool pose: quaternion scalar first `[q0, qx, qy, qz]`, translation mm, and the
/// device's RMS error estimate (ndicapi calls it unitless, NDI documents mm: unconfirmed).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ToolTransform {
    pub q: [f64; 4],
    pub t_mm: [f64; 3],
    pub rms: f64,
}

impl ToolTransform {
    /// The pose `cam_T_tool` (the quaternion is normalised; NDI sends it unit within rounding).
    pub fn to_isometry(&self) -> Isometry3<f64> {
        let [w, x, y, z] = self.q;
        let q = UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z));
        let [tx, ty, tz] = self.t_mm;
        Isometry3::from_parts(Translation3::new(tx, ty, tz), q)
    }

    pub(crate) fn values(&self) -> [f64; 8] {
        let [a, b, c, d] = self.q;
        let [e, f, g] = self.t_mm;
        [a, b, c, d, e, f, g, self.rms]
    }

    pub(crate) fn from_values(v: [f64; 8]) -> Self {
        let [a, b, c, d, e, f, g, rms] = v;
        Self {
            q: [a, b, c, d],
            t_mm: [e, f, g],
            rms,
        }
    }
}

/// What a BX/TX reply says about one port handle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum HandleRecord {
    /// Status 0x01: a transform, its port status and frame number.
    Valid {
        transform: ToolTransform,
        port_status: PortStatus,
        frame: u32,
    },
    /// Status 0x02 (`MISSING`): no transform, but port status and frame.
    Missing { port_status: PortStatus, frame: u32 },
    /// Status 0x04 (`DISABLED`): nothing follows.
    Disabled,
    /// TX only (`UNOCCUPIED`): nothing follows.
    Unoccupied,
}

/// One handle's report.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ToolReport {
    pub handle: u8,
    pub record: HandleRecord,
}

/// A BX or TX reply: one report per handle, then the system status.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TrackingReply {
    pub tools: Vec<ToolReport>,
    pub system_status: SystemStatus,
}
