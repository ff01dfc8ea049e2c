//! MCAP (<https://mcap.dev/spec>), the log container that robotics viewers (Foxglove, Rerun,
//! PlotJuggler) open: a minimal writer and a reader of unchunked files.
//!
//! A file written here is `magic, Header, (Schema | Channel | Message)*, DataEnd, summary,
//! summary offsets, Footer, magic`. The summary repeats the schemas and channels and holds a
//! Statistics record, so a viewer shows the topics and message counts without a full scan. The
//! data section and the summary carry their CRC-32s. The reader checks both, skips records it
//! does not know (as the specification asks) and refuses chunked files, which otodrill never
//! writes. A file cut short (no footer, or a record running past the end) is an error, never a
//! panic.

use std::collections::BTreeMap;
use std::io::{self, Write};

use crc::{CRC_32_ISO_HDLC, Crc, Digest};

/// The leading and trailing magic: `\x89MCAP0\r\n`.
pub const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

/// Record opcodes (the specification's table).
mod op {
    pub const HEADER: u8 = 0x01;
    pub const FOOTER: u8 = 0x02;
    pub const SCHEMA: u8 = 0x03;
    pub const CHANNEL: u8 = 0x04;
    pub const MESSAGE: u8 = 0x05;
    pub const CHUNK: u8 = 0x06;
    pub const STATISTICS: u8 = 0x0B;
    pub const SUMMARY_OFFSET: u8 = 0x0E;
    pub const DATA_END: u8 = 0x0F;
}

/// MCAP's CRC-32 (zlib's).
static CRC32: Crc<u32> = Crc::<u32>::new(&CRC_32_ISO_HDLC);

/// How the messages of one or more channels are laid out.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Schema {
    /// Never 0 (0 means "no schema" in a channel).
    pub id: u16,
    pub name: String,
    /// `jsonschema`, `protobuf`, ...
    pub encoding: String,
    pub data: Vec<u8>,
}

/// One stream of messages (a topic). The reader drops the channel's metadata.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Channel {
    pub id: u16,
    pub schema_id: u16,
    pub topic: String,
    /// `json`, `protobuf`, ...
    pub message_encoding: String,
}

/// One message; times in nanoseconds on the recording's clock.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Message {
    pub channel_id: u16,
    pub sequence: u32,
    pub log_time_ns: u64,
    pub publish_time_ns: u64,
    pub data: Vec<u8>,
}

/// Everything [`read`] found in a file, messages in file order.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct McapFile {
    pub profile: String,
    pub library: String,
    pub schemas: Vec<Schema>,
    pub channels: Vec<Channel>,
    pub messages: Vec<Message>,
}

impl McapFile {
    /// The channel of `topic`, if the file has one.
    pub fn channel(&self, topic: &str) -> Option<&Channel> {
        self.channels.iter().find(|c| c.topic == topic)
    }
}

/// Why bytes are not a readable MCAP file.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum McapError {
    #[error("not an MCAP file (no leading magic)")]
    NotMcap,
    #[error("truncated at byte {offset}: {what} (was the recording finished?)")]
    Truncated { offset: u64, what: &'static str },
    #[error("malformed record at byte {offset}: {message}")]
    Malformed { offset: u64, message: String },
    #[error(
        "{section} CRC mismatch: the file says {expected:#010x}, its bytes give {actual:#010x}"
    )]
    Crc {
        section: &'static str,
        expected: u32,
        actual: u32,
    },
    #[error("{0} are not supported by this reader")]
    Unsupported(&'static str),
}

/// Per-file counts for the Statistics record.
#[derive(Debug, Default)]
struct Statistics {
    messages: u64,
    start_ns: Option<u64>,
    end_ns: u64,
    per_channel: BTreeMap<u16, u64>,
}

