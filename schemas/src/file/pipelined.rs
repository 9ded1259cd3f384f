//! A chunked MCAP writer that compresses each chunk on a worker thread while the next one fills.
//!
//! It writes what `mcap::Writer` 0.26 writes with zstd on its writing thread
//! (`compression_threads(0)`), record for record and byte for byte (the tests compare the two): the
//! header; schemas, channels and messages in chunks, each
//! chunk followed by its message indexes; metadata records and attachments between chunks; data end
//! with the data section's CRC; the summary section (schemas, channels, statistics, chunk,
//! attachment and metadata indexes), the summary offsets and the footer with the summary's CRC. The
//! records are the mcap crate's own types, serialised with the crate's binrw derives. (mcap's
//! default, zstd's own multithreading with a thread per physical core, can compress the same chunk
//! into other bytes: `datasets/samples/mrr-r1.mcap`, written that way before, changed by a few bytes
//! per chunk when it was regenerated with this writer.)
//!
//! What differs is where the work is done. The writing thread only appends records to the open
//! chunk's buffer. A full chunk goes to a worker, which compresses it and computes its CRCs, while
//! the writing thread fills the next; sealed chunks come back and are written in order, as the next
//! chunk is handed on, and all of them at [`PipelinedWriter::flush`] before the stream is flushed.
//! mcap's own writer cannot take a chunk compressed elsewhere, and its `compression_threads` (zstd's
//! multithreading) splits jobs larger than a 1 MiB chunk at the default level, so there it overlaps
//! nothing.

use std::borrow::Cow;
use std::collections::{BTreeMap, VecDeque};
use std::io::{self, Cursor, Write};
use std::sync::Arc;
use std::sync::mpsc::{self, Receiver, Sender, TryRecvError};
use std::thread::JoinHandle;

use binrw::BinWriterExt;
use mcap::records::{self, MessageHeader, MessageIndexEntry, op};
use mcap::{Compression, McapError, Summary};

use crate::{Result, SchemaError};

/// Options of a [`PipelinedWriter`], built like `mcap::WriteOptions`.
#[derive(Debug, Clone)]
pub struct PipelinedOptions {
    profile: String,
    library: String,
    compression: Option<Compression>,
    compression_level: u32,
    chunk_size: Option<u64>,
    workers: u32,
}

impl Default for PipelinedOptions {
    fn default() -> Self {
        Self {
            profile: String::new(),
            library: mcap::LIBRARY_IDENTIFIER.to_owned(),
            compression: Some(Compression::Zstd),
            compression_level: 0,
            chunk_size: Some(mcap::WriteOptions::DEFAULT_CHUNK_SIZE),
            workers: 1,
        }
    }
}

impl PipelinedOptions {
    /// Defaults: zstd at its default level, chunks of 1 MiB, one worker.
    pub fn new() -> Self {
        Self::default()
    }

    /// The profile of the header record.
    pub fn profile(mut self, profile: impl Into<String>) -> Self {
        self.profile = profile.into();
        self
    }

    /// The library of the header record.
    pub fn library(mut self, library: impl Into<String>) -> Self {
        self.library = library.into();
        self
    }

    /// Chunk compression (`None`: uncompressed).
    pub fn compression(mut self, compression: Option<Compression>) -> Self {
        self.compression = compression;
        self
    }

    /// Compression level (0: the library's default).
    pub fn compression_level(mut self, level: u32) -> Self {
        self.compression_level = level;
        self
    }

    /// Target uncompressed chunk size in bytes: a chunk is closed before the first message that
    /// finds it larger (`None`: only [`PipelinedWriter::flush`] closes chunks).
    pub fn chunk_size(mut self, chunk_size: Option<u64>) -> Self {
        self.chunk_size = chunk_size;
        self
    }

    /// Threads that compress chunks while the next fills (0: compress on the writing thread).
    pub fn workers(mut self, workers: u32) -> Self {
        self.workers = workers;
        self
    }

    /// Starts the file: magic and header, then the workers.
    pub fn create<W: Write>(self, w: W) -> Result<PipelinedWriter<W>> {
        let mut out = Output {
            w: Some(w),
            position: 0,
            crc: crc32fast::Hasher::new(),
            failed: false,
        };
        let mut start = mcap::MAGIC.to_vec();
        put(
            &mut start,
            op::HEADER,
            &records::Header {
                profile: self.profile,
                library: self.library,
            },
        )?;
        out.write(&start)?;
        let sealer = || Sealer {
            compression: self.compression,
            level: self.compression_level,
            zstd: None,
            compressed: Vec::new(),
        };
        let sealing = if self.workers == 0 {
            Sealing::Inline(sealer())
        } else {
            let workers = (0..self.workers)
                .map(|i| Worker::spawn(i, sealer()))
                .collect::<io::Result<Vec<_>>>()
                .map_err(McapError::from)?;
            Sealing::Workers {
                workers,
                next: 0,
                in_flight: VecDeque::new(),
            }
        };
        Ok(PipelinedWriter {
            out,
            chunk: ChunkBuffers::default(),
            chunk_bounds: None,
            chunk_size: self.chunk_size,
            sealing,
            spare: Vec::new(),
            schemas: BTreeMap::new(),
            channels: BTreeMap::new(),
            next_schema_id: 1,
            next_channel_id: 1,
            message_counts: Vec::new(),
            message_bounds: None,
            chunk_indexes: Vec::new(),
            attachment_indexes: Vec::new(),
            metadata_indexes: Vec::new(),
            finished: None,
        })
    }
}

/// Writes an MCAP file, compressing chunks on worker threads (see the [module](self) docs). Call
/// [`PipelinedWriter::finish`]; dropping finishes as a safety net but swallows errors.
pub struct PipelinedWriter<W: Write> {
    out: Output<W>,
    /// The open chunk; open while it holds records.
    chunk: ChunkBuffers,
    /// The open chunk's first and last log time.
    chunk_bounds: Option<(u64, u64)>,
    chunk_size: Option<u64>,
    sealing: Sealing,
    /// Buffers of written chunks, for the next ones.
    spare: Vec<ChunkBuffers>,
    schemas: BTreeMap<u16, Arc<mcap::Schema<'static>>>,
    channels: BTreeMap<u16, Arc<mcap::Channel<'static>>>,
    next_schema_id: u32,
    next_channel_id: u32,
    /// Messages per channel id; `None` for an id no channel has.
    message_counts: Vec<Option<u64>>,
    message_bounds: Option<(u64, u64)>,
    chunk_indexes: Vec<records::ChunkIndex>,
    attachment_indexes: Vec<records::AttachmentIndex>,
    metadata_indexes: Vec<records::MetadataIndex>,
    finished: Option<Summary>,
}

