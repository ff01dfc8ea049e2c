//! The NDI Combined API device simulator: the sans-IO [`NdiDevice`] and [`NdiSim`], which serves
//! it over TCP or a pseudo-terminal.

pub mod device;
pub mod sim;

pub use device::{NdiDevice, NdiDeviceConfig};
pub use sim::{NdiSim, SimHandle};

use otodrill_devices::MarkerId;
use otodrill_formats::system::{SystemConfig, TrackerId};
use otodrill_protocols::ndi::{ROM_LEN, RomError, encode_rom};

/// The marker geometry of the system's NDI passive tools (those named by a definition file),
/// by which the simulated device identifies what a host uploads.
pub fn geometry_of(cfg: &SystemConfig) -> Vec<(MarkerId, Vec<[f64; 3]>)> {
    cfg.tools
        .iter()
        .filter(|t| matches!(t.tracker_id, TrackerId::Name(_)))
        .map(|t| (MarkerId(t.name.clone()), t.markers_mm.clone()))
        .collect()
}

/// The definition files of the system's simulated passive tools: for each tool named by a
/// file, that path (relative to the system file) and the image of its `markers_mm`.
pub fn tool_definitions(cfg: &SystemConfig) -> Result<Vec<(String, [u8; ROM_LEN])>, RomError> {
    cfg.tools
        .iter()
        .filter_map(|t| match &t.tracker_id {
            TrackerId::Name(p) => Some((p.clone(), encode_rom(&t.markers_mm))),
            TrackerId::Number(_) => None,
        })
        .map(|(p, image)| Ok((p, image?)))
        .collect()
}

#[cfg(test)]
mod tests;