/// Writes an unchunked MCAP file to `W`; call [`Writer::finish`] to close it (without it the
/// file has no footer and readers call it truncated).
pub struct Writer<W: Write> {
    out: W,
    position: u64,
    data_crc: Digest<'static, u32>,
    schemas: Vec<Schema>,
    channels: Vec<Channel>,
    statistics: Statistics,
}

fn put_u16(buf: &mut Vec<u8>, v: u16) {
    buf.extend_from_slice(&v.to_le_bytes());
}

fn put_u32(buf: &mut Vec<u8>, v: u32) {
    buf.extend_from_slice(&v.to_le_bytes());
}

fn put_u64(buf: &mut Vec<u8>, v: u64) {
    buf.extend_from_slice(&v.to_le_bytes());
}

/// A `uint32` length prefix and the bytes (the specification's `String` and `Bytes`).
fn put_prefixed(buf: &mut Vec<u8>, bytes: &[u8]) -> io::Result<()> {
    let n = u32::try_from(bytes.len())
        .map_err(|_| io::Error::new(io::ErrorKind::InvalidInput, "field over 4 GiB"))?;
    put_u32(buf, n);
    buf.extend_from_slice(bytes);
    Ok(())
}

/// Appends one record (opcode, `uint64` length, content) to `buf`.
fn put_record(buf: &mut Vec<u8>, opcode: u8, content: &[u8]) {
    buf.push(opcode);
    put_u64(buf, content.len() as u64);
    buf.extend_from_slice(content);
}

fn schema_content(s: &Schema) -> io::Result<Vec<u8>> {
    let mut c = Vec::new();
    put_u16(&mut c, s.id);
    put_prefixed(&mut c, s.name.as_bytes())?;
    put_prefixed(&mut c, s.encoding.as_bytes())?;
    put_prefixed(&mut c, &s.data)?;
    Ok(c)
}

fn channel_content(ch: &Channel) -> io::Result<Vec<u8>> {
    let mut c = Vec::new();
    put_u16(&mut c, ch.id);
    put_u16(&mut c, ch.schema_id);
    put_prefixed(&mut c, ch.topic.as_bytes())?;
    put_prefixed(&mut c, ch.message_encoding.as_bytes())?;
    put_u32(&mut c, 0); // metadata: an empty map
    Ok(c)
}

fn too_many(what: &str) -> io::Error {
    io::Error::new(io::ErrorKind::InvalidInput, format!("too many {what}"))
}

impl<W: Write> Writer<W> {
    /// Starts a file: the magic and a Header naming `profile` (may be empty) and `library`.
    pub fn new(out: W, profile: &str, library: &str) -> io::Result<Self> {
        let mut w = Self {
            out,
            position: 0,
            data_crc: CRC32.digest(),
            schemas: Vec::new(),
            channels: Vec::new(),
            statistics: Statistics::default(),
        };
        w.write_data(MAGIC)?;
        let mut c = Vec::new();
        put_prefixed(&mut c, profile.as_bytes())?;
        put_prefixed(&mut c, library.as_bytes())?;
        w.record(op::HEADER, &c)?;
        Ok(w)
    }

    /// Writes bytes of the data section (they count into its CRC).
    fn write_data(&mut self, bytes: &[u8]) -> io::Result<()> {
        self.out.write_all(bytes)?;
        self.data_crc.update(bytes);
        self.position += bytes.len() as u64;
        Ok(())
    }

    fn record(&mut self, opcode: u8, content: &[u8]) -> io::Result<()> {
        let mut buf = Vec::with_capacity(9 + content.len());
        put_record(&mut buf, opcode, content);
        self.write_data(&buf)
    }

    /// Declares a schema and returns its id.
    pub fn add_schema(&mut self, name: &str, encoding: &str, data: &[u8]) -> io::Result<u16> {
        let id = u16::try_from(self.schemas.len() + 1).map_err(|_| too_many("schemas"))?;
        let s = Schema {
            id,
            name: name.into(),
            encoding: encoding.into(),
            data: data.into(),
        };
        self.record(op::SCHEMA, &schema_content(&s)?)?;
        self.schemas.push(s);
        Ok(id)
    }

