//! ASCII replies and reply framing: `OKAY`, `ERRORxx`, `RESET`, `WARNING`, PHSR and PHRQ
//! replies, each with its CRC.

use super::command::{Command, CommandKind};
use super::status::TrackingReply;
use super::{Cursor, NdiError, crc16, parse_hex, push_hex};

/// Longest ASCII reply accepted before its CR.
pub const MAX_REPLY: usize = 8192;

/// An `ERRORxx` code.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct ErrorCode(pub u8);

const MEANINGS: [(u8, &str); 17] = [
    (0x01, "invalid command"),
    (0x02, "command too long"),
    (0x03, "command too short"),
    (0x04, "invalid CRC"),
    (0x05, "command timeout"),
    (0x06, "unable to set communication parameters"),
    (0x07, "wrong number of parameters"),
    (0x08, "invalid port handle"),
    (0x09, "invalid tracking priority (must be S, D or B)"),
    (0x0A, "invalid LED"),
    (0x0B, "invalid LED state"),
    (0x0C, "command invalid in current mode"),
    (0x0D, "no tool assigned"),
    (0x0E, "port handle not initialized"),
    (0x0F, "port handle not enabled"),
    (0x10, "system not initialized"),
    (0x11, "unable to stop tracking"),
];

impl ErrorCode {
    pub const INVALID_COMMAND: ErrorCode = ErrorCode(0x01);
    pub const TOO_LONG: ErrorCode = ErrorCode(0x02);
    pub const TOO_SHORT: ErrorCode = ErrorCode(0x03);
    pub const INVALID_CRC: ErrorCode = ErrorCode(0x04);
    pub const WRONG_PARAMETER_COUNT: ErrorCode = ErrorCode(0x07);
    pub const INVALID_HANDLE: ErrorCode = ErrorCode(0x08);
    pub const INVALID_MODE: ErrorCode = ErrorCode(0x0C);
    pub const NOT_INITIALIZED_HANDLE: ErrorCode = ErrorCode(0x0E);
    pub const NOT_ENABLED_HANDLE: ErrorCode = ErrorCode(0x0F);
    pub const SYSTEM_NOT_INITIALIZED: ErrorCode = ErrorCode(0x10);

    /// The meaning, numbered by ndicapi's `NDI_*` error defines (ndicapi's own text table is
    /// off by one; NDI's API guide was not at hand to confirm every code).
    pub fn meaning(self) -> &'static str {
        MEANINGS
            .iter()
            .find(|m| m.0 == self.0)
            .map_or("unknown error", |m| m.1)
    }
}

/// One entry of a PHSR reply: handle and its 3-hex status.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct HandleInfo {
    pub handle: u8,
    pub status: u16,
}

/// A reply, typed by the command it answers.
#[derive(Debug, Clone, PartialEq)]
pub enum Reply {
    Okay,
    /// After a serial break.
    Reset,
    /// `WARNING` with its optional 2-hex code.
    Warning(Option<u8>),
    Error(ErrorCode),
    Phsr(Vec<HandleInfo>),
    /// PHRQ: the new port handle.
    Handle(u8),
    Bx(TrackingReply),
    Tx(TrackingReply),
    /// Any other ASCII reply (`APIREV`, `VER`, `BEEP`), without CRC.
    Text(String),
}

/// Length of the first complete reply in `buf`: a binary reply (`C4 A5`) is its header's
/// length + 8 (as ndicapi sizes it), an ASCII one runs through its CR. `None` means more bytes
/// are needed.
pub fn reply_len(buf: &[u8]) -> Result<Option<usize>, NdiError> {
    match buf {
        [0xC4] => Ok(None),
        [0xC4, 0xA5, rest @ ..] => Ok(match rest {
            [lo, hi, ..] => Some(usize::from(u16::from_le_bytes([*lo, *hi])) + 8),
            _ => None,
        }),
        _ => match buf.iter().take(MAX_REPLY).position(|b| *b == b'\r') {
            Some(i) => Ok(Some(i + 1)),
            None if buf.len() >= MAX_REPLY => Err(NdiError::Oversize(MAX_REPLY)),
            None => Ok(None),
        },
    }
}

