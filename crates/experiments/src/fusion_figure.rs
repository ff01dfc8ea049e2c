//! Fig. 7 of the paper (sec. 5.3): one coordinate of the TCP in the `rob` frame while the robot
//! moves back and forth, as raw optical data, the raw data low-pass filtered at 3 Hz, the
//! paper's Kalman filter, our improved filter, and the truth, on the simulated world.
//!
//! The run: the robot holds still while the workstation records the optical TCP and measures
//! R from its jitter ([`measure_fusion_noise`], as the paper did); the filters start, the robot
//! holds [`HOLD_US`] longer, then moves along `rob`'s x axis at [`SPEED_MM_S`], reversing every
//! [`HALF_PERIOD_US`] within [`REVERSAL_US`], for [`MOTION_US`], and holds again for
//! [`HOLD_US`]. The translation's velocity Q is set by that motion's largest acceleration (the
//! rule of [`otodrill_algorithms::kalman::noise`]); with the workstation's default, taken from
//! the controller's step limits for the slow motion of drilling, the paper's filter trusts the
//! encoders' velocity too little for these reversals and lags. Every 20 ms filter
//! step (sec. 5.3: T = 0.02 s) records one row: the truth, the newest optical sample (held
//! between the tracker's frames, as the workstation has it), the low-pass of the optical
//! samples, and both filters' estimates, each stepped with whatever arrived since the last step.
//! The optical TCP is eq. 5 with the true `tool_T_tcp`, and the encoders' TCP uses the true
//! `rob_T_base`: the figure shows the fusion, not the calibrations.
//!
//! Each signal is scored against the truth over the motion (from [`SETTLE_US`] after it starts
//! to its end, reversals included): its **lag** is the time shift of the truth that best
//! explains it (the shift that minimises the variance of `signal(t) - truth(t - lag)`, searched
//! on a 1 ms grid in [`LAG_SEARCH_MS`]; positive: late, negative: leading); its **noise** is
//! the RMS of that residual about its mean, i.e. against the truth shifted by the lag, so that
//! lag, offset and noise are three separate numbers. The offset (the residual's mean: the
//! tracker's bias at that place) and the plain RMS error against the unshifted truth are
//! reported too.

use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Vector3, Vector6};
use otodrill_algorithms::kalman::{
    ChannelNoise, Components, EncoderPose, FusionConfig, LowPass, OpticalPose, PAPER_STEP_US,
    PoseFusion,
};
use otodrill_devices::{MarkerId, TimeUs, TrackerFrame};
use otodrill_formats::system::SystemConfig;
use otodrill_geometry::Transform;
use otodrill_geometry::frames::{Rob, Tcp};
use otodrill_report::{Figure, Line, PlotError, TimeSeriesPlot};
use otodrill_sim::link::measure_fusion_noise;
use otodrill_world::world::World;

use otodrill_session::roles::Roles;

/// The static recording from which R is measured, µs.
pub const STATIC_US: i64 = 2_500_000;
/// Stillness after the filters start and after the motion ends, µs.
pub const HOLD_US: i64 = 500_000;
/// The back-and-forth motion, µs (six legs, five reversals).
pub const MOTION_US: i64 = 9_000_000;
/// One leg of the motion, µs.
pub const HALF_PERIOD_US: i64 = 1_500_000;
/// Speed along `rob`'s x axis, mm/s.
pub const SPEED_MM_S: f64 = 5.0;
/// How long a reversal takes (the velocity ramps from +speed to -speed), µs.
pub const REVERSAL_US: i64 = 100_000;
/// Scoring starts this long after the motion starts (the filters have converged), µs.
pub const SETTLE_US: i64 = 500_000;
/// The range of time shifts searched for each signal's lag, ms.
pub const LAG_SEARCH_MS: [i64; 2] = [-200, 300];
/// The low-pass the paper compares against (Fig. 7: "a corner frequency of 3 Hz").
pub const LOWPASS_HZ: f64 = 3.0;
/// The coordinate plotted: `rob`'s x axis (index into the translation).
const AXIS: usize = 0;

/// The signals of Fig. 7 besides the truth, in the CSV's column order.
pub const SIGNALS: [SignalKind; 4] = [
    SignalKind::Raw,
    SignalKind::LowPass,
    SignalKind::KalmanPaper,
    SignalKind::KalmanImproved,
];