impl<W: Write> std::fmt::Debug for PipelinedWriter<W> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PipelinedWriter")
            .field("position", &self.out.position)
            .field("chunks", &self.chunk_indexes.len())
            .field("finished", &self.finished.is_some())
            .finish_non_exhaustive()
    }
}

impl<W: Write> PipelinedWriter<W> {
    fn check_live(&self) -> Result<()> {
        if self.finished.is_some() {
            Err(SchemaError::WriterFinished)
        } else if self.out.failed {
            Err(McapError::AttemptedWriteAfterFailure.into())
        } else {
            Ok(())
        }
    }

    /// Adds a schema (into the open chunk) and returns its id; a schema with the same content
    /// added before keeps its id.
    pub fn add_schema(&mut self, name: &str, encoding: &str, data: &[u8]) -> Result<u16> {
        self.check_live()?;
        if let Some(schema) = self
            .schemas
            .values()
            .find(|s| s.name == name && s.encoding == encoding && *s.data == *data)
        {
            return Ok(schema.id);
        }
        let id = u16::try_from(self.next_schema_id).map_err(|_| McapError::TooManySchemas)?;
        let header = records::SchemaHeader {
            id,
            name: name.to_owned(),
            encoding: encoding.to_owned(),
        };
        put_with(&mut self.chunk.records, op::SCHEMA, |c| {
            c.write_le(&header)?;
            c.write_all(&len_u32(data.len())?.to_le_bytes())?;
            c.write_all(data)?;
            Ok(())
        })?;
        self.next_schema_id += 1;
        let schema = mcap::Schema {
            id,
            name: header.name,
            encoding: header.encoding,
            data: Cow::Owned(data.to_vec()),
        };
        self.schemas.insert(id, Arc::new(schema));
        Ok(id)
    }

    /// Adds a channel (into the open chunk) and returns its id; a channel with the same content
    /// added before keeps its id. `schema_id` 0 is a channel without a schema.
    pub fn add_channel(
        &mut self,
        schema_id: u16,
        topic: &str,
        message_encoding: &str,
        metadata: &BTreeMap<String, String>,
    ) -> Result<u16> {
        self.check_live()?;
        if let Some(channel) = self.channels.values().find(|c| {
            c.topic == topic
                && c.message_encoding == message_encoding
                && c.metadata == *metadata
                && c.schema.as_ref().map_or(0, |s| s.id) == schema_id
        }) {
            return Ok(channel.id);
        }
        let schema = match schema_id {
            0 => None,
            id => Some(
                self.schemas
                    .get(&id)
                    .cloned()
                    .ok_or_else(|| McapError::UnknownSchema(topic.to_owned(), id))?,
            ),
        };
        let id = u16::try_from(self.next_channel_id).map_err(|_| McapError::TooManyChannels)?;
        let record = records::Channel {
            id,
            schema_id,
            topic: topic.to_owned(),
            message_encoding: message_encoding.to_owned(),
            metadata: metadata.clone(),
        };
        put(&mut self.chunk.records, op::CHANNEL, &record)?;
        self.next_channel_id += 1;
        let index = usize::from(id);
        if self.message_counts.len() <= index {
            self.message_counts.resize(index + 1, None);
        }
        self.message_counts[index] = Some(0);
        let channel = mcap::Channel {
            id,
            topic: record.topic,
            schema,
            message_encoding: record.message_encoding,
            metadata: record.metadata,
        };
        self.channels.insert(id, Arc::new(channel));
        Ok(id)
    }

    /// Writes a message to a channel from [`PipelinedWriter::add_channel`]: the hot path, which
    /// only appends to the open chunk (after handing it on if it is full).
    pub fn write_to_known_channel(&mut self, header: &MessageHeader, data: &[u8]) -> Result<()> {
        self.check_live()?;
        let channel = usize::from(header.channel_id);
        let Some(Some(count)) = self.message_counts.get_mut(channel) else {
            return Err(McapError::UnknownChannel(header.sequence, header.channel_id).into());
        };
        *count += 1;
        self.message_bounds = Some(widen(self.message_bounds, header.log_time));
        if let Some(target) = self.chunk_size
            && self.chunk.records.len() as u64 > target
        {
            self.close_chunk()?;
        }
        self.chunk_bounds = Some(widen(self.chunk_bounds, header.log_time));
        let chunk = &mut self.chunk;
        if chunk.indexes.len() <= channel {
            chunk.indexes.resize_with(channel + 1, Vec::new);
        }
        chunk.indexes[channel].push(MessageIndexEntry {
            log_time: header.log_time,
            offset: chunk.records.len() as u64,
        });
        put_message(&mut chunk.records, header, data);
        Ok(())
    }

    /// Writes a metadata record, after the open chunk and every chunk still being sealed.
    pub fn write_metadata(&mut self, metadata: &records::Metadata) -> Result<()> {
        self.check_live()?;
        self.write_out_chunks()?;
        let mut record = Vec::new();
        put(&mut record, op::METADATA, metadata)?;
        let offset = self.out.position;
        self.out.write(&record)?;
        self.metadata_indexes.push(records::MetadataIndex {
            offset,
            length: record.len() as u64,
            name: metadata.name.clone(),
        });
        Ok(())
    }

    /// Writes an attachment, after the open chunk and every chunk still being sealed.
    pub fn attach(&mut self, attachment: &mcap::Attachment<'_>) -> Result<()> {
        self.check_live()?;
        self.write_out_chunks()?;
        let header = records::AttachmentHeader {
            log_time: attachment.log_time,
            create_time: attachment.create_time,
            name: attachment.name.clone(),
            media_type: attachment.media_type.clone(),
        };
        // The CRC covers the whole body before it: header, data length and data.
        let mut body = Vec::with_capacity(attachment.data.len() + 64);
        Cursor::new(&mut body)
            .write_le(&header)
            .map_err(McapError::from)?;
        body.extend_from_slice(&(attachment.data.len() as u64).to_le_bytes());
        body.extend_from_slice(&attachment.data);
        let crc = crc32fast::hash(&body);
        let mut record = Vec::with_capacity(body.len() + 13);
        record.push(op::ATTACHMENT);
        record.extend_from_slice(&(body.len() as u64 + 4).to_le_bytes());
        record.extend_from_slice(&body);
        record.extend_from_slice(&crc.to_le_bytes());
        let offset = self.out.position;
        self.out.write(&record)?;
        self.attachment_indexes.push(records::AttachmentIndex {
            offset,
            length: record.len() as u64,
            log_time: attachment.log_time,
            create_time: attachment.create_time,
            data_size: attachment.data.len() as u64,
            name: attachment.name.clone(),
            media_type: attachment.media_type.clone(),
        });
        Ok(())
    }

