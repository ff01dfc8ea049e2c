//! Layer 4 of otodrill: the device drivers.
//!
//! A **driver** moves protocol messages over a transport (UDP, TCP, a serial line) and
//! implements the workstation's [`otodrill_devices::Robot`] or [`otodrill_devices::Tracker`].
//! It never blocks the control cycle: every call is non-blocking and takes the runtime's time.
//! The device simulators that play the other side of each protocol live in the simulation crate
//! (`otodrill-sim`), which tests every driver against its peer over a real socket or
//! pseudo-terminal; nothing here depends on it.
//!
//! Device URLs ([`url`]): `kuka-rsi://LISTEN_ADDR:PORT`, `melfa://ROBOT_ADDR:PORT`,
//! `ndi-tcp://HOST:PORT`, `ndi-serial:///dev/ttyUSB0?baud=115200`, `dtrack://LISTEN_ADDR:PORT`.

pub mod dtrack;
pub mod faults;
pub mod igtl;
pub mod melfa;
pub mod ndi;
pub mod robot_poll;
pub mod rsi;
pub mod udp;
pub mod url;
