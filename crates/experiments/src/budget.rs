//! The error budget: the lateral experiment rerun with one error source
//! switched off at a time, so each source's part of the final error shows. A source is off
//! when the simulation makes it (nearly) perfect: each of the tracker's three parts (jitter,
//! drift, bias over the volume) alone, the others kept as they were; the robot without
//! kinematic errors or play; the drill and base calibration replaced by the truth; the
//! registration replaced by the phantom's true pose; the calliper and the CMM without error.
//! What is left with every source off is the control loop's own error.

use otodrill_formats::sim::KinematicErrorPreset;
use otodrill_formats::system::SystemConfig;

use crate::lateral::RunOptions;

/// An error source that can be switched off.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Source {
    TrackerJitter,
    TrackerDrift,
    TrackerBias,
    Robot,
    Calibration,
    Registration,
    Measurement,
}

impl Source {
    pub const ALL: [Source; 7] = [
        Source::TrackerJitter,
        Source::TrackerDrift,
        Source::TrackerBias,
        Source::Robot,
        Source::Calibration,
        Source::Registration,
        Source::Measurement,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Self::TrackerJitter => "tracker jitter",
            Self::TrackerDrift => "tracker drift",
            Self::TrackerBias => "tracker bias over the volume",
            Self::Robot => "robot kinematics and repeatability",
            Self::Calibration => "drill and base calibration",
            Self::Registration => "registration",
            Self::Measurement => "calliper and CMM",
        }
    }

    pub fn key(self) -> &'static str {
        match self {
            Self::TrackerJitter => "tracker-jitter",
            Self::TrackerDrift => "tracker-drift",
            Self::TrackerBias => "tracker-bias",
            Self::Robot => "robot",
            Self::Calibration => "calibration",
            Self::Registration => "registration",
            Self::Measurement => "measurement",
        }
    }
}

/// The tracker's accuracy without one of its parts: the others keep their size.
fn accuracy_without(cfg: &SystemConfig, part: Source) -> f64 {
    let t = &cfg.sim.tracker;
    let total = cfg.tracker.noise_rms_mm.powi(2);
    let bias = (total - t.jitter_rms_mm.powi(2) - t.drift_rms_mm.powi(2)).max(0.0);
    let left = match part {
        Source::TrackerJitter => total - t.jitter_rms_mm.powi(2),
        Source::TrackerDrift => total - t.drift_rms_mm.powi(2),
        _ => total - bias,
    };
    left.max(0.0).sqrt().max(NEGLIGIBLE_MM)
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
            Source::TrackerJitter => {
                cfg.tracker.noise_rms_mm = accuracy_without(&cfg, *s);
                cfg.sim.tracker.jitter_rms_mm = 0.0;
                cfg.sim.tracker.latency_jitter_ms = 0.0;
            }
            Source::TrackerDrift => {
                cfg.tracker.noise_rms_mm = accuracy_without(&cfg, *s);
                cfg.sim.tracker.drift_rms_mm = 0.0;
            }
            Source::TrackerBias => cfg.tracker.noise_rms_mm = accuracy_without(&cfg, *s),
            Source::Measurement => {
                let l = &mut cfg.sim.phantoms.lateral;
                l.calliper_error_mm = 0.0;
                l.cmm_probe_error_mm = 0.0;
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
        let mut drifting = cfg.clone();
        drifting.sim.tracker.drift_rms_mm = 0.1;
        let bias = |c: &SystemConfig| {
            let t = &c.sim.tracker;
            (c.tracker.noise_rms_mm.powi(2) - t.jitter_rms_mm.powi(2) - t.drift_rms_mm.powi(2))
                .max(0.0)
                .sqrt()
        };
        // Each part of the tracker off leaves the other two as they were.
        let (c, o) = without(&drifting, &opts, &[Source::TrackerJitter]);
        assert_eq!(o, opts);
        assert_eq!(c.sim.tracker.drift_rms_mm, 0.1);
        assert!((bias(&c) - bias(&drifting)).abs() < 1e-9 && c.robot == cfg.robot);
        let (c, _) = without(&drifting, &opts, &[Source::TrackerDrift]);
        assert!((bias(&c) - bias(&drifting)).abs() < 1e-9);
        let (c, _) = without(&drifting, &opts, &[Source::TrackerBias]);
        assert!(bias(&c) < 1e-6 && c.sim.tracker == drifting.sim.tracker);
        let all3 = [
            Source::TrackerJitter,
            Source::TrackerDrift,
            Source::TrackerBias,
        ];
        let (c, _) = without(&drifting, &opts, &all3);
        assert!(c.tracker.noise_rms_mm <= NEGLIGIBLE_MM);
        let (c, _) = without(&cfg, &opts, &Source::ALL);
        assert_eq!(c.sim.robot.kinematic_errors, KinematicErrorPreset::None);
    }
}