    /// Closes the open chunk, waits for every chunk being sealed, writes them and flushes the
    /// stream, so that an interrupted file is readable up to here.
    pub fn flush(&mut self) -> Result<()> {
        self.check_live()?;
        self.write_out_chunks()?;
        self.out.flush()
    }

    /// Writes the remaining chunks, data end, the summary section and the footer, and returns the
    /// summary. Further writes fail with [`SchemaError::WriterFinished`]; a second call returns the
    /// same summary.
    pub fn finish(&mut self) -> Result<Summary> {
        if let Some(summary) = &self.finished {
            return Ok(summary.clone());
        }
        self.check_live()?;
        self.write_out_chunks()?;
        let mut data_end = Vec::new();
        put(
            &mut data_end,
            op::DATA_END,
            &records::DataEnd {
                data_section_crc: self.out.crc.clone().finalize(),
            },
        )?;
        self.out.write(&data_end)?;
        let summary = self.summary();
        let tail = summary_and_footer(&summary, self.out.position)?;
        self.out.write(&tail)?;
        self.out.flush()?;
        self.finished = Some(summary.clone());
        Ok(summary)
    }

    /// Returns the underlying stream. Unless [`PipelinedWriter::finish`] was called first, it does
    /// not hold a complete file.
    pub fn into_inner(mut self) -> Result<W> {
        // Drop then finds the writer failed and writes nothing more.
        self.out.failed = true;
        self.out
            .w
            .take()
            .ok_or_else(|| McapError::AttemptedWriteAfterFailure.into())
    }

    fn summary(&self) -> Summary {
        let channel_message_counts: BTreeMap<u16, u64> = self
            .message_counts
            .iter()
            .enumerate()
            .filter_map(|(id, count)| Some((u16::try_from(id).ok()?, (*count)?)))
            .filter(|(_, count)| *count > 0)
            .collect();
        let (message_start_time, message_end_time) = self.message_bounds.unwrap_or((0, 0));
        let stats = records::Statistics {
            message_count: channel_message_counts.values().sum(),
            schema_count: self.schemas.len() as u16,
            channel_count: self.channels.len() as u32,
            attachment_count: self.attachment_indexes.len() as u32,
            metadata_count: self.metadata_indexes.len() as u32,
            chunk_count: self.chunk_indexes.len() as u32,
            message_start_time,
            message_end_time,
            channel_message_counts,
        };
        Summary {
            stats: Some(stats),
            channels: self.channels.iter().map(|(id, c)| (*id, c.clone())).collect(),
            schemas: self.schemas.iter().map(|(id, s)| (*id, s.clone())).collect(),
            chunk_indexes: self.chunk_indexes.clone(),
            attachment_indexes: self.attachment_indexes.clone(),
            metadata_indexes: self.metadata_indexes.clone(),
        }
    }

    /// Hands the open chunk (if any) to be sealed; writes the chunks already sealed.
    fn close_chunk(&mut self) -> Result<()> {
        if self.chunk.records.is_empty() {
            return Ok(());
        }
        let bounds = self.chunk_bounds.take().unwrap_or((0, 0));
        let next = self.spare.pop().unwrap_or_default();
        let full = std::mem::replace(&mut self.chunk, next);
        let (workers, in_flight) = match &mut self.sealing {
            Sealing::Inline(sealer) => {
                let sealed = sealer.seal(full, bounds);
                return self.write_sealed(sealed);
            }
            Sealing::Workers {
                workers, in_flight, ..
            } => (workers.len(), in_flight.len()),
        };
        // Two chunks per worker: one being sealed, one sealed or waiting to be.
        if in_flight >= 2 * workers {
            self.write_oldest()?;
        }
        if let Sealing::Workers {
            workers,
            next,
            in_flight,
        } = &mut self.sealing
        {
            workers
                .get(*next)
                .and_then(|worker| worker.jobs.as_ref())
                .and_then(|jobs| jobs.send((full, bounds)).ok())
                .ok_or(SchemaError::ChunkWorkerStopped)?;
            in_flight.push_back(*next);
            *next = (*next + 1) % workers.len();
        }
        self.write_ready()
    }

    /// Writes the chunks that are sealed already, oldest first, up to the first that is not.
    fn write_ready(&mut self) -> Result<()> {
        loop {
            let Sealing::Workers {
                workers, in_flight, ..
            } = &mut self.sealing
            else {
                return Ok(());
            };
            let Some(&oldest) = in_flight.front() else {
                return Ok(());
            };
            let done = workers.get(oldest).ok_or(SchemaError::ChunkWorkerStopped)?;
            let sealed = match done.done.try_recv() {
                Ok(sealed) => sealed,
                Err(TryRecvError::Empty) => return Ok(()),
                Err(TryRecvError::Disconnected) => return Err(SchemaError::ChunkWorkerStopped),
            };
            in_flight.pop_front();
            self.write_sealed(sealed)?;
        }
    }

    /// Waits for the oldest chunk being sealed and writes it.
    fn write_oldest(&mut self) -> Result<()> {
        let Sealing::Workers {
            workers, in_flight, ..
        } = &mut self.sealing
        else {
            return Ok(());
        };
        let Some(oldest) = in_flight.pop_front() else {
            return Ok(());
        };
        let sealed = workers
            .get(oldest)
            .and_then(|w| w.done.recv().ok())
            .ok_or(SchemaError::ChunkWorkerStopped)?;
        self.write_sealed(sealed)
    }

    /// Closes the open chunk and writes it and every chunk being sealed, in order.
    fn write_out_chunks(&mut self) -> Result<()> {
        self.close_chunk()?;
        while matches!(&self.sealing, Sealing::Workers { in_flight, .. } if !in_flight.is_empty()) {
            self.write_oldest()?;
        }
        Ok(())
    }

