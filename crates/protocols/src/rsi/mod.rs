//! KUKA RSI Ethernet XML: the robot's `<Rob>` datagram and the PC's `<Sen>` reply, both
//! directions (the host driver parses `<Rob>` and emits `<Sen>`; the robot simulator does the
//! reverse).
//!
//! - `<Rob>` is parsed order-agnostically, element and attribute names case-insensitively
//!   (KUKA's SDK writes `Type`, the ROS-I simulator `TYPE`); unknown elements are skipped and
//!   counted.
//! - `IPOC` is kept as the original text and echoed verbatim: no public source fixes the step by
//!   which a controller advances it, so none is assumed.
//! - Units: `X Y Z` mm, `A B C` and `A1..A6` degrees on the wire, radians in our types;
//!   R = Rz(A)·Ry(B)·Rx(C) via [`otodrill_geometry::euler::kuka_abc_deg_to_rotation`].
//! - Encoders write into the caller's buffer: no allocation per cycle.
//!
//! Sources: KUKA's RSI manuals as quoted by ROS-Industrial `kuka_experimental`
//! (`kuka_rsi_hw_interface`, `krl/KR_C4/README.md`, `krl/KR_C2/README.md`), the message builder
//! of KUKA's own external-control SDK (`kroshu/kuka-external-control-sdk`, `message_builder.h`),
//! and KUKA's RSI 3 example configuration (`RSI_EthernetConfig.xml`); see
//! `docs/devices/kuka-rsi.md`.

mod rob;
mod sen;
mod xml;

pub use rob::{decode_rob, encode_rob};
pub use sen::{decode_sen, encode_sen};

use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use otodrill_geometry::euler::{kuka_abc_deg_to_rotation, rotation_to_kuka_abc_deg};

use crate::text::InlineStr;

/// Largest datagram the ROS-I driver reads (its receive buffer is 1024 bytes); a good size for
/// reply buffers.
pub const MAX_DATAGRAM: usize = 1024;

/// Why an RSI datagram could not be decoded or encoded.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RsiError {
    #[error("datagram is not UTF-8")]
    NotUtf8,
    #[error("malformed XML: {0}")]
    Xml(String),
    #[error("datagram ends before the root element is closed")]
    Truncated,
    #[error("root element is not <{0}>")]
    WrongRoot(&'static str),
    #[error("no <IPOC> element")]
    MissingIpoc,
    #[error("IPOC is not an unsigned integer of at most 20 digits")]
    InvalidIpoc,
    #[error("<{element}> lacks attribute {attribute}")]
    MissingAttribute {
        element: &'static str,
        attribute: &'static str,
    },
    #[error("<{element}> attribute {attribute} is not a number")]
    InvalidNumber {
        element: &'static str,
        attribute: &'static str,
    },
    #[error("<{element}> attribute {attribute} is NaN or infinite")]
    NonFinite {
        element: &'static str,
        attribute: &'static str,
    },
    #[error("element <{0}> appears twice")]
    Duplicate(&'static str),
    #[error("text {0:?} is too long or not XML-safe")]
    InvalidText(&'static str),
    #[error("<{0}> is neither 0 nor 1")]
    InvalidBool(&'static str),
    #[error("correction in {0:?} mode, but the program runs in the other mode")]
    ModeMismatch(CorrectionMode),
    #[error("output buffer too small")]
    BufferTooSmall,
}

/// The RSI interpolation counter, kept as the robot sent it so the reply echoes it verbatim
/// (leading zeros included, as in KUKA's example reply), with its numeric value for late
/// detection.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct Ipoc {
    text: InlineStr<24>,
    value: u64,
}

impl Ipoc {
    /// From the element's text (surrounding whitespace ignored): 1 to 20 ASCII digits.
    pub fn parse(text: &str) -> Result<Self, RsiError> {
        let t = text.trim();
        if t.is_empty() || t.len() > 20 || !t.bytes().all(|b| b.is_ascii_digit()) {
            return Err(RsiError::InvalidIpoc);
        }
        let value = t.parse().map_err(|_| RsiError::InvalidIpoc)?;
        let text = InlineStr::new(t).ok_or(RsiError::InvalidIpoc)?;
        Ok(Self { text, value })
    }

    /// An IPOC written in plain decimal (the simulator's counter).
    pub fn from_value(value: u64) -> Self {
        let mut buf = [0u8; 20];
        let mut w = crate::text::SliceWriter::new(&mut buf);
        let _ = std::fmt::Write::write_fmt(&mut w, format_args!("{value}"));
        let n = w.finish().unwrap_or(0);
        let text = std::str::from_utf8(buf.get(..n).unwrap_or(&[])).unwrap_or("0");
        Self {
            text: InlineStr::new(text).unwrap_or_default(),
            value,
        }
    }

    /// The original text, to echo.
    pub fn as_str(&self) -> &str {
        self.text.as_str()
    }

    pub fn value(&self) -> u64 {
        self.value
    }
}

/// A Cartesian pose or offset in KUKA's convention: `xyz_mm`, and A, B, C in radians with
/// R = Rz(A)·Ry(B)·Rx(C) (degrees on the wire).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct KukaPose {
    pub xyz_mm: [f64; 3],
    pub abc_rad: [f64; 3],
}

impl KukaPose {
    pub fn to_isometry(&self) -> Isometry3<f64> {
        let r = kuka_abc_deg_to_rotation(self.abc_rad.map(f64::to_degrees));
        let [x, y, z] = self.xyz_mm;
        Isometry3::from_parts(
            Translation3::new(x, y, z),
            UnitQuaternion::from_rotation_matrix(&r),
        )
    }

    pub fn from_isometry(iso: &Isometry3<f64>) -> Self {
        let t = iso.translation.vector;
        let abc_deg = rotation_to_kuka_abc_deg(&iso.rotation.to_rotation_matrix());
        Self {
            xyz_mm: [t.x, t.y, t.z],
            abc_rad: abc_deg.map(f64::to_radians),
        }
    }
}

/// One `<Rob>` datagram. Optional elements are `None` when the SEND list lacks them.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Rob {
    /// `Type`/`TYPE` attribute of the root (`KUKA`); empty when absent.
    pub robot_type: InlineStr<32>,
    pub ipoc: Ipoc,
    /// `RIst`: actual Cartesian pose.
    pub actual_pose: Option<KukaPose>,
    /// `RSol`: setpoint Cartesian pose.
    pub setpoint_pose: Option<KukaPose>,
    /// `AIPos` A1..A6 in radians.
    pub actual_axes_rad: Option<[f64; 6]>,
    /// `ASPos` A1..A6 in radians.
    pub setpoint_axes_rad: Option<[f64; 6]>,
    /// `Delay D`: late packets counted by the robot.
    pub delay: Option<u64>,
    /// Elements this codec does not know (skipped).
    pub unknown_elements: u16,
}

