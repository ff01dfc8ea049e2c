//! The recording on its own thread: the control cycle hands each cycle to a bounded channel
//! and returns at once; the writer thread encodes and writes it. A full channel (the disk fell
//! behind) drops the cycle and counts it, rather than delay the cycle's reply to the robot; the
//! next cycle that gets through carries the gap, which the writer records before it
//! ([`crate::record::GAP_TOPIC`]), and a replay stops there.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError, sync_channel};
use std::thread::JoinHandle;

use otodrill_devices::TimeUs;

use crate::cycle::Outputs;
use crate::record::{CycleRecorder, RecordError, RecordedInputs, Recorder};

/// Cycles the channel holds: about 50 s of Hannover's 12 ms cycle.
pub const DEFAULT_CAPACITY: usize = 4096;

/// One cycle for the writer, with the cycles dropped just before it.
struct Message {
    gap: Option<(TimeUs, u64)>,
    inputs: RecordedInputs,
    outputs: Outputs,
}

/// What the writer thread did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct RecordingStats {
    /// Cycles written.
    pub written: u64,
    /// Cycles dropped because the writer was behind.
    pub dropped: u64,
    /// Gap records written.
    pub gaps: u64,
}

/// A [`Recorder`] behind a bounded channel, on its own thread.
pub struct RecorderThread {
    tx: Option<SyncSender<Message>>,
    join: Option<JoinHandle<Result<(Recorder, RecordingStats), RecordError>>>,
    /// Cycles dropped since the last one sent: the first one's time and their number.
    pending_gap: Option<(TimeUs, u64)>,
    dropped: u64,
    failed: Arc<AtomicBool>,
}

fn write_all(
    mut recorder: Recorder,
    rx: Receiver<Message>,
    failed: &AtomicBool,
) -> Result<(Recorder, RecordingStats), RecordError> {
    let mut stats = RecordingStats::default();
    let result = (|| {
        for m in rx {
            if let Some((from, n)) = m.gap {
                recorder.gap(from, n)?;
                stats.gaps += 1;
            }
            recorder.cycle_owned(&m.inputs, &m.outputs)?;
            stats.written += 1;
        }
        Ok(())
    })();
    match result {
        Ok(()) => Ok((recorder, stats)),
        Err(e) => {
            failed.store(true, Ordering::Relaxed);
            Err(e)
        }
    }
}

impl RecorderThread {
    /// Starts the writer thread for `recorder`, with room for `capacity` cycles.
    pub fn spawn(recorder: Recorder, capacity: usize) -> Self {
        let (tx, rx) = sync_channel(capacity);
        let failed = Arc::new(AtomicBool::new(false));
        let flag = failed.clone();
        let join = std::thread::Builder::new()
            .name("recorder".into())
            .spawn(move || write_all(recorder, rx, &flag))
            .ok();
        Self {
            tx: Some(tx),
            join,
            pending_gap: None,
            dropped: 0,
            failed,
        }
    }

    /// Cycles dropped so far.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    /// Writes what is queued, the last gap if the final cycles were dropped, and closes the
    /// file; what was written and dropped.
    pub fn finish(mut self) -> Result<RecordingStats, RecordError> {
        drop(self.tx.take());
        let join = self.join.take().ok_or(RecordError::WriterStopped)?;
        let (mut recorder, mut stats) = join.join().map_err(|_| RecordError::WriterStopped)??;
        if let Some((from, n)) = self.pending_gap.take() {
            recorder.gap(from, n)?;
            stats.gaps += 1;
        }
        stats.dropped = self.dropped;
        recorder.finish()?;
        Ok(stats)
    }
}

impl CycleRecorder for RecorderThread {
    fn cycle(&mut self, inputs: RecordedInputs, outputs: &Outputs) -> Result<(), RecordError> {
        if self.failed.load(Ordering::Relaxed) {
            return Err(RecordError::WriterStopped);
        }
        let Some(tx) = &self.tx else {
            return Err(RecordError::WriterStopped);
        };
        let now = inputs.now();
        let m = Message {
            gap: self.pending_gap,
            inputs,
            outputs: *outputs,
        };
        match tx.try_send(m) {
            Ok(()) => self.pending_gap = None,
            Err(TrySendError::Full(_)) => {
                self.dropped += 1;
                let (from, n) = self.pending_gap.unwrap_or((now, 0));
                self.pending_gap = Some((from, n + 1));
            }
            Err(TrySendError::Disconnected(_)) => return Err(RecordError::WriterStopped),
        }
        Ok(())
    }
}
