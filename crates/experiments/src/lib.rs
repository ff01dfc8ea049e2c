//! Layer 7: the accuracy experiments of sec. 6 on the simulated Hannover and Vanderbilt systems,
//! through the workstation's own pipeline: the pointer is pivot-calibrated, the phantom is
//! registered by touching its spheres, the drill is calibrated by the site's method, the robot
//! base by hand-eye calibration, and each channel is drilled by the control loop; the CMM then
//! measures what the material shows.

pub mod absolute;
pub mod budget;
pub mod campaign;
pub mod faults;
pub mod figures;
pub mod fusion_figure;
pub mod lateral;
pub mod parallel;
pub mod planning;
pub mod setup;
pub mod study;