    fn write_sealed(&mut self, sealed: io::Result<Sealed>) -> Result<()> {
        let sealed = match sealed {
            Ok(sealed) => sealed,
            Err(e) => {
                // A chunk that is lost would leave a gap in the file: nothing after it is written.
                self.out.failed = true;
                return Err(McapError::Io(e).into());
            }
        };
        let offset = self.out.position;
        self.out.write_hashed(&sealed.buffers.sealed, &sealed.crc)?;
        let header = sealed.header;
        self.chunk_indexes.push(records::ChunkIndex {
            message_start_time: header.message_start_time,
            message_end_time: header.message_end_time,
            chunk_start_offset: offset,
            chunk_length: sealed.chunk_length,
            message_index_offsets: sealed
                .message_index_offsets
                .into_iter()
                .map(|(channel, at)| (channel, offset + at))
                .collect(),
            message_index_length: sealed.buffers.sealed.len() as u64 - sealed.chunk_length,
            compression: header.compression,
            compressed_size: header.compressed_size,
            uncompressed_size: header.uncompressed_size,
        });
        self.spare.push(sealed.buffers);
        Ok(())
    }
}

impl<W: Write> Drop for PipelinedWriter<W> {
    fn drop(&mut self) {
        let _ = self.finish();
    }
}

/// The stream, where it is, and the CRC of everything written to it so far.
struct Output<W> {
    /// `None` once handed back by [`PipelinedWriter::into_inner`].
    w: Option<W>,
    position: u64,
    crc: crc32fast::Hasher,
    /// A write failed: the file ends somewhere in what it was given, so nothing more is written.
    failed: bool,
}

impl<W: Write> Output<W> {
    fn write(&mut self, bytes: &[u8]) -> Result<()> {
        self.write_raw(bytes)?;
        self.crc.update(bytes);
        Ok(())
    }

    /// Writes bytes whose CRC has been computed already.
    fn write_hashed(&mut self, bytes: &[u8], crc: &crc32fast::Hasher) -> Result<()> {
        self.write_raw(bytes)?;
        self.crc.combine(crc);
        Ok(())
    }

    fn write_raw(&mut self, bytes: &[u8]) -> Result<()> {
        let written = match (&mut self.w, self.failed) {
            (Some(w), false) => w.write_all(bytes),
            _ => return Err(McapError::AttemptedWriteAfterFailure.into()),
        };
        if let Err(e) = written {
            self.failed = true;
            return Err(McapError::Io(e).into());
        }
        self.position += bytes.len() as u64;
        Ok(())
    }

    fn flush(&mut self) -> Result<()> {
        let flushed = match (&mut self.w, self.failed) {
            (Some(w), false) => w.flush(),
            _ => return Err(McapError::AttemptedWriteAfterFailure.into()),
        };
        flushed.map_err(|e| {
            self.failed = true;
            McapError::Io(e).into()
        })
    }
}

/// A chunk's buffers, reused from chunk to chunk.
#[derive(Default)]
struct ChunkBuffers {
    /// The uncompressed records.
    records: Vec<u8>,
    /// Message index entries by channel id.
    indexes: Vec<Vec<MessageIndexEntry>>,
    /// The sealed chunk: the chunk record and its message index records.
    sealed: Vec<u8>,
}

/// A chunk ready to be written.
struct Sealed {
    /// `sealed` holds the records; the others are empty.
    buffers: ChunkBuffers,
    /// The CRC of `buffers.sealed`, to combine into the data section's.
    crc: crc32fast::Hasher,
    header: records::ChunkHeader,
    /// The chunk record's length, opcode and length field included.
    chunk_length: u64,
    /// Where each channel's message index starts, from the start of the chunk record.
    message_index_offsets: BTreeMap<u16, u64>,
}

/// Compresses chunks and computes their CRCs, on whichever thread owns it.
struct Sealer {
    compression: Option<Compression>,
    level: u32,
    /// Kept from chunk to chunk, as mcap's writer keeps it.
    zstd: Option<zstd::stream::raw::Encoder<'static>>,
    compressed: Vec<u8>,
}

impl Sealer {
    fn seal(&mut self, mut buffers: ChunkBuffers, bounds: (u64, u64)) -> io::Result<Sealed> {
        let (name, data): (&str, &[u8]) = match self.compression {
            None => ("", &buffers.records),
            Some(Compression::Zstd) => {
                self.zstd(&buffers.records)?;
                ("zstd", &self.compressed)
            }
            Some(Compression::Lz4) => {
                self.lz4(&buffers.records)?;
                ("lz4", &self.compressed)
            }
        };
        let header = records::ChunkHeader {
            message_start_time: bounds.0,
            message_end_time: bounds.1,
            uncompressed_size: buffers.records.len() as u64,
            uncompressed_crc: crc32fast::hash(&buffers.records),
            compression: name.to_owned(),
            compressed_size: data.len() as u64,
        };
        let sealed = &mut buffers.sealed;
        sealed.clear();
        put_with(sealed, op::CHUNK, |c| {
            c.write_le(&header)?;
            c.write_all(data)?;
            Ok(())
        })
        .map_err(io::Error::other)?;
        let chunk_length = sealed.len() as u64;
        let mut message_index_offsets = BTreeMap::new();
        for (channel_id, entries) in buffers.indexes.iter_mut().enumerate() {
            let Ok(channel_id) = u16::try_from(channel_id) else {
                break;
            };
            if entries.is_empty() {
                continue;
            }
            message_index_offsets.insert(channel_id, sealed.len() as u64);
            let index = records::MessageIndex {
                channel_id,
                records: std::mem::take(entries),
            };
            put(sealed, op::MESSAGE_INDEX, &index).map_err(io::Error::other)?;
            // The allocation goes back for the next chunk's entries.
            *entries = index.records;
            entries.clear();
        }
        let mut crc = crc32fast::Hasher::new();
        crc.update(sealed);
        buffers.records.clear();
        Ok(Sealed {
            buffers,
            crc,
            header,
            chunk_length,
            message_index_offsets,
        })
    }

