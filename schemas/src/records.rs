//! Reading MCAP records from bytes that came from outside: every length is bounded by what is
//! actually there, and a damaged chunk is refused whole before any of its records is used.
//!
//! The mcap crate's own readers trust some lengths: an Attachment record shorter than its header
//! panics in [`mcap::parse_record`] (it slices `body[header..len - 4]`), and the chunk reader
//! reserves whatever length a decompressed record declares. Every reader of files in this workspace
//! (`analyze`, `acquire recover`, [`crate::file::read_extras`]) goes through this module instead:
//!
//! * [`TopLevel`] walks a file's data section without copying; a record's length is checked against
//!   the bytes that follow it.
//! * [`parse_record`] is [`mcap::parse_record`] with the Attachment header checked first.
//! * [`chunk_records`] decodes one chunk with the crate's sans-io reader, its decompressed size and
//!   every record in it bounded by [`record_length_limit`], and its CRC checked before the first
//!   record is handed out.
//! * [`ChunkDecoder`] does the same for many chunks, with one zstd context and one buffer kept
//!   between them (the analysis hot path). Its [`ChunkDecoder::messages`] hands out a zstd chunk's
//!   records block by block, as they are decompressed, and refuses the chunk at its end: a caller
//!   keeps what it saw only if the chunk is read whole.

use mcap::McapError;
use mcap::records::{Record, op};
use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader, LinearReaderOptions};

/// Why records could not be read.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// The record's own bytes are malformed (the mcap crate's message).
    #[error(transparent)]
    Mcap(#[from] McapError),
    /// A record claims more bytes than follow it in the file.
    #[error("record with opcode {opcode:#04x} at byte {offset} claims {len} bytes, {available} remain")]
    Truncated {
        /// The record's opcode.
        opcode: u8,
        /// Its offset in the file.
        offset: usize,
        /// The length it declares.
        len: u64,
        /// Bytes after its length field.
        available: usize,
    },
    /// The bytes end, at a record boundary or within a length field, before the Data End record.
    #[error("the file ends at byte {offset} before its Data End record (it was cut short)")]
    Unfinished {
        /// Where the bytes end, or where the incomplete length field starts.
        offset: usize,
    },
    /// An Attachment record is too short for the header it declares.
    #[error("attachment record of {len} bytes is shorter than its header ({needed} bytes)")]
    ShortAttachment {
        /// The record's body length.
        len: usize,
        /// Header plus CRC, as its fields declare.
        needed: usize,
    },
}

/// Opcode (1 byte) and length (8 bytes) before every record body.
pub const RECORD_PREFIX_LEN: usize = 9;

const MIB: usize = 1 << 20;

/// The largest chunk (decompressed) or record in a chunk accepted from a file of `file_len` bytes:
/// 16 times the file, at least 64 MiB (a small file may hold a large compressible chunk), at most
/// 1 GiB. A reader's memory is so bounded by the file's size, whatever lengths its bytes claim.
pub fn record_length_limit(file_len: usize) -> usize {
    file_len.saturating_mul(16).clamp(64 * MIB, 1024 * MIB)
}

/// [`mcap::parse_record`], except that an Attachment record shorter than its header plus CRC is an
/// error instead of a panic.
pub fn parse_record(opcode: u8, body: &[u8]) -> Result<Record<'_>, RecordError> {
    if opcode == op::ATTACHMENT {
        let needed = attachment_header_len(body).map_or(usize::MAX, |h| h.saturating_add(4));
        if needed > body.len() {
            return Err(RecordError::ShortAttachment {
                len: body.len(),
                needed,
            });
        }
    }
    Ok(mcap::parse_record(opcode, body)?)
}

/// Whether [`parse_record`] reads a Message Index of this body, without building its entries: a
/// channel id and a byte length, with room for every 16-byte entry that length starts (trailing bytes
/// are allowed). A reader that skips the index walks past it at this cost.
pub fn message_index_is_whole(body: &[u8]) -> bool {
    const ENTRY: u64 = 16;
    let Some(len) = body
        .get(2..6)
        .and_then(|b| b.try_into().ok())
        .map(u32::from_le_bytes)
    else {
        return false;
    };
    u64::from(len).div_ceil(ENTRY) * ENTRY <= (body.len() - 6) as u64
}

/// Bytes of an Attachment body before its data: log and create time, name, media type, data length.
fn attachment_header_len(body: &[u8]) -> Option<usize> {
    let string_end = |at: usize| -> Option<usize> {
        let len = u32::from_le_bytes(body.get(at..at + 4)?.try_into().ok()?);
        (at + 4).checked_add(usize::try_from(len).ok()?)
    };
    let after_name = string_end(16)?;
    let after_media_type = string_end(after_name)?;
    after_media_type.checked_add(8)
}

/// The records of a file's data section, from after the magic up to and including Data End (or the
/// end of the bytes), each as its opcode, offset and body, borrowed from the file.
///
/// A record whose length runs past the end of the bytes ends the walk with
/// [`RecordError::Truncated`], bytes that end before Data End with [`RecordError::Unfinished`].
#[derive(Debug, Clone)]
pub struct TopLevel<'a> {
    bytes: &'a [u8],
    pos: usize,
    done: bool,
    /// A section of records (the summary), which simply ends, rather than a file's data section.
    section: bool,
}

