//! An indexed recording read posture by posture: chunks are read from their offsets, decompressed and
//! decoded on every core, handed on in file order, and cut into postures at the trial events, or
//! without them at the stationary clusters of the joints ([`Stationary`], the whole-file path's own).
//! A posture's rows are lent out as the [`Streams`] it is aligned from, and then dropped, so memory
//! grows with the longest posture, not with the file.
//!
//! The stream gives the rows the whole-file reader would give, and only for files where it can be
//! sure of that: indexed, every chunk whole, every stream in stamp order with stamps and finite values,
//! the trial events in order. Anything else is [`Streamed::Irregular`], and the caller reads the whole
//! file, which handles all of it.

use std::fs::File;
use std::os::unix::fs::FileExt;
use std::path::Path;
use std::sync::mpsc;

use mcap::records::{Record, op};
use nullstiff_schemas::Role;
use nullstiff_schemas::file::FileExtras;
use nullstiff_schemas::records::{
    ChunkDecoder, FOOTER_TAIL_LEN, RECORD_PREFIX_LEN, TopLevel, message_index_is_whole, parse_record,
    record_length_limit, summary_start,
};

use super::frames::{Columns, decode_warnings};
use super::topics::{Channels, TopicMap};
use super::walk::{ChannelCounts, Decoded, decode_chunk};
use crate::columns::{DISPLACEMENT_M, POSITION_M};
use crate::error::{AnalyzeError, Result};
use crate::segment::{
    DeflectionScan, EventWindow, SegmentOptions, Stationary, Streams, automatic_thresholds, event_postures,
    joint_step,
};
use crate::topic::TopicInfo;

/// Chunks decoded ahead of the posture cutter, per worker: the decoders go on while the cutter
/// aligns and segments a posture and waits for the fitter to take it. A chunk's rows are about
/// 250 KB.
const AHEAD_PER_WORKER: usize = 32;

/// How a streamed posture's load steps are found.
#[derive(Debug, Clone, PartialEq)]
pub enum PostureWindows {
    /// By the trial events: posture `index` of the events, with these windows.
    Events {
        /// The posture's index in the trial events.
        index: usize,
        /// Its load steps.
        windows: Vec<EventWindow>,
    },
    /// By the force magnitude over all its rows (automatic segmentation): the postures are numbered
    /// in order of those that have load plateaus.
    Automatic,
}

/// How the stream finds the postures.
#[derive(Debug, Clone, Copy)]
pub enum StreamSegmentation {
    /// By the trial events.
    Events,
    /// By the joints' motion: thresholds as [`crate::segment::SegmentOptions`] gives them.
    Automatic(SegmentOptions),
}

/// One posture of the trial: how its load steps are found, and its rows, lent while it is handed out.
#[derive(Debug)]
pub struct PostureRows<'a> {
    /// Its load steps.
    pub windows: PostureWindows,
    /// Its wrench rows (those within its windows, at least one), and tracker and joint rows that
    /// hold every row nearest to them.
    pub streams: Streams<'a>,
}

/// What the stream found besides the postures.
#[derive(Debug)]
pub struct StreamEnd {
    /// Messages decoded with a warning (as [`super::Recording::warnings`]).
    pub warnings: Vec<String>,
    /// Every topic of the file with its message count.
    pub topics: Vec<TopicInfo>,
    /// The file's metadata records and attachments.
    pub extras: FileExtras,
    /// The most rows (of all streams) held at once: what the memory grows with.
    pub peak_rows: usize,
}

/// How a stream ended.
#[derive(Debug)]
pub enum Streamed {
    /// Every posture was handed out.
    Done(StreamEnd),
    /// The file is not one the stream can be sure of (see the module's text): read it whole.
    Irregular(String),
}

/// An indexed recording, opened for streaming.
#[derive(Debug)]
pub struct PostureStream {
    file: File,
    /// The file's length when opened.
    len: u64,
    path: String,
    limit: usize,
    /// Offset and length of each chunk record, in file order.
    chunks: Vec<(u64, u64)>,
    channels: Channels,
    extras: FileExtras,
    /// Chunks after which the records up to the next chunk were walked when opening.
    gaps_walked: usize,
    /// Messages the summary counts, per channel and in all.
    counts: std::collections::BTreeMap<u16, u64>,
    messages: u64,
    tracker: Role,
    has_events: bool,
}