    /// Compresses `records` into `self.compressed` as one zstd frame, as mcap's writer streams it.
    fn zstd(&mut self, records: &[u8]) -> io::Result<()> {
        use zstd::stream::raw::{Encoder, Operation};
        let encoder = match self.zstd.take() {
            Some(mut encoder) => {
                encoder.reinit()?;
                encoder
            }
            None => Encoder::with_dictionary(self.level as i32, &[])?,
        };
        let mut compressed = std::mem::take(&mut self.compressed);
        compressed.clear();
        let mut writer = zstd::stream::zio::Writer::new(compressed, encoder);
        let written = writer.write_all(records).and_then(|()| writer.finish());
        let (compressed, encoder) = writer.into_inner();
        self.compressed = compressed;
        self.zstd = Some(encoder);
        written
    }

    /// Compresses `records` into `self.compressed` as one lz4 frame, with mcap's writer's settings.
    fn lz4(&mut self, records: &[u8]) -> io::Result<()> {
        let mut compressed = std::mem::take(&mut self.compressed);
        compressed.clear();
        let mut encoder = lz4::EncoderBuilder::new()
            .level(self.level)
            // As mcap's writer: the chunk's CRC already covers the data.
            .block_checksum(lz4::liblz4::BlockChecksum::NoBlockChecksum)
            .build(compressed)?;
        let written = encoder.write_all(records);
        let (compressed, finished) = encoder.finish();
        self.compressed = compressed;
        written.and(finished)
    }
}

/// How chunks are sealed: on the writing thread, or by workers in turn.
enum Sealing {
    Inline(Sealer),
    Workers {
        workers: Vec<Worker>,
        /// The worker the next chunk goes to.
        next: usize,
        /// The worker of each chunk being sealed, oldest first: chunks go round the workers and
        /// come back in the order they went.
        in_flight: VecDeque<usize>,
    },
}

/// A thread that seals the chunks it is sent, in order.
struct Worker {
    /// `None` once dropped, which ends the thread.
    jobs: Option<Sender<(ChunkBuffers, (u64, u64))>>,
    done: Receiver<io::Result<Sealed>>,
    thread: Option<JoinHandle<()>>,
}

impl Worker {
    fn spawn(index: u32, mut sealer: Sealer) -> io::Result<Self> {
        let (jobs, inbox) = mpsc::channel::<(ChunkBuffers, (u64, u64))>();
        let (outbox, done) = mpsc::channel();
        let thread = std::thread::Builder::new()
            .name(format!("mcap-chunk-{index}"))
            .spawn(move || {
                for (buffers, bounds) in inbox {
                    if outbox.send(sealer.seal(buffers, bounds)).is_err() {
                        break;
                    }
                }
            })?;
        Ok(Self {
            jobs: Some(jobs),
            done,
            thread: Some(thread),
        })
    }
}