/// One record as [`TopLevel`] finds it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RawRecord<'a> {
    /// The record's opcode ([`mcap::records::op`]).
    pub opcode: u8,
    /// Offset of its opcode byte in the file.
    pub offset: usize,
    /// Its body, without opcode and length.
    pub body: &'a [u8],
}

impl<'a> TopLevel<'a> {
    /// The records of `bytes`, a whole file that begins with the MCAP magic (not checked here).
    pub fn new(bytes: &'a [u8]) -> Self {
        Self {
            bytes,
            pos: mcap::MAGIC.len().min(bytes.len()),
            done: false,
            section: false,
        }
    }

    /// The records of a section that holds nothing else, such as the summary section; offsets are
    /// within `section`.
    pub fn section(section: &'a [u8]) -> Self {
        Self {
            bytes: section,
            pos: 0,
            done: false,
            section: true,
        }
    }
}

impl<'a> Iterator for TopLevel<'a> {
    type Item = Result<RawRecord<'a>, RecordError>;

    #[inline]
    fn next(&mut self) -> Option<Self::Item> {
        if self.done {
            return None;
        }
        let rest = &self.bytes[self.pos..];
        let Some((prefix, after)) = rest.split_first_chunk::<RECORD_PREFIX_LEN>() else {
            self.done = true;
            if self.section && rest.is_empty() {
                return None;
            }
            return Some(Err(RecordError::Unfinished { offset: self.pos }));
        };
        let opcode = prefix[0];
        let mut len_bytes = [0u8; 8];
        len_bytes.copy_from_slice(&prefix[1..]);
        let len = u64::from_le_bytes(len_bytes);
        let offset = self.pos;
        let Some(body) = usize::try_from(len).ok().and_then(|n| after.get(..n)) else {
            self.done = true;
            return Some(Err(RecordError::Truncated {
                opcode,
                offset,
                len,
                available: after.len(),
            }));
        };
        self.pos += RECORD_PREFIX_LEN + body.len();
        if opcode == op::DATA_END {
            self.done = true;
        }
        Some(Ok(RawRecord { opcode, offset, body }))
    }
}

/// Bytes at the end of an MCAP file that hold its Footer record (opcode, length, summary start,
/// summary offset start, CRC) and the end magic.
pub const FOOTER_TAIL_LEN: usize = RECORD_PREFIX_LEN + 8 + 8 + 4 + 8;

/// The summary start (0: no summary) that a file's last [`FOOTER_TAIL_LEN`] bytes give; `None`
/// unless they are a Footer record and the end magic.
pub fn summary_start(tail: &[u8]) -> Option<u64> {
    if tail.len() != FOOTER_TAIL_LEN || tail[0] != op::FOOTER || !tail.ends_with(mcap::MAGIC) {
        return None;
    }
    let start = tail.get(RECORD_PREFIX_LEN..RECORD_PREFIX_LEN + 8)?;
    Some(u64::from_le_bytes(start.try_into().ok()?))
}

/// [`mcap::Summary::read`], after checking the Attachment records its parser would meet in the
/// summary section (a short one would panic there). `None` for a file without footer or summary.
pub fn read_summary(bytes: &[u8]) -> Result<Option<mcap::Summary>, RecordError> {
    let Some(footer_at) = bytes.len().checked_sub(FOOTER_TAIL_LEN) else {
        return Ok(None);
    };
    let Some(summary_start) = summary_start(&bytes[footer_at..]) else {
        return Ok(None);
    };
    if let Some(section) = usize::try_from(summary_start)
        .ok()
        .filter(|&s| s > 0)
        .and_then(|s| bytes.get(s..footer_at))
    {
        for record in TopLevel::section(section) {
            let record = record?;
            if record.opcode == op::ATTACHMENT {
                parse_record(record.opcode, record.body)?;
            }
        }
    }
    Ok(mcap::Summary::read(bytes)?)
}

/// Calls `each` with every record of one chunk, given the chunk record's body.
///
/// The chunk is decompressed with the mcap crate's sans-io reader, its declared uncompressed size
/// and every record in it bounded by `limit` (see [`record_length_limit`]); a non-zero CRC is
/// checked over the whole decompressed chunk before `each` sees its first record. A record inside
/// that is malformed ends the chunk with an error; `each` may then have seen the records before it,
/// so a caller that must drop a damaged chunk whole keeps what `each` gathers until this returns
/// `Ok`.
pub fn chunk_records<E: From<RecordError>>(
    chunk_body: &[u8],
    limit: usize,
    mut each: impl FnMut(Record<'_>) -> Result<(), E>,
) -> Result<(), E> {
    if let Record::Chunk { header, data } = parse_record(op::CHUNK, chunk_body)? {
        // An uncompressed chunk's records are read in place: the sans-io reader subtracts a
        // record's length from the chunk's remaining bytes unchecked (found by fuzzing `recover`).
        if header.compression.is_empty() {
            return section_records(&data, header.uncompressed_crc, &mut each);
        }
    }
    let options = LinearReaderOptions::default()
        .with_skip_start_magic(true)
        .with_skip_end_magic(true)
        .with_validate_chunk_crcs(true)
        .with_prevalidate_chunk_crcs(true)
        .with_record_length_limit(limit);
    let mut reader = LinearReader::new_with_options(options);
    let mut prefix = [0u8; RECORD_PREFIX_LEN];
    prefix[0] = op::CHUNK;
    prefix[1..].copy_from_slice(&(chunk_body.len() as u64).to_le_bytes());
    let mut fed = 0usize;
    let total = RECORD_PREFIX_LEN + chunk_body.len();
    while let Some(event) = reader.next_event() {
        match event.map_err(RecordError::from)? {
            LinearReadEvent::ReadRequest(want) => {
                let n = want.min(total - fed);
                let buf = reader.insert(n);
                // What is left of the prefix, then the body: two copies, not a branch per byte.
                let mut written = 0;
                if let Some(rest) = prefix.get(fed..) {
                    written = rest.len().min(n);
                    buf[..written].copy_from_slice(&rest[..written]);
                }
                if written < n {
                    let at = fed + written - RECORD_PREFIX_LEN;
                    buf[written..].copy_from_slice(&chunk_body[at..at + (n - written)]);
                }
                reader.notify_read(n);
                fed += n;
            }
            LinearReadEvent::Record { data, opcode } => each(parse_record(opcode, data)?)?,
        }
    }
    Ok(())
}

/// A Message record's fields that a reader of chunks needs, read from its body in place.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MessageRecord<'a> {
    /// The channel it was written on.
    pub channel_id: u16,
    /// Its log time (ns).
    pub log_time: u64,
    /// The serialised message.
    pub data: &'a [u8],
}