/// One of the compared signals.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SignalKind {
    /// The newest optical sample (eq. 5), held until the next.
    Raw,
    /// The optical samples through the first-order [`LowPass`] at [`LOWPASS_HZ`].
    LowPass,
    /// The paper's Kalman filter (sec. 5.3, eq. 10-12), [`Components::PAPER`].
    KalmanPaper,
    /// The improved filter, [`Components::ALL`].
    KalmanImproved,
}

impl SignalKind {
    /// The key in JSON and, with `_mm`, the CSV column.
    pub fn key(self) -> &'static str {
        match self {
            Self::Raw => "raw",
            Self::LowPass => "lowpass",
            Self::KalmanPaper => "kalman_paper",
            Self::KalmanImproved => "kalman_improved",
        }
    }

    /// The name in the figure's legend.
    pub fn label(self) -> &'static str {
        match self {
            Self::Raw => "raw optical",
            Self::LowPass => "3 Hz low-pass",
            Self::KalmanPaper => "Kalman, paper (sec. 5.3)",
            Self::KalmanImproved => "Kalman, improved (all components)",
        }
    }
}

/// How one signal compares with the truth over the motion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Score {
    /// The shift of the truth that best explains the signal, ms (positive: the signal is late).
    pub lag_ms: f64,
    /// RMS of the residual against the truth shifted by the lag, about its mean, mm.
    pub noise_rms_mm: f64,
    /// Mean of that residual, mm.
    pub offset_mm: f64,
    /// RMS of the signal minus the unshifted truth, mm.
    pub error_rms_mm: f64,
}

/// One signal's samples and score.
#[derive(Debug, Clone, PartialEq)]
pub struct Signal {
    pub kind: SignalKind,
    /// One value per row of [`FusionFigure::t_s`], mm.
    pub values_mm: Vec<f64>,
    pub score: Score,
}

/// What Fig. 7 shows.
#[derive(Debug, Clone, PartialEq)]
pub struct FusionFigure {
    pub system: String,
    pub seed: u64,
    /// Virtual time of each row, s.
    pub t_s: Vec<f64>,
    /// The true TCP's x in `rob`, mm.
    pub truth_mm: Vec<f64>,
    /// In the order of [`SIGNALS`].
    pub signals: Vec<Signal>,
    /// The window the scores cover, s.
    pub scored_s: [f64; 2],
    /// Virtual times of the direction changes, s.
    pub reversals_s: Vec<f64>,
}

impl FusionFigure {
    /// The signal of `kind`.
    pub fn signal(&self, kind: SignalKind) -> &Signal {
        self.signals
            .iter()
            .find(|s| s.kind == kind)
            .unwrap_or_else(|| panic!("every kind of SIGNALS is recorded"))
    }
}

/// The files [`write_fusion_figure`] wrote, and what they show.
#[derive(Debug, Clone, PartialEq)]
pub struct WrittenFusionFigure {
    pub figure: FusionFigure,
    pub csv: PathBuf,
    pub png: PathBuf,
    pub svg: PathBuf,
}