impl Drop for Worker {
    fn drop(&mut self) {
        self.jobs = None;
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

fn widen(bounds: Option<(u64, u64)>, t: u64) -> (u64, u64) {
    match bounds {
        None => (t, t),
        Some((start, end)) => (start.min(t), end.max(t)),
    }
}

fn len_u32(len: usize) -> binrw::BinResult<u32> {
    u32::try_from(len).map_err(|_| {
        binrw::Error::Io(io::Error::new(
            io::ErrorKind::InvalidInput,
            format!("{len} bytes do not fit a 32-bit length"),
        ))
    })
}

/// Appends a message record: the per-message path, without binrw's per-field calls.
fn put_message(buf: &mut Vec<u8>, header: &MessageHeader, data: &[u8]) {
    const HEADER_LEN: u64 = 2 + 4 + 8 + 8;
    buf.reserve(9 + HEADER_LEN as usize + data.len());
    buf.push(op::MESSAGE);
    buf.extend_from_slice(&(HEADER_LEN + data.len() as u64).to_le_bytes());
    buf.extend_from_slice(&header.channel_id.to_le_bytes());
    buf.extend_from_slice(&header.sequence.to_le_bytes());
    buf.extend_from_slice(&header.log_time.to_le_bytes());
    buf.extend_from_slice(&header.publish_time.to_le_bytes());
    buf.extend_from_slice(data);
}

/// Appends a record: opcode, length, and the body `body` writes.
fn put_with(
    buf: &mut Vec<u8>,
    opcode: u8,
    body: impl FnOnce(&mut Cursor<&mut Vec<u8>>) -> binrw::BinResult<()>,
) -> std::result::Result<(), McapError> {
    let start = buf.len();
    buf.push(opcode);
    buf.extend_from_slice(&[0; 8]);
    let end = buf.len() as u64;
    let mut cursor = Cursor::new(&mut *buf);
    cursor.set_position(end);
    body(&mut cursor)?;
    let len = (buf.len() - start - 9) as u64;
    buf[start + 1..start + 9].copy_from_slice(&len.to_le_bytes());
    Ok(())
}

/// Appends a record whose body is one of mcap's record types.
fn put<T>(buf: &mut Vec<u8>, opcode: u8, record: &T) -> std::result::Result<(), McapError>
where
    T: for<'a> binrw::BinWrite<Args<'a> = ()>,
{
    put_with(buf, opcode, |c| c.write_le(record))
}

/// The summary section from `start` on, the summary offsets, the footer and the closing magic.
fn summary_and_footer(summary: &Summary, start: u64) -> Result<Vec<u8>> {
    let mut buf = Vec::new();
    let mut offsets = Vec::new();
    let mut group = |buf: &mut Vec<u8>, opcode: u8, write: &mut dyn FnMut(&mut Vec<u8>) -> Result<()>| {
        let group_start = buf.len();
        write(buf)?;
        if buf.len() > group_start {
            offsets.push(records::SummaryOffset {
                group_opcode: opcode,
                group_start: start + group_start as u64,
                group_length: (buf.len() - group_start) as u64,
            });
        }
        Ok::<_, SchemaError>(())
    };
    let schemas: BTreeMap<_, _> = summary.schemas.iter().collect();
    group(&mut buf, op::SCHEMA, &mut |buf| {
        for (id, schema) in &schemas {
            let header = records::SchemaHeader {
                id: **id,
                name: schema.name.clone(),
                encoding: schema.encoding.clone(),
            };
            put_with(buf, op::SCHEMA, |c| {
                c.write_le(&header)?;
                c.write_all(&len_u32(schema.data.len())?.to_le_bytes())?;
                c.write_all(&schema.data)?;
                Ok(())
            })?;
        }
        Ok(())
    })?;
    let channels: BTreeMap<_, _> = summary.channels.iter().collect();
    group(&mut buf, op::CHANNEL, &mut |buf| {
        for (id, channel) in &channels {
            let record = records::Channel {
                id: **id,
                schema_id: channel.schema.as_ref().map_or(0, |s| s.id),
                topic: channel.topic.clone(),
                message_encoding: channel.message_encoding.clone(),
                metadata: channel.metadata.clone(),
            };
            put(buf, op::CHANNEL, &record)?;
        }
        Ok(())
    })?;
    group(&mut buf, op::STATISTICS, &mut |buf| {
        Ok(put(
            buf,
            op::STATISTICS,
            &summary.stats.clone().unwrap_or_default(),
        )?)
    })?;
    group(&mut buf, op::CHUNK_INDEX, &mut |buf| {
        for index in &summary.chunk_indexes {
            put(buf, op::CHUNK_INDEX, index)?;
        }
        Ok(())
    })?;
    group(&mut buf, op::ATTACHMENT_INDEX, &mut |buf| {
        for index in &summary.attachment_indexes {
            put(buf, op::ATTACHMENT_INDEX, index)?;
        }
        Ok(())
    })?;
    group(&mut buf, op::METADATA_INDEX, &mut |buf| {
        for index in &summary.metadata_indexes {
            put(buf, op::METADATA_INDEX, index)?;
        }
        Ok(())
    })?;
    let summary_offset_start = start + buf.len() as u64;
    for offset in &offsets {
        put(&mut buf, op::SUMMARY_OFFSET, offset)?;
    }
    // The footer's CRC covers the summary section and the footer up to the CRC itself.
    buf.push(op::FOOTER);
    buf.extend_from_slice(&(8u64 + 8 + 4).to_le_bytes());
    buf.extend_from_slice(&start.to_le_bytes());
    buf.extend_from_slice(&summary_offset_start.to_le_bytes());
    let crc = crc32fast::hash(&buf);
    buf.extend_from_slice(&crc.to_le_bytes());
    buf.extend_from_slice(mcap::MAGIC);
    Ok(buf)
}

#[cfg(test)]
mod tests {
    use std::sync::Mutex;

    use mcap::read::Options;
    use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader, LinearReaderOptions};
    use proptest::prelude::*;

    use super::*;

    /// One step of a test file, after its schemas and channels.
    #[derive(Debug, Clone)]
    enum Step {
        /// A message of `len` bytes on the `channel`-th channel.
        Message {
            channel: usize,
            log_time: u64,
            len: usize,
        },
        Flush,
        Metadata(u8),
        Attachment(usize),
    }

    /// What both writers do, so that one script drives either.
    trait Writes {
        fn add_schema(&mut self, name: &str, encoding: &str, data: &[u8]) -> u16;
        fn add_channel(&mut self, schema: u16, topic: &str, metadata: &BTreeMap<String, String>) -> u16;
        fn message(&mut self, header: &MessageHeader, data: &[u8]);
        fn metadata(&mut self, metadata: &records::Metadata);
        fn attach(&mut self, attachment: &mcap::Attachment<'_>);
        fn flush(&mut self);
        fn finish(&mut self) -> Summary;
    }

    impl<W: Write + std::io::Seek> Writes for mcap::Writer<W> {
        fn add_schema(&mut self, name: &str, encoding: &str, data: &[u8]) -> u16 {
            mcap::Writer::add_schema(self, name, encoding, data).unwrap()
        }
        fn add_channel(&mut self, schema: u16, topic: &str, metadata: &BTreeMap<String, String>) -> u16 {
            mcap::Writer::add_channel(self, schema, topic, "cdr", metadata).unwrap()
        }
        fn message(&mut self, header: &MessageHeader, data: &[u8]) {
            self.write_to_known_channel(header, data).unwrap()
        }
        fn metadata(&mut self, metadata: &records::Metadata) {
            self.write_metadata(metadata).unwrap()
        }
        fn attach(&mut self, attachment: &mcap::Attachment<'_>) {
            mcap::Writer::attach(self, attachment).unwrap()
        }
        fn flush(&mut self) {
            mcap::Writer::flush(self).unwrap()
        }
        fn finish(&mut self) -> Summary {
            mcap::Writer::finish(self).unwrap()
        }
    }

    impl<W: Write> Writes for PipelinedWriter<W> {
        fn add_schema(&mut self, name: &str, encoding: &str, data: &[u8]) -> u16 {
            PipelinedWriter::add_schema(self, name, encoding, data).unwrap()
        }
        fn add_channel(&mut self, schema: u16, topic: &str, metadata: &BTreeMap<String, String>) -> u16 {
            PipelinedWriter::add_channel(self, schema, topic, "cdr", metadata).unwrap()
        }
        fn message(&mut self, header: &MessageHeader, data: &[u8]) {
            self.write_to_known_channel(header, data).unwrap()
        }
        fn metadata(&mut self, metadata: &records::Metadata) {
            self.write_metadata(metadata).unwrap()
        }
        fn attach(&mut self, attachment: &mcap::Attachment<'_>) {
            PipelinedWriter::attach(self, attachment).unwrap()
        }
        fn flush(&mut self) {
            PipelinedWriter::flush(self).unwrap()
        }
        fn finish(&mut self) -> Summary {
            PipelinedWriter::finish(self).unwrap()
        }
    }

    /// Message `i`'s bytes: compressible, but not trivially.
    fn payload(i: usize, len: usize) -> Vec<u8> {
        (0..len).map(|k| (i * 31 + k * 7 + k / 13) as u8).collect()
    }

    /// Two schemas, three channels (one without a schema, one with metadata), then the steps.
    fn play(w: &mut impl Writes, steps: &[Step]) -> Summary {
        let a = w.add_schema("pkg/msg/A", "ros2msg", b"float64 x");
        let b = w.add_schema("pkg/msg/B", "ros2msg", b"string s\nuint8[] d");
        assert_eq!(
            w.add_schema("pkg/msg/A", "ros2msg", b"float64 x"),
            a,
            "same content, same id"
        );
        let tagged = BTreeMap::from([("nullstiff.role".to_owned(), "wrench".to_owned())]);
        let channels = [
            w.add_channel(a, "/a", &BTreeMap::new()),
            w.add_channel(b, "/b", &tagged),
            w.add_channel(0, "/raw", &BTreeMap::new()),
        ];
        assert_eq!(
            w.add_channel(b, "/b", &tagged),
            channels[1],
            "same content, same id"
        );
        for (i, step) in steps.iter().enumerate() {
            match *step {
                Step::Message {
                    channel,
                    log_time,
                    len,
                } => {
                    let header = MessageHeader {
                        channel_id: channels[channel % channels.len()],
                        sequence: i as u32,
                        log_time,
                        publish_time: log_time / 2,
                    };
                    w.message(&header, &payload(i, len));
                }
                Step::Flush => w.flush(),
                Step::Metadata(n) => w.metadata(&records::Metadata {
                    name: format!("meta{n}"),
                    metadata: BTreeMap::from([("n".to_owned(), n.to_string()), ("k".to_owned(), "v".into())]),
                }),
                Step::Attachment(len) => w.attach(&mcap::Attachment {
                    log_time: i as u64,
                    create_time: 7,
                    name: format!("robot_description/{i}.urdf"),
                    media_type: "application/xml".into(),
                    data: payload(i, len).into(),
                }),
            }
        }
        w.finish()
    }

    fn by_mcap(
        steps: &[Step],
        compression: Option<Compression>,
        chunk_size: Option<u64>,
    ) -> (Vec<u8>, Summary) {
        let mut w = mcap::WriteOptions::new()
            .profile("ros2")
            .library("test")
            .compression(compression)
            .chunk_size(chunk_size)
            .compression_threads(0)
            .create(Cursor::new(Vec::new()))
            .unwrap();
        let summary = play(&mut w, steps);
        (w.into_inner().into_inner(), summary)
    }

    fn by_pipelined(
        steps: &[Step],
        compression: Option<Compression>,
        chunk_size: Option<u64>,
        workers: u32,
    ) -> (Vec<u8>, Summary) {
        let mut w = PipelinedOptions::new()
            .profile("ros2")
            .library("test")
            .compression(compression)
            .chunk_size(chunk_size)
            .workers(workers)
            .create(Vec::new())
            .unwrap();
        let summary = play(&mut w, steps);
        (w.into_inner().unwrap(), summary)
    }

    fn compressions() -> impl Strategy<Value = Option<Compression>> {
        prop_oneof![
            Just(None),
            Just(Some(Compression::Zstd)),
            Just(Some(Compression::Lz4))
        ]
    }

    fn steps() -> impl Strategy<Value = Vec<Step>> {
        let step = prop_oneof![
            20 => (0..3usize, 0..10_000u64, 0..300usize)
                .prop_map(|(channel, log_time, len)| Step::Message { channel, log_time, len }),
            1 => Just(Step::Flush),
            1 => any::<u8>().prop_map(Step::Metadata),
            1 => (0..2000usize).prop_map(Step::Attachment),
        ];
        proptest::collection::vec(step, 0..400)
    }

    /// A long file of the lab's shape: many small messages, many chunks, a few flushes.
    fn long_steps() -> Vec<Step> {
        let mut steps = vec![Step::Metadata(1), Step::Attachment(5000)];
        for i in 0..30_000usize {
            steps.push(Step::Message {
                channel: i % 9 / 7 + usize::from(i % 9 == 8),
                log_time: 1_000_000 + i as u64 * 111,
                len: if i % 9 == 7 { 200 } else { 60 },
            });
            if i % 7_000 == 6_999 {
                steps.push(Step::Flush);
            }
        }
        steps.push(Step::Metadata(2));
        steps
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(48))]

        #[test]
        fn the_bytes_are_mcap_writers_bytes(
            steps in steps(),
            compression in compressions(),
            chunk_size in prop_oneof![Just(None), (0..6000u64).prop_map(Some)],
            workers in 0..4u32,
        ) {
            let (expected, expected_summary) = by_mcap(&steps, compression, chunk_size);
            let (bytes, summary) = by_pipelined(&steps, compression, chunk_size, workers);
            prop_assert!(bytes == expected, "{} bytes, mcap's writer {}", bytes.len(), expected.len());
            prop_assert_eq!(summary, expected_summary);
        }
    }

