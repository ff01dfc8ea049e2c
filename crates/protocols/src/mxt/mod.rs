//! Mitsubishi MELFA real-time external control (`Mxt`): the 196-byte little-endian `MXTCMD`
//! packet, the same layout in both directions (PC command, controller monitor). Every `dat`
//! slot is typed by the type id beside it (`SendType` for `dat`, `RecvType1..3` for
//! `dat1..3`), so one codec serves the driver and the simulator.
//!
//! Units: POSE x, y, z mm and a, b, c **radians** (R = Rz(C)·Ry(B)·Rx(A), see
//! [`otodrill_geometry::euler::melfa_abc_rad_to_rotation`]); JOINT radians (linear J7/J8 mm);
//! PULSE motor pulses, or % for the current types 10/11. f32 on the wire, f64 here.
//!
//! Sources: the real-time external control chapter of Mitsubishi's CR750/CR751 and CR800
//! controller manuals (field meanings, "little-endian, 196 bytes fixed"); the `MXTCMD` struct
//! in `tork-a/melfa_robot` (`melfa_driver/include/melfa_driver/strdef.h`) and in Mitsubishi's
//! own ROS 2 driver (`Mitsubishi-Electric-Asia/melfa_ros2_driver`, `rt_exc_def.hpp`, with
//! explicit `reserve` fields at the same offsets); the packet sequences of both drivers. See
//! `docs/devices/melfa-mxt.md`.

mod codec;

pub use codec::{decode, encode};

use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use otodrill_geometry::euler::{melfa_abc_rad_to_rotation, rotation_to_melfa_abc_rad};

/// `sizeof(MXTCMD)` with natural alignment.
pub const PACKET_LEN: usize = 196;

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum MxtError {
    #[error("packet is {0} bytes, shorter than 196")]
    Truncated(usize),
    #[error("packet is {0} bytes, longer than 196")]
    Oversize(usize),
    #[error("unknown command {0}")]
    UnknownCommand(u16),
    #[error("unknown data type id {0}")]
    UnknownDataType(u16),
    #[error("unknown I/O type {0}")]
    UnknownIoType(u16),
    #[error("NaN or infinite value in a {0:?} slot")]
    NonFinite(DataType),
    #[error("slot of type {0:?} holds data of another kind")]
    MismatchedData(DataType),
}

/// `Command`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Command {
    /// 0 `MXT_CMD_NULL`: no motion command.
    Null,
    /// 1 `MXT_CMD_MOVE`.
    Move,
    /// 255 `MXT_CMD_END`: ends `Mxt`.
    End,
}

impl Command {
    pub fn id(self) -> u16 {
        match self {
            Command::Null => 0,
            Command::Move => 1,
            Command::End => 255,
        }
    }

    pub fn from_id(id: u16) -> Result<Self, MxtError> {
        match id {
            0 => Ok(Command::Null),
            1 => Ok(Command::Move),
            255 => Ok(Command::End),
            _ => Err(MxtError::UnknownCommand(id)),
        }
    }
}

/// Data-type ids 0..11, as in both drivers' headers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum DataType {
    Null,
    Pose,
    Joint,
    Pulse,
    /// After the `Mxt` filter.
    FilteredPose,
    FilteredJoint,
    FilteredPulse,
    /// Encoder feedback.
    FeedbackPose,
    FeedbackJoint,
    FeedbackPulse,
    /// Current command, % in the pulse slots.
    CurrentCommand,
    /// Current feedback, % in the pulse slots.
    CurrentFeedback,
}

const DATA_TYPES: [DataType; 12] = [
    DataType::Null,
    DataType::Pose,
    DataType::Joint,
    DataType::Pulse,
    DataType::FilteredPose,
    DataType::FilteredJoint,
    DataType::FilteredPulse,
    DataType::FeedbackPose,
    DataType::FeedbackJoint,
    DataType::FeedbackPulse,
    DataType::CurrentCommand,
    DataType::CurrentFeedback,
];

/// Which member of the 40-byte union a data type uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Layout {
    Null,
    Pose,
    Joint,
    Pulse,
}

impl DataType {
    pub fn id(self) -> u16 {
        DATA_TYPES.iter().position(|t| *t == self).unwrap_or(0) as u16
    }

    pub fn from_id(id: u16) -> Result<Self, MxtError> {
        DATA_TYPES
            .get(id as usize)
            .copied()
            .ok_or(MxtError::UnknownDataType(id))
    }

