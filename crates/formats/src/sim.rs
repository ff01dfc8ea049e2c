//! `[sim]` of a system file: how the world simulator models this system. Ignored when driving
//! real devices. Every key has a default (from data sheets and the literature, or marked as an
//! assumption; `docs/system-files.md` gives each source), so a system file may leave the
//! section out.

use serde::{Deserialize, Serialize};

use crate::system::{ConfigIssue, issue, non_negative, positive};

/// `[sim]`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimConfig {
    pub robot: SimRobotConfig,
    pub tracker: SimTrackerConfig,
    pub patient: SimPatientConfig,
    pub tools: SimToolsConfig,
    pub phantoms: SimPhantomsConfig,
}

/// `[sim.phantoms]`: the phantoms of sec. 6. The paper's figures are not in the text we have, so
/// their geometry is our reconstruction, stated here (block frame: origin at a corner of the
/// entry face, x along the longest edge, z out of the entry face).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimPhantomsConfig {
    pub lateral: LateralBlockConfig,
    pub absolute: AbsoluteBlockConfig,
}

/// The most holes a lateral block may have.
pub const MAX_HOLES: usize = 400;

/// `[sim.phantoms.lateral]`: the aluminium block of sec. 6.1.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LateralBlockConfig {
    pub size_mm: [f64; 3],
    /// Holes along x and y, centred on the entry face.
    pub hole_grid: [usize; 2],
    pub hole_pitch_mm: [f64; 2],
    pub hole_diameter_mm: f64,
    /// The target lies this far below the bottom face (sec. 6.1: 2 mm).
    pub target_beyond_mm: f64,
    pub sphere_diameter_mm: f64,
    /// Sphere centres on their mounts, block frame.
    pub spheres_mm: Vec<[f64; 3]>,
    /// The sphere positions are "measured by calliper" at this resolution, each coordinate
    /// with a Gaussian error of this sd.
    pub calliper_resolution_mm: f64,
    pub calliper_error_mm: f64,
    /// The CMM's probing error (sd per probed point) on the holes' walls.
    pub cmm_probe_error_mm: f64,
}

impl Default for LateralBlockConfig {
    fn default() -> Self {
        Self {
            size_mm: [125.0, 75.0, 35.0],
            hole_grid: [6, 4],
            hole_pitch_mm: [20.0, 16.0],
            hole_diameter_mm: 10.0,
            target_beyond_mm: 2.0,
            sphere_diameter_mm: 5.0,
            spheres_mm: vec![
                [4.0, 4.0, 6.0],
                [121.0, 4.0, 9.0],
                [121.0, 71.0, 6.0],
                [4.0, 71.0, 12.0],
                [62.5, 81.0, -17.5],
            ],
            calliper_resolution_mm: 0.01,
            calliper_error_mm: 0.012,
            cmm_probe_error_mm: 0.002,
        }
    }
}

/// One planned trajectory of the absolute experiment: its target and the direction it comes
/// from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrajectoryConfig {
    pub name: String,
    /// Target x, y in the block frame and its depth below the entry face.
    pub target_xy_mm: [f64; 2],
    pub depth_mm: f64,
    /// Tilt from the face's normal, and the direction of the tilt from +x toward +y.
    pub inclination_deg: f64,
    pub azimuth_deg: f64,
}

/// `[sim.phantoms.absolute]`: the acrylic block of sec. 6.3.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AbsoluteBlockConfig {
    pub size_mm: [f64; 3],
    pub sphere_diameter_mm: f64,
    pub spheres_mm: Vec<[f64; 3]>,
    pub trajectories: Vec<TrajectoryConfig>,
}

impl Default for AbsoluteBlockConfig {
    fn default() -> Self {
        let t =
            |name: &str, x: f64, y: f64, depth_mm: f64, inclination_deg: f64, azimuth_deg: f64| {
                TrajectoryConfig {
                    name: name.into(),
                    target_xy_mm: [x, y],
                    depth_mm,
                    inclination_deg,
                    azimuth_deg,
                }
            };
        Self {
            size_mm: [80.0, 60.0, 50.0],
            sphere_diameter_mm: 5.0,
            spheres_mm: vec![[10.0, 10.0, -8.0], [70.0, 15.0, -25.0], [38.0, 52.0, -40.0]],
            trajectories: vec![
                t("T1", 25.0, 25.0, 30.0, 0.0, 0.0),
                t("T2", 40.0, 30.0, 35.0, 10.0, 45.0),
                t("T3", 55.0, 28.0, 38.0, 20.0, 160.0),
                t("T4", 30.0, 38.0, 32.0, 30.0, 140.0),
                t("T5", 50.0, 42.0, 40.0, 15.0, 20.0),
                t("T6", 62.0, 36.0, 34.0, 25.0, 100.0),
            ],
        }
    }
}