/// Why the figure could not be made.
#[derive(Debug, thiserror::Error)]
pub enum FusionFigureError {
    #[error("the world")]
    World(#[from] otodrill_world::world::WorldError),
    #[error("the static recording gave no optical samples to measure the noise from")]
    Noise,
    #[error("{0}")]
    Roles(String),
    #[error("the tracker saw the robot base or the drill too rarely to score the filters")]
    TooFewSamples,
    #[error("cannot write {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error(transparent)]
    Plot(#[from] PlotError),
}

/// The file names in the output folder, without suffix.
pub const FILE_STEM: &str = "fig7_fusion";
/// The CSV's header.
pub const CSV_HEADER: &str = "t_s,truth_mm,raw_mm,lowpass_mm,kalman_paper_mm,kalman_improved_mm";

/// Runs the motion of Fig. 7 on `cfg`'s simulated system and scores each signal.
pub fn run_fusion_figure(cfg: &SystemConfig, seed: u64) -> Result<FusionFigure, FusionFigureError> {
    let mut rig = Rig::new(cfg, seed)?;
    let fusion = rig.measure_noise(cfg)?;
    let motion = Motion::new(rig.world.now().0 + HOLD_US, &rig);
    let rows = rig.record(fusion, &motion);
    let window_us = [motion.start_us + SETTLE_US, motion.end_us];
    figure_from_rows(cfg.name.clone(), seed, &rows, window_us, &motion)
}

/// Runs [`run_fusion_figure`] and writes `fig7_fusion.csv`, `.png` and `.svg` into `out_dir`
/// (created when missing).
pub fn write_fusion_figure(
    cfg: &SystemConfig,
    seed: u64,
    out_dir: &Path,
) -> Result<WrittenFusionFigure, FusionFigureError> {
    let figure = run_fusion_figure(cfg, seed)?;
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| FusionFigureError::Io { path, source }
    };
    std::fs::create_dir_all(out_dir).map_err(io(out_dir))?;
    let csv = out_dir.join(format!("{FILE_STEM}.csv"));
    std::fs::write(&csv, to_csv(&figure)).map_err(io(&csv))?;
    let [png, svg] = otodrill_report::save(&plot(&figure), &out_dir.join(FILE_STEM))?;
    Ok(WrittenFusionFigure {
        figure,
        csv,
        png,
        svg,
    })
}

/// The rows as CSV under [`CSV_HEADER`].
pub fn to_csv(f: &FusionFigure) -> String {
    let mut out = format!("{CSV_HEADER}\n");
    for (i, t) in f.t_s.iter().enumerate() {
        out.push_str(&format!("{t:.3},{:.5}", f.truth_mm[i]));
        for s in &f.signals {
            out.push_str(&format!(",{:.5}", s.values_mm[i]));
        }
        out.push('\n');
    }
    out
}

/// Fig. 7 as a figure: the whole run above, a zoom on a direction change below; each signal's
/// lag and noise in the legend.
pub fn plot(f: &FusionFigure) -> impl Figure {
    let points = |v: &[f64]| f.t_s.iter().copied().zip(v.iter().copied()).collect();
    let mut fig = TimeSeriesPlot::new(
        format!("Fig. 7: Kalman fusion of the TCP, {} (x in rob)", f.system),
        "virtual time (s)",
        "x (mm)",
    )
    .with_panel(
        format!(
            "the whole run (the optical signals share the tracker's bias here: {:+.2} mm)",
            f.signal(SignalKind::Raw).score.offset_mm
        ),
        None,
    );
    if let Some(r) = f.reversals_s.get(f.reversals_s.len() / 2) {
        fig = fig.with_panel(
            format!("zoom on the direction change at {r:.1} s"),
            Some([r - 0.4, r + 0.4]),
        );
    }
    for (s, colour) in f.signals.iter().zip(COLOURS) {
        let label = format!(
            "{}: lag {:.0} ms, noise {:.3} mm RMS",
            s.kind.label(),
            s.score.lag_ms,
            s.score.noise_rms_mm
        );
        fig = fig.with_line(Line::new(label, points(&s.values_mm)).with_colour(colour));
    }
    fig.with_line(
        Line::new("truth", points(&f.truth_mm))
            .with_colour([0, 0, 0])
            .with_width(2),
    )
}

/// Raw grey, low-pass orange, paper's Kalman blue, improved green.
const COLOURS: [[u8; 3]; 4] = [[150, 150, 150], [230, 140, 0], [30, 90, 220], [0, 150, 60]];

/// The simulated world and the tracker's names of its bodies.
struct Rig {
    world: World,
    bodies: Roles,
}

/// One filter step's values of the plotted coordinate, mm.
#[derive(Debug, Clone, Copy)]
struct Row {
    t_us: i64,
    truth: f64,
    signals: [f64; 4],
}

impl Rig {
    fn new(cfg: &SystemConfig, seed: u64) -> Result<Self, FusionFigureError> {
        Ok(Self {
            world: World::from_system(cfg, seed)?,
            bodies: Roles::of(cfg).map_err(|e| FusionFigureError::Roles(e.to_string()))?,
        })
    }