/// Reads `len` bytes at `offset` of `file` (of `file_len` bytes), if it has them and they are at
/// most `limit`.
fn read_at(file: &File, file_len: u64, offset: u64, len: u64, limit: usize) -> Option<Vec<u8>> {
    let mut buf = Vec::new();
    read_into(file, file_len, offset, len, limit, &mut buf)?;
    Some(buf)
}

/// [`read_at`] into `buf`, which keeps its allocation from one read to the next.
fn read_into(
    file: &File,
    file_len: u64,
    offset: u64,
    len: u64,
    limit: usize,
    buf: &mut Vec<u8>,
) -> Option<()> {
    if offset.checked_add(len)? > file_len {
        return None;
    }
    let len = usize::try_from(len).ok().filter(|&n| n <= limit)?;
    buf.resize(len, 0);
    file.read_exact_at(buf, offset).ok()
}

/// Whether the records between two chunks are message indexes only, each whole as the whole-file
/// walk parses it. A file's message indexes are a quarter of it, so the decoder threads check them
/// beside their chunks; anything else between chunks (metadata, attachments, schemas) makes the file
/// the whole-file reader's, which takes it in file order.
fn indexes_only(gap: &[u8]) -> bool {
    TopLevel::section(gap)
        .all(|raw| raw.is_ok_and(|r| r.opcode == op::MESSAGE_INDEX && message_index_is_whole(r.body)))
}

/// The body of the record of `opcode` that `bytes` hold whole (prefix and all), if they do.
fn record_body(bytes: &[u8], opcode: u8) -> Option<&[u8]> {
    let (prefix, body) = bytes.split_first_chunk::<RECORD_PREFIX_LEN>()?;
    let mut len = [0u8; 8];
    len.copy_from_slice(&prefix[1..]);
    (prefix[0] == opcode && u64::from_le_bytes(len) == body.len() as u64).then_some(body)
}

/// The offset and bytes of the summary section of `file` (of `len` bytes), if its footer points to one
/// of at most `limit` bytes.
fn read_summary_section(file: &File, len: u64, limit: usize) -> Option<(u64, Vec<u8>)> {
    let footer_at = len.checked_sub(FOOTER_TAIL_LEN as u64)?;
    let tail = read_at(file, len, footer_at, FOOTER_TAIL_LEN as u64, limit)?;
    let summary_start = summary_start(&tail).filter(|&s| s > 0 && s < footer_at)?;
    Some((
        summary_start,
        read_at(file, len, summary_start, footer_at - summary_start, limit)?,
    ))
}

/// Every topic of the file at `path` with its message count, from its summary alone (channels,
/// schemas and statistics): `None` if it has no summary with statistics to read them from.
pub(super) fn summary_topics(path: &Path) -> Result<Option<Vec<TopicInfo>>> {
    let name = path.display().to_string();
    let io = |source| AnalyzeError::Read {
        path: name.clone(),
        source,
    };
    let file = File::open(path).map_err(io)?;
    let len = file.metadata().map_err(io)?.len();
    let Some(limit) = usize::try_from(len).ok().map(record_length_limit) else {
        return Ok(None);
    };
    let Some((_, summary)) = read_summary_section(&file, len, limit) else {
        return Ok(None);
    };
    let mut schemas = std::collections::BTreeMap::new();
    let (mut channels, mut statistics) = (Vec::new(), None);
    for raw in TopLevel::section(&summary) {
        let Ok(raw) = raw else { return Ok(None) };
        match parse_record(raw.opcode, raw.body) {
            Ok(Record::Schema { header, .. }) => {
                schemas.insert(header.id, header.name);
            }
            Ok(Record::Channel(c)) => channels.push(c),
            Ok(Record::Statistics(s)) => statistics = Some(s),
            Ok(_) => {}
            Err(_) => return Ok(None),
        }
    }
    let Some(statistics) = statistics else {
        return Ok(None);
    };
    Ok(Some(
        channels
            .into_iter()
            .map(|c| TopicInfo {
                schema: schemas.get(&c.schema_id).cloned().unwrap_or_default(),
                messages: statistics.channel_message_counts.get(&c.id).copied().unwrap_or(0),
                topic: c.topic,
            })
            .collect(),
    ))
}