    /// Declares a channel of messages in `message_encoding` laid out by `schema_id`.
    pub fn add_channel(
        &mut self,
        schema_id: u16,
        topic: &str,
        message_encoding: &str,
    ) -> io::Result<u16> {
        let id = u16::try_from(self.channels.len()).map_err(|_| too_many("channels"))?;
        let ch = Channel {
            id,
            schema_id,
            topic: topic.into(),
            message_encoding: message_encoding.into(),
        };
        self.record(op::CHANNEL, &channel_content(&ch)?)?;
        self.channels.push(ch);
        Ok(id)
    }

    /// Writes one message on `channel_id` (log and publish time `log_time_ns`; the sequence
    /// number counts the channel's messages from 0).
    pub fn write_message(
        &mut self,
        channel_id: u16,
        log_time_ns: u64,
        data: &[u8],
    ) -> io::Result<()> {
        if usize::from(channel_id) >= self.channels.len() {
            return Err(io::Error::new(
                io::ErrorKind::InvalidInput,
                format!("channel {channel_id} was never added"),
            ));
        }
        let st = &mut self.statistics;
        let count = st.per_channel.entry(channel_id).or_default();
        let sequence = *count as u32;
        *count += 1;
        st.messages += 1;
        st.start_ns = Some(st.start_ns.map_or(log_time_ns, |s| s.min(log_time_ns)));
        st.end_ns = st.end_ns.max(log_time_ns);
        let mut c = Vec::with_capacity(22 + data.len());
        put_u16(&mut c, channel_id);
        put_u32(&mut c, sequence);
        put_u64(&mut c, log_time_ns);
        put_u64(&mut c, log_time_ns);
        c.extend_from_slice(data);
        self.record(op::MESSAGE, &c)
    }

    fn statistics_content(&self) -> io::Result<Vec<u8>> {
        let st = &self.statistics;
        let mut c = Vec::new();
        put_u64(&mut c, st.messages);
        put_u16(&mut c, self.schemas.len() as u16);
        put_u32(&mut c, self.channels.len() as u32);
        for _ in 0..3 {
            put_u32(&mut c, 0); // attachments, metadata, chunks
        }
        put_u64(&mut c, st.start_ns.unwrap_or(0));
        put_u64(&mut c, st.end_ns);
        let mut counts = Vec::new();
        for (&id, &n) in &st.per_channel {
            put_u16(&mut counts, id);
            put_u64(&mut counts, n);
        }
        put_prefixed(&mut c, &counts)?;
        Ok(c)
    }

    /// The summary section (schemas, channels, statistics) followed by its summary offsets,
    /// for a summary that starts at byte `start`; and where the offsets start.
    fn summary(&self, start: u64) -> io::Result<(Vec<u8>, u64)> {
        let mut groups: Vec<(u8, Vec<Vec<u8>>)> = vec![
            (op::SCHEMA, Vec::new()),
            (op::CHANNEL, Vec::new()),
            (op::STATISTICS, vec![self.statistics_content()?]),
        ];
        for s in &self.schemas {
            groups[0].1.push(schema_content(s)?);
        }
        for ch in &self.channels {
            groups[1].1.push(channel_content(ch)?);
        }
        let mut summary = Vec::new();
        let mut offsets = Vec::new();
        for (opcode, records) in groups.iter().filter(|g| !g.1.is_empty()) {
            let group_start = summary.len() as u64;
            for r in records {
                put_record(&mut summary, *opcode, r);
            }
            let mut c = vec![*opcode];
            put_u64(&mut c, start + group_start);
            put_u64(&mut c, summary.len() as u64 - group_start);
            offsets.push(c);
        }
        let offsets_start = start + summary.len() as u64;
        for c in &offsets {
            put_record(&mut summary, op::SUMMARY_OFFSET, c);
        }
        Ok((summary, offsets_start))
    }

