//! Layer 6 of otodrill: the workstation's runtime. The safety supervisor between the controller
//! and the robot driver, the procedure's state machine, and the control cycle, which runs over a
//! [`link::Link`]: real devices in real time here, simulated ones from the simulation crate
//! (`otodrill-sim`), which attaches through the same trait and a [`link::Observer`]. Nothing
//! here depends on a simulator.

pub mod connect;
pub mod cycle;
pub mod evdev;
pub mod hmi;
pub mod igtl_stream;
pub mod link;
pub mod procedure;
pub mod realtime;
pub mod record;
pub mod recorder_thread;
pub mod roles;
pub mod safety;
pub mod terminal;
pub mod virtual_time;