    /// The workstation's fusion configuration from a static recording of [`STATIC_US`]
    /// (sec. 5.3: R from the tracker's noise), with the translation's velocity Q set by the
    /// commanded motion's largest acceleration ([`otodrill_algorithms::kalman::noise`]: `accel`
    /// is the largest acceleration commanded; the workstation's default takes it from the
    /// controller's step limits, for the slow motion of drilling).
    fn measure_noise(&mut self, cfg: &SystemConfig) -> Result<FusionConfig, FusionFigureError> {
        let ids = self.bodies.loop_markers();
        let tool_t_tcp = Transform::from_isometry(self.world.scene().tool_t_tcp);
        let mut fusion = measure_fusion_noise(&mut self.world, &ids, &tool_t_tcp, STATIC_US, cfg)
            .ok_or(FusionFigureError::Noise)?;
        let t = fusion.translation;
        fusion.translation = ChannelNoise::from_measured(
            t.optical_var,
            t.velocity_var,
            Motion::max_acceleration_mm_s2(),
            fusion.step_us as f64 * 1e-6,
        );
        Ok(fusion)
    }

    /// Eq. 5 on a tracker frame: `(cam_T_rob)^-1 cam_T_tool tool_T_tcp`, if both are seen.
    fn optical(&self, f: &TrackerFrame) -> Option<OpticalPose> {
        let find = |id: &MarkerId| {
            let m = f.markers.iter().find(|m| &m.id == id)?;
            m.pose.value().map(|p| *p.isometry())
        };
        let iso = find(&self.bodies.robot_base)?.inverse()
            * find(&self.bodies.drill)?
            * self.world.scene().tool_t_tcp;
        Some(OpticalPose {
            measured_at_us: f.measured_at.0,
            received_at_us: f.received_at.0,
            pose: Transform::<Rob, Tcp>::from_isometry(iso),
        })
    }

    /// The encoders' TCP in `rob`: nominal kinematics and `rob_T_base`.
    fn encoder(&self) -> EncoderPose {
        let iso = self.world.scene().rob_t_base * self.world.robot().measured_cp();
        EncoderPose {
            at_us: self.world.now().0,
            pose: Transform::from_isometry(iso),
        }
    }

    /// The true TCP in `rob`.
    fn truth(&self) -> Option<Isometry3<f64>> {
        Some(self.world.truth(&self.bodies.robot_base)?.inverse() * self.world.true_tcp())
    }

    /// Steps the robot at its link cycle and the filters every 20 ms until the motion and the
    /// hold after it are over; a row for every filter step at which every signal has a value.
    fn record(&mut self, fusion: FusionConfig, motion: &Motion) -> Vec<Row> {
        let cycle_us = self.world.robot().params().cycle_us;
        let now = self.world.now().0;
        let mut next_robot = (now / cycle_us + 1) * cycle_us;
        let mut next_tick = now + PAPER_STEP_US;
        let mut filters = Filters::new(fusion);
        let mut encoders = Vec::new();
        let mut rows = Vec::new();
        while next_tick <= motion.end_us + HOLD_US {
            let t = next_robot.min(next_tick);
            self.world.advance_to(TimeUs(t));
            if t == next_robot {
                encoders.push(self.encoder());
                let step = motion.velocity(t) * (cycle_us as f64 * 1e-6);
                self.world.robot_mut().correct(&step);
                next_robot += cycle_us;
            }
            if t == next_tick {
                next_tick += PAPER_STEP_US;
                let frame = self.world.tracker_mut().poll(TimeUs(t));
                let optical = frame.and_then(|f| self.optical(&f));
                let signals = filters.step(t, optical.as_ref(), &encoders);
                encoders.clear();
                if let (Some(signals), Some(truth)) = (signals, self.truth()) {
                    rows.push(Row {
                        t_us: t,
                        truth: truth.translation.vector[AXIS],
                        signals,
                    });
                }
            }
        }
        rows
    }
}

/// The four signals' state between filter steps.
struct Filters {
    raw: Option<OpticalPose>,
    lowpass: LowPass,
    lowpass_out: Option<Vector3<f64>>,
    paper: PoseFusion,
    improved: PoseFusion,
}

impl Filters {
    fn new(fusion: FusionConfig) -> Self {
        Self {
            raw: None,
            lowpass: LowPass::new(LOWPASS_HZ),
            lowpass_out: None,
            paper: PoseFusion::new(fusion.with(Components::PAPER)),
            improved: PoseFusion::new(fusion.with(Components::ALL)),
        }
    }