    /// Closes the file: DataEnd with the data section's CRC, the summary, the Footer with the
    /// summary's CRC, and the trailing magic. Returns the flushed output.
    pub fn finish(mut self) -> io::Result<W> {
        let mut c = Vec::new();
        put_u32(&mut c, self.data_crc.clone().finalize());
        self.record(op::DATA_END, &c)?;
        let start = self.position;
        let (mut tail, offsets_start) = self.summary(start)?;
        tail.push(op::FOOTER);
        put_u64(&mut tail, 20);
        put_u64(&mut tail, start);
        put_u64(&mut tail, offsets_start);
        let crc = CRC32.checksum(&tail);
        put_u32(&mut tail, crc);
        tail.extend_from_slice(MAGIC);
        self.out.write_all(&tail)?;
        self.out.flush()?;
        Ok(self.out)
    }
}

/// Reads fields of one record's content.
struct Fields<'a> {
    bytes: &'a [u8],
    pos: usize,
    /// The record's offset in the file, for messages.
    offset: u64,
}

impl<'a> Fields<'a> {
    fn take(&mut self, n: usize, what: &str) -> Result<&'a [u8], McapError> {
        match self.bytes.get(self.pos..self.pos.saturating_add(n)) {
            Some(b) => {
                self.pos += n;
                Ok(b)
            }
            None => Err(McapError::Malformed {
                offset: self.offset,
                message: format!("{what} runs past the end of its record"),
            }),
        }
    }

    fn u16(&mut self, what: &str) -> Result<u16, McapError> {
        Ok(u16::from_le_bytes(self.take(2, what)?.try_into().unwrap()))
    }

    fn u32(&mut self, what: &str) -> Result<u32, McapError> {
        Ok(u32::from_le_bytes(self.take(4, what)?.try_into().unwrap()))
    }

    fn u64(&mut self, what: &str) -> Result<u64, McapError> {
        Ok(u64::from_le_bytes(self.take(8, what)?.try_into().unwrap()))
    }

    fn prefixed(&mut self, what: &str) -> Result<&'a [u8], McapError> {
        let n = self.u32(what)? as usize;
        self.take(n, what)
    }

    fn string(&mut self, what: &str) -> Result<String, McapError> {
        let b = self.prefixed(what)?;
        String::from_utf8(b.to_vec()).map_err(|_| McapError::Malformed {
            offset: self.offset,
            message: format!("{what} is not UTF-8"),
        })
    }

    fn rest(&mut self) -> &'a [u8] {
        let r = &self.bytes[self.pos..];
        self.pos = self.bytes.len();
        r
    }
}

/// One record of the file: its opcode, content and offset.
struct Record<'a> {
    opcode: u8,
    offset: u64,
    content: &'a [u8],
}

impl<'a> Record<'a> {
    fn fields(&self) -> Fields<'a> {
        Fields {
            bytes: self.content,
            pos: 0,
            offset: self.offset,
        }
    }
}

/// Splits the bytes after the leading magic into records, up to and including the Footer.
struct Records<'a> {
    bytes: &'a [u8],
    pos: usize,
}

impl<'a> Records<'a> {
    fn truncated(&self, what: &'static str) -> McapError {
        McapError::Truncated {
            offset: self.pos as u64,
            what,
        }
    }

    fn next(&mut self) -> Result<Record<'a>, McapError> {
        let head = self
            .bytes
            .get(self.pos..self.pos + 9)
            .ok_or_else(|| self.truncated("no footer record"))?;
        let len = u64::from_le_bytes(head[1..].try_into().unwrap());
        let start = self.pos + 9;
        let content = usize::try_from(len)
            .ok()
            .and_then(|n| self.bytes.get(start..start.checked_add(n)?))
            .ok_or_else(|| self.truncated("a record runs past the end of the file"))?;
        let r = Record {
            opcode: head[0],
            offset: self.pos as u64,
            content,
        };
        self.pos = start + content.len();
        Ok(r)
    }
}