/// Decodes one complete reply to `sent`, verifying its CRC(s).
pub fn decode_reply(sent: &Command, bytes: &[u8]) -> Result<Reply, NdiError> {
    if bytes.starts_with(&[0xC4, 0xA5]) {
        return match sent {
            Command::Bx(o) => Ok(Reply::Bx(super::bx::decode_bx(bytes, *o)?)),
            _ => Err(NdiError::Garbage("binary reply to an ASCII command")),
        };
    }
    let payload = ascii_payload(bytes)?;
    if let Some(r) = general(payload)? {
        return Ok(r);
    }
    match sent.kind() {
        CommandKind::Phsr => parse_phsr(payload).map(Reply::Phsr),
        CommandKind::Phrq if payload.len() == 2 => Ok(Reply::Handle(parse_hex(payload)? as u8)),
        CommandKind::Phrq => Err(NdiError::Garbage("PHRQ reply")),
        CommandKind::Tx => super::tx::parse_tx(payload).map(Reply::Tx),
        CommandKind::Bx => Err(NdiError::Garbage("ASCII data reply to BX")),
        _ if payload.iter().all(|c| c.is_ascii() && *c != b'\r') => {
            Ok(Reply::Text(String::from_utf8_lossy(payload).into_owned()))
        }
        _ => Err(NdiError::Garbage("non-ASCII reply")),
    }
}

/// The reply text before its CRC, after checking the CRC.
pub(crate) fn ascii_payload(bytes: &[u8]) -> Result<&[u8], NdiError> {
    let body = bytes.strip_suffix(b"\r").ok_or(NdiError::Truncated)?;
    if body.contains(&b'\r') {
        return Err(NdiError::Garbage("CR inside a reply"));
    }
    let split = body.len().checked_sub(4).ok_or(NdiError::Truncated)?;
    let (payload, crc_hex) = body.split_at(split);
    let received = parse_hex(crc_hex)? as u16;
    let computed = crc16(payload);
    if computed != received {
        return Err(NdiError::BadCrc { computed, received });
    }
    Ok(payload)
}

fn general(p: &[u8]) -> Result<Option<Reply>, NdiError> {
    Ok(Some(match p {
        b"OKAY" => Reply::Okay,
        b"RESET" => Reply::Reset,
        b"WARNING" => Reply::Warning(None),
        [b'W', b'A', b'R', b'N', b'I', b'N', b'G', code @ ..] => {
            Reply::Warning(Some(hex_u8(code)?))
        }
        [b'E', b'R', b'R', b'O', b'R', code @ ..] => Reply::Error(ErrorCode(hex_u8(code)?)),
        _ => return Ok(None),
    }))
}

fn hex_u8(code: &[u8]) -> Result<u8, NdiError> {
    if code.len() != 2 {
        return Err(NdiError::Garbage("2-hex code"));
    }
    Ok(parse_hex(code)? as u8)
}

fn parse_phsr(p: &[u8]) -> Result<Vec<HandleInfo>, NdiError> {
    let mut c = Cursor::new(p);
    let n = c.hex(2)? as usize;
    if c.rest().len() != 5 * n {
        return Err(NdiError::Garbage("PHSR length"));
    }
    (0..n)
        .map(|_| {
            Ok(HandleInfo {
                handle: c.hex(2)? as u8,
                status: c.hex(3)? as u16,
            })
        })
        .collect()
}

/// Appends `reply` (the device's side): ASCII text + CRC16 hex + CR, or the BX binary form.
pub fn encode_reply(reply: &Reply, out: &mut Vec<u8>) -> Result<(), NdiError> {
    let start = out.len();
    match reply {
        Reply::Bx(t) => return super::bx::encode_bx(t, out),
        Reply::Okay => out.extend_from_slice(b"OKAY"),
        Reply::Reset => out.extend_from_slice(b"RESET"),
        Reply::Warning(code) => {
            out.extend_from_slice(b"WARNING");
            code.iter().for_each(|c| push_hex(out, u32::from(*c), 2));
        }
        Reply::Error(e) => {
            out.extend_from_slice(b"ERROR");
            push_hex(out, u32::from(e.0), 2);
        }
        Reply::Phsr(list) => push_phsr(list, out)?,
        Reply::Handle(h) => push_hex(out, u32::from(*h), 2),
        Reply::Tx(t) => super::tx::push_tx(t, out).inspect_err(|_| out.truncate(start))?,
        Reply::Text(s) if s.bytes().all(|c| c.is_ascii() && c != b'\r') => {
            out.extend_from_slice(s.as_bytes())
        }
        Reply::Text(_) => {
            return Err(NdiError::InvalidArgument(
                "reply text must be ASCII without CR",
            ));
        }
    }
    let crc = crc16(out.get(start..).unwrap_or(&[]));
    push_hex(out, u32::from(crc), 4);
    out.push(b'\r');
    Ok(())
}

fn push_phsr(list: &[HandleInfo], out: &mut Vec<u8>) -> Result<(), NdiError> {
    if list.len() > 0xFF || list.iter().any(|h| h.status > 0xFFF) {
        return Err(NdiError::OutOfRange("PHSR entry"));
    }
    push_hex(out, list.len() as u32, 2);
    for h in list {
        push_hex(out, u32::from(h.handle), 2);
        push_hex(out, u32::from(h.status), 3);
    }
    Ok(())
}