/// `[sim.tools]`: errors of the tools and their use.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimToolsConfig {
    /// The drill tip's inadvertent deflection while the detent marker presses on it during
    /// calibration (sec. 7), in the TCP frame.
    pub calibration_deflection_mm: [f64; 3],
}

/// The as-built robot's kinematic errors, as presets (the magnitudes and their TCP errors are
/// documented on `otodrill_world::kinematics::KinematicErrors`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum KinematicErrorPreset {
    None,
    Good,
    Default,
    Poor,
}

/// `[sim.robot]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimRobotConfig {
    pub kinematic_errors: KinematicErrorPreset,
    /// First-order lag of the joint servos.
    pub servo_time_constant_ms: f64,
    /// Encoder resolution at the joint.
    pub encoder_resolution_urad: f64,
    /// Correlation time of the transmission error behind the encoders (repeatability).
    pub repeatability_correlation_s: f64,
}

impl Default for SimRobotConfig {
    fn default() -> Self {
        Self {
            kinematic_errors: KinematicErrorPreset::Default,
            servo_time_constant_ms: 20.0,
            encoder_resolution_urad: 1.5,
            repeatability_correlation_s: 0.5,
        }
    }
}

/// The tracker's measurement volume.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum VolumeShape {
    Unbounded,
    Pyramid,
}

/// `[sim.tracker]` (rate, latency and noise are `[tracker]`'s keys).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimTrackerConfig {
    /// Frame-to-frame jitter of one marker, 3-D RMS; the rest of `tracker.noise_rms_mm` is the
    /// drift and a smooth bias over the volume.
    pub jitter_rms_mm: f64,
    /// Over how far the bias changes.
    pub bias_length_scale_mm: f64,
    /// Temporally correlated drift of each marker, 3-D RMS (part of `tracker.noise_rms_mm`,
    /// like the jitter), and its time constant.
    pub drift_rms_mm: f64,
    pub drift_time_constant_s: f64,
    /// The marker error along the camera's line of sight over the error across it.
    pub depth_ratio: f64,
    /// The distance from the camera at which `tracker.noise_rms_mm` holds; the lateral error
    /// grows as the distance and the depth error as its square. 0: no distance law.
    pub reference_distance_mm: f64,
    /// ± uniform jitter on the latency.
    pub latency_jitter_ms: f64,
    pub volume: VolumeShape,
    pub volume_near_mm: f64,
    pub volume_far_mm: f64,
    pub volume_half_angle_x_deg: f64,
    pub volume_half_angle_y_deg: f64,
    /// Probability that a whole frame is lost.
    pub drop_probability: f64,
    /// Line-of-sight occlusion episodes per body and second, and their mean length.
    pub occlusion_per_s: f64,
    pub occlusion_mean_s: f64,
}

impl Default for SimTrackerConfig {
    fn default() -> Self {
        Self {
            jitter_rms_mm: 0.09,
            bias_length_scale_mm: 300.0,
            drift_rms_mm: 0.0,
            drift_time_constant_s: 10.0,
            depth_ratio: 1.0,
            reference_distance_mm: 0.0,
            latency_jitter_ms: 0.0,
            volume: VolumeShape::Unbounded,
            volume_near_mm: 950.0,
            volume_far_mm: 2400.0,
            volume_half_angle_x_deg: 30.0,
            volume_half_angle_y_deg: 25.0,
            drop_probability: 0.0,
            occlusion_per_s: 0.0,
            occlusion_mean_s: 0.5,
        }
    }
}

/// `[sim.patient]`: the patient's own motion episodes (sec. 5.2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimPatientConfig {
    pub episodes_per_min: f64,
    pub max_shift_mm: f64,
    pub max_turn_deg: f64,
    pub duration_s: f64,
}

impl Default for SimPatientConfig {
    fn default() -> Self {
        Self {
            episodes_per_min: 0.0,
            max_shift_mm: 1.0,
            max_turn_deg: 0.5,
            duration_s: 1.0,
        }
    }
}