impl PostureStream {
    /// Opens `path` for streaming; `None` if it cannot be streamed (no summary, no statistics, a role
    /// without messages, a record where the index says none is): the whole-file reader then decides
    /// what to make of it.
    pub fn open(path: &Path, topics: &TopicMap) -> Result<Option<Self>> {
        let name = path.display().to_string();
        let file = File::open(path).map_err(|source| AnalyzeError::Read {
            path: name.clone(),
            source,
        })?;
        let len = file
            .metadata()
            .map_err(|source| AnalyzeError::Read {
                path: name.clone(),
                source,
            })?
            .len();
        Ok(Self::index(file, name, len, topics))
    }

    fn index(file: File, path: String, len: u64, topics: &TopicMap) -> Option<Self> {
        let limit = record_length_limit(usize::try_from(len).ok()?);
        let (summary_start, summary) = read_summary_section(&file, len, limit)?;
        let mut schemas = std::collections::BTreeMap::new();
        let mut channels = Channels::default();
        let (mut chunks, mut statistics) = (Vec::new(), None);
        for raw in TopLevel::section(&summary) {
            let raw = raw.ok()?;
            match parse_record(raw.opcode, raw.body).ok()? {
                Record::Schema { header, .. } => {
                    schemas.insert(header.id, header.name);
                }
                Record::Channel(c) => {
                    let schema = schemas.get(&c.schema_id).cloned().unwrap_or_default();
                    channels.insert(topics, c.id, c.topic, schema);
                }
                Record::ChunkIndex(c) => chunks.push((c.chunk_start_offset, c.chunk_length)),
                Record::Statistics(s) => statistics = Some(s),
                _ => {}
            }
        }
        let statistics = statistics?;
        channels.check(topics, &path).ok()?;
        chunks.sort_unstable();
        if chunks.windows(2).any(|w| w[0].0.saturating_add(w[0].1) > w[1].0) {
            return None;
        }
        // The records before the first chunk, and after each chunk up to the first run of message
        // indexes only (the header, schemas, channels, metadata and attachments a writer puts
        // before its messages), and after the last chunk, are walked here as the whole-file reader
        // walks them: damage there is the whole-file reader's to report, and the metadata and
        // attachments are taken in file order. The decoder threads check the rest (`indexes_only`).
        let mut extras = FileExtras::default();
        let mut bytes = Vec::new();
        let mut walk = |from: u64, to: u64, extras: &mut FileExtras| -> Option<bool> {
            read_into(&file, len, from, to.checked_sub(from)?, limit, &mut bytes)?;
            let mut indexes = true;
            for raw in TopLevel::section(&bytes) {
                let raw = raw.ok()?;
                if raw.opcode == op::CHUNK {
                    return None;
                }
                // Checked as the walk parses them, not built.
                if raw.opcode == op::MESSAGE_INDEX {
                    if !message_index_is_whole(raw.body) {
                        return None;
                    }
                    continue;
                }
                indexes = false;
                extras.take_record(parse_record(raw.opcode, raw.body).ok()?);
                if raw.opcode == op::DATA_END {
                    break;
                }
            }
            Some(indexes)
        };
        let (first, last) = (*chunks.first()?, *chunks.last()?);
        walk(mcap::MAGIC.len() as u64, first.0, &mut extras)?;
        let mut gaps_walked = 0;
        while gaps_walked + 1 < chunks.len() {
            let (offset, length) = chunks[gaps_walked];
            let next = chunks[gaps_walked + 1].0;
            gaps_walked += 1;
            if walk(offset.saturating_add(length), next, &mut extras)? {
                break;
            }
        }
        walk(last.0.saturating_add(last.1), summary_start, &mut extras)?;
        let count = |role: Role| -> u64 {
            statistics
                .channel_message_counts
                .iter()
                .filter(|(id, _)| channels.get(**id).and_then(|c| c.role) == Some(role))
                .map(|(_, n)| n)
                .sum()
        };
        let tracker = if count(Role::TcpPose) > 0 {
            Role::TcpPose
        } else {
            Role::TcpDisplacement
        };
        let needed = [Role::Wrench, Role::JointState, tracker];
        if needed.into_iter().any(|role| count(role) == 0) {
            return None;
        }
        let has_events = count(Role::Events) > 0;
        let mut counts = statistics.channel_message_counts;
        counts.retain(|_, n| *n > 0);
        Some(Self {
            file,
            len,
            path,
            limit,
            chunks,
            channels,
            extras,
            gaps_walked,
            counts,
            messages: statistics.message_count,
            tracker,
            has_events,
        })
    }

