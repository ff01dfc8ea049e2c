//! `<Rob>`: robot to PC.

use std::fmt::Write;

use quick_xml::events::BytesStart;

use super::xml::{AXIS_KEYS, DEG, POSE_KEYS, is, numbers, once, walk};
use super::{Ipoc, KukaPose, Rob, RsiError};
use crate::text::SliceWriter;

/// Parses one `<Rob>` datagram. Elements may come in any order; unknown ones are counted in
/// [`Rob::unknown_elements`]. `IPOC` is mandatory (the controller always sends it, whatever the
/// SEND list); every other element is optional, but a present one must carry all its
/// attributes as finite numbers.
pub fn decode_rob(datagram: &[u8]) -> Result<Rob, RsiError> {
    let mut rob = Rob::default();
    let mut ipoc = None;
    let mut delay = None;
    let robot_type = walk(datagram, "Rob", |e, text| {
        child(&mut rob, &mut ipoc, &mut delay, e, text)
    })?;
    rob.robot_type = robot_type;
    rob.ipoc = ipoc.ok_or(RsiError::MissingIpoc)?;
    rob.delay = delay;
    Ok(rob)
}

fn child(
    rob: &mut Rob,
    ipoc: &mut Option<Ipoc>,
    delay: &mut Option<u64>,
    e: &BytesStart<'_>,
    text: &str,
) -> Result<(), RsiError> {
    if is(e, "RIst") {
        once(&mut rob.actual_pose, "RIst", pose(e, "RIst")?)
    } else if is(e, "RSol") {
        once(&mut rob.setpoint_pose, "RSol", pose(e, "RSol")?)
    } else if is(e, "AIPos") {
        once(
            &mut rob.actual_axes_rad,
            "AIPos",
            numbers(e, "AIPos", AXIS_KEYS, DEG)?,
        )
    } else if is(e, "ASPos") {
        once(
            &mut rob.setpoint_axes_rad,
            "ASPos",
            numbers(e, "ASPos", AXIS_KEYS, DEG)?,
        )
    } else if is(e, "Delay") {
        once(delay, "Delay", delay_count(e)?)
    } else if is(e, "IPOC") {
        once(ipoc, "IPOC", Ipoc::parse(text)?)
    } else {
        rob.unknown_elements = rob.unknown_elements.saturating_add(1);
        Ok(())
    }
}

fn pose(e: &BytesStart<'_>, element: &'static str) -> Result<KukaPose, RsiError> {
    let [x, y, z, a, b, c] = numbers(e, element, POSE_KEYS, 1.0)?;
    Ok(KukaPose {
        xyz_mm: [x, y, z],
        abc_rad: [a * DEG, b * DEG, c * DEG],
    })
}

fn delay_count(e: &BytesStart<'_>) -> Result<u64, RsiError> {
    let [d] = numbers(e, "Delay", ["D"], 1.0)?;
    if d < 0.0 || d.fract() != 0.0 || d > u32::MAX as f64 {
        return Err(RsiError::InvalidNumber {
            element: "Delay",
            attribute: "D",
        });
    }
    Ok(d as u64)
}

/// Writes `rob` as one line, as a real controller does (no whitespace), into `buf` with
/// `decimals` places; returns the length. Refuses non-finite values. Used by the robot
/// simulator.
pub fn encode_rob(rob: &Rob, decimals: usize, buf: &mut [u8]) -> Result<usize, RsiError> {
    let mut w = SliceWriter::new(buf);
    write_rob(&mut w, rob, decimals).map_err(|_| RsiError::BufferTooSmall)?;
    w.finish().ok_or(RsiError::BufferTooSmall)
}

fn write_rob(w: &mut SliceWriter<'_>, rob: &Rob, d: usize) -> Result<(), RsiError> {
    let fail = |_| RsiError::BufferTooSmall;
    write!(w, "<Rob Type=\"{}\">", rob.robot_type).map_err(fail)?;
    if let Some(p) = &rob.actual_pose {
        write_pose(w, "RIst", p, d)?;
    }
    if let Some(p) = &rob.setpoint_pose {
        write_pose(w, "RSol", p, d)?;
    }
    if let Some(a) = &rob.actual_axes_rad {
        write_axes(w, "AIPos", a, d)?;
    }
    if let Some(a) = &rob.setpoint_axes_rad {
        write_axes(w, "ASPos", a, d)?;
    }
    if let Some(n) = rob.delay {
        write!(w, "<Delay D=\"{n}\"/>").map_err(fail)?;
    }
    write!(w, "<IPOC>{}</IPOC></Rob>", rob.ipoc.as_str()).map_err(fail)
}

/// `<tag X=".." Y=".." Z=".." A=".." B=".." C=".."/>` with A, B, C in degrees.
pub(super) fn write_pose(
    w: &mut SliceWriter<'_>,
    tag: &'static str,
    p: &KukaPose,
    d: usize,
) -> Result<(), RsiError> {
    let [x, y, z] = p.xyz_mm;
    let [a, b, c] = p.abc_rad.map(f64::to_degrees);
    write_numbers(w, tag, POSE_KEYS, [x, y, z, a, b, c], d)
}

/// `<tag A1=".." .. A6=".."/>` in degrees.
pub(super) fn write_axes(
    w: &mut SliceWriter<'_>,
    tag: &'static str,
    axes_rad: &[f64; 6],
    d: usize,
) -> Result<(), RsiError> {
    write_numbers(w, tag, AXIS_KEYS, axes_rad.map(f64::to_degrees), d)
}

fn write_numbers(
    w: &mut SliceWriter<'_>,
    tag: &'static str,
    keys: [&'static str; 6],
    values: [f64; 6],
    d: usize,
) -> Result<(), RsiError> {
    let fail = |_| RsiError::BufferTooSmall;
    write!(w, "<{tag}").map_err(fail)?;
    for (k, v) in keys.iter().zip(values) {
        if !v.is_finite() {
            return Err(RsiError::NonFinite {
                element: tag,
                attribute: k,
            });
        }
        write!(w, " {k}=\"{v:.d$}\"").map_err(fail)?;
    }
    write!(w, "/>").map_err(fail)
}
