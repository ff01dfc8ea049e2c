//! The 58-byte header and the v3 extended header and metadata (`header.md` of the OpenIGTLink
//! specification).

use super::body::Body;
use super::{DecoderConfig, IgtlError, Message, MetaEntry, crc64};

pub const HEADER_LEN: usize = 58;
const EXT_HEADER_LEN: usize = 12;

/// TIME_STAMP: upper 32 bits seconds since 1970 UTC, lower 32 bits fraction of 2^-32 s.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct Timestamp(pub u64);

impl Timestamp {
    pub fn from_secs_f64(s: f64) -> Self {
        if !s.is_finite() || s < 0.0 {
            return Self(0);
        }
        let secs = s.trunc().min(f64::from(u32::MAX)) as u64;
        let frac = (s.fract() * 4_294_967_296.0).min(4_294_967_295.0) as u64;
        Self((secs << 32) | frac)
    }

    pub fn as_secs_f64(self) -> f64 {
        (self.0 >> 32) as f64 + (self.0 & 0xFFFF_FFFF) as f64 / 4_294_967_296.0
    }
}

/// The fixed header, as on the wire.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Header {
    pub version: u16,
    pub type_name: String,
    pub device_name: String,
    pub timestamp: Timestamp,
    pub body_size: u64,
    pub crc: u64,
}

pub(super) fn be_u16(b: &[u8], at: usize) -> u16 {
    b.get(at..at + 2)
        .and_then(|s| s.try_into().ok())
        .map_or(0, u16::from_be_bytes)
}
pub(super) fn be_u32(b: &[u8], at: usize) -> u32 {
    b.get(at..at + 4)
        .and_then(|s| s.try_into().ok())
        .map_or(0, u32::from_be_bytes)
}
pub(super) fn be_u64(b: &[u8], at: usize) -> u64 {
    b.get(at..at + 8)
        .and_then(|s| s.try_into().ok())
        .map_or(0, u64::from_be_bytes)
}

/// A NUL-padded char field (not NUL-terminated when full) as text.
pub(super) fn fixed_str(field: &[u8], what: &'static str) -> Result<String, IgtlError> {
    let end = field.iter().position(|b| *b == 0).unwrap_or(field.len());
    let s = std::str::from_utf8(field.get(..end).unwrap_or(&[]))
        .map_err(|_| IgtlError::Garbage(what))?;
    Ok(s.to_owned())
}

/// Appends `text` NUL-padded to `width` bytes.
pub(super) fn push_fixed(
    out: &mut Vec<u8>,
    text: &str,
    width: usize,
    what: &'static str,
) -> Result<(), IgtlError> {
    if text.len() > width || text.bytes().any(|b| b == 0) {
        return Err(IgtlError::TooLong(what));
    }
    out.extend_from_slice(text.as_bytes());
    out.resize(out.len() + width - text.len(), 0);
    Ok(())
}

impl Header {
    pub fn decode(b: &[u8; HEADER_LEN]) -> Result<Self, IgtlError> {
        let version = be_u16(b, 0);
        if !(1..=2).contains(&version) {
            return Err(IgtlError::UnknownVersion(version));
        }
        let type_name = fixed_str(b.get(2..14).unwrap_or(&[]), "type name")?;
        if type_name.is_empty() || !type_name.bytes().all(|c| c.is_ascii_graphic()) {
            return Err(IgtlError::Garbage("type name"));
        }
        Ok(Self {
            version,
            type_name,
            device_name: fixed_str(b.get(14..34).unwrap_or(&[]), "device name")?,
            timestamp: Timestamp(be_u64(b, 34)),
            body_size: be_u64(b, 42),
            crc: be_u64(b, 50),
        })
    }

    pub fn encode(&self, out: &mut Vec<u8>) -> Result<(), IgtlError> {
        out.extend_from_slice(&self.version.to_be_bytes());
        push_fixed(out, &self.type_name, 12, "type name")?;
        push_fixed(out, &self.device_name, 20, "device name")?;
        out.extend_from_slice(&self.timestamp.0.to_be_bytes());
        out.extend_from_slice(&self.body_size.to_be_bytes());
        out.extend_from_slice(&self.crc.to_be_bytes());
        Ok(())
    }
}

/// The message of header `h` and its complete `body`.
pub(super) fn decode_with_body(
    h: &Header,
    body: &[u8],
    config: &DecoderConfig,
) -> Result<Message, IgtlError> {
    if config.verify_crc {
        let computed = crc64(body);
        if computed != h.crc {
            return Err(IgtlError::BadCrc {
                computed,
                received: h.crc,
            });
        }
    }
    let (content, message_id, metadata) = match h.version {
        2 => split_v3(body)?,
        _ => (body, 0, Vec::new()),
    };
    Ok(Message {
        version: h.version,
        device_name: h.device_name.clone(),
        timestamp: h.timestamp,
        message_id,
        metadata,
        body: Body::decode(&h.type_name, content)?,
    })
}