    #[test]
    fn a_long_file_is_mcap_writers_file_with_every_compression_and_worker_count() {
        let steps = long_steps();
        for compression in [Some(Compression::Zstd), None, Some(Compression::Lz4)] {
            let (expected, _) = by_mcap(&steps, compression, Some(16 << 10));
            for workers in [0, 1, 3] {
                let (bytes, _) = by_pipelined(&steps, compression, Some(16 << 10), workers);
                assert!(bytes == expected, "{compression:?}, {workers} workers");
            }
        }
    }

    #[test]
    fn every_record_reads_back_in_order_with_its_crcs_checked() {
        let steps = long_steps();
        let (bytes, summary) = by_pipelined(&steps, Some(Compression::Zstd), Some(16 << 10), 2);

        // Every message, in order, with its channel, stamps and data; chunk CRCs checked.
        let messages: Vec<_> =
            mcap::MessageStream::new_with_options(&bytes, Options::ValidateChunkCrcs.into())
                .unwrap()
                .map(Result::unwrap)
                .collect();
        let written: Vec<_> = steps
            .iter()
            .enumerate()
            .filter_map(|(i, s)| match s {
                Step::Message {
                    channel,
                    log_time,
                    len,
                } => Some((i, *channel, *log_time, *len)),
                _ => None,
            })
            .collect();
        assert_eq!(messages.len(), written.len());
        let topics = ["/a", "/b", "/raw"];
        for (m, (i, channel, log_time, len)) in messages.iter().zip(&written) {
            assert_eq!(m.sequence, *i as u32);
            assert_eq!(m.channel.topic, topics[*channel]);
            assert_eq!((m.log_time, m.publish_time), (*log_time, log_time / 2));
            assert_eq!(*m.data, payload(*i, *len)[..]);
        }
        assert_eq!(messages[0].channel.schema.as_ref().unwrap().name, "pkg/msg/A");
        assert!(messages.iter().any(|m| m.channel.schema.is_none()));

        // The summary section says what finish said, and what is in the file.
        let read = mcap::Summary::read(&bytes).unwrap().unwrap();
        assert_eq!(read, summary);
        let stats = read.stats.as_ref().unwrap();
        assert_eq!(stats.message_count, written.len() as u64);
        assert_eq!(
            stats.channel_message_counts.values().sum::<u64>(),
            written.len() as u64
        );
        assert_eq!(stats.message_start_time, 1_000_000);
        assert_eq!(stats.message_end_time, 1_000_000 + 29_999 * 111);
        assert_eq!((stats.schema_count, stats.channel_count), (2, 3));
        assert_eq!((stats.attachment_count, stats.metadata_count), (1, 2));
        assert!(stats.chunk_count > 20, "{} chunks", stats.chunk_count);
        assert_eq!(read.chunk_indexes.len(), stats.chunk_count as usize);
        let mut through_indexes = 0;
        // mcap's reader takes a chunk without messages (the first: schemas and channels) for a bad index.
        for index in read
            .chunk_indexes
            .iter()
            .filter(|i| !i.message_index_offsets.is_empty())
        {
            for (channel, entries) in read.read_message_indexes(&bytes, index).unwrap() {
                for entry in entries {
                    let m = read.seek_message(&bytes, index, &entry).unwrap();
                    assert_eq!(m.channel.id, channel.id);
                    assert_eq!(m.log_time, entry.log_time);
                    through_indexes += 1;
                }
            }
        }
        assert_eq!(through_indexes, written.len());
        let attachment = mcap::read::attachment(&bytes, &read.attachment_indexes[0]).unwrap();
        assert_eq!(attachment.name, "robot_description/1.urdf");
        assert_eq!(*attachment.data, payload(1, 5000)[..]);
        let names: Vec<_> = read
            .metadata_indexes
            .iter()
            .map(|index| mcap::read::metadata(&bytes, index).unwrap().name)
            .collect();
        assert_eq!(names, ["meta1", "meta2"]);

        // The data section's and the summary section's CRCs, and every chunk's again.
        let mut reader = LinearReader::new_with_options(
            LinearReaderOptions::default()
                .with_validate_chunk_crcs(true)
                .with_validate_data_section_crc(true)
                .with_validate_summary_section_crc(true),
        );
        let mut input = &bytes[..];
        let mut records = 0;
        while let Some(event) = reader.next_event() {
            match event.unwrap() {
                LinearReadEvent::ReadRequest(n) => {
                    let n = n.min(input.len());
                    reader.insert(n).copy_from_slice(&input[..n]);
                    input = &input[n..];
                    reader.notify_read(n);
                }
                LinearReadEvent::Record { .. } => records += 1,
            }
        }
        assert!(records > written.len());
    }