    /// One 20 ms step; the plotted coordinate of each signal in the order of [`SIGNALS`], once
    /// all have one.
    fn step(
        &mut self,
        t_us: i64,
        optical: Option<&OpticalPose>,
        encoders: &[EncoderPose],
    ) -> Option<[f64; 4]> {
        if let Some(o) = optical {
            self.raw = Some(*o);
            self.lowpass_out = Some(self.lowpass.step(o.received_at_us, o.pose.translation_mm()));
        }
        let paper = self.paper.step(t_us, optical, encoders);
        let improved = self.improved.step(t_us, optical, encoders);
        Some([
            self.raw?.pose.translation_mm()[AXIS],
            self.lowpass_out?[AXIS],
            paper?.pose.translation_mm()[AXIS],
            improved?.pose.translation_mm()[AXIS],
        ])
    }
}

/// Back and forth along `rob`'s x axis: legs of [`HALF_PERIOD_US`] at [`SPEED_MM_S`].
struct Motion {
    start_us: i64,
    end_us: i64,
    /// `rob`'s x axis in the robot's `base` frame, where corrections are given.
    direction_base: Vector3<f64>,
}

impl Motion {
    fn new(start_us: i64, rig: &Rig) -> Self {
        let rob_t_base = rig.world.scene().rob_t_base;
        Self {
            start_us,
            end_us: start_us + MOTION_US,
            direction_base: rob_t_base.rotation.inverse() * Vector3::x(),
        }
    }

    /// The commanded TCP velocity at `t_us` ([mm/s; rad/s] in `base`): [`SPEED_MM_S`], its
    /// sign alternating every leg, ramped linearly through zero over [`REVERSAL_US`] around
    /// each reversal (and over half of it at the start and the end).
    fn velocity(&self, t_us: i64) -> Vector6<f64> {
        if t_us < self.start_us || t_us >= self.end_us {
            return Vector6::zeros();
        }
        let (leg, into) = (
            (t_us - self.start_us) / HALF_PERIOD_US,
            (t_us - self.start_us) % HALF_PERIOD_US,
        );
        let sign = if leg % 2 == 0 { 1.0 } else { -1.0 };
        let from_reversal = into.min(HALF_PERIOD_US - into) as f64;
        let ramp = (from_reversal / (REVERSAL_US as f64 / 2.0)).min(1.0);
        let v = self.direction_base * (sign * ramp * SPEED_MM_S);
        Vector6::new(v.x, v.y, v.z, 0.0, 0.0, 0.0)
    }

    /// The largest acceleration commanded, mm/s^2.
    fn max_acceleration_mm_s2() -> f64 {
        2.0 * SPEED_MM_S / (REVERSAL_US as f64 * 1e-6)
    }

