//! Recording and replay of the control loop. A [`Recorder`] writes one MCAP
//! file ([`otodrill_formats::mcap`]) that Foxglove Studio and other robotics viewers open, with
//! JSON messages on three topics:
//!
//! | topic | log time | content |
//! |---|---|---|
//! | [`START_TOPIC`] | 0 | the loop's [`LoopConfig`], [`Setup`] and [`Procedure`] before its first cycle |
//! | [`INPUTS_TOPIC`] | the cycle's `now` | the cycle's [`Inputs`] |
//! | [`OUTPUTS_TOPIC`] | the cycle's `now` | the cycle's [`Outputs`] |
//! | [`GAP_TOPIC`] | the first cycle missing | `{"from_us", "cycles"}`: cycles that were not recorded |
//!
//! In real time the recording is written on its own thread ([`RecorderThread`]): the control
//! cycle hands each cycle to a bounded channel and never waits on the disk; when the channel is
//! full the cycle is dropped and counted, and a gap record says so before the next one written.
//!
//! [`replay`] rebuilds the loop from the start message alone, feeds it the recorded inputs and
//! compares each command it computes with the recorded one bit for bit. The loop has no clock
//! and no randomness, so a replay with the recorded gains reproduces every command; one with a
//! gain changed shows where and how far the commands part.
//!
//! The messages are the types' serde forms; a pose is `{"rotation": [qx, qy, qz, qw],
//! "translation": [x, y, z]}` (nalgebra's layout, scalar **last**, as ROS and Foxglove, unlike
//! the scalar-first pose files of `otodrill_formats`), mm. The operator's resume
//! ([`ControlLoop::resume`]) is not an input of a cycle and is not recorded: a recording covers
//! a run without one.
//!
//! Every message must decode back to exactly what was recorded (JSON numbers carry every `f64`
//! exactly: serde_json's `float_roundtrip`); a value that cannot, such as a NaN, which JSON has
//! no number for, is refused with [`RecordError::NotExact`] rather than written as `null`.

use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use otodrill_devices::{RobotCommand, RobotState, Sample, TimeUs, TrackerFrame};
use otodrill_formats::mcap::{self, McapError, McapFile};
use serde::Serialize;
use serde::de::DeserializeOwned;

use crate::cycle::{ControlLoop, Inputs, LoopConfig, Outputs, Setup};
use crate::hmi::HmiInput;
use crate::link::Tap;
use crate::procedure::Procedure;
use crate::safety::BadLimit;

/// The topic of the message that rebuilds the loop.
pub const START_TOPIC: &str = "/loop/start";
/// The topic of each cycle's inputs.
pub const INPUTS_TOPIC: &str = "/loop/inputs";
/// The topic of each cycle's outputs.
pub const OUTPUTS_TOPIC: &str = "/loop/outputs";
/// The topic of the records of cycles that were not recorded.
pub const GAP_TOPIC: &str = "/loop/gap";

/// The version of the messages' layout, in the start message (2: the set-up's markers by role).
const FORMAT: u32 = 3;