    /// The file's metadata records and attachments.
    pub fn extras(&self) -> &FileExtras {
        &self.extras
    }

    /// Whether the file has trial events to segment by.
    pub fn has_events(&self) -> bool {
        self.has_events
    }

    /// The file's path, as errors and results name it.
    pub fn path(&self) -> &str {
        &self.path
    }

    /// Hands each posture to `each`, in trial order; stops at `each`'s first error. Automatic
    /// segmentation without a motion threshold reads the file twice: first for the joints' steps,
    /// whose median gives the threshold.
    pub fn run(
        self,
        segmentation: StreamSegmentation,
        mut each: impl FnMut(PostureRows<'_>) -> Result<()>,
    ) -> Result<Streamed> {
        let segmenter = match segmentation {
            StreamSegmentation::Events => Segmenter::Events {
                groups: Vec::new(),
                grouped: usize::MAX,
            },
            StreamSegmentation::Automatic(opts) => {
                // Without a threshold or a tolerance given, a first pass reads the joints' steps for
                // the one and their deflections under load for the other.
                let (steps, deflection) = match (opts.motion_threshold_rad, opts.posture_tolerance_rad) {
                    (Some(_), Some(_)) => (Vec::new(), 0.0),
                    (threshold, _) => match self.first_pass(threshold.is_none())? {
                        Ok(found) => found,
                        Err(why) => return Ok(Streamed::Irregular(why)),
                    },
                };
                let (threshold, tolerance) = automatic_thresholds(&opts, || steps, || deflection);
                Segmenter::Automatic {
                    stationary: Stationary::new(threshold, tolerance),
                    finished: false,
                }
            }
        };
        let mut cutter = Cutter::new(self.tracker, &self.path, segmenter);
        let irregular = self.chunks(|part| {
            if let Some(why) = cutter.push(part) {
                return Ok(Some(why));
            }
            while cutter.next_posture(false, &mut each)? {}
            Ok(None)
        })?;
        if let Some(why) = irregular {
            return Ok(Streamed::Irregular(why));
        }
        while cutter.next_posture(true, &mut each)? {}
        let mut warnings = Vec::new();
        decode_warnings(&cutter.pending, &mut warnings);
        Ok(Streamed::Done(StreamEnd {
            warnings,
            topics: self.channels.topics(&cutter.pending.counts.to_map()),
            extras: self.extras,
            peak_rows: cutter.peak_rows,
        }))
    }

    /// The joints' steps in file order (see [`joint_step`]; none unless `steps`) and their largest
    /// deflection under load (see [`DeflectionScan`]), or why the file cannot be streamed.
    fn first_pass(&self, steps: bool) -> Result<std::result::Result<(Vec<f64>, f64), String>> {
        let mut found = Vec::new();
        let mut scan = DeflectionScan::default();
        let mut rows = Decoded::default();
        let mut last: Vec<f64> = Vec::new();
        let mut sample = Vec::new();
        self.chunks(|part| {
            let before = rows.joints.len();
            rows.append(part);
            let wrench = rows.wrench.values();
            if let [x, y, z, ..] = wrench {
                scan.wrench(rows.wrench.stamps(), [x, y, z]);
            }
            let cols = rows.joints.values();
            let columns: Vec<&[f64]> = cols.iter().map(|c| &c[before..]).collect();
            scan.joints(&rows.joints.stamps()[before..], &columns);
            for k in before..rows.joints.len() {
                sample.clear();
                sample.extend(cols.iter().map(|c| c[k]));
                if steps && !last.is_empty() {
                    found.push(joint_step(&last, &sample));
                }
                std::mem::swap(&mut last, &mut sample);
            }
            // Of the rows only the last joint sample is needed, and it is in `last`.
            rows = rows.carrying();
            Ok(None)
        })
        .map(|irregular| irregular.map_or(Ok((found, scan.finish())), Err))
    }

    /// Hands each chunk's rows to `each` in file order, decoded on up to 8 threads; stops at the
    /// first chunk that cannot be read whole, and checks the messages against the summary's counts.
    fn chunks(&self, mut each: impl FnMut(Decoded) -> Result<Option<String>>) -> Result<Option<String>> {
        let workers = std::thread::available_parallelism()
            .map_or(1, |n| n.get())
            .clamp(1, 8);
        let ahead = AHEAD_PER_WORKER * workers;
        let (mut messages, mut counts) = (0u64, ChannelCounts::default());
        // The first chunk is decoded here: every later one starts from the joint names it found, so
        // that what a chunk gives does not depend on which thread decoded it after which other.
        let mut decoder = ChunkDecoder::default();
        let mut bytes = Vec::new();
        let Some(&(offset, _)) = self.chunks.first() else {
            return Ok(None);
        };
        let Ok(first) = self.decode(0, Decoded::streamed(), &mut decoder, &mut bytes) else {
            return Ok(Some(unreadable(offset)));
        };
        let start = first.carrying();
        let window = Window::after_first();
        (1..=ahead).for_each(|i| self.prefetch(i));
        std::thread::scope(|scope| {
            // Each worker takes the next chunk not taken, once it is within `ahead` chunks of the
            // one handed out next; the results come back in any order and are handed out in file
            // order. A worker that is descheduled holds up only its own chunk.
            let (send, receive) = mpsc::channel();
            for _ in 0..workers {
                let (send, window, start) = (send.clone(), &window, &start);
                scope.spawn(move || {
                    let (mut decoder, mut bytes) = (ChunkDecoder::default(), Vec::new());
                    let mut next = start.carrying();
                    while let Some(i) = window.take(self.chunks.len(), ahead) {
                        // The chunk a worker takes `ahead` chunks from now is read from disk while
                        // this one is decoded.
                        self.prefetch(i + ahead);
                        let part = self.decode(i, next, &mut decoder, &mut bytes);
                        next = match &part {
                            Ok(part) => start.carrying_sized_like(part),
                            Err(_) => start.carrying(),
                        };
                        if send.send((i, part)).is_err() {
                            return;
                        }
                    }
                });
            }
            drop(send);
            // Stops the workers however this returns.
            let _stop = window.stop_on_drop();
            let mut ring: Vec<Option<std::result::Result<Decoded, u64>>> = (0..ahead).map(|_| None).collect();
            let mut first = Some(first);
            for i in 0..self.chunks.len() {
                let part = match first.take() {
                    Some(part) => Ok(part),
                    None => loop {
                        if let Some(part) = ring[i % ahead].take() {
                            break part;
                        }
                        match receive.recv() {
                            Ok((k, part)) => ring[k % ahead] = Some(part),
                            Err(_) => return Ok(Some("a decoder thread failed".into())),
                        }
                    }
                    .map_err(unreadable),
                };
                window.handed_out(i + 1);
                let part = match part {
                    Ok(part) => part,
                    Err(why) => return Ok(Some(why)),
                };
                messages += part.messages;
                counts.merge(&part.counts);
                if let Some(why) = each(part)? {
                    return Ok(Some(why));
                }
            }
            if messages != self.messages || counts.to_map() != self.counts {
                return Ok(Some(format!(
                    "the chunks hold {messages} messages, the summary counts {}",
                    self.messages
                )));
            }
            Ok(None)
        })
    }

    /// Asks the kernel to read chunk `i` (and the records after it) into the page cache, if it is
    /// not there, without waiting for it: a file that is not cached, or that the kernel has partly
    /// evicted, is read ahead of the decoders rather than a few pages at a time as they ask.
    fn prefetch(&self, i: usize) {
        if let Some(&(offset, _)) = self.chunks.get(i) {
            let end = self.chunks.get(i + 1).map_or(self.len, |&(next, _)| next);
            // `None` would advise the rest of the file.
            if let Some(len) = std::num::NonZeroU64::new(end.saturating_sub(offset)) {
                // Only advice: where the kernel ignores it, the reads still work.
                let _ = rustix::fs::fadvise(&self.file, offset, Some(len), rustix::fs::Advice::WillNeed);
            }
        }
    }

    /// Chunk `i`'s rows decoded into `into`, or the chunk's offset if it, or the message indexes
    /// after it, cannot be read whole.
    fn decode(
        &self,
        i: usize,
        into: Decoded,
        decoder: &mut ChunkDecoder,
        bytes: &mut Vec<u8>,
    ) -> std::result::Result<Decoded, u64> {
        let (offset, length) = self.chunks[i];
        // The chunk and, unless they were walked when opening, the records after it up to the
        // next chunk.
        let end = match self.chunks.get(i + 1) {
            Some(&(following, _)) if i >= self.gaps_walked => following,
            _ => offset.saturating_add(length),
        };
        read_into(&self.file, self.len, offset, end - offset, self.limit, bytes)
            .and_then(|()| {
                let (chunk, gap) = bytes.split_at_checked(usize::try_from(length).ok()?)?;
                let body = record_body(chunk, op::CHUNK).filter(|_| indexes_only(gap))?;
                decode_chunk(decoder, body, self.limit, &self.channels, into).ok()
            })
            .ok_or(offset)
    }
}

/// Why the stream cannot read the chunk at `offset`.
fn unreadable(offset: u64) -> String {
    format!("the chunk at byte {offset}, or the message indexes after it, could not be read whole")
}

/// Which chunks the decoder threads may take: the next one not taken, once it is within `ahead`
/// chunks of the next one handed out.
struct Window {
    /// The next chunk not taken.
    taken: std::sync::atomic::AtomicUsize,
    /// The next chunk to hand out, and whether the stream has stopped.
    handed_out: std::sync::Mutex<(usize, bool)>,
    moved: std::sync::Condvar,
}

impl Window {
    /// Chunk 0 is taken (it is decoded before the threads start), and none is handed out.
    fn after_first() -> Self {
        Self {
            taken: std::sync::atomic::AtomicUsize::new(1),
            handed_out: std::sync::Mutex::new((0, false)),
            moved: std::sync::Condvar::new(),
        }
    }

