//! The simulated world. It stands beside the layers, not among them: it may use the lower ones
//! (geometry, algorithms, devices, formats, imaging), and no production crate depends on it.
//!
//! A KUKA KR 3 or Mitsubishi RV-3S that is repeatable but not absolutely accurate (sec. 3.1),
//! an optical tracker that is noisy, slow and late (sec. 3.2), a patient who sometimes moves
//! (sec. 5.2), in integer-microsecond virtual time. Every error source draws from its own seeded
//! stream ([`streams`]), so one seed gives a bit-identical run and switching one source off does
//! not change the others. Parameters come from data sheets, the literature and the paper (each
//! number's source is in the system files' comments and `docs/system-files.md`). A magnitude no
//! source gives is chosen within its cited range by `otodrill study fit` against the paper's
//! lateral experiment, and checked on its absolute one (`docs/simulator.md`).

pub mod assistant;
pub mod bias;
pub mod clock;
pub mod cmm;
pub mod ct;
pub mod drill;
pub mod kinematics;
pub mod marker_error;
pub mod patient;
pub mod phantom;
pub mod robot;
pub mod seam;
pub mod streams;
pub mod temporal_bone;
pub mod tracker;
pub mod world;
