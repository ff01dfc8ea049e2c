//! `otodrill jog --robot URL --dx MM --dy MM --dz MM`: moves the TCP by an offset from where it
//! starts (in the robot's BASE frame) through differential corrections limited per cycle, then
//! holds; exits once the move is done and the robot has been told to stop (RSI `<Stop>1</Stop>`,
//! MXT `END`), or with `--hold` keeps answering until interrupted. Prints a JSON summary.
//!
//! KUKA RSI (`kuka-rsi://LISTEN:PORT`): we are the server; one step per `<Rob>`, relative RKorr
//! increments by default, `--correction absolute` sends the total offset since RSI_ON.
//! MELFA (`melfa://ROBOT:PORT`): a new target every `--target-period-ms` (40 ms as the paper),
//! the driver repeats it on every 7.1 ms link cycle.

use std::time::{Duration, Instant};

use anyhow::Context;
use nalgebra::{Isometry3, Vector3};
use otodrill_devices::{DeviceError, Robot, RobotCommand, TimeUs};
use otodrill_drivers::rsi::Limited;
use otodrill_drivers::url::DeviceUrl;
use otodrill_runtime::connect::{self, RobotDriver};
use serde_json::json;

use super::sim_robot::{Correction, correction_mode};
use crate::output;

#[derive(clap::Args)]
pub struct Args {
    /// kuka-rsi://LISTEN_ADDR:PORT or melfa://ROBOT_ADDR:PORT.
    #[arg(long)]
    robot: String,
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    dx: f64,
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    dy: f64,
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    dz: f64,
    /// Speed of the move, mm/s.
    #[arg(long, default_value_t = 5.0)]
    speed_mm_s: f64,
    /// RSI correction mode; must match the controller's RSI_ON. Default: the system file's
    /// `robot.correction_mode`, else relative.
    #[arg(long, value_enum)]
    correction: Option<Correction>,
    /// A system file (or `hannover` / `vanderbilt`) whose `robot.correction_mode` applies.
    #[arg(long)]
    system: Option<String>,
    /// Keep holding (answering every cycle) until interrupted.
    #[arg(long)]
    hold: bool,
    /// RSI cycle (12 or 4 ms) or MXT link cycle (7.1 or 3.5 ms); default by protocol.
    #[arg(long)]
    cycle_ms: Option<f64>,
    /// MELFA only: period of new targets, ms.
    #[arg(long, default_value_t = 40.0)]
    target_period_ms: f64,
    /// Largest step per correction, mm (the limiter around the driver).
    #[arg(long, default_value_t = 0.5)]
    max_step_mm: f64,
    /// Give up if the robot says nothing for this long, s.
    #[arg(long, default_value_t = 10.0)]
    connect_timeout_s: f64,
    /// Holding cycles after the last step before the stop (lets the last corrections land).
    #[arg(long, default_value_t = 10)]
    settle_cycles: u32,
}

struct Tally {
    cycles: u64,
    lost: u64,
    errors: u64,
}

/// Runs one jog on any robot whose socket can be waited on.
fn jog<R: Robot>(
    robot: &mut Limited<R>,
    wait: impl Fn(&R, Duration) -> bool,
    stopped: impl Fn(&R) -> bool,
    a: &Args,
    step_period_us: i64,
) -> anyhow::Result<(Tally, Vector3<f64>, Vector3<f64>)> {
    let goal = Vector3::new(a.dx, a.dy, a.dz);
    anyhow::ensure!(
        goal.iter().all(|v| v.is_finite()),
        "--dx/--dy/--dz must be finite"
    );
    anyhow::ensure!(
        a.speed_mm_s.is_finite() && a.speed_mm_s > 0.0,
        "--speed-mm-s must be positive"
    );
    anyhow::ensure!(
        a.max_step_mm.is_finite() && a.max_step_mm > 0.0,
        "--max-step-mm must be positive"
    );
    // Never more than the limiter passes, so what is counted as commanded was sent.
    let per_step = (a.speed_mm_s * step_period_us as f64 * 1e-6).min(a.max_step_mm);
    let t0 = Instant::now();
    let now = || TimeUs(t0.elapsed().as_micros() as i64);
    let silence = Duration::from_secs_f64(a.connect_timeout_s.max(0.1));
    let cycle = Duration::from_micros(robot.cycle_us().max(1) as u64);
    let mut tally = Tally {
        cycles: 0,
        lost: 0,
        errors: 0,
    };
    let mut start: Option<Isometry3<f64>> = None;
    let mut measured = Vector3::zeros();
    let mut commanded = Vector3::zeros();
    let mut next_step_us = 0;
    let mut settled = 0;
    let mut last_heard = Instant::now();
    let mut stop_at: Option<Instant> = None;
    loop {
        if last_heard.elapsed() > silence {
            anyhow::bail!("the robot said nothing for {:.1} s", silence.as_secs_f64());
        }
        if stop_at.is_some_and(|t| stopped(robot.inner()) || t.elapsed() > 20 * cycle) {
            break;
        }
        if !wait(robot.inner(), cycle * 3) {
            continue;
        }
        let state = match robot.poll(now()) {
            Ok(Some(s)) => s,
            Ok(None) => continue,
            Err(DeviceError::Lost { silent_us }) => {
                tally.lost += 1;
                eprintln!("jog: link lost ({silent_us} us silent)");
                continue;
            }
            Err(e) => {
                tally.errors += 1;
                eprintln!("jog: {e}");
                continue;
            }
        };
        last_heard = Instant::now();
        tally.cycles += 1;
        let Some(pose) = state.value().map(|s| *s.measured_cp.isometry()) else {
            continue;
        };
        let p0 = *start.get_or_insert(pose);
        measured = pose.translation.vector - p0.translation.vector;
        if stop_at.is_some() {
            continue;
        }
        let t = now().0;
        if t < next_step_us {
            continue; // MELFA: the driver repeats the target between target periods
        }
        next_step_us = t + step_period_us;
        let remaining = goal - commanded;
        if remaining.norm() > 1e-9 {
            let d = if remaining.norm() > per_step {
                remaining * (per_step / remaining.norm())
            } else {
                remaining
            };
            robot.servo(
                now(),
                RobotCommand::Step {
                    translation_mm: d,
                    rotation_rad: Vector3::zeros(),
                },
            )?;
            commanded += d;
        } else if settled < a.settle_cycles || a.hold {
            settled += 1;
            // RSI holds with a zero increment / the last total; on MELFA the target is repeated
            // until the robot has reached it.
            if robot.cycle_us() == step_period_us || (goal - measured).norm() < 1e-3 {
                robot.servo(now(), RobotCommand::Hold)?;
            }
        } else {
            robot.stop(now())?;
            stop_at = Some(Instant::now());
        }
    }
    Ok((tally, commanded, measured))
}

