//! Layer 2 of otodrill: registration (sec. 4.2), calibration (sec. 4.3), the patient filter
//! (sec. 5.2), the control law (sec. 5.1), trajectories (sec. 4.1) and accuracy statistics
//! (sec. 6.2). Pure functions on numbers: no sockets, threads, clocks or files.

pub mod calibration;
pub mod control;
pub mod kalman;
pub mod patient_filter;
pub mod prediction;
pub mod registration;
pub mod stats;
pub mod trajectory;
