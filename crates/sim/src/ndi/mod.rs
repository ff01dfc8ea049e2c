//! The NDI Combined API device simulator: the sans-IO [`NdiDevice`] and [`NdiSim`], which serves
//! it over TCP or a pseudo-terminal.

pub mod device;
pub mod sim;

pub use device::{NdiDevice, NdiDeviceConfig};
pub use sim::{NdiSim, SimHandle};

#[cfg(test)]
mod tests;
