//! NDI Combined API (Polaris, Vega, Aurora), both directions: the host encodes [`Command`]s and
//! decodes [`Reply`]s; the device simulator decodes commands and encodes replies. [`Session`]
//! is the start-up sequence (reset, `INIT`, `COMM`, tool ports, `TSTART`) as a state machine.
//!
//! - Framing: `CMD:args` + CRC-16/ARC as 4 uppercase hex + CR, or `CMD args` + CR with no
//!   CRC; ASCII replies always carry the CRC; binary replies (`BX`) carry a header CRC and a body
//!   CRC, little-endian.
//! - Quaternions are scalar first (q0, qx, qy, qz) on this wire already; positions mm.
//!
//! Sources: NDI's Polaris / Combined API guides as implemented by NDI's host library
//! `PlusToolkit/ndicapi` (`ndicapi.h`, `ndicapi.cxx`: framing, CRC, error codes, reply options,
//! BX and TX layouts, status bits), `scikit-surgerynditracker` (`nditracker.py`: the session
//! sequence, Vega's TCP port 8765) and `jhu-saw/sawNDITracker` (`mtsNDISerial.cpp`: the
//! space form without CRC). See `docs/devices/ndi-polaris.md`.

mod bx;
mod command;
mod reply;
mod rom;
mod session;
mod status;
mod tx;

pub use bx::{decode_bx, encode_bx};
pub use command::{
    Baud, CommSettings, Command, CommandKind, Framing, Parity, PhsrFilter, Priority, ReplyOptions,
    StopBits, command_len, decode_command, encode_command,
};
pub use reply::{ErrorCode, HandleInfo, Reply, decode_reply, encode_reply, reply_len};
pub use rom::{MAX_MARKERS, ROM_LEN, RomError, decode_rom, encode_rom};
pub use session::{HandleState, Mode, Session, Transition};
pub use status::{
    HandleRecord, PortStatus, SystemStatus, ToolReport, ToolTransform, TrackingReply,
};
pub use tx::{decode_tx, encode_tx};

/// CRC-16/ARC, NDI's CRC: poly 0x8005 reflected, init 0, no final XOR.
pub const CRC16: crc::Crc<u16> = crc::Crc::<u16>::new(&crc::CRC_16_ARC);

/// CRC-16/ARC of `bytes`.
pub fn crc16(bytes: &[u8]) -> u16 {
    CRC16.checksum(bytes)
}

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum NdiError {
    #[error("message ends early")]
    Truncated,
    #[error("{0} bytes after the end of the message")]
    TrailingBytes(usize),
    #[error("message longer than {0} bytes")]
    Oversize(usize),
    #[error("CRC mismatch: computed {computed:04X}, received {received:04X}")]
    BadCrc { computed: u16, received: u16 },
    #[error("malformed: {0}")]
    Garbage(&'static str),
    #[error("unknown command")]
    UnknownCommand,
    #[error("invalid argument: {0}")]
    InvalidArgument(&'static str),
    #[error("unknown handle status {0:#04x}")]
    UnknownHandleStatus(u8),
    #[error("reply option bits {0:#06x} not supported by this codec")]
    UnsupportedOptions(u16),
    #[error("NaN or infinite value in {0}")]
    NonFinite(&'static str),
    #[error("{0} does not fit the field's width")]
    OutOfRange(&'static str),
}

impl NdiError {
    /// The `ERRORxx` a device answers to a command that failed to decode like this.
    pub fn device_error(&self) -> ErrorCode {
        match self {
            NdiError::BadCrc { .. } => ErrorCode::INVALID_CRC,
            NdiError::UnknownCommand | NdiError::Garbage(_) => ErrorCode::INVALID_COMMAND,
            NdiError::Oversize(_) | NdiError::TrailingBytes(_) => ErrorCode::TOO_LONG,
            NdiError::Truncated => ErrorCode::TOO_SHORT,
            _ => ErrorCode::WRONG_PARAMETER_COUNT,
        }
    }
}

/// Two uppercase hex digits per byte of `v`, most significant first, `digits` wide.
pub(crate) fn push_hex(out: &mut Vec<u8>, v: u32, digits: usize) {
    for i in (0..digits).rev() {
        let nib = ((v >> (4 * i)) & 0xF) as usize;
        out.push(b"0123456789ABCDEF".get(nib).copied().unwrap_or(b'0'));
    }
}

/// `text` as hex (either case), at most 8 digits.
pub(crate) fn parse_hex(text: &[u8]) -> Result<u32, NdiError> {
    if text.is_empty() || text.len() > 8 {
        return Err(NdiError::Garbage("hex field"));
    }
    let mut v = 0u32;
    for c in text {
        let d = (*c as char)
            .to_digit(16)
            .ok_or(NdiError::Garbage("hex field"))?;
        v = (v << 4) | d;
    }
    Ok(v)
}

/// A cursor over ASCII reply text.
pub(crate) struct Cursor<'a> {
    rest: &'a [u8],
}

impl<'a> Cursor<'a> {
    pub(crate) fn new(b: &'a [u8]) -> Self {
        Self { rest: b }
    }

    pub(crate) fn take(&mut self, n: usize) -> Result<&'a [u8], NdiError> {
        if self.rest.len() < n {
            return Err(NdiError::Truncated);
        }
        let (head, tail) = self.rest.split_at(n);
        self.rest = tail;
        Ok(head)
    }

    pub(crate) fn hex(&mut self, n: usize) -> Result<u32, NdiError> {
        parse_hex(self.take(n)?)
    }

    pub(crate) fn eat(&mut self, prefix: &[u8]) -> bool {
        match self.rest.strip_prefix(prefix) {
            Some(r) => {
                self.rest = r;
                true
            }
            None => false,
        }
    }

    pub(crate) fn rest(&self) -> &'a [u8] {
        self.rest
    }
}

#[cfg(test)]
mod tests;