/// Splits a v3 body into content, MESSAGE_ID and metadata.
fn split_v3(body: &[u8]) -> Result<(&[u8], u32, Vec<MetaEntry>), IgtlError> {
    let bad = IgtlError::Garbage("v3 extended header");
    if body.len() < EXT_HEADER_LEN {
        return Err(bad);
    }
    let ext = usize::from(be_u16(body, 0));
    let meta_header = usize::from(be_u16(body, 2));
    let meta = be_u32(body, 4) as usize;
    let id = be_u32(body, 8);
    let content_len = body
        .len()
        .checked_sub(ext)
        .and_then(|n| n.checked_sub(meta_header))
        .and_then(|n| n.checked_sub(meta))
        .ok_or(bad.clone())?;
    if ext < EXT_HEADER_LEN {
        return Err(bad);
    }
    let content = body.get(ext..ext + content_len).ok_or(bad)?;
    let tail = body.get(ext + content_len..).unwrap_or(&[]);
    Ok((content, id, metadata(tail, meta_header)?))
}

/// INDEX_COUNT, then (KEY_SIZE u16, VALUE_ENCODING u16, VALUE_SIZE u32) per entry, then the keys
/// and values.
fn metadata(tail: &[u8], meta_header: usize) -> Result<Vec<MetaEntry>, IgtlError> {
    let bad = IgtlError::Garbage("v3 metadata");
    if meta_header == 0 {
        return if tail.is_empty() {
            Ok(Vec::new())
        } else {
            Err(bad)
        };
    }
    let count = usize::from(be_u16(tail, 0));
    if meta_header != 2 + 8 * count || tail.len() < meta_header {
        return Err(bad);
    }
    let mut at = meta_header;
    let mut out = Vec::with_capacity(count);
    for i in 0..count {
        let row = 2 + 8 * i;
        let key_len = usize::from(be_u16(tail, row));
        let encoding = be_u16(tail, row + 2);
        let value_len = be_u32(tail, row + 4) as usize;
        let key = tail.get(at..at + key_len).ok_or(bad.clone())?;
        let value = tail
            .get(at + key_len..at + key_len + value_len)
            .ok_or(bad.clone())?;
        at += key_len + value_len;
        let key = String::from_utf8(key.to_vec()).map_err(|_| bad.clone())?;
        out.push(MetaEntry {
            key,
            encoding,
            value: value.to_vec(),
        });
    }
    if at != tail.len() {
        return Err(bad);
    }
    Ok(out)
}

pub(super) fn encode_message(m: &Message, out: &mut Vec<u8>) -> Result<(), IgtlError> {
    let mut content = Vec::new();
    let type_name = m.body.encode(&mut content)?;
    let body = match m.version {
        1 if m.metadata.is_empty() && m.message_id == 0 => content,
        1 => return Err(IgtlError::Garbage("metadata needs header version 2")),
        2 => v3_body(m, &content)?,
        v => return Err(IgtlError::UnknownVersion(v)),
    };
    let header = Header {
        version: m.version,
        type_name,
        device_name: m.device_name.clone(),
        timestamp: m.timestamp,
        body_size: body.len() as u64,
        crc: crc64(&body),
    };
    let start = out.len();
    header.encode(out).inspect_err(|_| out.truncate(start))?;
    out.extend_from_slice(&body);
    Ok(())
}

fn v3_body(m: &Message, content: &[u8]) -> Result<Vec<u8>, IgtlError> {
    let count = u16::try_from(m.metadata.len()).map_err(|_| IgtlError::TooLong("metadata"))?;
    let meta_header = if count == 0 {
        0
    } else {
        2 + 8 * usize::from(count)
    };
    let meta_header_u16 = u16::try_from(meta_header).map_err(|_| IgtlError::TooLong("metadata"))?;
    let mut index = Vec::with_capacity(meta_header);
    let mut data = Vec::new();
    if count > 0 {
        index.extend_from_slice(&count.to_be_bytes());
    }
    for e in &m.metadata {
        let k = u16::try_from(e.key.len()).map_err(|_| IgtlError::TooLong("metadata key"))?;
        let v = u32::try_from(e.value.len()).map_err(|_| IgtlError::TooLong("metadata value"))?;
        index.extend_from_slice(&k.to_be_bytes());
        index.extend_from_slice(&e.encoding.to_be_bytes());
        index.extend_from_slice(&v.to_be_bytes());
        data.extend_from_slice(e.key.as_bytes());
        data.extend_from_slice(&e.value);
    }
    let meta = u32::try_from(data.len()).map_err(|_| IgtlError::TooLong("metadata"))?;
    let mut body = Vec::with_capacity(EXT_HEADER_LEN + content.len() + index.len() + data.len());
    body.extend_from_slice(&(EXT_HEADER_LEN as u16).to_be_bytes());
    body.extend_from_slice(&meta_header_u16.to_be_bytes());
    body.extend_from_slice(&meta.to_be_bytes());
    body.extend_from_slice(&m.message_id.to_be_bytes());
    body.extend_from_slice(content);
    body.extend_from_slice(&index);
    body.extend_from_slice(&data);
    Ok(body)
}
