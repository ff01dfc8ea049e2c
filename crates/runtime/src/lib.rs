//! Layer 6 of otodrill: the workstation's runtime. The safety supervisor between the controller
//! and the robot driver, the procedure's state machine, and the control cycle that the same code
//! runs in virtual time against the world, in lockstep over the real protocols and in real time
//! against real devices.

pub mod capture;
pub mod cycle;
pub mod evdev;
pub mod hmi;
pub mod link;
pub mod lockstep;
pub mod procedure;
pub mod realtime;
pub mod record;
pub mod safety;
pub mod terminal;
pub mod virtual_time;
