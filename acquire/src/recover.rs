//! `acquire recover IN OUT`: salvages a truncated or damaged recording into a valid, indexed file.
//!
//! The input is walked record by record (not with a reader that stops at the first error):
//!
//! * a chunk whose contents fail to decompress or whose CRC does not match is skipped whole, counted,
//!   and reading goes on after it (its length field is still good);
//! * where a length field itself is broken, the walk resynchronises on the next offset that holds a
//!   plausible record (a chunk header with a known compression, a metadata record, ...) that parses;
//! * the tail after the last complete record (the chunk a crash interrupted) is skipped and counted.
//!
//! Schemas, channels, messages (with their stamps and sequence numbers), metadata records and
//! attachments are copied into a new file with zstd chunks and a summary section. A recording that
//! lacks the recorder's `nullstiff.recorder_summary` (it was killed) gets one built from what was
//! salvaged, with `stop_reason` `recovered`, and every output gets a `nullstiff.recovery` record
//! saying what was kept.

use std::collections::{BTreeMap, HashMap};
use std::io::{BufWriter, Seek, Write};
use std::path::Path;

use mcap::records::{self, MessageHeader, Record, op};
use nullstiff_schemas::Role;
use nullstiff_schemas::metadata::{RECORDER_SUMMARY_RECORD, RecorderSummary};
use nullstiff_schemas::records::{
    RECORD_PREFIX_LEN, RecordError, chunk_records, parse_record, record_length_limit,
};
use nullstiff_schemas::ros::{AnyMessage, RecorderStats, decode_any};
use serde::Serialize;

use crate::error::{AcquireError, Result, io_error};
use crate::stop::StopReason;

/// Name of the metadata record recovery adds.
pub const RECOVERY_RECORD: &str = "nullstiff.recovery";

/// What a recovery kept and skipped.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize)]
pub struct RecoverReport {
    /// Messages copied.
    pub messages: u64,
    /// Messages copied per topic.
    pub per_topic: BTreeMap<String, u64>,
    /// Chunks copied.
    pub chunks: u64,
    /// Chunks skipped because their contents were damaged.
    pub damaged_chunks: u64,
    /// Bytes that belonged to no readable record (damaged regions and the interrupted tail).
    pub skipped_bytes: u64,
    /// Messages whose channel was never defined in a readable part of the file.
    pub orphaned_messages: u64,
    /// Metadata records copied.
    pub metadata_records: u64,
    /// Attachments copied.
    pub attachments: u64,
    /// Whether the input reached its data end (it was finished, recovery only re-indexed it).
    pub complete: bool,
    /// Log time (ns) of the newest message kept.
    pub last_log_ns: u64,
}

impl RecoverReport {
    /// The line `acquire recover` prints for `input` salvaged into `output`, or with `json` the
    /// report as a JSON object.
    pub fn print(&self, out: &mut dyn Write, input: &Path, output: &Path, json: bool) -> std::io::Result<()> {
        if json {
            writeln!(out, "{}", serde_json::to_string_pretty(self).unwrap_or_default())
        } else {
            writeln!(
                out,
                "recovered {} into {}: {self}",
                input.display(),
                output.display()
            )
        }
    }
}

impl std::fmt::Display for RecoverReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "kept {} messages in {} chunks ({}), {} damaged chunks skipped, {} bytes skipped, {} orphaned, {} metadata records, {} attachments{}",
            self.messages,
            self.chunks,
            self.per_topic
                .iter()
                .map(|(t, n)| format!("{t} {n}"))
                .collect::<Vec<_>>()
                .join(", "),
            self.damaged_chunks,
            self.skipped_bytes,
            self.orphaned_messages,
            self.metadata_records,
            self.attachments,
            if self.complete {
                "; the input was complete"
            } else {
                ""
            }
        )
    }
}

