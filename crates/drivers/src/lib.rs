//! Layer 4 of otodrill: drivers and device simulators.
//!
//! - A **driver** moves protocol messages over a transport (UDP, TCP, a serial line) and
//!   implements the workstation's [`otodrill_devices::Robot`] or [`otodrill_devices::Tracker`].
//!   It never blocks the control cycle: every call is non-blocking and takes the runtime's time.
//! - A **simulator** plays the device's side of the same protocol with the device's timing and
//!   fault behaviour, so every driver is tested against a peer over a real socket or
//!   pseudo-terminal. Simulators take their truth through the [`seam`]: a small scripted model
//!   of their own, or the world simulator (layer 5) implementing the same traits.
//!
//! Device URLs ([`url`]): `kuka-rsi://LISTEN_ADDR:PORT`, `melfa://ROBOT_ADDR:PORT`,
//! `ndi-tcp://HOST:PORT`, `ndi-serial:///dev/ttyUSB0?baud=115200`, `dtrack://LISTEN_ADDR:PORT`.

pub mod dtrack;
pub mod igtl;
pub mod melfa;
pub mod ndi;
pub mod robot_poll;
pub mod rsi;
pub mod seam;
pub mod udp;
pub mod url;