impl SimConfig {
    pub fn validate(&self) -> Result<(), ConfigIssue> {
        let r = &self.robot;
        positive(
            "sim.robot.servo_time_constant_ms",
            r.servo_time_constant_ms,
            1000.0,
            "ms",
        )?;
        non_negative(
            "sim.robot.encoder_resolution_urad",
            r.encoder_resolution_urad,
            1e4,
            "µrad",
        )?;
        positive(
            "sim.robot.repeatability_correlation_s",
            r.repeatability_correlation_s,
            3600.0,
            "s",
        )?;
        let t = &self.tracker;
        non_negative(
            "sim.tracker.latency_jitter_ms",
            t.latency_jitter_ms,
            100.0,
            "ms",
        )?;
        non_negative("sim.tracker.drift_rms_mm", t.drift_rms_mm, 10.0, "mm")?;
        positive(
            "sim.tracker.drift_time_constant_s",
            t.drift_time_constant_s,
            3600.0,
            "s",
        )?;
        positive("sim.tracker.depth_ratio", t.depth_ratio, 20.0, "")?;
        non_negative(
            "sim.tracker.reference_distance_mm",
            t.reference_distance_mm,
            1e5,
            "mm",
        )?;
        positive("sim.tracker.volume_near_mm", t.volume_near_mm, 1e5, "mm")?;
        positive("sim.tracker.volume_far_mm", t.volume_far_mm, 1e5, "mm")?;
        if t.volume_far_mm <= t.volume_near_mm {
            return Err(issue(
                "sim.tracker.volume_far_mm",
                "must be beyond volume_near_mm",
            ));
        }
        positive(
            "sim.tracker.volume_half_angle_x_deg",
            t.volume_half_angle_x_deg,
            89.0,
            "deg",
        )?;
        positive(
            "sim.tracker.volume_half_angle_y_deg",
            t.volume_half_angle_y_deg,
            89.0,
            "deg",
        )?;
        non_negative("sim.tracker.drop_probability", t.drop_probability, 1.0, "")?;
        non_negative(
            "sim.tracker.occlusion_per_s",
            t.occlusion_per_s,
            100.0,
            "per s",
        )?;
        positive(
            "sim.tracker.occlusion_mean_s",
            t.occlusion_mean_s,
            3600.0,
            "s",
        )?;
        let p = &self.patient;
        non_negative(
            "sim.patient.episodes_per_min",
            p.episodes_per_min,
            600.0,
            "per min",
        )?;
        non_negative("sim.patient.max_shift_mm", p.max_shift_mm, 100.0, "mm")?;
        non_negative("sim.patient.max_turn_deg", p.max_turn_deg, 90.0, "deg")?;
        positive("sim.patient.duration_s", p.duration_s, 600.0, "s")?;
        self.validate_phantoms()?;
        if self
            .tools
            .calibration_deflection_mm
            .iter()
            .any(|v| !(v.is_finite() && v.abs() <= 10.0))
        {
            return Err(issue(
                "sim.tools.calibration_deflection_mm",
                "each component must be finite and within ±10 mm",
            ));
        }
        Ok(())
    }
}

