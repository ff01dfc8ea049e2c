//! NDI Combined API (Polaris, Vega, Aurora): the host driver ([`NdiTracker`], over TCP or a
//! serial line) and the byte links.

pub mod driver;
pub mod link;

pub use crate::faults::{FaultKind, FaultLog};
pub use driver::{NdiConfig, NdiTracker, PollCommand, RomTool, tool_name};
pub use link::{NdiLink, Pty, SerialLink, TcpLink};