/// Recovers `input` into `output`, which must not exist unless `force` is given, and must not be
/// `input` itself. The copy is written beside `output` under a temporary name, synced, and renamed
/// into place only once it is complete, so a failed or interrupted recovery leaves nothing
/// half-written.
pub fn recover(input: &Path, output: &Path, force: bool) -> Result<RecoverReport> {
    if let (Ok(a), Ok(b)) = (std::fs::metadata(input), std::fs::metadata(output)) {
        use std::os::unix::fs::MetadataExt;
        if (a.dev(), a.ino()) == (b.dev(), b.ino()) {
            return Err(AcquireError::RecoverInPlace {
                path: output.to_path_buf(),
            });
        }
    }
    if !force && output.exists() {
        return Err(AcquireError::OutputExists {
            path: output.to_path_buf(),
        });
    }
    let bytes = std::fs::read(input).map_err(io_error("read", input))?;
    if bytes.len() < mcap::MAGIC.len() || &bytes[..mcap::MAGIC.len()] != mcap::MAGIC {
        return Err(AcquireError::NotMcap {
            path: input.to_path_buf(),
            len: bytes.len(),
        });
    }
    let dir = match output.parent() {
        Some(parent) if !parent.as_os_str().is_empty() => parent,
        _ => Path::new("."),
    };
    let file = tempfile::Builder::new()
        .prefix(".recover-")
        .suffix(".mcap.part")
        .tempfile_in(dir)
        .map_err(io_error("create", output))?;
    let mut out = BufWriter::new(file);
    let report = recover_bytes(&bytes, &mut out)?;
    if report.messages == 0 {
        return Err(AcquireError::NothingRecovered {
            path: input.to_path_buf(),
            damaged: report.damaged_chunks as usize,
            skipped_bytes: report.skipped_bytes,
        });
    }
    let file = out
        .into_inner()
        .map_err(|e| io_error("write", output)(e.into_error()))?;
    file.as_file().sync_all().map_err(io_error("sync", output))?;
    // Without --force, a file that appeared meanwhile is still not replaced.
    let persisted = if force {
        file.persist(output)
    } else {
        file.persist_noclobber(output)
    };
    persisted.map_err(|e| match e.error.kind() {
        std::io::ErrorKind::AlreadyExists => AcquireError::OutputExists {
            path: output.to_path_buf(),
        },
        _ => io_error("rename into", output)(e.error),
    })?;
    Ok(report)
}

struct SchemaDef {
    name: String,
    encoding: String,
    data: Vec<u8>,
}

/// The output side: mirrors the input's schemas and channels under the ids the writer gives them.
struct Copier<W: Write + Seek> {
    writer: mcap::Writer<W>,
    schemas: HashMap<u16, SchemaDef>,
    channels: HashMap<u16, records::Channel>,
    out_schemas: HashMap<u16, u16>,
    out_channels: HashMap<u16, (u16, String, Option<Role>)>,
    summary: Option<records::Metadata>,
    last_stats: Option<RecorderStats>,
    report: RecoverReport,
}

impl<W: Write + Seek> Copier<W> {
    fn out_channel(&mut self, src: u16) -> Result<Option<(u16, String, Option<Role>)>> {
        if let Some(c) = self.out_channels.get(&src) {
            return Ok(Some(c.clone()));
        }
        let Some(channel) = self.channels.get(&src).cloned() else {
            return Ok(None);
        };
        let (schema_id, role) = if channel.schema_id == 0 {
            (0, None)
        } else if let Some(&id) = self.out_schemas.get(&channel.schema_id) {
            let role = self
                .schemas
                .get(&channel.schema_id)
                .and_then(|s| Role::from_schema_name(&s.name));
            (id, role)
        } else {
            let Some(schema) = self.schemas.get(&channel.schema_id) else {
                return Ok(None);
            };
            let id = self
                .writer
                .add_schema(&schema.name, &schema.encoding, &schema.data)?;
            self.out_schemas.insert(channel.schema_id, id);
            (id, Role::from_schema_name(&schema.name))
        };
        let id = self.writer.add_channel(
            schema_id,
            &channel.topic,
            &channel.message_encoding,
            &channel.metadata,
        )?;
        let entry = (id, channel.topic.clone(), role);
        self.out_channels.insert(src, entry.clone());
        Ok(Some(entry))
    }

    fn message(&mut self, header: MessageHeader, data: &[u8]) -> Result<()> {
        let Some((channel_id, topic, role)) = self.out_channel(header.channel_id)? else {
            self.report.orphaned_messages += 1;
            return Ok(());
        };
        self.writer
            .write_to_known_channel(&MessageHeader { channel_id, ..header }, data)?;
        self.report.messages += 1;
        *self.report.per_topic.entry(topic).or_default() += 1;
        self.report.last_log_ns = self.report.last_log_ns.max(header.log_time);
        if role == Some(Role::RecorderStats)
            && let Ok(AnyMessage::RecorderStats(stats)) = decode_any(Role::RecorderStats.ros_type(), data)
        {
            self.last_stats = Some(stats);
        }
        Ok(())
    }