fn read_schema(r: &Record) -> Result<Schema, McapError> {
    let mut f = r.fields();
    Ok(Schema {
        id: f.u16("schema id")?,
        name: f.string("schema name")?,
        encoding: f.string("schema encoding")?,
        data: f.prefixed("schema data")?.to_vec(),
    })
}

fn read_channel(r: &Record) -> Result<Channel, McapError> {
    let mut f = r.fields();
    Ok(Channel {
        id: f.u16("channel id")?,
        schema_id: f.u16("schema id")?,
        topic: f.string("topic")?,
        message_encoding: f.string("message encoding")?,
    })
}

fn read_message(r: &Record) -> Result<Message, McapError> {
    let mut f = r.fields();
    Ok(Message {
        channel_id: f.u16("channel id")?,
        sequence: f.u32("sequence")?,
        log_time_ns: f.u64("log time")?,
        publish_time_ns: f.u64("publish time")?,
        data: f.rest().to_vec(),
    })
}

fn malformed(r: &Record, message: impl Into<String>) -> McapError {
    McapError::Malformed {
        offset: r.offset,
        message: message.into(),
    }
}

/// Adds one data-section record to `file`; `Ok(false)` at the DataEnd record.
fn read_data_record(file: &mut McapFile, r: &Record) -> Result<bool, McapError> {
    match r.opcode {
        op::SCHEMA => file.schemas.push(read_schema(r)?),
        op::CHANNEL => file.channels.push(read_channel(r)?),
        op::MESSAGE => {
            let m = read_message(r)?;
            if !file.channels.iter().any(|c| c.id == m.channel_id) {
                return Err(malformed(r, format!("unknown channel {}", m.channel_id)));
            }
            file.messages.push(m);
        }
        op::CHUNK => return Err(McapError::Unsupported("chunked files")),
        op::DATA_END | op::FOOTER => return Ok(false),
        _ => {} // attachments, metadata, indexes and future records
    }
    Ok(true)
}

/// Checks the DataEnd record's CRC (0: not computed) against the data section's bytes.
fn check_data_crc(r: &Record, data: &[u8]) -> Result<(), McapError> {
    let expected = r.fields().u32("data section CRC")?;
    let actual = CRC32.checksum(data);
    if expected != 0 && expected != actual {
        return Err(McapError::Crc {
            section: "data section",
            expected,
            actual,
        });
    }
    Ok(())
}

/// Checks the Footer's summary CRC (0: not computed) over the summary and the footer's start.
fn check_footer(r: &Record, bytes: &[u8]) -> Result<(), McapError> {
    let mut f = r.fields();
    let summary_start = f.u64("summary start")?;
    f.u64("summary offset start")?;
    let expected = f.u32("summary CRC")?;
    let from = match summary_start {
        0 => r.offset,
        s => s,
    } as usize;
    let covered = bytes
        .get(from..r.offset as usize + 9 + 16)
        .ok_or_else(|| malformed(r, "summary start is past the footer"))?;
    let actual = CRC32.checksum(covered);
    if expected != 0 && expected != actual {
        return Err(McapError::Crc {
            section: "summary",
            expected,
            actual,
        });
    }
    Ok(())
}

