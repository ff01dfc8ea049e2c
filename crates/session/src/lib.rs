//! A site's session, step by step, the one path from the demo to the patient. Each step is a
//! function that takes the devices (a [`station::Station`] over the runtime's link) and returns
//! a typed result, in the shape of the file that can replace it:
//!
//! | step | module | result |
//! |---|---|---|
//! | pivot the pointer, touch the fiducials (any order), register | [`capture`], [`identify`] | `RegistrationFile` |
//! | calibrate the drill: two-bit or detent | [`capture`] | `DrillFile` |
//! | calibrate the robot base (hand-eye, turns with rest detection) | [`base`] | `HandEyeFile` |
//! | record the static noise | [`noise`] | the fusion's R |
//! | predict the accuracy at the targets | [`prediction`] | per-target error distribution |
//! | pass the quality gates | [`gates`] | the procedure, ready to align |
//! | align, drill under the operator, retract | [`drill`] | the control loop |
//!
//! [`setup::run`] runs the set-up's steps in order. `otodrill run` drives them against real
//! devices in real time, the demo against the simulated ones in lockstep; nothing here knows
//! which.

pub mod base;
pub mod capture;
pub mod drill;
pub mod gates;
pub mod identify;
pub mod noise;
pub mod prediction;
pub mod roles;
pub mod setup;
pub mod station;