    /// Schema, channel and message records, from the data section or a chunk.
    fn content(&mut self, record: Record<'_>) -> Result<()> {
        match record {
            Record::Schema { header, data } => {
                self.schemas.entry(header.id).or_insert(SchemaDef {
                    name: header.name,
                    encoding: header.encoding,
                    data: data.into_owned(),
                });
            }
            Record::Channel(channel) => {
                self.channels.entry(channel.id).or_insert(channel);
            }
            Record::Message { header, data } => self.message(header, &data)?,
            _ => {}
        }
        Ok(())
    }

    fn chunk(&mut self, body: &[u8], limit: usize) -> Result<()> {
        // Read the whole chunk first: a damaged one (bad compression stream, CRC, a malformed record)
        // is dropped whole, since records before the point of failure are not known to be intact.
        let mut records = Vec::new();
        let read = chunk_records(body, limit, |record| {
            records.push(record.into_owned());
            Ok::<_, RecordError>(())
        });
        match read {
            Ok(()) => {
                self.report.chunks += 1;
                for record in records {
                    self.content(record)?;
                }
            }
            Err(_) => self.report.damaged_chunks += 1,
        }
        Ok(())
    }
}

/// Whether `body` starts like a chunk record's: known compression and self-consistent lengths.
fn looks_like_chunk(body: &[u8]) -> bool {
    let read_u32 = |at: usize| {
        body.get(at..at + 4)
            .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    };
    let Some(name_len) = read_u32(28) else {
        return false;
    };
    let name_len = name_len as usize;
    if name_len > 4 {
        return false;
    }
    let name = body.get(32..32 + name_len);
    if !matches!(name, Some(b"" | b"zstd" | b"lz4")) {
        return false;
    }
    let at = 32 + name_len;
    let Some(records_len) = body
        .get(at..at + 8)
        .map(|b| u64::from_le_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]))
    else {
        return false;
    };
    records_len == (body.len() - at - 8) as u64
}

/// How a record is looked for: where the walk expects one, or anywhere while resynchronising, where
/// it must also look right and the bytes its parse reads come out of a budget.
enum Lookup<'b> {
    Expected,
    Resync { budget: &'b mut usize },
}

/// The record at `pos` (opcode, body, parsed), if it is whole, parses, and (for a resync) looks right.
fn record_at<'a>(bytes: &'a [u8], pos: usize, lookup: Lookup<'_>) -> Option<(u8, &'a [u8], Record<'a>)> {
    let opcode = *bytes.get(pos)?;
    let len_bytes = bytes.get(pos + 1..pos + 9)?;
    let len = u64::from_le_bytes(len_bytes.try_into().ok()?);
    let start = pos + 9;
    let end = start.checked_add(usize::try_from(len).ok()?)?;
    let body = bytes.get(start..end)?;
    if !(op::HEADER..=op::DATA_END).contains(&opcode) {
        return None;
    }
    if let Lookup::Resync { budget } = lookup {
        // Data End is never a place to resume: 13 bytes that look like one would end the salvage.
        let plausible = match opcode {
            op::CHUNK => looks_like_chunk(body),
            op::METADATA | op::ATTACHMENT | op::MESSAGE_INDEX => true,
            _ => false,
        };
        // Parsing a candidate reads its whole claimed body (an attachment's CRC, a metadata map).
        // Crafted bytes can make every offset a candidate that claims the rest of the file; the
        // budget keeps the whole resynchronisation linear in the file size.
        if !plausible || *budget < body.len() {
            return None;
        }
        *budget -= body.len();
    }
    let record = parse_record(opcode, body).ok()?;
    Some((opcode, body, record))
}

