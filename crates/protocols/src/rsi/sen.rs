//! `<Sen>`: PC to robot.

use std::fmt::Write;

use quick_xml::events::BytesStart;

use super::rob::{write_axes, write_pose};
use super::xml::{AXIS_KEYS, DEG, POSE_KEYS, is, numbers, once, walk};
use super::{Correction, CorrectionValue, Ipoc, KukaPose, RsiError, Sen, SenFormat};
use crate::text::SliceWriter;

/// Writes `sen` into `buf` and returns its length: `<Sen Type="..">[<Stop>b</Stop>]`
/// `[<RKorr X Y Z A B C/> | <AK A1..A6/>]<IPOC>verbatim</IPOC></Sen>`, angles in degrees with
/// `format.decimals` places. Refuses non-finite values (nothing NaN ever reaches the robot) and a
/// correction whose mode differs from the program's (`format.mode`).
pub fn encode_sen(sen: &Sen, format: &SenFormat, buf: &mut [u8]) -> Result<usize, RsiError> {
    let mut w = SliceWriter::new(buf);
    write_sen(&mut w, sen, format)?;
    w.finish().ok_or(RsiError::BufferTooSmall)
}

fn write_sen(w: &mut SliceWriter<'_>, sen: &Sen, f: &SenFormat) -> Result<(), RsiError> {
    let fail = |_| RsiError::BufferTooSmall;
    write!(w, "<Sen Type=\"{}\">", sen.sen_type).map_err(fail)?;
    if let Some(stop) = sen.stop {
        write!(w, "<Stop>{}</Stop>", u8::from(stop)).map_err(fail)?;
    }
    if let Some(c) = &sen.correction {
        if c.mode != f.mode {
            return Err(RsiError::ModeMismatch(c.mode));
        }
        match &c.value {
            CorrectionValue::Cartesian(p) => write_pose(w, f.cartesian_tag, p, f.decimals)?,
            CorrectionValue::Axis(a) => write_axes(w, f.axis_tag, a, f.decimals)?,
        }
    }
    write!(w, "<IPOC>{}</IPOC></Sen>", sen.ipoc.as_str()).map_err(fail)
}

/// Parses a `<Sen>` reply (the robot simulator's side). Correction elements are recognised by
/// the tags of `format` (plus `AK`/`AKorr` for axes) and get `format.mode`.
pub fn decode_sen(datagram: &[u8], format: &SenFormat) -> Result<Sen, RsiError> {
    let mut ipoc = None;
    let mut value = None;
    let mut stop = None;
    let sen_type = walk(datagram, "Sen", |e, text| {
        child(format, &mut ipoc, &mut value, &mut stop, e, text)
    })?;
    Ok(Sen {
        sen_type,
        ipoc: ipoc.ok_or(RsiError::MissingIpoc)?,
        correction: value.map(|value| Correction {
            mode: format.mode,
            value,
        }),
        stop,
    })
}

fn child(
    f: &SenFormat,
    ipoc: &mut Option<Ipoc>,
    value: &mut Option<CorrectionValue>,
    stop: &mut Option<bool>,
    e: &BytesStart<'_>,
    text: &str,
) -> Result<(), RsiError> {
    if is(e, "IPOC") {
        once(ipoc, "IPOC", Ipoc::parse(text)?)
    } else if is(e, "Stop") {
        once(stop, "Stop", parse_bool(text)?)
    } else if is(e, f.cartesian_tag) {
        let [x, y, z, a, b, c] = numbers(e, "RKorr", POSE_KEYS, 1.0)?;
        let p = KukaPose {
            xyz_mm: [x, y, z],
            abc_rad: [a * DEG, b * DEG, c * DEG],
        };
        once(value, "correction", CorrectionValue::Cartesian(p))
    } else if is(e, f.axis_tag) || is(e, "AK") || is(e, "AKorr") {
        let a = numbers(e, "AK", AXIS_KEYS, DEG)?;
        once(value, "correction", CorrectionValue::Axis(a))
    } else {
        Ok(())
    }
}

fn parse_bool(text: &str) -> Result<bool, RsiError> {
    match text.trim() {
        "0" | "false" | "FALSE" => Ok(false),
        "1" | "true" | "TRUE" => Ok(true),
        _ => Err(RsiError::InvalidBool("Stop")),
    }
}