    /// The chunk a decoder thread is to decode next, of `chunks`; `None` when none is left or the
    /// stream has stopped.
    fn take(&self, chunks: usize, ahead: usize) -> Option<usize> {
        let i = self.taken.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        if i >= chunks {
            return None;
        }
        let mut state = self.handed_out.lock().ok()?;
        while !state.1 && i >= state.0 + ahead {
            state = self.moved.wait(state).ok()?;
        }
        (!state.1).then_some(i)
    }

    /// The chunks before `n` are handed out.
    fn handed_out(&self, n: usize) {
        if let Ok(mut state) = self.handed_out.lock() {
            state.0 = n;
        }
        self.moved.notify_all();
    }

    /// Stops the decoder threads when dropped.
    fn stop_on_drop(&self) -> impl Drop + '_ {
        struct Stop<'w>(&'w Window);
        impl Drop for Stop<'_> {
            fn drop(&mut self) {
                if let Ok(mut state) = self.0.handed_out.lock() {
                    state.1 = true;
                }
                self.0.moved.notify_all();
            }
        }
        Stop(self)
    }
}

/// Where the postures are, as the rows arrive.
enum Segmenter {
    /// The postures of the pending events, and how many events they were found from.
    Events {
        groups: Vec<(usize, Vec<EventWindow>)>,
        grouped: usize,
    },
    /// Stationary clusters of the joint rows, each fed once.
    Automatic { stationary: Stationary, finished: bool },
}