    /// The times at which the commanded direction reverses, µs.
    fn reversals_us(&self) -> Vec<i64> {
        (1..MOTION_US / HALF_PERIOD_US)
            .map(|k| self.start_us + k * HALF_PERIOD_US)
            .collect()
    }
}

fn figure_from_rows(
    system: String,
    seed: u64,
    rows: &[Row],
    window_us: [i64; 2],
    motion: &Motion,
) -> Result<FusionFigure, FusionFigureError> {
    let t_us: Vec<i64> = rows.iter().map(|r| r.t_us).collect();
    let truth: Vec<f64> = rows.iter().map(|r| r.truth).collect();
    let signals = SIGNALS
        .iter()
        .enumerate()
        .map(|(k, kind)| {
            let values: Vec<f64> = rows.iter().map(|r| r.signals[k]).collect();
            let score = score(&t_us, &truth, &values, window_us)?;
            Some(Signal {
                kind: *kind,
                values_mm: values,
                score,
            })
        })
        .collect::<Option<Vec<_>>>()
        .ok_or(FusionFigureError::TooFewSamples)?;
    let s = |t: i64| t as f64 * 1e-6;
    Ok(FusionFigure {
        system,
        seed,
        t_s: t_us.iter().map(|t| s(*t)).collect(),
        truth_mm: truth,
        signals,
        scored_s: window_us.map(s),
        reversals_s: motion.reversals_us().into_iter().map(s).collect(),
    })
}

/// Scores `values` against `truth` (both at the times `t_us`) over `window_us`; `None` when the
/// window holds fewer than two rows or the shifted truth leaves the recording.
fn score(t_us: &[i64], truth: &[f64], values: &[f64], window_us: [i64; 2]) -> Option<Score> {
    let idx: Vec<usize> = (0..t_us.len())
        .filter(|&i| t_us[i] >= window_us[0] && t_us[i] <= window_us[1])
        .collect();
    if idx.len() < 2 {
        return None;
    }
    let residual = |shift_us: i64| -> Option<Vec<f64>> {
        idx.iter()
            .map(|&i| Some(values[i] - interpolate(t_us, truth, t_us[i] - shift_us)?))
            .collect()
    };
    let mut best: Option<(i64, f64, f64)> = None;
    for ms in LAG_SEARCH_MS[0]..=LAG_SEARCH_MS[1] {
        let (mean, sd) = mean_sd(&residual(ms * 1000)?);
        if best.is_none_or(|(_, _, b)| sd < b) {
            best = Some((ms, mean, sd));
        }
    }
    let (lag_ms, offset_mm, noise_rms_mm) = best?;
    let plain = residual(0)?;
    let error_rms_mm = (plain.iter().map(|e| e * e).sum::<f64>() / plain.len() as f64).sqrt();
    Some(Score {
        lag_ms: lag_ms as f64,
        noise_rms_mm,
        offset_mm,
        error_rms_mm,
    })
}

/// Mean and RMS about the mean (population) of `r`.
fn mean_sd(r: &[f64]) -> (f64, f64) {
    let n = r.len() as f64;
    let mean = r.iter().sum::<f64>() / n;
    let var = r.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / n;
    (mean, var.sqrt())
}

/// `y` at `t`, linear between the samples at the sorted times `ts`; `None` outside them.
fn interpolate(ts: &[i64], ys: &[f64], t: i64) -> Option<f64> {
    let k = ts.partition_point(|&s| s <= t);
    if k == 0 {
        return None;
    }
    if ts[k - 1] == t {
        return Some(ys[k - 1]);
    }
    let (t0, t1) = (ts[k - 1], *ts.get(k)?);
    let a = (t - t0) as f64 / (t1 - t0) as f64;
    Some(ys[k - 1] + a * (ys[k] - ys[k - 1]))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interpolation_is_linear_and_refuses_to_extrapolate() {
        let ts = [0, 10, 30];
        let ys = [0.0, 1.0, 3.0];
        assert_eq!(interpolate(&ts, &ys, 10), Some(1.0));
        assert_eq!(interpolate(&ts, &ys, 20), Some(2.0));
        assert_eq!(interpolate(&ts, &ys, 30), Some(3.0));
        assert_eq!(interpolate(&ts, &ys, -1), None);
        assert_eq!(interpolate(&ts, &ys, 31), None);
    }

    #[test]
    fn the_score_finds_a_known_delay_offset_and_noise() {
        // A triangle at 5 mm/s; the signal is it 60 ms late, 0.2 mm high, with +-0.05 mm
        // alternating noise.
        let t_us: Vec<i64> = (0..500).map(|k| k * 20_000).collect();
        let tri = |t: i64| {
            let p = (t.rem_euclid(2_000_000)) as f64 * 1e-6;
            5.0 * if p < 1.0 { p } else { 2.0 - p }
        };
        let truth: Vec<f64> = t_us.iter().map(|&t| tri(t)).collect();
        let values: Vec<f64> = t_us
            .iter()
            .enumerate()
            .map(|(k, &t)| tri(t - 60_000) + 0.2 + if k % 2 == 0 { 0.05 } else { -0.05 })
            .collect();
        let s = score(&t_us, &truth, &values, [1_000_000, 9_000_000]).unwrap();
        assert!((s.lag_ms - 60.0).abs() <= 1.0, "{s:?}");
        assert!((s.offset_mm - 0.2).abs() < 0.01, "{s:?}");
        assert!((s.noise_rms_mm - 0.05).abs() < 0.01, "{s:?}");
        assert!(s.error_rms_mm > 0.3, "{s:?}");
    }
}