/// `#ABSOLUTE` (total offset since RSI_ON) or `#RELATIVE` (increment per cycle). The mode
/// is set in KRL and never appears on the wire; it travels with the correction so no one adds
/// an absolute offset as if it were an increment.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum CorrectionMode {
    Absolute,
    Relative,
}

/// What the `<Sen>` reply corrects.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CorrectionValue {
    /// `RKorr X Y Z A B C` (mm; radians here, degrees on the wire).
    Cartesian(KukaPose),
    /// `AK A1..A6` (radians here, degrees on the wire).
    Axis([f64; 6]),
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Correction {
    pub mode: CorrectionMode,
    pub value: CorrectionValue,
}

/// One `<Sen>` reply.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sen {
    /// `Sen Type`, normally the config's `SENTYPE` (`ImFree`).
    pub sen_type: InlineStr<32>,
    /// The IPOC of the `<Rob>` being answered, echoed verbatim.
    pub ipoc: Ipoc,
    pub correction: Option<Correction>,
    /// `<Stop>1</Stop>` ends `RSI_MOVECORR` (kroshu's STOP object).
    pub stop: Option<bool>,
}

/// Element names and number format of the reply; they come from the RSI config's RECEIVE tags
/// and the ETHERNET object's `Precision`, not from the cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SenFormat {
    /// Cartesian correction element, `RKorr`.
    pub cartesian_tag: &'static str,
    /// Axis correction element, `AK` (ROS-I, kroshu) or `AKorr` (KUKA's example).
    pub axis_tag: &'static str,
    /// Decimal places written (ROS-I and kroshu: 6).
    pub decimals: usize,
    /// The mode the KRL program runs in (`RSI_ON(#ABSOLUTE)` or `#RELATIVE`).
    pub mode: CorrectionMode,
}

impl Default for SenFormat {
    fn default() -> Self {
        Self {
            cartesian_tag: "RKorr",
            axis_tag: "AK",
            decimals: 6,
            mode: CorrectionMode::Relative,
        }
    }
}

#[cfg(test)]
mod tests;
