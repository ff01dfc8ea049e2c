//! A small scripted tracker truth for the tracker simulators (NDI and DTrack): static or slowly
//! moving tools, optionally dropping out (missing) or leaving the volume for part of a period.
//! The world simulator replaces it through the same [`TrackerTruth`] seam.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use otodrill_devices::{MarkerId, Sample, Status, TimeUs, TrackedMarker, TrackerFrame};
use otodrill_geometry::Transform;

use crate::seam::TrackerTruth;

/// How a scripted tool moves.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Motion {
    Static,
    /// A circle of `radius_mm` in the camera's x-y plane about the base position, one turn per
    /// `period_s`, turning about z with it.
    Circle {
        radius_mm: f64,
        period_s: f64,
    },
}

/// When a scripted tool is not measurable: within every `period_s`, from `start_s` for
/// `length_s` seconds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Dropout {
    pub period_s: f64,
    pub start_s: f64,
    pub length_s: f64,
    /// `Missing` (occluded) or `OutOfVolume`.
    pub status: Status,
}

/// One scripted tool.
#[derive(Debug, Clone, PartialEq)]
pub struct ScriptedTool {
    pub id: MarkerId,
    /// `cam_T_marker` at time zero.
    pub base: Isometry3<f64>,
    pub motion: Motion,
    pub dropout: Option<Dropout>,
    /// The fit error the device reports, mm.
    pub rms_mm: f64,
}

impl ScriptedTool {
    pub fn pose_at(&self, t_s: f64) -> Isometry3<f64> {
        match self.motion {
            Motion::Static => self.base,
            Motion::Circle {
                radius_mm,
                period_s,
            } => {
                let a = if period_s > 0.0 {
                    std::f64::consts::TAU * t_s / period_s
                } else {
                    0.0
                };
                let offset = Vector3::new(radius_mm * a.cos(), radius_mm * a.sin(), 0.0);
                let turn = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.1 * a.sin());
                Isometry3::from_parts(
                    Translation3::from(self.base.translation.vector + offset),
                    turn * self.base.rotation,
                )
            }
        }
    }

    /// `Valid` or the dropout's status at `t_s`.
    pub fn status_at(&self, t_s: f64) -> Status {
        match self.dropout {
            Some(d) if d.period_s > 0.0 => {
                let phase = t_s.rem_euclid(d.period_s);
                if phase >= d.start_s && phase < d.start_s + d.length_s {
                    d.status
                } else {
                    Status::Valid
                }
            }
            _ => Status::Valid,
        }
    }
}

/// Frames at `rate_hz` of a list of scripted tools; frame `k` describes time `k / rate_hz`.
#[derive(Debug, Clone)]
pub struct ScriptedTracker {
    pub tools: Vec<ScriptedTool>,
    pub rate_hz: f64,
    last_frame: Option<u64>,
}

impl ScriptedTracker {
    pub fn new(tools: Vec<ScriptedTool>, rate_hz: f64) -> Self {
        Self {
            tools,
            rate_hz: if rate_hz.is_finite() && rate_hz > 0.0 {
                rate_hz
            } else {
                60.0
            },
            last_frame: None,
        }
    }

    /// Three tools 200 mm apart, 1 m in front of the camera: `0` static, `1` circling 20 mm
    /// every 10 s, `2` circling 10 mm every 20 s and occluded for 0.5 s of every 5 s.
    pub fn default_tools(rate_hz: f64) -> Self {
        let at = |x: f64| Isometry3::translation(x, 0.0, -1000.0);
        let tools = vec![
            ScriptedTool {
                id: MarkerId("0".into()),
                base: at(-200.0),
                motion: Motion::Static,
                dropout: None,
                rms_mm: 0.1,
            },
            ScriptedTool {
                id: MarkerId("1".into()),
                base: at(0.0),
                motion: Motion::Circle {
                    radius_mm: 20.0,
                    period_s: 10.0,
                },
                dropout: None,
                rms_mm: 0.12,
            },
            ScriptedTool {
                id: MarkerId("2".into()),
                base: at(200.0),
                motion: Motion::Circle {
                    radius_mm: 10.0,
                    period_s: 20.0,
                },
                dropout: Some(Dropout {
                    period_s: 5.0,
                    start_s: 4.0,
                    length_s: 0.5,
                    status: Status::Missing,
                }),
                rms_mm: 0.15,
            },
        ];
        Self::new(tools, rate_hz)
    }

    /// The frame index current at `now`.
    pub fn frame_index(&self, now: TimeUs) -> u64 {
        // The epsilon keeps exact multiples of the period (0.12 s at 25 Hz) on their frame.
        let k = (now.0 as f64 * self.rate_hz / 1e6 + 1e-6).floor();
        if k > 0.0 { k as u64 } else { 0 }
    }

    /// Frame `k`, whether or not it was delivered before.
    pub fn frame_at(&self, k: u64) -> TrackerFrame {
        let t_s = k as f64 / self.rate_hz;
        let t = TimeUs::from_secs_f64(t_s);
        let markers = self
            .tools
            .iter()
            .map(|tool| {
                let status = tool.status_at(t_s);
                let pose = if status == Status::Valid {
                    Sample::valid(Transform::from_isometry(tool.pose_at(t_s)), t, t)
                } else {
                    Sample::unusable(status, t, t)
                };
                TrackedMarker {
                    id: tool.id.clone(),
                    pose,
                    quality: Some(tool.rms_mm),
                }
            })
            .collect();
        TrackerFrame {
            frame_number: k,
            measured_at: t,
            received_at: t,
            markers,
        }
    }
}

impl TrackerTruth for ScriptedTracker {
    fn frame(&mut self, now: TimeUs) -> Option<TrackerFrame> {
        let k = self.frame_index(now);
        if self.last_frame == Some(k) {
            return None;
        }
        self.last_frame = Some(k);
        Some(self.frame_at(k))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_advance_at_the_rate_and_tools_drop_out() {
        let mut s = ScriptedTracker::default_tools(25.0);
        let f = s.frame(TimeUs(0)).unwrap();
        assert_eq!(f.frame_number, 0);
        assert!(s.frame(TimeUs(39_999)).is_none());
        assert_eq!(s.frame(TimeUs(40_000)).unwrap().frame_number, 1);
        let occluded = s.frame_at(25 * 4 + 5); // 4.2 s
        assert_eq!(occluded.markers[2].pose.status(), Status::Missing);
        assert_eq!(occluded.markers[1].pose.status(), Status::Valid);
    }
}
