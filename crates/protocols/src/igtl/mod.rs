//! OpenIGTLink v1/v2/v3: the 58-byte big-endian header, the v3 extended header and metadata,
//! the bodies TRANSFORM, POSITION, STATUS, STRING, POINT and the `GET_`/`STT_`/`STP_`/`RTS_`
//! queries, with CRC-64/ECMA-182 over the body,
//! verified on receive unless configured off. Other types are kept as raw bytes.
//! [`StreamDecoder`] turns arbitrary TCP chunks into whole messages.
//!
//! Units: mm. POSITION's quaternion is `ox, oy, oz, w` on the wire and scalar first here.
//!
//! Sources: the protocol specification in `openigtlink/OpenIGTLink`
//! (`Documents/Protocol/header.md`, `transform.md`, `position.md`, `status.md`, `string.md`,
//! `point.md`, `query.md`, `timestamp.md`), its C library (`Source/igtlutil/igtl_util.c` for the
//! CRC) and its golden messages (`Testing/igtlutil/igtl_test_data_*.h`). See
//! `docs/devices/openigtlink.md`.

mod body;
mod header;
mod stream;

pub use body::{
    Body, PointRecord, PositionBody, Query, QueryKind, StatusBody, StatusCode, StringBody,
    TransformBody,
};
pub use header::{HEADER_LEN, Header, Timestamp};
pub use stream::StreamDecoder;

/// CRC-64/ECMA-182 (`igtl_util.c`'s `crc64`): poly 0x42F0E1EBA9EA3693, init 0, no reflection,
/// no final XOR.
pub const CRC64: crc::Crc<u64> = crc::Crc::<u64>::new(&crc::CRC_64_ECMA_182);

pub fn crc64(bytes: &[u8]) -> u64 {
    CRC64.checksum(bytes)
}

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum IgtlError {
    #[error("need {needed} bytes, have {got}")]
    Truncated { needed: u64, got: usize },
    #[error("body of {size} bytes exceeds the limit of {limit}")]
    Oversize { size: u64, limit: u64 },
    #[error("CRC mismatch: computed {computed:016x}, header says {received:016x}")]
    BadCrc { computed: u64, received: u64 },
    #[error("unknown header version {0}")]
    UnknownVersion(u16),
    #[error("malformed: {0}")]
    Garbage(&'static str),
    #[error("NaN or infinite value in {0}")]
    NonFinite(&'static str),
    #[error("{type_name} body of {size} bytes has the wrong size")]
    BodySize {
        type_name: &'static str,
        size: usize,
    },
    #[error("{0} does not fit its fixed-size field")]
    TooLong(&'static str),
}

/// Receive-side settings.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DecoderConfig {
    /// Check the header CRC against the body. Many peers do not (pyigtl never checks it, PLUS
    /// has `IgtlMessageCrcCheckEnabled` off by default), hence the switch.
    pub verify_crc: bool,
    /// Largest BODY_SIZE accepted; bigger messages are skipped with [`IgtlError::Oversize`].
    pub max_body_size: u64,
}

impl Default for DecoderConfig {
    fn default() -> Self {
        Self {
            verify_crc: true,
            max_body_size: 16 << 20,
        }
    }
}

/// One v3 metadata entry. `encoding` is an IANA MIBenum (3 US-ASCII, 106 UTF-8).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MetaEntry {
    pub key: String,
    pub encoding: u16,
    pub value: Vec<u8>,
}

impl MetaEntry {
    pub fn text(key: &str, value: &str) -> Self {
        Self {
            key: key.into(),
            encoding: 3,
            value: value.as_bytes().to_vec(),
        }
    }
}

/// A whole message.
#[derive(Debug, Clone, PartialEq)]
pub struct Message {
    /// Header V: 1 (protocol v1/v2) or 2 (v3, extended header and metadata).
    pub version: u16,
    pub device_name: String,
    pub timestamp: Timestamp,
    /// v3 MESSAGE_ID (0 in v1).
    pub message_id: u32,
    /// v3 only; must be empty for version 1.
    pub metadata: Vec<MetaEntry>,
    pub body: Body,
}

impl Message {
    /// A v1 message.
    pub fn new(device_name: &str, timestamp: Timestamp, body: Body) -> Self {
        Self {
            version: 1,
            device_name: device_name.into(),
            timestamp,
            message_id: 0,
            metadata: Vec::new(),
            body,
        }
    }
}

/// Decodes the first message of `bytes`; returns it and the bytes it used.
pub fn decode(bytes: &[u8], config: &DecoderConfig) -> Result<(Message, usize), IgtlError> {
    let head = bytes
        .first_chunk::<HEADER_LEN>()
        .ok_or(IgtlError::Truncated {
            needed: HEADER_LEN as u64,
            got: bytes.len(),
        })?;
    let h = Header::decode(head)?;
    if h.body_size > config.max_body_size {
        return Err(IgtlError::Oversize {
            size: h.body_size,
            limit: config.max_body_size,
        });
    }
    let total = HEADER_LEN as u64 + h.body_size;
    let body = usize::try_from(total)
        .ok()
        .and_then(|end| bytes.get(HEADER_LEN..end))
        .ok_or(IgtlError::Truncated {
            needed: total,
            got: bytes.len(),
        })?;
    Ok((
        header::decode_with_body(&h, body, config)?,
        HEADER_LEN + body.len(),
    ))
}

/// Appends `message` (header + body, CRC filled in).
pub fn encode(message: &Message, out: &mut Vec<u8>) -> Result<(), IgtlError> {
    header::encode_message(message, out)
}

#[cfg(test)]
mod tests;