/// Cuts the decoded rows into postures.
struct Cutter<'p> {
    /// The rows not yet handed out, and the events from the first posture not handed out, with the
    /// file's counts so far.
    pending: Decoded,
    tracker: Role,
    segmenter: Segmenter,
    peak_rows: usize,
    path: &'p str,
}

impl<'p> Cutter<'p> {
    fn new(tracker: Role, path: &'p str, segmenter: Segmenter) -> Self {
        Self {
            pending: Decoded::streamed(),
            tracker,
            segmenter,
            peak_rows: 0,
            path,
        }
    }

    fn tracker(&self) -> &Columns {
        columns(&self.pending, self.tracker)
    }

    /// Appends a chunk's rows; why the stream cannot go on, if it cannot.
    fn push(&mut self, part: Decoded) -> Option<String> {
        for role in [Role::Wrench, Role::JointState, self.tracker, Role::Events] {
            let (mine, theirs) = (columns(&self.pending, role), columns(&part, role));
            let after = mine.stamps().last().copied().unwrap_or(i64::MIN);
            let later = theirs.stamps().first().is_none_or(|&t| t >= after);
            if !theirs.is_clean() || !theirs.stamps().is_sorted() || !later {
                return Some(format!(
                    "the {role} stream is not in stamp order, or has unstamped or non-finite samples"
                ));
            }
        }
        let joints_before = self.pending.joints.len();
        self.pending.append(part);
        if let Segmenter::Automatic { stationary, .. } = &mut self.segmenter {
            let joints = &self.pending.joints;
            let mut q = Vec::with_capacity(joints.values().len());
            for k in joints_before..joints.len() {
                q.clear();
                q.extend(joints.values().iter().map(|c| c[k]));
                stationary.push(joints.stamps()[k], &q);
            }
        }
        let d = &self.pending;
        let rows = d.wrench.len() + d.joints.len() + d.pose.len() + d.disp.len() + d.events.len();
        self.peak_rows = self.peak_rows.max(rows);
        // The tracker stream the analysis does not use is not kept.
        match self.tracker {
            Role::TcpPose => self.pending.disp = Columns::default(),
            _ => self.pending.pose = Columns::default(),
        }
        None
    }