    pub fn layout(self) -> Layout {
        use DataType::*;
        match self {
            Null => Layout::Null,
            Pose | FilteredPose | FeedbackPose => Layout::Pose,
            Joint | FilteredJoint | FeedbackJoint => Layout::Joint,
            Pulse | FilteredPulse | FeedbackPulse | CurrentCommand | CurrentFeedback => {
                Layout::Pulse
            }
        }
    }
}

/// `SendIOType` / `RecvIOType`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum IoType {
    None,
    Output,
    Input,
}

impl IoType {
    pub fn id(self) -> u16 {
        match self {
            IoType::None => 0,
            IoType::Output => 1,
            IoType::Input => 2,
        }
    }

    pub fn from_id(id: u16) -> Result<Self, MxtError> {
        match id {
            0 => Ok(IoType::None),
            1 => Ok(IoType::Output),
            2 => Ok(IoType::Input),
            _ => Err(MxtError::UnknownIoType(id)),
        }
    }
}

/// The `POSE` union member: x, y, z mm; a, b, c rad; l1, l2 additional axes; `sflg1, sflg2`
/// structure flags.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MelfaPose {
    pub xyz_mm: [f64; 3],
    pub abc_rad: [f64; 3],
    pub l1_l2: [f64; 2],
    pub flags: [u32; 2],
}

impl MelfaPose {
    /// The pose as an isometry (additional axes and flags dropped).
    pub fn to_isometry(&self) -> Isometry3<f64> {
        let [x, y, z] = self.xyz_mm;
        let r = melfa_abc_rad_to_rotation(self.abc_rad);
        Isometry3::from_parts(
            Translation3::new(x, y, z),
            UnitQuaternion::from_rotation_matrix(&r),
        )
    }

    /// A pose from an isometry, with `flags` and additional axes as given.
    pub fn from_isometry(iso: &Isometry3<f64>, l1_l2: [f64; 2], flags: [u32; 2]) -> Self {
        let t = iso.translation.vector;
        let abc_rad = rotation_to_melfa_abc_rad(&iso.rotation.to_rotation_matrix());
        Self {
            xyz_mm: [t.x, t.y, t.z],
            abc_rad,
            l1_l2,
            flags,
        }
    }
}

/// The content of one 40-byte `dat` slot, as its type id says.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SlotData {
    /// Type 0: nothing (the bytes are ignored on decode and zero on encode).
    Null,
    Pose(MelfaPose),
    /// J1..J8 in rad (linear axes mm).
    Joint([f64; 8]),
    /// P1..P8 pulses (or % for types 10/11).
    Pulse([i32; 8]),
}

/// A typed slot: the type id and the data it selects. [`Slot::zero`] builds a consistent one.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Slot {
    pub data_type: DataType,
    pub data: SlotData,
}

impl Slot {
    pub const NULL: Slot = Slot {
        data_type: DataType::Null,
        data: SlotData::Null,
    };

    /// A slot of `data_type` whose data are all zero (what a request carries in `dat1..3`).
    pub fn zero(data_type: DataType) -> Self {
        let data = match data_type.layout() {
            Layout::Null => SlotData::Null,
            Layout::Pose => SlotData::Pose(MelfaPose::default()),
            Layout::Joint => SlotData::Joint([0.0; 8]),
            Layout::Pulse => SlotData::Pulse([0; 8]),
        };
        Self { data_type, data }
    }
}

/// One `MXTCMD` packet. Field comments give the command (PC → robot) meaning.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Packet {
    pub command: Command,
    /// `SendType` + `dat`: the commanded position (command) or the returned data (monitor).
    pub dat: Slot,
    /// `RecvType`: monitor data requested in `dat`.
    pub recv_type: DataType,
    pub send_io_type: IoType,
    pub recv_io_type: IoType,
    pub bit_top: u16,
    pub bit_mask: u16,
    pub io_data: u16,
    /// Monitor: times communication was not possible (`MXTTOUT` ≠ −1).
    pub t_count: u16,
    /// Communication counter.
    pub c_count: u32,
    /// `RecvType1..3` + `dat1..3`: extra monitor data (zero in commands).
    pub extra: [Slot; 3],
}

impl Packet {
    /// tork-a's first packet (`melfa_hardware_interface.cpp`): no motion, no data, ask for
    /// JOINT.
    pub fn first(recv_type: DataType) -> Self {
        Self {
            command: Command::Null,
            dat: Slot::NULL,
            recv_type,
            send_io_type: IoType::None,
            recv_io_type: IoType::None,
            bit_top: 0,
            bit_mask: 0,
            io_data: 0,
            t_count: 0,
            c_count: 0,
            extra: [Slot::NULL; 3],
        }
    }
}

#[cfg(test)]
mod tests;