/// Why a recording could not be written or replayed.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error("cannot write {}: {cause}", path.display())]
    Write {
        path: PathBuf,
        cause: std::io::Error,
    },
    #[error("{}: {cause}", path.display())]
    Mcap { path: PathBuf, cause: McapError },
    /// A readable MCAP file that is not a loop recording (or not a whole one).
    #[error("{}: not a loop recording: {message}", path.display())]
    Log { path: PathBuf, message: String },
    /// A value whose JSON would not decode back to it (a NaN or an infinity).
    #[error("{what} cannot be recorded exactly (a non-finite number?)")]
    NotExact { what: String },
    /// A cycle before time 0 (MCAP times are unsigned nanoseconds).
    #[error("cycle time {0} is before the recording's epoch")]
    BeforeEpoch(TimeUs),
    #[error("the recorded loop cannot be rebuilt")]
    Rebuild(#[from] BadLimit),
    /// The recording's writer thread stopped (its error comes with [`RecorderThread::finish`]).
    #[error("the recording's writer has stopped")]
    WriterStopped,
    /// A file that cannot be read whole: not a regular file, or larger than replay reads.
    #[error(transparent)]
    File(#[from] otodrill_formats::FormatError),
}

/// The largest recording `replay` reads (4 GiB: hours of cycles at 250 Hz).
pub const MAX_RECORDING_BYTES: u64 = 4 << 30;

/// Where the control cycle hands each cycle to be recorded: a [`Recorder`] writes it at once
/// (virtual time), a [`RecorderThread`] queues it for its own thread (real time).
pub trait CycleRecorder {
    /// Records one cycle: what [`ControlLoop::cycle`] was given (moved here: the frame is not
    /// copied) and what it returned.
    fn cycle(&mut self, inputs: RecordedInputs, outputs: &Outputs) -> Result<(), RecordError>;
}

/// The first message: everything [`ControlLoop::new`] takes.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
struct Start {
    format: u32,
    config: LoopConfig,
    setup: Setup,
    procedure: Procedure,
}

/// [`Inputs`] owning what `Inputs` borrows: as the loop hands them to the recorder and as they
/// come back from the log.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
pub struct RecordedInputs {
    now: TimeUs,
    frame: Option<TrackerFrame>,
    robot: Option<Sample<RobotState>>,
    malformed: u32,
    hmi: HmiInput,
    spindle_at_speed: bool,
}

impl RecordedInputs {
    /// The inputs of the cycle at `now`: what the devices delivered (`tap`, moved) and the
    /// operator's and spindle's state.
    pub fn taken(now: TimeUs, tap: Tap, hmi: HmiInput, spindle_at_speed: bool) -> Self {
        Self {
            now,
            frame: tap.frame,
            robot: tap.robot,
            malformed: tap.malformed,
            hmi,
            spindle_at_speed,
        }
    }

    /// A copy of `i` that owns its frame and state.
    pub fn of(i: &Inputs) -> Self {
        Self {
            now: i.now,
            frame: i.frame.cloned(),
            robot: i.robot.cloned(),
            malformed: i.malformed,
            hmi: i.hmi,
            spindle_at_speed: i.spindle_at_speed,
        }
    }

    /// The cycle's time.
    pub fn now(&self) -> TimeUs {
        self.now
    }

    pub fn as_inputs(&self) -> Inputs<'_> {
        Inputs {
            now: self.now,
            frame: self.frame.as_ref(),
            robot: self.robot.as_ref(),
            malformed: self.malformed,
            hmi: self.hmi,
            spindle_at_speed: self.spindle_at_speed,
        }
    }
}

/// `value` as JSON, if it decodes back into a `D` that `same` accepts.
fn encode_exact<T: Serialize, D: DeserializeOwned>(
    what: impl Fn() -> String,
    value: &T,
    same: impl FnOnce(&D) -> bool,
) -> Result<Vec<u8>, RecordError> {
    let not_exact = || RecordError::NotExact { what: what() };
    let json = serde_json::to_vec(value).map_err(|_| not_exact())?;
    match serde_json::from_slice::<D>(&json) {
        Ok(back) if same(&back) => Ok(json),
        _ => Err(not_exact()),
    }
}

/// A JSON schema that names a message type (viewers need no more to show JSON messages).
fn schema(title: &str, description: &str) -> Vec<u8> {
    serde_json::json!({ "title": title, "description": description, "type": "object" })
        .to_string()
        .into_bytes()
}