    /// The stamp window `[from, to)` of the next posture, if its extent is known.
    fn next_extent(&mut self, at_end: bool) -> Option<(i64, i64)> {
        let d = &self.pending;
        match &mut self.segmenter {
            Segmenter::Events { groups, grouped } => {
                if at_end || d.events.len() != *grouped {
                    let end_ns = match at_end {
                        true => d.wrench.stamps().last().copied().unwrap_or(0).saturating_add(1),
                        false => i64::MAX,
                    };
                    *groups = event_postures(d.events.stamps(), &d.event_postures, &d.event_labels, end_ns);
                    *grouped = d.events.len();
                }
                // Before the end, the last posture may still grow.
                if groups.len() == 1 && !at_end {
                    return None;
                }
                match &groups.first()?.1[..] {
                    [first, .., last] => Some((first.from_ns, last.to_ns)),
                    [only] => Some((only.from_ns, only.to_ns)),
                    [] => Some((0, 0)),
                }
            }
            Segmenter::Automatic { stationary, finished } => {
                if at_end && !*finished {
                    stationary.finish();
                    *finished = true;
                }
                stationary.peek_closed()
            }
        }
    }

    /// Takes the posture [`Cutter::next_extent`] found.
    fn take_posture(&mut self) -> Option<PostureWindows> {
        match &mut self.segmenter {
            Segmenter::Events { groups, grouped } => {
                let (index, windows) = (!groups.is_empty()).then(|| groups.remove(0))?;
                // The events from this posture's end on are what later postures are found from.
                *grouped = usize::MAX;
                Some(PostureWindows::Events { index, windows })
            }
            Segmenter::Automatic { stationary, .. } => {
                stationary.next_closed().map(|_| PostureWindows::Automatic)
            }
        }
    }