/// Reads a whole unchunked MCAP file: the data section's schemas, channels and messages
/// (the summary is checked, not read: it repeats them).
pub fn read(bytes: &[u8]) -> Result<McapFile, McapError> {
    if !bytes.starts_with(MAGIC) {
        return Err(McapError::NotMcap);
    }
    let mut records = Records {
        bytes,
        pos: MAGIC.len(),
    };
    let header = records.next()?;
    if header.opcode != op::HEADER {
        return Err(malformed(&header, "the first record is not a header"));
    }
    let mut f = header.fields();
    let mut file = McapFile {
        profile: f.string("profile")?,
        library: f.string("library")?,
        ..McapFile::default()
    };
    let mut end = records.next()?;
    while read_data_record(&mut file, &end)? {
        end = records.next()?;
    }
    if end.opcode == op::DATA_END {
        check_data_crc(&end, &bytes[..end.offset as usize])?;
    }
    while end.opcode != op::FOOTER {
        end = records.next()?;
    }
    check_footer(&end, bytes)?;
    match &bytes[records.pos..] {
        rest if rest == MAGIC => Ok(file),
        rest if rest.len() < MAGIC.len() => Err(records.truncated("no closing magic")),
        _ => Err(McapError::Malformed {
            offset: records.pos as u64,
            message: "bytes after the footer are not the closing magic".into(),
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample_file() -> Vec<u8> {
        let mut w = Writer::new(Vec::new(), "", "test").unwrap();
        let s = w
            .add_schema("Point", "jsonschema", br#"{"type":"object"}"#)
            .unwrap();
        let a = w.add_channel(s, "/a", "json").unwrap();
        let b = w.add_channel(s, "/b", "json").unwrap();
        w.write_message(a, 5, br#"{"x":1}"#).unwrap();
        w.write_message(b, 3, br#"{"x":2}"#).unwrap();
        w.write_message(a, 9, br#"{"x":3}"#).unwrap();
        w.finish().unwrap()
    }

    #[test]
    fn a_file_reads_back_as_written() {
        let bytes = sample_file();
        assert!(bytes.starts_with(MAGIC) && bytes.ends_with(MAGIC));
        let f = read(&bytes).unwrap();
        assert_eq!(f.library, "test");
        assert_eq!(f.schemas.len(), 1);
        assert_eq!(f.schemas[0].id, 1, "schema id 0 means no schema");
        assert_eq!(f.channel("/b").unwrap().id, 1);
        let got: Vec<_> = f
            .messages
            .iter()
            .map(|m| (m.channel_id, m.sequence, m.log_time_ns, m.data.as_slice()))
            .collect();
        assert_eq!(
            got,
            [
                (0, 0, 5, &br#"{"x":1}"#[..]),
                (1, 0, 3, &br#"{"x":2}"#[..]),
                (0, 1, 9, &br#"{"x":3}"#[..]),
            ]
        );
    }

    #[test]
    fn an_empty_file_is_valid() {
        let bytes = Writer::new(Vec::new(), "p", "l").unwrap().finish().unwrap();
        let f = read(&bytes).unwrap();
        assert_eq!((f.profile.as_str(), f.messages.len()), ("p", 0));
    }

    #[test]
    fn every_truncation_is_an_error() {
        let bytes = sample_file();
        for n in 0..bytes.len() {
            assert!(read(&bytes[..n]).is_err(), "{n} of {} bytes", bytes.len());
        }
        let err = read(&bytes[..bytes.len() / 2]).unwrap_err();
        assert!(matches!(err, McapError::Truncated { .. }), "{err}");
    }

    #[test]
    fn a_changed_byte_fails_a_crc() {
        let mut bytes = sample_file();
        let at = bytes.windows(3).position(|w| w == b"x\":").unwrap();
        bytes[at] = b'y';
        let err = read(&bytes).unwrap_err();
        assert!(
            matches!(
                err,
                McapError::Crc {
                    section: "data section",
                    ..
                }
            ),
            "{err}"
        );
        let mut bytes = sample_file();
        let n = bytes.len();
        bytes[n - 8 - 4 - 40] ^= 1; // inside the summary
        let err = read(&bytes).unwrap_err();
        assert!(
            matches!(
                err,
                McapError::Crc {
                    section: "summary",
                    ..
                }
            ),
            "{err}"
        );
    }

    #[test]
    fn a_message_on_an_unknown_channel_is_refused() {
        let mut w = Writer::new(Vec::new(), "", "t").unwrap();
        assert!(w.write_message(0, 0, b"{}").is_err());
    }
}