/// Recovers an in-memory file into `w`.
pub fn recover_bytes<W: Write + Seek>(bytes: &[u8], w: W) -> Result<RecoverReport> {
    let mut profile = String::new();
    if let Some((_, _, Record::Header(header))) = record_at(bytes, mcap::MAGIC.len(), Lookup::Expected) {
        profile = header.profile;
    }
    let writer = mcap::WriteOptions::new()
        .profile(profile)
        .library(concat!(
            "nullstiff-acquire/",
            env!("CARGO_PKG_VERSION"),
            " recover"
        ))
        .compression(Some(mcap::Compression::Zstd))
        .create(w)?;
    let mut copier = Copier {
        writer,
        schemas: HashMap::new(),
        channels: HashMap::new(),
        out_schemas: HashMap::new(),
        out_channels: HashMap::new(),
        summary: None,
        last_stats: None,
        report: RecoverReport::default(),
    };

    let limit = record_length_limit(bytes.len());
    let mut budget = bytes.len().saturating_mul(2);
    let mut data_end = false;
    let mut pos = mcap::MAGIC.len();
    while pos < bytes.len() {
        let Some((opcode, body, record)) = record_at(bytes, pos, Lookup::Expected) else {
            // Broken here: find the next plausible record, or give up on the tail.
            let next = (pos + 1..bytes.len())
                .find(|&p| record_at(bytes, p, Lookup::Resync { budget: &mut budget }).is_some());
            let resume = next.unwrap_or(bytes.len());
            copier.report.skipped_bytes += (resume - pos) as u64;
            pos = resume;
            continue;
        };
        pos += RECORD_PREFIX_LEN + body.len();
        if opcode == op::CHUNK {
            copier.chunk(body, limit)?;
            continue;
        }
        match record {
            Record::Attachment { header, data, .. } => {
                copier.writer.attach(&mcap::Attachment {
                    log_time: header.log_time,
                    create_time: header.create_time,
                    name: header.name,
                    media_type: header.media_type,
                    data,
                })?;
                copier.report.attachments += 1;
            }
            Record::Metadata(m) if m.name == RECORDER_SUMMARY_RECORD => copier.summary = Some(m),
            Record::Metadata(m) => {
                copier.writer.write_metadata(&m)?;
                copier.report.metadata_records += 1;
            }
            // Data End may be a few bytes that happen to look like one: walk on (the summary
            // section after a real one holds nothing that is copied twice), up to the footer.
            Record::DataEnd(_) => data_end = true,
            Record::Footer(_) => break,
            record => copier.content(record)?,
        }
    }
    // Complete means nothing was lost on the way, not only that a Data End was met.
    copier.report.complete =
        data_end && copier.report.skipped_bytes == 0 && copier.report.damaged_chunks == 0;

    let summary = match copier.summary.take() {
        Some(summary) => summary,
        None => synthesized_summary(&copier)?,
    };
    copier.writer.write_metadata(&summary)?;
    copier.report.metadata_records += 1;
    let mut recovery = BTreeMap::new();
    recovery.insert(
        "report".to_owned(),
        serde_json::to_string(&copier.report).unwrap_or_default(),
    );
    copier.writer.write_metadata(&records::Metadata {
        name: RECOVERY_RECORD.to_owned(),
        metadata: recovery,
    })?;
    copier.writer.finish()?;
    Ok(copier.report)
}

/// A summary record for a file that has none: counters from the last salvaged stats message, with
/// `received` set to what was actually kept.
fn synthesized_summary<W: Write + Seek>(copier: &Copier<W>) -> Result<records::Metadata> {
    let mut topics = match &copier.last_stats {
        Some(stats) => stats.to_topics()?,
        None => Vec::new(),
    };
    for (topic, &count) in &copier.report.per_topic {
        if topic == Role::RecorderStats.default_topic() {
            continue;
        }
        match topics.iter_mut().find(|t| &t.topic == topic) {
            Some(t) => t.received = count,
            None => topics.push(nullstiff_schemas::ros::TopicStats {
                topic: topic.clone(),
                received: count,
                ..Default::default()
            }),
        }
    }
    let summary = RecorderSummary {
        topics,
        stop_reason: StopReason::Recovered.as_str().into(),
    };
    Ok(records::Metadata {
        name: RECORDER_SUMMARY_RECORD.to_owned(),
        metadata: summary.to_map()?,
    })
}

#[cfg(test)]
mod tests {
    use std::io::Cursor;

    use nullstiff_schemas::file::TrialWriterOptions;
    use nullstiff_schemas::live::WrenchSample;

    use super::*;

    #[test]
    fn recovery_never_writes_over_its_input_or_an_existing_file_unless_forced() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("trial.mcap");
        let (bytes, starts) = trial(3);
        let cut = &bytes[..starts[3] + 40];
        std::fs::write(&path, cut).unwrap();
        let err = recover(&path, &path, true).unwrap_err();
        assert!(matches!(err, AcquireError::RecoverInPlace { .. }), "{err}");
        let link = dir.path().join("link.mcap");
        std::fs::hard_link(&path, &link).unwrap();
        let err = recover(&path, &link, true).unwrap_err();
        assert!(matches!(err, AcquireError::RecoverInPlace { .. }), "{err}");
        assert_eq!(std::fs::read(&path).unwrap(), cut);