    /// A stream shared with the test, to look at while the writer owns it.
    #[derive(Clone, Default)]
    struct Shared(Arc<Mutex<Vec<u8>>>);

    impl Write for Shared {
        fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
            self.0.lock().unwrap().extend_from_slice(buf);
            Ok(buf.len())
        }
        fn flush(&mut self) -> io::Result<()> {
            Ok(())
        }
    }

    #[test]
    fn chunks_reach_the_stream_while_the_next_ones_fill_and_all_at_a_flush() {
        let shared = Shared::default();
        let mut w = PipelinedOptions::new()
            .chunk_size(Some(4096))
            .workers(1)
            .create(shared.clone())
            .unwrap();
        let channel = w.add_channel(0, "/raw", "cdr", &BTreeMap::new()).unwrap();
        let chunks_written = || {
            crate::records::TopLevel::new(&shared.0.lock().unwrap())
                .map_while(Result::ok)
                .filter(|r| r.opcode == op::CHUNK)
                .count()
        };
        // 100 bytes a message, 4 KiB chunks: 40 chunks.
        for i in 0..1640u32 {
            let header = MessageHeader {
                channel_id: channel,
                sequence: i,
                log_time: u64::from(i),
                publish_time: 0,
            };
            w.write_to_known_channel(&header, &[0u8; 69]).unwrap();
        }
        // At most two chunks are being sealed, and one is open.
        assert!(chunks_written() >= 37, "{} chunks written", chunks_written());
        w.flush().unwrap();
        assert_eq!(chunks_written(), 40);
        assert_eq!(w.finish().unwrap().chunk_indexes.len(), 40);
    }

    /// Takes `budget` bytes, then fails every write.
    struct FullDisk {
        budget: usize,
        written: Vec<u8>,
    }

    impl Write for FullDisk {
        fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
            if self.written.len() + buf.len() > self.budget {
                return Err(io::Error::other("disk full"));
            }
            self.written.extend_from_slice(buf);
            Ok(buf.len())
        }
        fn flush(&mut self) -> io::Result<()> {
            Ok(())
        }
    }

    #[test]
    fn a_failed_write_is_reported_once_and_then_every_call_refuses() {
        for workers in [0, 1, 2] {
            let mut w = PipelinedOptions::new()
                .chunk_size(Some(1024))
                .workers(workers)
                .create(FullDisk {
                    budget: 5000,
                    written: Vec::new(),
                })
                .unwrap();
            let channel = w.add_channel(0, "/raw", "cdr", &BTreeMap::new()).unwrap();
            let header = |i: u32| MessageHeader {
                channel_id: channel,
                sequence: i,
                log_time: u64::from(i),
                publish_time: 0,
            };
            let failed = (0..10_000)
                .map(|i| w.write_to_known_channel(&header(i), &payload(i as usize, 50)))
                .find_map(Result::err)
                .or_else(|| w.flush().err());
            assert!(
                matches!(failed, Some(SchemaError::Mcap(McapError::Io(_)))),
                "{workers} workers: {failed:?}"
            );
            assert!(matches!(
                w.write_to_known_channel(&header(0), b"x"),
                Err(SchemaError::Mcap(McapError::AttemptedWriteAfterFailure))
            ));
            assert!(w.flush().is_err());
            assert!(w.finish().is_err());
            let disk = w.into_inner().unwrap();
            assert!(disk.written.len() <= 5000);
        }
    }

    #[test]
    fn unknown_ids_and_writes_after_finish_are_errors() {
        let mut w = PipelinedOptions::new().create(Vec::new()).unwrap();
        assert!(matches!(
            w.add_channel(3, "/a", "cdr", &BTreeMap::new()),
            Err(SchemaError::Mcap(McapError::UnknownSchema(_, 3)))
        ));
        let header = MessageHeader {
            channel_id: 1,
            sequence: 9,
            log_time: 0,
            publish_time: 0,
        };
        assert!(matches!(
            w.write_to_known_channel(&header, b""),
            Err(SchemaError::Mcap(McapError::UnknownChannel(9, 1)))
        ));
        let first = w.finish().unwrap();
        assert_eq!(w.finish().unwrap(), first);
        assert!(matches!(w.flush(), Err(SchemaError::WriterFinished)));
        let bytes = w.into_inner().unwrap();
        assert!(mcap::Summary::read(&bytes).unwrap().is_some());
    }
}
