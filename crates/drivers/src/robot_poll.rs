//! What a robot driver's `poll` reports once it has read and answered what arrived: the one
//! rule the RSI and MXT drivers share.

use otodrill_devices::{DeviceError, RobotState, Sample, TimeUs};

/// The newest state if one came; else the decode error of the malformed messages, if only
/// those came; else `Lost` once the controller (heard from at `last_rx`) has been silent
/// longer than `lost_after_us`; else nothing yet.
pub(crate) fn outcome(
    latest: Option<Sample<RobotState>>,
    malformed: Option<String>,
    last_rx: Option<TimeUs>,
    now: TimeUs,
    lost_after_us: i64,
) -> Result<Option<Sample<RobotState>>, DeviceError> {
    if let Some(s) = latest {
        return Ok(Some(s));
    }
    if let Some(e) = malformed {
        return Err(DeviceError::Protocol(e));
    }
    match last_rx.map(|t| now.since(t)) {
        Some(silent_us) if silent_us > lost_after_us => Err(DeviceError::Lost { silent_us }),
        _ => Ok(None),
    }
}