        let existing = dir.path().join("existing.mcap");
        std::fs::write(&existing, b"keep me").unwrap();
        let err = recover(&path, &existing, false).unwrap_err();
        assert!(matches!(err, AcquireError::OutputExists { .. }), "{err}");
        assert_eq!(std::fs::read(&existing).unwrap(), b"keep me");
        let report = recover(&path, &existing, true).unwrap();
        assert_eq!(report.messages, 20);
        assert!(
            mcap::Summary::read(&std::fs::read(&existing).unwrap())
                .unwrap()
                .is_some()
        );
    }

    #[test]
    fn a_failed_recovery_leaves_nothing_behind() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("trial.mcap");
        // The magic and then garbage: no message to recover.
        let mut bytes = mcap::MAGIC.to_vec();
        bytes.extend_from_slice(&[0xAB; 64]);
        std::fs::write(&path, &bytes).unwrap();
        let out = dir.path().join("fixed.mcap");
        let err = recover(&path, &out, false).unwrap_err();
        assert!(matches!(err, AcquireError::NothingRecovered { .. }), "{err}");
        // Neither the output nor a temporary file is left behind.
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    /// A trial file with `chunks` flushed chunks of 10 wrench samples each, and where each chunk starts.
    fn trial(chunks: u64) -> (Vec<u8>, Vec<usize>) {
        let mut w = TrialWriterOptions::new().create(Cursor::new(Vec::new())).unwrap();
        let mut starts = Vec::new();
        w.flush().unwrap();
        for c in 0..chunks {
            for i in 0..10 {
                let seq = c * 10 + i;
                let s = WrenchSample::new(1_000 + seq, seq, "ft", [seq as f64, 0.0, 0.0], [0.0; 3]).unwrap();
                w.write_sample(&s, 2_000 + seq).unwrap();
            }
            w.flush().unwrap();
        }
        let inner = w.into_inner().unwrap();
        let bytes = inner.into_inner();
        // Find chunk records by walking the top level.
        let mut pos = 8;
        while let Some((opcode, body, _)) = record_at(&bytes, pos, Lookup::Expected) {
            if opcode == op::CHUNK {
                starts.push(pos);
            }
            pos += 9 + body.len();
        }
        (bytes, starts)
    }

    fn sequences(bytes: &[u8]) -> Vec<u32> {
        mcap::MessageStream::new(bytes)
            .unwrap()
            .map(|m| m.unwrap())
            .filter(|m| m.channel.topic == "/wrench")
            .map(|m| m.sequence)
            .collect()
    }

    #[test]
    fn a_truncated_file_keeps_every_whole_chunk() {
        let (bytes, starts) = trial(3);
        // The first chunk holds the schemas and channels, then one per flush.
        assert_eq!(starts.len(), 4);
        // Cut in the middle of the last chunk.
        let cut = &bytes[..starts[3] + 40];
        let mut out = Cursor::new(Vec::new());
        let report = recover_bytes(cut, &mut out).unwrap();
        assert_eq!(report.per_topic["/wrench"], 20);
        assert!(!report.complete);
        assert!(report.skipped_bytes > 0);
        let out = out.into_inner();
        assert!(mcap::Summary::read(&out).unwrap().is_some(), "indexed");
        assert_eq!(sequences(&out), (0..20).collect::<Vec<_>>());
        let extras = nullstiff_schemas::file::read_extras(&out).unwrap();
        let summary = extras.recorder_summary().unwrap().unwrap();
        assert_eq!(summary.stop_reason, "recovered");
        assert!(extras.metadata.contains_key(RECOVERY_RECORD));
    }

    #[test]
    fn a_file_cut_anywhere_keeps_exactly_the_chunks_before_the_cut() {
        // Written as the recorder writes: chunks compressed on a worker, a flush per chunk.
        let (bytes, starts) = trial(4);
        let chunk_end = |start: usize| {
            let len = u64::from_le_bytes(bytes[start + 1..start + 9].try_into().unwrap());
            start + 9 + len as usize
        };
        // The first chunk holds the schemas and channels, each later one 10 wrenches.
        let ends: Vec<usize> = starts[1..].iter().map(|&s| chunk_end(s)).collect();
        for cut in (mcap::MAGIC.len()..bytes.len()).step_by(7).chain([bytes.len()]) {
            let whole = ends.iter().filter(|&&end| end <= cut).count() as u32;
            let mut out = Cursor::new(Vec::new());
            let report = recover_bytes(&bytes[..cut], &mut out).unwrap();
            let expected: Vec<u32> = (0..whole * 10).collect();
            if whole == 0 {
                assert_eq!(report.messages, 0, "cut at {cut}");
                continue;
            }
            let out = out.into_inner();
            assert_eq!(sequences(&out), expected, "cut at {cut} of {}", bytes.len());
            assert!(
                mcap::Summary::read(&out).unwrap().is_some(),
                "cut at {cut}: indexed"
            );
        }
    }

    #[test]
    fn a_damaged_chunk_is_skipped_and_reading_goes_on() {
        let (mut bytes, starts) = trial(3);
        // Corrupt the compressed contents of the second message chunk, keep its length intact.
        let i = starts[2] + 9 + 60;
        for b in &mut bytes[i..i + 16] {
            *b ^= 0x5a;
        }
        let report = recover_bytes(&bytes, Cursor::new(Vec::new())).unwrap();
        assert_eq!(report.damaged_chunks, 1);
        assert_eq!(report.per_topic["/wrench"], 20);

        // Break the length field of the second message chunk: the walk resynchronises on the third.
        let (mut bytes, starts) = trial(3);
        bytes[starts[2] + 1..starts[2] + 9].copy_from_slice(&u64::MAX.to_le_bytes());
        let mut out = Cursor::new(Vec::new());
        let report = recover_bytes(&bytes, &mut out).unwrap();
        assert_eq!(report.per_topic["/wrench"], 20);
        let seqs = sequences(&out.into_inner());
        assert_eq!(seqs[..10], (0..10).collect::<Vec<_>>()[..]);
        assert_eq!(seqs[10..], (20..30).collect::<Vec<_>>()[..]);
        assert!(!report.complete, "a file that had damage is never complete");
    }

    #[test]
    fn bytes_that_look_like_data_end_in_a_damaged_region_do_not_end_the_salvage() {
        let (bytes, starts) = trial(3);
        // Garbage with a Data End pattern (opcode, length 4, CRC) in place of the second message chunk.
        let mut crafted = bytes[..starts[2]].to_vec();
        crafted.extend_from_slice(&[0xEE; 7]);
        crafted.push(op::DATA_END);
        crafted.extend_from_slice(&4u64.to_le_bytes());
        crafted.extend_from_slice(&[0; 4]);
        crafted.extend_from_slice(&bytes[starts[3]..]);
        let report = recover_bytes(&crafted, Cursor::new(Vec::new())).unwrap();
        assert_eq!(report.per_topic["/wrench"], 20);
        assert!(!report.complete);
        assert!(report.skipped_bytes >= 20);
    }

    #[test]
    fn an_attachment_shorter_than_its_header_is_skipped_not_a_panic() {
        let (bytes, starts) = trial(2);
        let mut crafted = bytes[..starts[2]].to_vec();
        crafted.push(op::ATTACHMENT);
        crafted.extend_from_slice(&32u64.to_le_bytes());
        crafted.extend_from_slice(&[0; 32]);
        crafted.extend_from_slice(&bytes[starts[2]..]);
        let report = recover_bytes(&crafted, Cursor::new(Vec::new())).unwrap();
        assert_eq!(report.per_topic["/wrench"], 20);
        assert_eq!(report.attachments, 0);
    }

    #[test]
    fn resynchronising_over_crafted_candidates_is_linear() {
        // Every offset holds a metadata opcode whose length claims the rest of the file: parsing each
        // candidate in full would read the rest of the file at every offset (about 2^35 bytes here).
        let (bytes, _) = trial(1);
        let mut crafted = bytes[..8].to_vec();
        let n = 1 << 18;
        for i in 0..n {
            let remaining = (n - i) * 9;
            crafted.push(op::METADATA);
            crafted.extend_from_slice(&(remaining as u64 - 9).to_le_bytes());
        }
        crafted.extend_from_slice(&bytes[8..]);
        let start = std::time::Instant::now();
        let report = recover_bytes(&crafted, Cursor::new(Vec::new())).unwrap();
        assert!(!report.complete);
        // Generous for a shared machine; the quadratic walk took minutes.
        assert!(
            start.elapsed() < std::time::Duration::from_secs(20),
            "{:?}",
            start.elapsed()
        );
    }
}
