//! Whole messages from arbitrary TCP chunks (the stream has no framing beyond BODY_SIZE).

use super::header::{HEADER_LEN, Header, decode_with_body};
use super::{DecoderConfig, IgtlError, Message};

/// Buffers bytes and yields messages. A message over `max_body_size` is reported once and its
/// body skipped as it arrives, so the stream stays in step; a bad CRC or body is reported and
/// the stream continues with the next message. A header that cannot be parsed (unknown version,
/// garbage type) leaves no way to find the next message: the buffer is dropped and the caller
/// should close the connection.
///
/// Decoding is linear in the bytes pushed: messages are read at an offset into the buffer,
/// and what they took is removed once per [`StreamDecoder::push`], not once per message.
#[derive(Debug, Clone, Default)]
pub struct StreamDecoder {
    config: DecoderConfig,
    buf: Vec<u8>,
    /// Where the next message starts in `buf`.
    start: usize,
    skip: u64,
}

impl StreamDecoder {
    pub fn new(config: DecoderConfig) -> Self {
        Self {
            config,
            buf: Vec::new(),
            start: 0,
            skip: 0,
        }
    }

    /// Bytes waiting to be decoded.
    pub fn buffered(&self) -> usize {
        self.buf.len() - self.start
    }

    pub fn push(&mut self, chunk: &[u8]) {
        self.buf.drain(..self.start);
        self.start = 0;
        let skipped = usize::try_from(self.skip)
            .unwrap_or(usize::MAX)
            .min(chunk.len());
        self.skip -= skipped as u64;
        self.buf
            .extend_from_slice(chunk.get(skipped..).unwrap_or(&[]));
    }

    /// The next whole message, an error for a bad one, or `None` until more bytes arrive.
    pub fn next_message(&mut self) -> Option<Result<Message, IgtlError>> {
        let rest = self.buf.get(self.start..)?;
        let head = rest.first_chunk::<HEADER_LEN>()?;
        let h = match Header::decode(head) {
            Ok(h) => h,
            Err(e) => {
                self.buf.clear();
                self.start = 0;
                return Some(Err(e));
            }
        };
        if h.body_size > self.config.max_body_size {
            let now = usize::try_from(h.body_size)
                .unwrap_or(usize::MAX)
                .min(rest.len() - HEADER_LEN);
            self.start += HEADER_LEN + now;
            self.skip = h.body_size - now as u64;
            return Some(Err(IgtlError::Oversize {
                size: h.body_size,
                limit: self.config.max_body_size,
            }));
        }
        let end = HEADER_LEN + usize::try_from(h.body_size).ok()?;
        let body = rest.get(HEADER_LEN..end)?;
        let result = decode_with_body(&h, body, &self.config);
        self.start += end;
        Some(result)
    }
}

impl Iterator for StreamDecoder {
    type Item = Result<Message, IgtlError>;

    fn next(&mut self) -> Option<Self::Item> {
        self.next_message()
    }
}
