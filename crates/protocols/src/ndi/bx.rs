//! BX binary reply (ndicapi's `ndiBXHelper`): `C4 A5`, body length u16, header CRC u16, body,
//! body CRC u16, all little-endian. Supported options: 0x0001 (transforms) and 0x0800 (report
//! out-of-volume transforms, which changes no layout); other blocks are refused.

use super::command::ReplyOptions;
use super::status::{
    HandleRecord, PortStatus, SystemStatus, ToolReport, ToolTransform, TrackingReply,
};
use super::{NdiError, crc16};

const START: [u8; 2] = [0xC4, 0xA5];
const SUPPORTED: u16 = ReplyOptions::TRANSFORMS | ReplyOptions::OUT_OF_VOLUME;

/// Little-endian reader over the body.
struct Le<'a> {
    rest: &'a [u8],
}

impl<'a> Le<'a> {
    fn take<const N: usize>(&mut self) -> Result<[u8; N], NdiError> {
        let (head, tail) = self
            .rest
            .split_first_chunk::<N>()
            .ok_or(NdiError::Truncated)?;
        self.rest = tail;
        Ok(*head)
    }
    fn u8(&mut self) -> Result<u8, NdiError> {
        Ok(self.take::<1>()?[0])
    }
    fn u16(&mut self) -> Result<u16, NdiError> {
        Ok(u16::from_le_bytes(self.take()?))
    }
    fn u32(&mut self) -> Result<u32, NdiError> {
        Ok(u32::from_le_bytes(self.take()?))
    }
    fn f32(&mut self) -> Result<f64, NdiError> {
        let v = f32::from_le_bytes(self.take()?);
        if !v.is_finite() {
            return Err(NdiError::NonFinite("BX transform"));
        }
        Ok(f64::from(v))
    }
}

/// Decodes one complete BX reply sent for `options`, checking both CRCs.
pub fn decode_bx(bytes: &[u8], options: ReplyOptions) -> Result<TrackingReply, NdiError> {
    if options.0 & !SUPPORTED != 0 || options.0 & ReplyOptions::TRANSFORMS == 0 {
        return Err(NdiError::UnsupportedOptions(options.0));
    }
    let mut h = Le { rest: bytes };
    if h.take::<2>()? != START {
        return Err(NdiError::Garbage("BX start sequence"));
    }
    let len = usize::from(h.u16()?);
    let received = h.u16()?;
    let computed = crc16(bytes.get(..4).unwrap_or(&[]));
    if computed != received {
        return Err(NdiError::BadCrc { computed, received });
    }
    let body = h.rest.get(..len).ok_or(NdiError::Truncated)?;
    let mut tail = Le {
        rest: h.rest.get(len..).unwrap_or(&[]),
    };
    let received = tail.u16()?;
    if !tail.rest.is_empty() {
        return Err(NdiError::TrailingBytes(tail.rest.len()));
    }
    let computed = crc16(body);
    if computed != received {
        return Err(NdiError::BadCrc { computed, received });
    }
    parse_body(body)
}

fn parse_body(body: &[u8]) -> Result<TrackingReply, NdiError> {
    let mut b = Le { rest: body };
    let n = b.u8()?;
    let mut tools = Vec::with_capacity(usize::from(n));
    for _ in 0..n {
        tools.push(parse_handle(&mut b)?);
    }
    let system_status = SystemStatus(b.u16()?);
    if !b.rest.is_empty() {
        return Err(NdiError::TrailingBytes(b.rest.len()));
    }
    Ok(TrackingReply {
        tools,
        system_status,
    })
}

fn parse_handle(b: &mut Le<'_>) -> Result<ToolReport, NdiError> {
    let handle = b.u8()?;
    let record = match b.u8()? {
        0x01 => {
            let mut v = [0.0; 8];
            for x in v.iter_mut() {
                *x = b.f32()?;
            }
            let transform = ToolTransform::from_values(v);
            HandleRecord::Valid {
                transform,
                port_status: PortStatus(b.u32()?),
                frame: b.u32()?,
            }
        }
        0x02 => HandleRecord::Missing {
            port_status: PortStatus(b.u32()?),
            frame: b.u32()?,
        },
        0x04 => HandleRecord::Disabled,
        s => return Err(NdiError::UnknownHandleStatus(s)),
    };
    Ok(ToolReport { handle, record })
}

/// Appends the BX reply (option 0x0001 layout) for `reply`. An `Unoccupied` record (TX only) is
/// sent as disabled; non-finite transforms are refused.
pub fn encode_bx(reply: &TrackingReply, out: &mut Vec<u8>) -> Result<(), NdiError> {
    let mut body = Vec::with_capacity(3 + 44 * reply.tools.len());
    let n = u8::try_from(reply.tools.len()).map_err(|_| NdiError::OutOfRange("handle count"))?;
    body.push(n);
    for t in &reply.tools {
        push_handle(t, &mut body)?;
    }
    body.extend_from_slice(&reply.system_status.0.to_le_bytes());
    let len = u16::try_from(body.len()).map_err(|_| NdiError::OutOfRange("BX length"))?;
    let start = out.len();
    out.extend_from_slice(&START);
    out.extend_from_slice(&len.to_le_bytes());
    let header_crc = crc16(out.get(start..).unwrap_or(&[]));
    out.extend_from_slice(&header_crc.to_le_bytes());
    out.extend_from_slice(&body);
    out.extend_from_slice(&crc16(&body).to_le_bytes());
    Ok(())
}

fn push_handle(t: &ToolReport, body: &mut Vec<u8>) -> Result<(), NdiError> {
    body.push(t.handle);
    match &t.record {
        HandleRecord::Valid {
            transform,
            port_status,
            frame,
        } => {
            body.push(0x01);
            for v in transform.values() {
                let f = v as f32;
                if !f.is_finite() {
                    return Err(NdiError::NonFinite("BX transform"));
                }
                body.extend_from_slice(&f.to_le_bytes());
            }
            body.extend_from_slice(&port_status.0.to_le_bytes());
            body.extend_from_slice(&frame.to_le_bytes());
        }
        HandleRecord::Missing { port_status, frame } => {
            body.push(0x02);
            body.extend_from_slice(&port_status.0.to_le_bytes());
            body.extend_from_slice(&frame.to_le_bytes());
        }
        HandleRecord::Disabled | HandleRecord::Unoccupied => body.push(0x04),
    }
    Ok(())
}