impl SimConfig {
    fn validate_phantoms(&self) -> Result<(), ConfigIssue> {
        let (l, a) = (&self.phantoms.lateral, &self.phantoms.absolute);
        for (k, v) in l.size_mm.iter().chain(&a.size_mm).enumerate() {
            positive(
                if k < 3 {
                    "sim.phantoms.lateral.size_mm"
                } else {
                    "sim.phantoms.absolute.size_mm"
                },
                *v,
                1000.0,
                "mm",
            )?;
        }
        if l.spheres_mm.len() < 3 || a.spheres_mm.len() < 3 {
            return Err(issue(
                "sim.phantoms",
                "each phantom needs at least 3 spheres to be registered",
            ));
        }
        if l.hole_grid.contains(&0) {
            return Err(issue(
                "sim.phantoms.lateral.hole_grid",
                "needs at least one hole each way",
            ));
        }
        let holes = l.hole_grid[0].saturating_mul(l.hole_grid[1]);
        if holes > MAX_HOLES {
            return Err(issue(
                "sim.phantoms.lateral.hole_grid",
                format!(
                    "{holes} holes: at most {MAX_HOLES} are drilled (the paper's block has 24)"
                ),
            ));
        }
        positive(
            "sim.phantoms.lateral.hole_diameter_mm",
            l.hole_diameter_mm,
            100.0,
            "mm",
        )?;
        for axis in 0..2 {
            let (n, pitch) = (l.hole_grid[axis] as f64, l.hole_pitch_mm[axis]);
            let span = (n - 1.0) * pitch + l.hole_diameter_mm;
            if !(pitch.is_finite() && pitch >= l.hole_diameter_mm && span <= l.size_mm[axis]) {
                return Err(issue(
                    "sim.phantoms.lateral.hole_pitch_mm",
                    format!(
                        "{} holes of {} mm at a {pitch} mm pitch do not fit side by side in the block's {} mm",
                        l.hole_grid[axis], l.hole_diameter_mm, l.size_mm[axis]
                    ),
                ));
            }
        }
        for t in &a.trajectories {
            positive(
                "sim.phantoms.absolute.trajectories.depth_mm",
                t.depth_mm,
                a.size_mm[2],
                "mm",
            )?;
            non_negative(
                "sim.phantoms.absolute.trajectories.inclination_deg",
                t.inclination_deg,
                60.0,
                "deg",
            )?;
        }
        positive(
            "sim.phantoms.lateral.calliper_resolution_mm",
            l.calliper_resolution_mm,
            1.0,
            "mm",
        )?;
        non_negative(
            "sim.phantoms.lateral.calliper_error_mm",
            l.calliper_error_mm,
            1.0,
            "mm",
        )?;
        non_negative(
            "sim.phantoms.lateral.cmm_probe_error_mm",
            l.cmm_probe_error_mm,
            0.1,
            "mm",
        )?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_system_files_state_the_default_phantoms() {
        for name in ["hannover", "vanderbilt"] {
            let cfg = crate::system::SystemConfig::load(name).unwrap();
            assert_eq!(cfg.sim.phantoms, SimPhantomsConfig::default(), "{name}");
        }
    }

    #[test]
    fn a_drift_the_trackers_accuracy_cannot_hold_is_refused() {
        let mut cfg = crate::system::SystemConfig::load("vanderbilt").unwrap();
        assert!(cfg.validate().is_ok());
        // 0.25 mm of accuracy leave √(0.25² − 0.09²) = 0.233 mm beside the jitter.
        cfg.sim.tracker.drift_rms_mm = 0.24;
        assert_eq!(cfg.validate().unwrap_err().key, "sim.tracker.drift_rms_mm");
        cfg.sim.tracker.drift_rms_mm = 0.23;
        assert!(cfg.validate().is_ok());
        cfg.sim.tracker.depth_ratio = 0.0;
        assert_eq!(cfg.validate().unwrap_err().key, "sim.tracker.depth_ratio");
    }

    #[test]
    fn defaults_are_valid_and_a_section_may_be_partial() {
        assert!(SimConfig::default().validate().is_ok());
        let s: SimConfig = toml::from_str("[tracker]\nocclusion_per_s = 0.2\n").unwrap();
        assert_eq!(s.tracker.occlusion_per_s, 0.2);
        assert_eq!(s.robot, SimRobotConfig::default());
        assert!(toml::from_str::<SimConfig>("[robot]\nservo_lag_ms = 3\n").is_err());
        let mut bad = SimConfig::default();
        bad.tracker.volume_far_mm = 900.0;
        assert_eq!(bad.validate().unwrap_err().key, "sim.tracker.volume_far_mm");
    }

    #[test]
    fn a_hole_grid_too_large_to_drill_or_to_fit_is_refused() {
        let with_grid = |grid: [usize; 2], pitch: [f64; 2]| {
            let mut c = SimConfig::default();
            c.phantoms.lateral.hole_grid = grid;
            c.phantoms.lateral.hole_pitch_mm = pitch;
            c.validate().map_err(|e| (e.key, e.message))
        };
        let (key, message) = with_grid([100_000, 100_000], [20.0, 16.0]).unwrap_err();
        assert_eq!(key, "sim.phantoms.lateral.hole_grid");
        assert!(message.contains("10000000000 holes"), "{message}");
        let (key, _) = with_grid([7, 4], [20.0, 16.0]).unwrap_err();
        assert_eq!(
            key, "sim.phantoms.lateral.hole_pitch_mm",
            "7 x 20 mm in 125 mm"
        );
        let (key, _) = with_grid([6, 4], [5.0, 16.0]).unwrap_err();
        assert_eq!(
            key, "sim.phantoms.lateral.hole_pitch_mm",
            "10 mm holes 5 mm apart"
        );
        assert!(with_grid([6, 4], [20.0, 16.0]).is_ok());
    }
}
