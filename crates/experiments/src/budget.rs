//! The error budget: the lateral experiment rerun with one error source
//! switched off at a time, so each source's part of the final error shows. A source is off
//! when the simulation makes it (nearly) perfect: the tracker without noise or bias, the robot
//! without kinematic errors or play, the drill and base calibration replaced by the truth,
//! the registration replaced by the phantom's true pose. What is left with every source off
//! is the control loop's own error.

use otodrill_formats::sim::KinematicErrorPreset;
use otodrill_formats::system::SystemConfig;

use crate::lateral::RunOptions;

/// An error source that can be switched off.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Source {
    Tracker,
    Robot,
    Calibration,
    Registration,
}

impl Source {
    pub const ALL: [Source; 4] = [
        Source::Tracker,
        Source::Robot,
        Source::Calibration,
        Source::Registration,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Self::Tracker => "tracker noise and bias",
            Self::Robot => "robot kinematics and repeatability",
            Self::Calibration => "drill and base calibration",
            Self::Registration => "registration",
        }
    }

    pub fn key(self) -> &'static str {
        match self {
            Self::Tracker => "tracker",
            Self::Robot => "robot",
            Self::Calibration => "calibration",
            Self::Registration => "registration",
        }
    }
}

/// A residual small enough to be no error but large enough for the noise estimates that
/// divide by it (mm).
const NEGLIGIBLE_MM: f64 = 1e-3;

/// `cfg` and `opts` with `sources` switched off.
pub fn without(
    cfg: &SystemConfig,
    opts: &RunOptions,
    sources: &[Source],
) -> (SystemConfig, RunOptions) {
    let (mut cfg, mut opts) = (cfg.clone(), *opts);
    for s in sources {
        match s {
            Source::Tracker => {
                cfg.tracker.noise_rms_mm = NEGLIGIBLE_MM;
                cfg.sim.tracker.jitter_rms_mm = NEGLIGIBLE_MM;
                cfg.sim.tracker.latency_jitter_ms = 0.0;
            }
            Source::Robot => {
                cfg.sim.robot.kinematic_errors = KinematicErrorPreset::None;
                cfg.robot.repeatability_mm = NEGLIGIBLE_MM * 1e-2;
            }
            Source::Calibration => opts.ideal.calibration = true,
            Source::Registration => opts.ideal.registration = true,
        }
    }
    (cfg, opts)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lateral::Pipeline;

    #[test]
    fn each_source_changes_only_its_own_settings() {
        let cfg = SystemConfig::from_embedded("hannover").unwrap().unwrap();
        let opts = RunOptions::new(Pipeline::IMPROVED);
        let (c, o) = without(&cfg, &opts, &[Source::Calibration]);
        assert_eq!(
            (c, o.ideal.calibration, o.ideal.registration),
            (cfg.clone(), true, false)
        );
        let (c, o) = without(&cfg, &opts, &[Source::Tracker]);
        assert_eq!(o, opts);
        assert!(c.tracker.noise_rms_mm < 0.01 && c.robot == cfg.robot);
        let (c, _) = without(&cfg, &opts, &Source::ALL);
        assert_eq!(c.sim.robot.kinematic_errors, KinematicErrorPreset::None);
    }
}