    /// Hands the next posture whose rows are all here (at the end of the data, every one left) to
    /// `each`, unless it has no wrench row; whether there was one.
    fn next_posture(
        &mut self,
        at_end: bool,
        each: &mut impl FnMut(PostureRows<'_>) -> Result<()>,
    ) -> Result<bool> {
        let Some((from_ns, to_ns)) = self.next_extent(at_end) else {
            return Ok(false);
        };
        let t = self.pending.wrench.stamps();
        let (start, end) = (
            t.partition_point(|&x| x < from_ns),
            t.partition_point(|&x| x < to_ns),
        );
        // The wrench rows must have passed the posture's end, and the tracker and joint rows the
        // whole stamp after its last wrench row, so that every row nearest to one is here.
        let last = t[..end].last().copied();
        let passed = |c: &Columns| {
            let t = c.stamps();
            let after = t.partition_point(|&x| last.is_none_or(|w| x <= w));
            t.get(after).is_some_and(|&first| t[t.len() - 1] > first)
        };
        let wrench_passed = t.last().is_some_and(|&x| x >= to_ns);
        let ready = start == end || passed(self.tracker()) && passed(&self.pending.joints);
        if !(at_end || wrench_passed && ready) {
            return Ok(false);
        }
        let Some(windows) = self.take_posture() else {
            return Ok(false);
        };
        let d = &self.pending;
        if start < end {
            let tracker = columns(d, self.tracker);
            let wrench = d.wrench.values();
            let position = tracker.values();
            each(PostureRows {
                windows,
                streams: Streams {
                    path: self.path,
                    wrench_t_ns: &d.wrench.stamps()[start..end],
                    force_n: [0, 1, 2].map(|k| &wrench[k][start..end]),
                    wrench_frame: d.wrench.frame.as_deref().unwrap_or_default(),
                    tracker_t_ns: tracker.stamps(),
                    position_m: [&position[0], &position[1], &position[2]],
                    position_names: match self.tracker {
                        Role::TcpPose => POSITION_M,
                        _ => DISPLACEMENT_M,
                    },
                    joints_t_ns: d.joints.stamps(),
                    q_rad: d.joints.values().iter().map(Vec::as_slice).collect(),
                    joint_names: &d.joint_names,
                },
            })?;
        }
        // What a later posture may need: the wrench rows and events from this one's end, the
        // others from the last row before it (a later wrench row's nearest is that one, an equal
        // stamp or one after).
        let d = &mut self.pending;
        d.wrench.drop_front(end);
        let keep = |c: &Columns| c.stamps().partition_point(|&x| x < to_ns).saturating_sub(1);
        match self.tracker {
            Role::TcpPose => d.pose.drop_front(keep(&d.pose)),
            _ => d.disp.drop_front(keep(&d.disp)),
        }
        d.joints.drop_front(keep(&d.joints));
        let done = d.events.stamps().partition_point(|&x| x < to_ns);
        d.events.drop_front(done);
        d.event_postures.drain(..done);
        d.event_labels.drain(..done);
        Ok(true)
    }
}

/// A role's columns in `d`.
fn columns(d: &Decoded, role: Role) -> &Columns {
    match role {
        Role::Wrench => &d.wrench,
        Role::JointState => &d.joints,
        Role::TcpPose => &d.pose,
        Role::TcpDisplacement => &d.disp,
        _ => &d.events,
    }
}

#[cfg(test)]
mod tests {
    use std::sync::mpsc;
    use std::time::Duration;

    use super::Window;

    #[test]
    fn the_window_gives_each_chunk_once_at_most_ahead_of_the_handed_out_and_none_once_stopped() {
        let window = Window::after_first();
        let (chunks, ahead) = (7, 2);
        let (send, taken) = mpsc::channel();
        std::thread::scope(|scope| {
            for _ in 0..2 {
                let (send, window) = (send.clone(), &window);
                scope.spawn(move || {
                    while let Some(i) = window.take(chunks, ahead) {
                        send.send(i).unwrap();
                    }
                    send.send(usize::MAX).unwrap();
                });
            }
            // A failed assertion stops the threads too, rather than leaving them waiting.
            let stop = window.stop_on_drop();
            let next = || taken.recv_timeout(Duration::from_secs(10)).unwrap();
            // Chunk 0 was decoded before: 1 is within two of the first to hand out, 2 is not.
            assert_eq!(next(), 1);
            assert!(taken.recv_timeout(Duration::from_millis(50)).is_err());
            window.handed_out(1);
            assert_eq!(next(), 2);
            window.handed_out(3);
            let (a, b) = (next(), next());
            assert_eq!((a.min(b), a.max(b)), (3, 4));
            assert!(taken.recv_timeout(Duration::from_millis(50)).is_err());
            // Stopped, the threads waiting for room take nothing more.
            drop(stop);
            assert_eq!((next(), next()), (usize::MAX, usize::MAX));
        });
    }
}