/// Creates the file with its three channels and the start message; the inputs' and the
/// outputs' channel.
fn open(path: &Path, start: &[u8]) -> std::io::Result<(mcap::Writer<BufWriter<File>>, [u16; 3])> {
    let library = concat!("otodrill-runtime ", env!("CARGO_PKG_VERSION"));
    let mut mcap = mcap::Writer::new(BufWriter::new(File::create(path)?), "", library)?;
    let mut channel = |name: &str, about: &str, topic: &str| {
        let id = mcap.add_schema(name, "jsonschema", &schema(name, about))?;
        mcap.add_channel(id, topic, "json")
    };
    let start_id = channel(
        "otodrill.LoopStart",
        "the loop before its first cycle",
        START_TOPIC,
    )?;
    let inputs = channel(
        "otodrill.Inputs",
        "one control cycle's inputs",
        INPUTS_TOPIC,
    )?;
    let outputs = channel(
        "otodrill.Outputs",
        "one control cycle's outputs",
        OUTPUTS_TOPIC,
    )?;
    let gap = channel(
        "otodrill.Gap",
        "cycles that were not recorded (the writer fell behind)",
        GAP_TOPIC,
    )?;
    mcap.write_message(start_id, 0, start)?;
    Ok((mcap, [inputs, outputs, gap]))
}

/// Writes one loop's recording; see the [module documentation](self).
pub struct Recorder {
    path: PathBuf,
    mcap: mcap::Writer<BufWriter<File>>,
    inputs: u16,
    outputs: u16,
    gap: u16,
}

impl Recorder {
    /// Creates the recording at `path` with the start message of a loop that
    /// [`ControlLoop::new`] builds from these three and that has not yet run a cycle (the
    /// loop's own state is not recorded: a replay starts it afresh).
    pub fn create(
        path: &Path,
        config: &LoopConfig,
        setup: &Setup,
        procedure: &Procedure,
    ) -> Result<Self, RecordError> {
        let start = Start {
            format: FORMAT,
            config: config.clone(),
            setup: setup.clone(),
            procedure: procedure.clone(),
        };
        let json = encode_exact(
            || "the loop's configuration".into(),
            &start,
            |b: &Start| *b == start,
        )?;
        let (mcap, [inputs, outputs, gap]) =
            open(path, &json).map_err(|cause| RecordError::Write {
                path: path.into(),
                cause,
            })?;
        Ok(Self {
            path: path.into(),
            mcap,
            inputs,
            outputs,
            gap,
        })
    }

    fn write_error(&self, cause: std::io::Error) -> RecordError {
        RecordError::Write {
            path: self.path.clone(),
            cause,
        }
    }

    /// Records one cycle from an owned copy of its inputs. Nothing is written for a cycle that
    /// cannot be recorded exactly.
    pub(crate) fn cycle_owned(
        &mut self,
        inputs: &RecordedInputs,
        outputs: &Outputs,
    ) -> Result<(), RecordError> {
        let now = inputs.now;
        let time_ns = nanos(now)?;
        let i = encode_exact(
            || format!("the inputs at {now}"),
            inputs,
            |b: &RecordedInputs| b == inputs,
        )?;
        let o = encode_exact(
            || format!("the outputs at {now}"),
            outputs,
            |b: &Outputs| b == outputs,
        )?;
        self.mcap
            .write_message(self.inputs, time_ns, &i)
            .and_then(|()| self.mcap.write_message(self.outputs, time_ns, &o))
            .map_err(|e| self.write_error(e))
    }

    /// Records that `cycles` cycles from `from` were not recorded.
    pub fn gap(&mut self, from: TimeUs, cycles: u64) -> Result<(), RecordError> {
        let json = serde_json::json!({ "from_us": from.0, "cycles": cycles }).to_string();
        self.mcap
            .write_message(self.gap, nanos(from)?, json.as_bytes())
            .map_err(|e| self.write_error(e))
    }

    /// Closes the file (summary, footer). A recording that is not finished reads as truncated.
    pub fn finish(self) -> Result<(), RecordError> {
        match self.mcap.finish() {
            Ok(_) => Ok(()),
            Err(cause) => Err(RecordError::Write {
                path: self.path,
                cause,
            }),
        }
    }
}