/// The most bytes a zstd frame header takes (`ZSTD_FRAMEHEADERSIZE_MAX`).
const FRAME_HEADER_MAX: usize = 18;

/// Channel id (2), sequence (4), log time (8) and publish time (8) before a message's data.
const MESSAGE_HEADER_LEN: usize = 22;

impl<'a> MessageRecord<'a> {
    /// The fields of a Message record's body, as [`mcap::parse_record`] reads them; `None` if the body
    /// is shorter than the fixed header.
    #[inline]
    pub fn parse(body: &'a [u8]) -> Option<Self> {
        let (header, data) = body.split_first_chunk::<MESSAGE_HEADER_LEN>()?;
        let [c0, c1, _, _, _, _, log @ .., _, _, _, _, _, _, _, _] = *header;
        Some(Self {
            channel_id: u16::from_le_bytes([c0, c1]),
            log_time: u64::from_le_bytes(log),
            data,
        })
    }
}

/// One record of a chunk as [`ChunkDecoder::messages`] hands it on.
#[derive(Debug)]
pub enum ChunkRecord<'a> {
    /// A message, read in place.
    Message(MessageRecord<'a>),
    /// Any other record, parsed.
    Other(Record<'a>),
}

/// Decodes chunks one after another into a buffer it keeps, zstd chunks with one context: what
/// [`chunk_records`] does for one chunk, without a stream decoder's copies and allocations per chunk.
pub struct ChunkDecoder {
    zstd: Option<zstd::bulk::Decompressor<'static>>,
    /// For [`ChunkDecoder::messages`]: a stream context that writes into `data` in place.
    stream: Option<zstd::zstd_safe::DCtx<'static>>,
    data: Vec<u8>,
}

impl Default for ChunkDecoder {
    fn default() -> Self {
        Self {
            zstd: zstd::bulk::Decompressor::new().ok(),
            stream: zstd::zstd_safe::DCtx::try_create().and_then(|mut d| {
                d.set_parameter(zstd::zstd_safe::DParameter::StableOutBuffer(true))
                    .ok()
                    .map(|_| d)
            }),
            data: Vec::new(),
        }
    }
}

impl ChunkDecoder {
    /// [`chunk_records`]: `each` sees the records of the chunk whose record body is `chunk_body`,
    /// after the whole chunk is decompressed (at most `limit` bytes) and its CRC checked.
    pub fn records<E: From<RecordError>>(
        &mut self,
        chunk_body: &[u8],
        limit: usize,
        mut each: impl FnMut(Record<'_>) -> Result<(), E>,
    ) -> Result<(), E> {
        match self.decompress(chunk_body, limit)? {
            Some((data, crc)) => section_records(data, crc, &mut each),
            None => chunk_records(chunk_body, limit, each),
        }
    }

    /// [`ChunkDecoder::records`] with the Message records read in place ([`MessageRecord`]), not
    /// through [`parse_record`]: the chunk reader of the analysis, where nearly all records are
    /// messages. A zstd chunk is decompressed a block at a time, and each block's records are handed
    /// out while its bytes are still in the cache. So `each` may see records of a chunk that then
    /// fails (its CRC, its frame, a later record), some of them twice: what it saw is to be kept only
    /// if this returns `Ok`. A chunk that fails is read again whole, so that the error is the one
    /// [`ChunkDecoder::records`] gives.
    pub fn messages<E: From<RecordError>>(
        &mut self,
        chunk_body: &[u8],
        limit: usize,
        mut each: impl FnMut(ChunkRecord<'_>) -> Result<(), E>,
    ) -> Result<(), E> {
        match self.messages_by_block(chunk_body, limit, &mut each) {
            Ok(true) => Ok(()),
            Ok(false) => self.messages_whole(chunk_body, limit, each),
            Err(stopped) => Err(stopped),
        }
    }

    /// [`ChunkDecoder::messages`] of a zstd chunk, block by block: `Ok(false)` where the chunk is not
    /// zstd or fails, `Err` where `each` stopped.
    fn messages_by_block<E>(
        &mut self,
        chunk_body: &[u8],
        limit: usize,
        each: &mut impl FnMut(ChunkRecord<'_>) -> Result<(), E>,
    ) -> Result<bool, E> {
        let Ok(Record::Chunk { header, data }) = parse_record(op::CHUNK, chunk_body) else {
            return Ok(false);
        };
        let (Some(stream), "zstd") = (self.stream.as_mut(), header.compression.as_str()) else {
            return Ok(false);
        };
        let Some(size) = usize::try_from(header.uncompressed_size)
            .ok()
            .filter(|&n| n <= limit)
        else {
            return Ok(false);
        };
        if stream
            .reset(zstd::zstd_safe::ResetDirective::SessionOnly)
            .is_err()
        {
            return Ok(false);
        }
        self.data.clear();
        self.data.reserve(size);
        let mut crc = crc32fast::Hasher::new();
        // Input fed, output written, records handed out up to; after Data End, nothing more is.
        let (mut fed, mut written, mut parsed, mut ended) = (0usize, 0usize, 0usize, false);
        // The frame header first, then as much as zstd asks for: a block a call.
        let mut want = FRAME_HEADER_MAX;
        loop {
            let before = (fed, written);
            let end = fed.saturating_add(want).min(data.len());
            let mut input = zstd::zstd_safe::InBuffer::around(&data[fed..end]);
            // The buffer's capacity bounds the output, and it is the same buffer at the same
            // position on every call, as a stable output buffer must be.
            let mut output = zstd::zstd_safe::OutBuffer::around_pos(&mut self.data, written);
            let Ok(hint) = stream.decompress_stream(&mut output, &mut input) else {
                return Ok(false);
            };
            (fed, written) = (fed + input.pos(), output.pos());
            let out = &self.data[..written];
            crc.update(&out[before.1..]);
            while !ended && let Some((opcode, body)) = whole_record(&out[parsed..]) {
                parsed += RECORD_PREFIX_LEN + body.len();
                ended = opcode == op::DATA_END;
                match message_or_record(opcode, body, each) {
                    Ok(()) => {}
                    Err(Handed::Stopped(e)) => return Err(e),
                    Err(Handed::Bad(_)) => return Ok(false),
                }
            }
            if hint == 0 && fed == data.len() {
                break;
            }
            if (fed, written) == before {
                // The input ended inside a frame, or the output is full.
                return Ok(false);
            }
            want = if hint == 0 { FRAME_HEADER_MAX } else { hint };
        }
        let crc_ok = header.uncompressed_crc == 0 || crc.finalize() == header.uncompressed_crc;
        // Bytes left that are not a whole record are a damaged chunk.
        Ok(written == size && crc_ok && (ended || parsed == written))
    }

    /// [`ChunkDecoder::messages`] of a chunk decompressed whole, its CRC checked first.
    fn messages_whole<E: From<RecordError>>(
        &mut self,
        chunk_body: &[u8],
        limit: usize,
        mut each: impl FnMut(ChunkRecord<'_>) -> Result<(), E>,
    ) -> Result<(), E> {
        let Some((data, crc)) = self.decompress(chunk_body, limit)? else {
            return chunk_records(chunk_body, limit, |record| match record {
                Record::Message { header, data } => each(ChunkRecord::Message(MessageRecord {
                    channel_id: header.channel_id,
                    log_time: header.log_time,
                    data: &data,
                })),
                other => each(ChunkRecord::Other(other)),
            });
        };
        check_crc(data, crc)?;
        for raw in TopLevel::section(data) {
            let raw = raw?;
            message_or_record(raw.opcode, raw.body, &mut each).map_err(|e| match e {
                Handed::Bad(e) => e.into(),
                Handed::Stopped(e) => e,
            })?;
        }
        Ok(())
    }

    /// The chunk's records section and CRC, decompressed into the buffer for zstd, in place when
    /// uncompressed; `None` for other compressions (left to the stream reader).
    fn decompress<'s>(
        &'s mut self,
        chunk_body: &'s [u8],
        limit: usize,
    ) -> Result<Option<(&'s [u8], u32)>, RecordError> {
        let Record::Chunk { header, data } = parse_record(op::CHUNK, chunk_body)? else {
            return Err(McapError::UnexpectedEof.into());
        };
        let crc = header.uncompressed_crc;
        let (zstd, data) = match (header.compression.as_str(), self.zstd.as_mut(), data) {
            ("", _, std::borrow::Cow::Borrowed(data)) => return Ok(Some((data, crc))),
            ("zstd", Some(zstd), data) => (zstd, data),
            _ => return Ok(None),
        };
        let size = usize::try_from(header.uncompressed_size)
            .ok()
            .filter(|&n| n <= limit)
            .ok_or(McapError::ChunkTooLarge(header.uncompressed_size))?;
        self.data.clear();
        self.data.reserve(size);
        // The buffer's capacity bounds the output: a frame that claims less and holds more fails.
        let written = zstd
            .decompress_to_buffer(&data[..], &mut self.data)
            .map_err(|e| McapError::DecompressionError(e.to_string()))?;
        if written != size {
            return Err(McapError::UnexpectedEoc.into());
        }
        Ok(Some((&self.data, crc)))
    }
}

/// Fails unless `crc` is zero (not recorded) or the CRC of `data`.
fn check_crc(data: &[u8], crc: u32) -> Result<(), RecordError> {
    if crc != 0 {
        let calculated = crc32fast::hash(data);
        if calculated != crc {
            return Err(McapError::BadChunkCrc {
                saved: crc,
                calculated,
            }
            .into());
        }
    }
    Ok(())
}

/// How handing a record on failed: the record was bad, or `each` stopped.
enum Handed<E> {
    Bad(RecordError),
    Stopped(E),
}

/// A message read in place, any other record parsed, handed to `each`: inlined into the message
/// loop, as the loop it replaced was.
#[inline(always)]
fn message_or_record<E>(
    opcode: u8,
    body: &[u8],
    each: &mut impl FnMut(ChunkRecord<'_>) -> Result<(), E>,
) -> Result<(), Handed<E>> {
    let record = if opcode == op::MESSAGE {
        let message = MessageRecord::parse(body)
            .ok_or_else(|| Handed::Bad(RecordError::from(McapError::UnexpectedEoc)))?;
        ChunkRecord::Message(message)
    } else {
        ChunkRecord::Other(parse_record(opcode, body).map_err(Handed::Bad)?)
    };
    each(record).map_err(Handed::Stopped)
}

/// The record at the start of `bytes`, as its opcode and body, if all of it is there.
#[inline]
fn whole_record(bytes: &[u8]) -> Option<(u8, &[u8])> {
    let (prefix, after) = bytes.split_first_chunk::<RECORD_PREFIX_LEN>()?;
    let mut len = [0u8; 8];
    len.copy_from_slice(&prefix[1..]);
    let body = after.get(..usize::try_from(u64::from_le_bytes(len)).ok()?)?;
    Some((prefix[0], body))
}

/// The records of an uncompressed chunk section, after its CRC (if not zero) is checked.
fn section_records<E: From<RecordError>>(
    data: &[u8],
    crc: u32,
    each: &mut impl FnMut(Record<'_>) -> Result<(), E>,
) -> Result<(), E> {
    check_crc(data, crc)?;
    for record in TopLevel::section(data) {
        let record = record?;
        each(parse_record(record.opcode, record.body)?)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use std::collections::BTreeMap;
    use std::io::Cursor;

    use super::*;

    #[test]
    fn a_message_index_is_whole_exactly_when_it_parses() {
        // Every byte length against bodies a little shorter and longer than it needs.
        for entries in 0..4usize {
            for byte_len in (0..=entries * 16 + 17).step_by(1) {
                for extra in [0usize, 1, 15, 16, 17] {
                    let mut body = vec![7u8, 0];
                    body.extend((byte_len as u32).to_le_bytes());
                    body.extend(std::iter::repeat_n(0xA5, entries * 16 + extra));
                    let parses = parse_record(op::MESSAGE_INDEX, &body).is_ok();
                    assert_eq!(
                        message_index_is_whole(&body),
                        parses,
                        "{byte_len} bytes, body {}",
                        body.len()
                    );
                }
            }
        }
        assert!(!message_index_is_whole(&[1, 0, 0]));
        assert!(parse_record(op::MESSAGE_INDEX, &[1, 0, 0]).is_err());
    }

    /// A small file with an attachment and one chunk of ten messages.
    fn file(compression: Option<mcap::Compression>) -> Vec<u8> {
        let mut cursor = Cursor::new(Vec::new());
        {
            let mut w = mcap::WriteOptions::new()
                .compression(compression)
                .create(&mut cursor)
                .unwrap();
            let channel = w.add_channel(0, "/t", "raw", &BTreeMap::new()).unwrap();
            for i in 0..10u64 {
                let header = mcap::records::MessageHeader {
                    channel_id: channel,
                    sequence: i as u32,
                    log_time: i,
                    publish_time: i,
                };
                w.write_to_known_channel(&header, &[i as u8; 16]).unwrap();
            }
            w.attach(&mcap::Attachment {
                log_time: 1,
                create_time: 1,
                name: "a.txt".into(),
                media_type: "text/plain".into(),
                data: std::borrow::Cow::Borrowed(b"hello"),
            })
            .unwrap();
            w.finish().unwrap();
        }
        cursor.into_inner()
    }

    fn messages_in_chunks(bytes: &[u8]) -> Result<usize, RecordError> {
        let mut n = 0;
        for record in TopLevel::new(bytes) {
            let record = record?;
            if record.opcode == op::CHUNK {
                chunk_records(record.body, record_length_limit(bytes.len()), |r| {
                    n += usize::from(matches!(r, Record::Message { .. }));
                    Ok::<_, RecordError>(())
                })?;
            }
        }
        Ok(n)
    }

    #[test]
    fn a_whole_file_walks_to_data_end_with_every_message() {
        for compression in [None, Some(mcap::Compression::Zstd), Some(mcap::Compression::Lz4)] {
            let bytes = file(compression);
            let last = TopLevel::new(&bytes).last().unwrap().unwrap();
            assert_eq!(last.opcode, op::DATA_END, "{compression:?}");
            assert_eq!(messages_in_chunks(&bytes).unwrap(), 10, "{compression:?}");
        }
    }

    /// A chunk's messages as (log time, data), or why it could not be read.
    type ChunkMessages = Result<Vec<(u64, Vec<u8>)>, String>;

    /// Each chunk's messages, read by `read`.
    fn chunk_messages(
        bytes: &[u8],
        mut read: impl FnMut(&[u8], &mut dyn FnMut(Record<'_>)) -> Result<(), RecordError>,
    ) -> Vec<ChunkMessages> {
        TopLevel::new(bytes)
            .map(Result::unwrap)
            .filter(|r| r.opcode == op::CHUNK)
            .map(|chunk| {
                let mut seen = Vec::new();
                read(chunk.body, &mut |r| {
                    if let Record::Message { header, data } = r {
                        seen.push((header.log_time, data.into_owned()));
                    }
                })
                .map(|()| seen)
                .map_err(|e| e.to_string())
            })
            .collect()
    }

    #[test]
    fn the_chunk_decoder_gives_the_stream_readers_records_and_refuses_what_it_refuses() {
        let mut decoder = ChunkDecoder::default();
        let limit = 1 << 26;
        let mut by_decoder = |body: &[u8], each: &mut dyn FnMut(Record<'_>)| {
            decoder.records(body, limit, |r| {
                each(r);
                Ok::<_, RecordError>(())
            })
        };
        let by_stream = |body: &[u8], each: &mut dyn FnMut(Record<'_>)| {
            chunk_records(body, limit, |r| {
                each(r);
                Ok::<_, RecordError>(())
            })
        };
        let mut in_place = ChunkDecoder::default();
        let mut by_messages = |body: &[u8], each: &mut dyn FnMut(Record<'_>)| {
            in_place.messages(body, limit, |r| {
                if let ChunkRecord::Message(m) = r {
                    // As the record's own parser reads it.
                    let header = mcap::records::MessageHeader {
                        channel_id: m.channel_id,
                        sequence: 0,
                        log_time: m.log_time,
                        publish_time: 0,
                    };
                    each(Record::Message {
                        header,
                        data: std::borrow::Cow::Borrowed(m.data),
                    });
                }
                Ok::<_, RecordError>(())
            })
        };
        for compression in [Some(mcap::Compression::Zstd), None, Some(mcap::Compression::Lz4)] {
            let bytes = file(compression);
            let fast = chunk_messages(&bytes, &mut by_decoder);
            assert_eq!(fast, chunk_messages(&bytes, by_stream), "{compression:?}");
            assert_eq!(fast, chunk_messages(&bytes, &mut by_messages), "{compression:?}");
            assert_eq!(fast.iter().flatten().flatten().count(), 10, "{compression:?}");
        }
        // A zstd chunk with a flipped byte in its frame, and one that claims a smaller size.
        let bytes = file(Some(mcap::Compression::Zstd));
        let chunk = TopLevel::new(&bytes)
            .map(Result::unwrap)
            .find(|r| r.opcode == op::CHUNK)
            .unwrap();
        let Ok(Record::Chunk { header, .. }) = parse_record(op::CHUNK, chunk.body) else {
            panic!("a chunk");
        };
        let mut flipped = chunk.body.to_vec();
        let last = flipped.len() - 3;
        flipped[last] ^= 0x5a;
        // The uncompressed size follows the start and end times.
        let mut smaller = chunk.body.to_vec();
        smaller[16..24].copy_from_slice(&(header.uncompressed_size - 1).to_le_bytes());
        for body in [flipped, smaller] {
            let mut seen = 0;
            let result = decoder.records(&body, limit, |_| {
                seen += 1;
                Ok::<_, RecordError>(())
            });
            assert!(result.is_err());
            assert_eq!(seen, 0);
        }
    }

    #[test]
    fn a_message_record_read_in_place_has_the_parsers_fields_and_a_short_one_is_refused() {
        let mut body = Vec::new();
        body.extend_from_slice(&0x0102u16.to_le_bytes());
        body.extend_from_slice(&7u32.to_le_bytes());
        body.extend_from_slice(&0x1122_3344_5566_7788u64.to_le_bytes());
        body.extend_from_slice(&99u64.to_le_bytes());
        body.extend_from_slice(b"payload");
        let Ok(Record::Message { header, data }) = parse_record(op::MESSAGE, &body) else {
            panic!("a message");
        };
        let m = MessageRecord::parse(&body).unwrap();
        assert_eq!(
            (m.channel_id, m.log_time, m.data),
            (header.channel_id, header.log_time, &data[..])
        );
        assert_eq!(m.data, b"payload");
        for short in 0..22 {
            assert_eq!(MessageRecord::parse(&body[..short]), None, "{short} bytes");
        }
    }

    #[test]
    fn an_attachment_shorter_than_its_header_is_an_error_not_a_panic() {
        // Times, empty name, empty media type, data length 0: 32 bytes and no room for the CRC.
        let body = [0u8; 32];
        assert!(matches!(
            parse_record(op::ATTACHMENT, &body),
            Err(RecordError::ShortAttachment { len: 32, needed: 36 })
        ));
        let mut whole = body.to_vec();
        whole.extend_from_slice(&[0; 4]);
        assert!(matches!(
            parse_record(op::ATTACHMENT, &whole),
            Ok(Record::Attachment { .. })
        ));
        // A name length that runs past the body.
        let mut long_name = [0u8; 40];
        long_name[16..20].copy_from_slice(&u32::MAX.to_le_bytes());
        assert!(parse_record(op::ATTACHMENT, &long_name).is_err());
    }

    #[test]
    fn bytes_that_end_before_data_end_say_so() {
        let bytes = file(None);
        let records: Vec<_> = TopLevel::new(&bytes).collect();
        let data_end = records.iter().flatten().last().unwrap().offset;
        for cut in [data_end, data_end + 4] {
            let last = TopLevel::new(&bytes[..cut]).last().unwrap();
            assert!(
                matches!(last, Err(RecordError::Unfinished { offset }) if offset == data_end),
                "{last:?}"
            );
        }
    }

    #[test]
    fn a_record_longer_than_the_file_ends_the_walk() {
        let mut bytes = mcap::MAGIC.to_vec();
        bytes.push(op::METADATA);
        bytes.extend_from_slice(&(1u64 << 40).to_le_bytes());
        bytes.extend_from_slice(&[0; 10]);
        let records: Vec<_> = TopLevel::new(&bytes).collect();
        assert!(matches!(
            records[..],
            [Err(RecordError::Truncated { len, available: 10, .. })] if len == 1 << 40
        ));
    }

    /// A chunk record body holding `records` uncompressed, with their CRC (or 0).
    fn chunk_body(records: &[u8], crc: u32) -> Vec<u8> {
        let mut body = Vec::new();
        body.extend_from_slice(&0u64.to_le_bytes()); // start time
        body.extend_from_slice(&0u64.to_le_bytes()); // end time
        body.extend_from_slice(&(records.len() as u64).to_le_bytes());
        body.extend_from_slice(&crc.to_le_bytes());
        body.extend_from_slice(&0u32.to_le_bytes()); // compression ""
        body.extend_from_slice(&(records.len() as u64).to_le_bytes());
        body.extend_from_slice(records);
        body
    }

    /// A zstd chunk record body of `records`, compressed as `frames` frames one after another,
    /// with the uncompressed size and CRC it claims.
    fn zstd_chunk_body(records: &[u8], frames: usize, size: u64, crc: u32) -> Vec<u8> {
        let mut compressed = Vec::new();
        for part in records.chunks(records.len().div_ceil(frames).max(1)) {
            compressed.extend(zstd::bulk::compress(part, 1).unwrap());
        }
        let mut body = Vec::new();
        body.extend_from_slice(&0u64.to_le_bytes()); // start time
        body.extend_from_slice(&0u64.to_le_bytes()); // end time
        body.extend_from_slice(&size.to_le_bytes());
        body.extend_from_slice(&crc.to_le_bytes());
        body.extend_from_slice(&4u32.to_le_bytes());
        body.extend_from_slice(b"zstd");
        body.extend_from_slice(&(compressed.len() as u64).to_le_bytes());
        body.extend_from_slice(&compressed);
        body
    }

    /// Message records of pseudo-random lengths and bytes (so that zstd makes many blocks of
    /// them, with records across the blocks' ends), with a Metadata record among them.
    fn many_records(n: u64) -> Vec<u8> {
        let mut records = Vec::new();
        let mut x = 0x9E37_79B9_7F4A_7C15u64;
        let mut next = || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x
        };
        for i in 0..n {
            let len = 22 + usize::try_from(next() % 600).unwrap();
            records.push(op::MESSAGE);
            records.extend_from_slice(&(len as u64).to_le_bytes());
            records.extend_from_slice(&u16::try_from(i % 3).unwrap().to_le_bytes());
            records.extend_from_slice(&(i as u32).to_le_bytes());
            records.extend_from_slice(&i.to_le_bytes());
            records.extend_from_slice(&i.to_le_bytes());
            records.extend((22..len).map(|_| next() as u8));
            if i == n / 2 {
                let mut body = Vec::new();
                body.extend_from_slice(&1u32.to_le_bytes());
                body.push(b'm');
                body.extend_from_slice(&0u32.to_le_bytes());
                records.push(op::METADATA);
                records.extend_from_slice(&(body.len() as u64).to_le_bytes());
                records.extend_from_slice(&body);
            }
        }
        records
    }

    #[test]
    fn chunks_read_block_by_block_give_the_whole_chunks_records_and_errors() {
        let limit = 1 << 26;
        // Each record as (channel, log time, data) or the metadata's name; then the result.
        type Seen = (Vec<(u16, u64, Vec<u8>)>, Result<(), String>);
        let read = |decoder: &mut ChunkDecoder, body: &[u8], by_block: bool| -> Seen {
            let mut seen = Vec::new();
            let each = |r: ChunkRecord<'_>| {
                seen.push(match r {
                    ChunkRecord::Message(m) => (m.channel_id, m.log_time, m.data.to_vec()),
                    ChunkRecord::Other(Record::Metadata(m)) => (u16::MAX, 0, m.name.into_bytes()),
                    ChunkRecord::Other(_) => (u16::MAX, 1, Vec::new()),
                });
                Ok::<_, RecordError>(())
            };
            let result = match by_block {
                true => decoder.messages(body, limit, each),
                false => decoder.messages_whole(body, limit, each),
            };
            (seen, result.map_err(|e| e.to_string()))
        };
        let by_messages = |decoder: &mut ChunkDecoder, body: &[u8]| read(decoder, body, true);
        let by_whole = |decoder: &mut ChunkDecoder, body: &[u8]| read(decoder, body, false);
        let by_records = |decoder: &mut ChunkDecoder, body: &[u8]| -> Seen {
            let mut seen = Vec::new();
            let result = decoder.records(body, limit, |r| {
                seen.push(match r {
                    Record::Message { header, data } => (header.channel_id, header.log_time, data.to_vec()),
                    Record::Metadata(m) => (u16::MAX, 0, m.name.into_bytes()),
                    _ => (u16::MAX, 1, Vec::new()),
                });
                Ok::<_, RecordError>(())
            });
            (seen, result.map_err(|e| e.to_string()))
        };
        let records = many_records(3000);
        assert!(records.len() > 6 * 128 * 1024, "several zstd blocks");
        let crc = crc32fast::hash(&records);
        let size = records.len() as u64;
        let mut truncated = records.clone();
        truncated.truncate(records.len() - 5);
        let mut short_message = many_records(40);
        // The 22-byte header of the first message cut to 21.
        short_message[1..9].copy_from_slice(&21u64.to_le_bytes());
        short_message.remove(30);
        let cases = [
            ("whole", zstd_chunk_body(&records, 1, size, crc)),
            ("three frames", zstd_chunk_body(&records, 3, size, crc)),
            ("no CRC", zstd_chunk_body(&records, 1, size, 0)),
            ("bad CRC", zstd_chunk_body(&records, 1, size, crc ^ 1)),
            ("claims less", zstd_chunk_body(&records, 1, size - 1, crc)),
            ("claims more", zstd_chunk_body(&records, 1, size + 1, crc)),
            (
                "last record cut",
                zstd_chunk_body(&truncated, 1, size - 5, crc32fast::hash(&truncated)),
            ),
            (
                "short message",
                zstd_chunk_body(&short_message, 1, short_message.len() as u64, 0),
            ),
        ];
        let (mut fast, mut whole) = (ChunkDecoder::default(), ChunkDecoder::default());
        let mut failed = 0;
        for (name, body) in &cases {
            let (seen, result) = by_messages(&mut fast, body);
            let (expected, expected_result) = by_whole(&mut whole, body);
            assert_eq!(result, expected_result, "{name}");
            if result.is_ok() {
                assert_eq!(seen, expected, "{name}");
                assert_eq!(seen, by_records(&mut whole, body).0, "{name}");
                assert_eq!(seen.len(), 3001, "{name}");
            } else {
                failed += 1;
            }
            if *name == "bad CRC" {
                // Read block by block, the records were handed out before the CRC was known; read
                // whole, none was.
                assert_eq!((seen.len(), expected.len()), (3001, 0));
            }
        }
        assert_eq!(failed, 5);
        // A frame cut short: the input ends inside it.
        let body = zstd_chunk_body(&records, 1, size, crc);
        let cut = &body[..body.len() - 100];
        assert_eq!(by_messages(&mut fast, cut).1, by_whole(&mut whole, cut).1);
        assert!(by_messages(&mut fast, cut).1.is_err());
        // The decoder is still good for the next chunk.
        assert_eq!(by_messages(&mut fast, &body).0.len(), 3001);
    }

    #[test]
    fn a_record_in_a_chunk_that_claims_a_terabyte_is_refused_without_allocating_it() {
        let mut records = vec![op::MESSAGE];
        records.extend_from_slice(&(1u64 << 40).to_le_bytes());
        let body = chunk_body(&records, 0);
        let result = chunk_records(&body, record_length_limit(body.len()), |_| {
            Ok::<_, RecordError>(())
        });
        assert!(result.is_err());
    }

    #[test]
    fn a_chunk_whose_crc_fails_yields_no_record() {
        let bytes = file(None);
        let chunk = TopLevel::new(&bytes)
            .map(Result::unwrap)
            .find(|r| r.opcode == op::CHUNK)
            .unwrap();
        let mut body = chunk.body.to_vec();
        let last = body.len() - 1;
        body[last] ^= 0xff; // the last byte of the last message's data
        let mut seen = 0;
        let result = chunk_records(&body, record_length_limit(bytes.len()), |_| {
            seen += 1;
            Ok::<_, RecordError>(())
        });
        assert!(matches!(
            result,
            Err(RecordError::Mcap(McapError::BadChunkCrc { .. }))
        ));
        assert_eq!(seen, 0);
    }

    #[test]
    fn a_short_attachment_in_the_summary_section_is_an_error_not_a_panic() {
        let bytes = file(None);
        assert!(read_summary(&bytes).unwrap().is_some());
        // Put a 32-byte Attachment record in place of the summary section.
        let footer_at = bytes.len() - 8 - 29;
        let mut start = [0u8; 8];
        start.copy_from_slice(&bytes[footer_at + 9..footer_at + 17]);
        let summary_start = u64::from_le_bytes(start) as usize;
        let mut crafted = bytes[..summary_start].to_vec();
        crafted.push(op::ATTACHMENT);
        crafted.extend_from_slice(&32u64.to_le_bytes());
        crafted.extend_from_slice(&[0; 32]);
        crafted.extend_from_slice(&bytes[footer_at..]);
        assert!(matches!(
            read_summary(&crafted),
            Err(RecordError::ShortAttachment { .. })
        ));
    }

    #[test]
    fn a_record_longer_than_its_uncompressed_chunk_is_an_error_not_an_overflow() {
        // A message record that claims 2^20 bytes inside a chunk of 20 bytes.
        let mut records = vec![op::MESSAGE];
        records.extend_from_slice(&(1u64 << 20).to_le_bytes());
        records.extend_from_slice(&[0; 11]);
        let body = chunk_body(&records, 0);
        let result = chunk_records(&body, record_length_limit(body.len()), |_| {
            Ok::<_, RecordError>(())
        });
        assert!(matches!(result, Err(RecordError::Truncated { .. })), "{result:?}");
    }

    #[test]
    fn the_limit_scales_with_the_file_within_bounds() {
        assert_eq!(record_length_limit(0), 64 * MIB);
        assert_eq!(record_length_limit(10 * MIB), 160 * MIB);
        assert_eq!(record_length_limit(usize::MAX), 1024 * MIB);
    }
}
