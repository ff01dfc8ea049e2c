//! The tracked bodies by what they are for, named as the tracker reports them (the system
//! file's tools by role).

use otodrill_devices::MarkerId;
use otodrill_formats::system::{SystemConfig, ToolRole};
use otodrill_runtime::cycle::LoopMarkers;

/// The tracker's names of the bodies of a session.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Roles {
    /// The drill's marker (`tool`).
    pub drill: MarkerId,
    /// The marker on the robot's base (`rob`).
    pub robot_base: MarkerId,
    /// The patient's reference (`pat`).
    pub patient: MarkerId,
    /// The pointer that touches fiducials and calibration bits, if the site has one.
    pub pointer: Option<MarkerId>,
    /// The detent marker of the drill's calibration, if the site has one.
    pub detent: Option<MarkerId>,
}

/// A system file without a tool for a role the loop needs.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("the system file has no tool with role \"{0}\"")]
pub struct MissingRole(pub &'static str);

impl Roles {
    pub fn of(cfg: &SystemConfig) -> Result<Self, MissingRole> {
        let id = |role| cfg.tool(role).map(|t| MarkerId(t.name.clone()));
        Ok(Self {
            drill: id(ToolRole::Tool).ok_or(MissingRole("tool"))?,
            robot_base: id(ToolRole::RobotBase).ok_or(MissingRole("robot-base"))?,
            patient: id(ToolRole::Patient).ok_or(MissingRole("patient"))?,
            pointer: id(ToolRole::Pointer),
            detent: id(ToolRole::Detent),
        })
    }

    /// The three bodies the control loop follows.
    pub fn loop_markers(&self) -> LoopMarkers {
        LoopMarkers {
            drill: self.drill.clone(),
            robot_base: self.robot_base.clone(),
            patient: self.patient.clone(),
        }
    }
}