/// MCAP's log time of `t`: unsigned nanoseconds.
fn nanos(t: TimeUs) -> Result<u64, RecordError> {
    u64::try_from(t.0)
        .ok()
        .and_then(|us| us.checked_mul(1000))
        .ok_or(RecordError::BeforeEpoch(t))
}

impl CycleRecorder for Recorder {
    fn cycle(&mut self, inputs: RecordedInputs, outputs: &Outputs) -> Result<(), RecordError> {
        self.cycle_owned(&inputs, outputs)
    }
}

/// Gains a replay uses instead of the recorded ones (`None`: as recorded).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct GainOverrides {
    pub kp_position: Option<f64>,
    pub ki_position_per_s: Option<f64>,
    pub kp_orientation: Option<f64>,
    pub ki_orientation_per_s: Option<f64>,
}

impl GainOverrides {
    /// Whether no gain is overridden.
    pub fn is_empty(&self) -> bool {
        *self == Self::default()
    }

    fn apply(&self, config: &mut LoopConfig) {
        let g = &mut config.gains;
        g.kp_position = self.kp_position.unwrap_or(g.kp_position);
        g.ki_position_per_s = self.ki_position_per_s.unwrap_or(g.ki_position_per_s);
        g.kp_orientation = self.kp_orientation.unwrap_or(g.kp_orientation);
        g.ki_orientation_per_s = self.ki_orientation_per_s.unwrap_or(g.ki_orientation_per_s);
    }
}

/// How a replay's commands compare with the recorded ones.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ReplayReport {
    /// Cycles replayed (all of the recording's).
    pub cycles: u64,
    /// Every command equals the recorded one bit for bit (a hold equals only a hold).
    pub identical: bool,
    /// The first cycle (counted from 0) whose command differs, and its time.
    pub first_divergence_cycle: Option<u64>,
    pub first_divergence_time_us: Option<i64>,
    /// The largest difference of one cycle's translation and rotation (a hold counts as
    /// zero), mm and rad.
    pub max_command_difference_mm: f64,
    pub max_command_difference_rad: f64,
    pub overrides: GainOverrides,
    /// Where the replay stopped because cycles were not recorded: the cycle (counted from 0)
    /// after the last one replayed, its time, and how many were missing. A loop cannot be
    /// replayed past a gap: its state there is unknown.
    pub stopped_at_gap: Option<Gap>,
}

/// Cycles missing from a recording.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
pub struct Gap {
    #[serde(default)]
    pub cycle: u64,
    pub from_us: i64,
    pub cycles: u64,
}

/// A command's six numbers (a hold is zero) and the bits that identify it.
fn command_parts(c: &RobotCommand) -> ([f64; 6], Option<[u64; 6]>) {
    match c {
        RobotCommand::Hold => ([0.0; 6], None),
        RobotCommand::Step {
            translation_mm: t,
            rotation_rad: r,
        } => {
            let v = [t.x, t.y, t.z, r.x, r.y, r.z];
            (v, Some(v.map(f64::to_bits)))
        }
    }
}

impl ReplayReport {
    fn new(overrides: GainOverrides) -> Self {
        Self {
            cycles: 0,
            identical: true,
            first_divergence_cycle: None,
            first_divergence_time_us: None,
            max_command_difference_mm: 0.0,
            max_command_difference_rad: 0.0,
            overrides,
            stopped_at_gap: None,
        }
    }

    /// Adds one cycle's recorded and replayed commands.
    fn add(&mut self, now: TimeUs, recorded: &RobotCommand, replayed: &RobotCommand) {
        let ((a, a_bits), (b, b_bits)) = (command_parts(recorded), command_parts(replayed));
        let norm = |r: std::ops::Range<usize>| r.map(|k| (a[k] - b[k]).powi(2)).sum::<f64>().sqrt();
        self.max_command_difference_mm = self.max_command_difference_mm.max(norm(0..3));
        self.max_command_difference_rad = self.max_command_difference_rad.max(norm(3..6));
        if a_bits != b_bits && self.identical {
            self.identical = false;
            self.first_divergence_cycle = Some(self.cycles);
            self.first_divergence_time_us = Some(now.0);
        }
        self.cycles += 1;
    }
}