fn ms_to_us(ms: f64) -> anyhow::Result<i64> {
    anyhow::ensure!(
        ms.is_finite() && ms > 0.0 && ms <= 1000.0,
        "cycle times must be in (0, 1000] ms"
    );
    Ok((ms * 1000.0).round() as i64)
}

/// The move is done only if the robot reports the commanded offset (within 0.1 mm): a
/// controller in the other RSI correction mode, for one, would not move as asked.
fn arrived(commanded: Vector3<f64>, measured: Vector3<f64>) -> anyhow::Result<()> {
    let off = (commanded - measured).norm();
    if off > 0.1 {
        anyhow::bail!(
            "the robot reports an offset {off:.3} mm away from the commanded one: check that the \
             correction mode (--correction) matches the controller's RSI_ON"
        );
    }
    Ok(())
}

pub fn run(a: Args) -> anyhow::Result<()> {
    let url = DeviceUrl::parse(&a.robot)?;
    let max_rad = 0.5f64.to_radians();
    let v3 = |v: Vector3<f64>| [v.x, v.y, v.z];
    let default_cycle_ms = match url {
        DeviceUrl::KukaRsi { .. } => 12.0,
        DeviceUrl::Melfa { .. } => 7.1,
        other => anyhow::bail!("{other}: jog drives robots (kuka-rsi:// or melfa://)"),
    };
    let link_cycle_us = ms_to_us(a.cycle_ms.unwrap_or(default_cycle_ms))?;
    let correction = correction_mode(a.correction, a.system.as_deref())?;
    let spec = connect::RobotSpec {
        link_cycle_us,
        rsi_mode: correction.into(),
    };
    if let Some(w) = connect::unpinned_warning(&a.robot) {
        eprintln!("jog: warning: {w}");
    }
    match connect::robot_driver(&a.robot, &spec)? {
        RobotDriver::Rsi(server) => {
            let cycle_us = link_cycle_us;
            eprintln!(
                "jog: RSI server on {}",
                server.local_addr().map_err(|e| anyhow::anyhow!("{e}"))?
            );
            let mut robot = Limited::new(*server, a.max_step_mm, max_rad);
            let (tally, commanded, measured) = jog(
                &mut robot,
                |s, d| s.wait_readable(d).unwrap_or(false),
                |s| s.stats().stops_sent > 0,
                &a,
                cycle_us,
            )?;
            let s = robot.inner().stats();
            output::print(&json!({
                "robot": a.robot,
                "protocol": "kuka-rsi",
                "correction": format!("{correction:?}").to_lowercase(),
                "cycles": tally.cycles,
                "commanded_offset_mm": v3(commanded),
                "measured_offset_mm": v3(measured),
                "total_offset_sent_mm": v3(robot.inner().total_offset().translation.vector),
                "late": s.late,
                "malformed": s.malformed,
                "ipoc_not_increasing": s.ipoc_not_increasing,
                "robot_delay": s.robot_delay,
                "lost": tally.lost,
                "errors": tally.errors,
                "clamped": robot.clamped(),
                "stop_sent": s.stops_sent > 0,
            }))?;
            arrived(commanded, measured)
        }
        RobotDriver::Melfa(driver) => {
            let period_us = ms_to_us(a.target_period_ms)?;
            let mut robot = Limited::new(*driver, a.max_step_mm, max_rad);
            // Kick off the sequence: the first packet goes out on the first poll.
            robot
                .poll(TimeUs(0))
                .map_err(|e| anyhow::anyhow!("{e}"))
                .context("first packet")?;
            let (tally, commanded, measured) = jog(
                &mut robot,
                |d, t| d.wait_readable(t).unwrap_or(false),
                |d| d.is_ended(),
                &a,
                period_us,
            )?;
            let s = robot.inner().stats();
            output::print(&json!({
                "robot": a.robot,
                "protocol": "melfa-mxt",
                "cycles": tally.cycles,
                "commanded_offset_mm": v3(commanded),
                "measured_offset_mm": v3(measured),
                "late": s.late,
                "malformed": s.malformed,
                "robot_t_count": s.robot_t_count,
                "lost": tally.lost,
                "errors": tally.errors,
                "clamped": robot.clamped(),
                "end_sent": robot.inner().is_ended(),
            }))?;
            arrived(commanded, measured)
        }
    }
}
