//! `otodrill run`'s operator: the scripted hold-to-run or the terminal's keyboard, and the
//! interrupts (SIGINT, SIGTERM) that end the loop as the operator's quit.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::{Context, bail};
use otodrill_devices::TimeUs;
use otodrill_runtime::hmi::{HmiInput, KeyboardConfig, Operator};
use otodrill_runtime::terminal::TerminalOperator;
use otodrill_runtime::virtual_time::steady_operator;

/// The operator's source, before the devices connect.
pub(super) enum OperatorSpec {
    Script(f64),
    Keyboard,
}

pub(super) fn parse_operator(s: &str) -> anyhow::Result<OperatorSpec> {
    if s == "keyboard" {
        use std::io::IsTerminal;
        anyhow::ensure!(
            std::io::stdin().is_terminal(),
            "--operator keyboard needs a terminal on standard input (or use script:SPEED_MM_S)"
        );
        return Ok(OperatorSpec::Keyboard);
    }
    let speed = s
        .strip_prefix("script:")
        .and_then(|v| v.parse::<f64>().ok())
        .filter(|v| v.is_finite() && *v >= 0.0);
    match speed {
        Some(v) => Ok(OperatorSpec::Script(v)),
        None => bail!("--operator {s:?}: expected script:SPEED_MM_S (a speed >= 0) or keyboard"),
    }
}

/// SIGINT (Ctrl-C) or SIGTERM from the loop's start: the loop ends as if the operator had
/// quit (it holds, the robot is told to stop, the recording is finished). A second one while
/// the flag is set ends the process at once.
pub(super) fn catch_interrupts() -> anyhow::Result<Arc<AtomicBool>> {
    use signal_hook::consts::{SIGINT, SIGTERM};
    let flag = Arc::new(AtomicBool::new(false));
    for sig in [SIGINT, SIGTERM] {
        signal_hook::flag::register_conditional_shutdown(sig, 1, flag.clone())
            .and_then(|_| signal_hook::flag::register(sig, flag.clone()))
            .context("installing the SIGINT and SIGTERM handlers")?;
    }
    Ok(flag)
}

/// An operator that also stops when an interrupt arrived.
pub(super) struct Interruptible<'a> {
    pub(super) op: &'a mut dyn Operator,
    pub(super) interrupted: Arc<AtomicBool>,
}

impl Operator for Interruptible<'_> {
    fn input(&mut self, now: TimeUs, dt_s: f64) -> HmiInput {
        self.op.input(now, dt_s)
    }

    fn wants_to_stop(&self) -> bool {
        self.op.wants_to_stop() || self.interrupted.load(Ordering::Relaxed)
    }
}

/// The terminal's keyboard: q or Ctrl-C ends the session (the loop holds and stops).
struct Keyboard(TerminalOperator);

impl Operator for Keyboard {
    fn input(&mut self, now: TimeUs, dt_s: f64) -> HmiInput {
        self.0.input(now, dt_s)
    }

    fn wants_to_stop(&self) -> bool {
        self.0.wants_to_quit()
    }
}

pub(super) fn operator(spec: &OperatorSpec) -> anyhow::Result<Box<dyn Operator>> {
    Ok(match spec {
        OperatorSpec::Script(v) => Box::new(steady_operator(TimeUs(0), *v)),
        OperatorSpec::Keyboard => Box::new(Keyboard(
            TerminalOperator::stdin(KeyboardConfig::default())
                .context("--operator keyboard needs a terminal on standard input")?,
        )),
    })
}