/// A recording's messages, decoded: the start and each cycle's inputs and recorded command.
struct Recording {
    start: Start,
    cycles: Vec<(RecordedInputs, RobotCommand)>,
    /// The first gap, where the cycles end.
    gap: Option<Gap>,
}

/// The recorded command of an outputs message (the rest of it is for viewers).
#[derive(serde::Deserialize)]
struct RecordedCommand {
    command: RobotCommand,
}

fn decode<D: DeserializeOwned>(path: &Path, what: &str, data: &[u8]) -> Result<D, RecordError> {
    serde_json::from_slice(data).map_err(|e| RecordError::Log {
        path: path.into(),
        message: format!("{what}: {e}"),
    })
}

/// Decodes the messages of `file`: one start message, then inputs and outputs in turn.
fn recording(path: &Path, file: &McapFile) -> Result<Recording, RecordError> {
    let bad = |message: String| RecordError::Log {
        path: path.into(),
        message,
    };
    let id = |topic: &str| {
        file.channel(topic)
            .map(|c| c.id)
            .ok_or_else(|| bad(format!("no {topic} channel")))
    };
    let (start_id, inputs_id, outputs_id) =
        (id(START_TOPIC)?, id(INPUTS_TOPIC)?, id(OUTPUTS_TOPIC)?);
    let gap_id = file.channel(GAP_TOPIC).map(|c| c.id);
    let mut messages = file.messages.iter();
    let start: Start = match messages.next() {
        Some(m) if m.channel_id == start_id => decode(path, "the start message", &m.data)?,
        _ => return Err(bad("the first message is not the start message".into())),
    };
    if start.format != FORMAT {
        return Err(bad(format!(
            "message format {} (this build reads {FORMAT})",
            start.format
        )));
    }
    let mut cycles = Vec::new();
    while let Some(i) = messages.next() {
        let k = cycles.len();
        if Some(i.channel_id) == gap_id {
            let gap: Gap = decode(path, &format!("the gap after cycle {k}"), &i.data)?;
            let gap = Gap {
                cycle: k as u64,
                ..gap
            };
            return Ok(Recording {
                start,
                cycles,
                gap: Some(gap),
            });
        }
        let o = messages
            .next()
            .filter(|o| i.channel_id == inputs_id && o.channel_id == outputs_id)
            .ok_or_else(|| bad(format!("cycle {k} is not an inputs and an outputs message")))?;
        let inputs = decode(path, &format!("the inputs of cycle {k}"), &i.data)?;
        let out: RecordedCommand = decode(path, &format!("the outputs of cycle {k}"), &o.data)?;
        cycles.push((inputs, out.command));
    }
    Ok(Recording {
        start,
        cycles,
        gap: None,
    })
}

/// Rebuilds the loop recorded at `path` (with `overrides`), runs it on the recorded inputs and
/// compares its commands with the recorded ones.
pub fn replay(path: &Path, overrides: &GainOverrides) -> Result<ReplayReport, RecordError> {
    let bytes = otodrill_formats::error::read_bounded(path, MAX_RECORDING_BYTES)?;
    let file = mcap::read(&bytes).map_err(|cause| RecordError::Mcap {
        path: path.into(),
        cause,
    })?;
    let Recording { start, cycles, gap } = recording(path, &file)?;
    let mut config = start.config;
    overrides.apply(&mut config);
    let mut lp = ControlLoop::new(config, start.setup, start.procedure)?;
    let mut report = ReplayReport::new(*overrides);
    for (inputs, recorded) in &cycles {
        let out = lp.cycle(&inputs.as_inputs());
        report.add(inputs.now, recorded, &out.command);
    }
    report.stopped_at_gap = gap;
    Ok(report)
}
