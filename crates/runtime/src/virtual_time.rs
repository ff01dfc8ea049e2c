//! The loop over a link: every robot cycle the link runs the devices (real ones on the wall
//! clock, or simulated ones in virtual time), the tracker's newest frame and the robot's state
//! feed [`ControlLoop::cycle`], and its command goes back to the robot. The loop's parameters
//! come from the system file and the measured noise ([`loop_config`], [`fusion_from_static`]).

use otodrill_algorithms::control::{PiGains, PiLimits};
use otodrill_algorithms::kalman::{ChannelNoise, FusionConfig, estimate_static_noise};
use otodrill_algorithms::patient_filter::PatientFilterParams;
use otodrill_devices::{RobotCommand, TimeUs, TrackerFrame};
use otodrill_formats::system::SystemConfig;
use otodrill_geometry::Transform;
use otodrill_geometry::frames::{Rob, Tcp, Tool};

use crate::cycle::{ControlLoop, Inputs, LoopConfig, LoopMarkers, Outputs};
use crate::hmi::{Operator, Script, ScriptSegment};
use crate::link::{Link, Observer};
use crate::procedure::State;
use crate::record::{CycleRecorder, RecordedInputs};
use crate::safety::SafetyLimits;

/// The share of the step limits' largest acceleration taken as the fusion's process noise.
const ACCEL_SHARE: f64 = 0.1;

/// The share of the robot's step limits the controller may use; the rest is the supervisor's
/// margin against rounding.
const CONTROL_SHARE: f64 = 0.9;

/// The following limit in the robot's largest steps: a robot that follows lags its commands by
/// its servo lag and a cycle or two of latency, at most a few steps at full speed (the
/// campaign's clean runs measure the margin).
const FOLLOWING_STEPS: f64 = 10.0;

/// The patient-motion limit in the tracker's accuracy figures: a still patient's reference seen
/// at two moments differs by the part of the tracker's error that wanders in time, up to about
/// √2 times the accuracy, so a lower limit stops a patient who did not move (1.7 % of the
/// simulated holes stopped at 0.5 mm, with the drift the simulator is fitted with).
const PATIENT_MOTION_ACCURACIES: f64 = 3.0;

/// The least patient-motion limit, mm.
const PATIENT_MOTION_MIN_MM: f64 = 0.5;

/// The supervisor's default limits (a `[safety]` section may tighten them).
pub fn default_safety(cfg: &SystemConfig) -> SafetyLimits {
    let period_us = (1e6 / cfg.tracker.rate_hz) as i64;
    let latency_us = (cfg.tracker.latency_ms * 1e3) as i64;
    let max_speed_mm_s = 2.0 * cfg.robot.max_step_mm / (cfg.robot.cycle_ms * 1e-3);
    SafetyLimits {
        // A sample is stale when the tracker has been silent as long as the silent check waits:
        // three periods after its arrival (a marker missing from an arriving frame stops at once).
        marker_max_age_us: latency_us + 3 * period_us,
        tracker_silent_us: 3 * period_us,
        patient_motion_mm: (PATIENT_MOTION_ACCURACIES * cfg.tracker.noise_rms_mm)
            .max(PATIENT_MOTION_MIN_MM),
        corridor_mm: 0.5,
        depth_margin_mm: 0.5,
        max_step_mm: cfg.robot.max_step_mm,
        max_step_rad: cfg.robot.max_step_deg.to_radians(),
        max_speed_mm_s,
        following_mm: FOLLOWING_STEPS * cfg.robot.max_step_mm,
        // Three times the farthest the drill may go between two frames at the speed limit.
        marker_jump_mm: 3.0 * max_speed_mm_s / cfg.tracker.rate_hz,
    }
}

/// The loop's parameters from a system file and the noise the workstation measured.
pub fn loop_config(cfg: &SystemConfig, fusion: FusionConfig) -> LoopConfig {
    let c = &cfg.control;
    let pf = &cfg.patient_filter;
    LoopConfig {
        cycle_us: (cfg.robot.cycle_ms * 1e3).round() as i64,
        fusion,
        gains: PiGains {
            kp_position: c.kp_position,
            ki_position_per_s: c.ki_position_per_s,
            kp_orientation: c.kp_orientation,
            ki_orientation_per_s: c.ki_orientation_per_s,
        },
        // The controller stays inside the supervisor's limits, which are the backstop.
        limits: PiLimits {
            max_step_mm: CONTROL_SHARE * cfg.robot.max_step_mm,
            max_step_rad: CONTROL_SHARE * cfg.robot.max_step_deg.to_radians(),
            max_integral_mm: 0.5 * cfg.robot.max_step_mm,
            max_integral_rad: 0.5 * cfg.robot.max_step_deg.to_radians(),
        },
        safety: default_safety(cfg),
        patient_filter: PatientFilterParams {
            static_alpha: pf.static_alpha,
            moving_alpha: pf.moving_alpha,
            slerp_static_alpha: pf.slerp_static_alpha,
            slerp_moving_alpha: pf.slerp_moving_alpha,
            threshold_mm: pf.threshold_mm,
            threshold_rad: pf.threshold_deg.to_radians(),
            settle_samples: 5,
        },
        standoff_mm: 5.0,
        max_insertion_speed_mm_s: 1.0,
        retract_speed_mm_s: 2.0,
        align_tolerance_mm: 0.05,
        align_cycles: 10,
        feed_forward: false,
    }
}

