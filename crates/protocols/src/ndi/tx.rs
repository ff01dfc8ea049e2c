//! TX ASCII reply (ndicapi, sawNDITracker): `NN`, then per handle `hh` and either `MISSING` +
//! port status + frame, `DISABLED`, `UNOCCUPIED`, or the 51-character transform + port status
//! (8 hex) + frame (8 hex), each handle ending in LF; then the system status (4 hex), CRC, CR.
//!
//! After `DISABLED`/`UNOCCUPIED` NDI's own sample host reads nothing more, sawNDITracker skips
//! 8 hex: the decoder accepts both (anything up to the LF is ignored) and the encoder sends none.

use super::reply::ascii_payload;
use super::status::{
    HandleRecord, PortStatus, SystemStatus, ToolReport, ToolTransform, TrackingReply,
};
use super::{Cursor, NdiError, push_hex};

/// Widths and divisors of the transform fields: q0..qz, tx..tz, rms.
const FIELDS: [(usize, f64); 8] = [
    (6, 10_000.0),
    (6, 10_000.0),
    (6, 10_000.0),
    (6, 10_000.0),
    (7, 100.0),
    (7, 100.0),
    (7, 100.0),
    (6, 10_000.0),
];

/// Decodes one complete TX reply (CRC and CR included).
pub fn decode_tx(bytes: &[u8]) -> Result<TrackingReply, NdiError> {
    parse_tx(ascii_payload(bytes)?)
}

pub(crate) fn parse_tx(p: &[u8]) -> Result<TrackingReply, NdiError> {
    let mut c = Cursor::new(p);
    let n = c.hex(2)?;
    let mut tools = Vec::new();
    for _ in 0..n {
        tools.push(parse_handle(&mut c)?);
    }
    let system_status = SystemStatus(c.hex(4)? as u16);
    if !c.rest().is_empty() {
        return Err(NdiError::TrailingBytes(c.rest().len()));
    }
    Ok(TrackingReply {
        tools,
        system_status,
    })
}

fn parse_handle(c: &mut Cursor<'_>) -> Result<ToolReport, NdiError> {
    let handle = c.hex(2)? as u8;
    let record = if c.eat(b"MISSING") {
        HandleRecord::Missing {
            port_status: PortStatus(c.hex(8)?),
            frame: c.hex(8)?,
        }
    } else if c.eat(b"DISABLED") {
        skip_line(c)?;
        return Ok(ToolReport {
            handle,
            record: HandleRecord::Disabled,
        });
    } else if c.eat(b"UNOCCUPIED") {
        skip_line(c)?;
        return Ok(ToolReport {
            handle,
            record: HandleRecord::Unoccupied,
        });
    } else {
        let mut v = [0.0; 8];
        for (x, (width, div)) in v.iter_mut().zip(FIELDS) {
            *x = signed(c.take(width)?)? / div;
        }
        let transform = ToolTransform::from_values(v);
        HandleRecord::Valid {
            transform,
            port_status: PortStatus(c.hex(8)?),
            frame: c.hex(8)?,
        }
    };
    if !c.eat(b"\n") {
        return Err(NdiError::Garbage("TX handle record does not end in LF"));
    }
    Ok(ToolReport { handle, record })
}

fn skip_line(c: &mut Cursor<'_>) -> Result<(), NdiError> {
    let n = c
        .rest()
        .iter()
        .position(|b| *b == b'\n')
        .ok_or(NdiError::Truncated)?;
    c.take(n + 1).map(|_| ())
}

/// `±digits` as a number.
fn signed(field: &[u8]) -> Result<f64, NdiError> {
    let (sign, digits) = match field.split_first() {
        Some((b'+', d)) => (1.0, d),
        Some((b'-', d)) => (-1.0, d),
        _ => return Err(NdiError::Garbage("TX number sign")),
    };
    if digits.is_empty() || !digits.iter().all(u8::is_ascii_digit) {
        return Err(NdiError::Garbage("TX number digits"));
    }
    let v = digits
        .iter()
        .fold(0u64, |acc, d| acc * 10 + u64::from(d - b'0'));
    Ok(sign * v as f64)
}

/// Appends the TX payload (without CRC) for `reply`.
pub(crate) fn push_tx(reply: &TrackingReply, out: &mut Vec<u8>) -> Result<(), NdiError> {
    let n = u8::try_from(reply.tools.len()).map_err(|_| NdiError::OutOfRange("handle count"))?;
    push_hex(out, u32::from(n), 2);
    for t in &reply.tools {
        push_hex(out, u32::from(t.handle), 2);
        match &t.record {
            HandleRecord::Valid {
                transform,
                port_status,
                frame,
            } => {
                push_transform(transform, out)?;
                push_hex(out, port_status.0, 8);
                push_hex(out, *frame, 8);
            }
            HandleRecord::Missing { port_status, frame } => {
                out.extend_from_slice(b"MISSING");
                push_hex(out, port_status.0, 8);
                push_hex(out, *frame, 8);
            }
            HandleRecord::Disabled => out.extend_from_slice(b"DISABLED"),
            HandleRecord::Unoccupied => out.extend_from_slice(b"UNOCCUPIED"),
        }
        out.push(b'\n');
    }
    push_hex(out, u32::from(reply.system_status.0), 4);
    Ok(())
}

fn push_transform(t: &ToolTransform, out: &mut Vec<u8>) -> Result<(), NdiError> {
    for (v, (width, div)) in t.values().into_iter().zip(FIELDS) {
        if !v.is_finite() {
            return Err(NdiError::NonFinite("TX transform"));
        }
        let scaled = (v * div).round();
        let digits = width - 1;
        if scaled.abs() >= 10f64.powi(digits as i32) {
            return Err(NdiError::OutOfRange("TX transform field"));
        }
        let sign = if scaled < 0.0 { b'-' } else { b'+' };
        out.push(sign);
        let mut buf = [b'0'; 8];
        let mut m = scaled.abs() as u64;
        for d in buf.iter_mut().take(digits).rev() {
            *d = b'0' + (m % 10) as u8;
            m /= 10;
        }
        out.extend_from_slice(buf.get(..digits).unwrap_or(&[]));
    }
    Ok(())
}

/// Appends a complete TX reply (payload, CRC16 hex, CR) for `reply`.
pub fn encode_tx(reply: &TrackingReply, out: &mut Vec<u8>) -> Result<(), NdiError> {
    let start = out.len();
    push_tx(reply, out).inspect_err(|_| out.truncate(start))?;
    let crc = super::crc16(out.get(start..).unwrap_or(&[]));
    push_hex(out, u32::from(crc), 4);
    out.push(b'\r');
    Ok(())
}