/// The optical TCP in `rob` (`rob_T_cam cam_T_tool tool_T_tcp`) of a frame that sees both the
/// drill's marker and the robot base's.
pub fn optical_tcp(
    frame: &TrackerFrame,
    ids: &LoopMarkers,
    tool_t_tcp: &Transform<Tool, Tcp>,
) -> Option<Transform<Rob, Tcp>> {
    let tool = frame.pose::<Tool>(&ids.drill)?;
    let rob = frame.pose::<Rob>(&ids.robot_base)?;
    Some(rob.inverse() * tool * *tool_t_tcp)
}

/// The fusion's configuration from the frames of a static recording (the robot holding still):
/// R from the jitter of the optical TCP ([`estimate_static_noise`]), Q from the step limits;
/// `None` with fewer than two frames that see the drill and the robot base. The paper's
/// filter: callers choose the improvements with [`FusionConfig::with`].
pub fn fusion_from_static(
    frames: &[TrackerFrame],
    ids: &LoopMarkers,
    tool_t_tcp: &Transform<Tool, Tcp>,
    cfg: &SystemConfig,
) -> Option<FusionConfig> {
    let poses: Vec<Transform<Rob, Tcp>> = frames
        .iter()
        .filter_map(|f| optical_tcp(f, ids, tool_t_tcp))
        .collect();
    let noise = estimate_static_noise(&poses)?;
    let step_s = cfg.kalman.sample_time_s;
    // Process noise: a tenth of the largest acceleration the step limits allow (a full step
    // gained or lost in one cycle). A hundredth left the paper's filter ~150 ms late on the
    // 40 ms Vanderbilt cycle, and one more cycle of delay (the robot's real protocol in
    // lockstep) made the loop oscillate.
    let cycle_s2 = (cfg.robot.cycle_ms * 1e-3).powi(2);
    let accel_mm = ACCEL_SHARE * cfg.robot.max_step_mm / cycle_s2;
    let accel_rad = ACCEL_SHARE * cfg.robot.max_step_deg.to_radians() / cycle_s2;
    let velocity_var = |v: nalgebra::Vector3<f64>| v / (step_s * step_s) * 1e-2;
    let t = ChannelNoise::from_measured(
        noise.position_var_mm2,
        velocity_var(noise.position_var_mm2),
        accel_mm,
        step_s,
    );
    let r = ChannelNoise::from_measured(
        noise.euler_var_rad2,
        velocity_var(noise.euler_var_rad2),
        accel_rad,
        step_s,
    );
    Some(FusionConfig::paper(t, r))
}

/// What happened in one drilling run.
#[derive(Debug, Clone, PartialEq)]
pub struct RunSummary {
    pub final_state: State,
    pub stopped_by: Option<&'static str>,
    pub stop_time: Option<TimeUs>,
    pub cycles: u64,
    /// The cycles in which the supervisor saw evidence of some fault (before persistence).
    pub evidence: Vec<TimeUs>,
    pub outputs_last: Option<Outputs>,
    /// Why the recording stopped early, if it did.
    pub record_error: Option<String>,
}

/// A scripted operator who holds the control and advances at `speed_mm_s` from `start`.
pub fn steady_operator(start: TimeUs, speed_mm_s: f64) -> Script {
    Script(vec![ScriptSegment {
        from: start,
        until: TimeUs(i64::MAX),
        speed_mm_s,
    }])
}

/// Runs `lp` over `link` with `operator` until the procedure is done or faulted, or `until`.
/// `recorder`, if given, records every cycle's inputs and outputs (it must have been created for
/// `lp` before its first cycle; a failed write ends the recording, not the run, and is
/// reported). `observer` is told of each cycle before the devices run and after the command went
/// out (a simulation injects its faults and keeps its truth there).
pub fn run(
    link: &mut dyn Link,
    lp: &mut ControlLoop,
    operator: &mut dyn Operator,
    until: TimeUs,
    mut recorder: Option<&mut dyn CycleRecorder>,
    observer: &mut dyn Observer,
) -> RunSummary {
    let cycle_us = lp.config().cycle_us;
    let mut s = RunSummary {
        final_state: lp.procedure().state(),
        stopped_by: None,
        stop_time: None,
        cycles: 0,
        evidence: Vec::new(),
        outputs_last: None,
        record_error: None,
    };
    let mut t = link.now();
    while t < until {
        t = TimeUs(t.0 + cycle_us);
        observer.before_cycle(t);
        let tap = link.exchange(t);
        let hmi = operator.input(t, cycle_us as f64 * 1e-6);
        if operator.wants_to_stop() {
            link.send(t, &RobotCommand::Hold, false);
            s.stopped_by = Some("operator");
            s.stop_time = Some(t);
            break;
        }
        let spindle_at_speed = link.spindle_at_speed();
        let inputs = Inputs {
            now: t,
            frame: tap.frame.as_ref(),
            robot: tap.robot.as_ref(),
            malformed: tap.malformed,
            hmi,
            spindle_at_speed,
        };
        let out = lp.cycle(&inputs);
        let recorded = || RecordedInputs::taken(t, tap, hmi, spindle_at_speed);
        if let Some(Err(e)) = recorder.as_mut().map(|r| r.cycle(recorded(), &out)) {
            s.record_error = Some(e.to_string());
            recorder = None;
        }
        link.send(t, &out.command, out.spindle_on);
        observer.after_cycle(t, &out);
        if !lp.supervisor().findings(&out.evidence).is_empty() {
            s.evidence.push(t);
        }
        s.cycles += 1;
        if let crate::safety::Decision::Hold(r) = out.decision
            && s.stopped_by.is_none()
        {
            s.stopped_by = Some(r.name());
            s.stop_time = Some(t);
        }
        s.final_state = out.state;
        s.outputs_last = Some(out);
        if matches!(out.state, State::Done | State::Fault) {
            break;
        }
    }
    s
}
