//! The write thread: queued messages into MCAP files, flushed on a clock, with the stats topic, the
//! summary record, size limits and splitting.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Instant;

use nullstiff_schemas::Role;
use nullstiff_schemas::file::{TrialWriter, TrialWriterOptions};
use nullstiff_schemas::metadata::RecorderSummary;
use nullstiff_schemas::ros::{RecorderStats, encode};

use crate::error::{AcquireError, Result, io_error};
use crate::now_ns;
use crate::record::options::SinkOptions;
use crate::record::queue::{BatchQueue, Popped};
use crate::record::stats::{Counters, Snapshot};
use crate::stop::{StopFlag, StopReason};

/// A file that counts what reaches it and makes `flush` durable (`fdatasync`), so that a power loss
/// keeps everything up to the last flush.
pub(crate) struct SyncFile {
    inner: BufWriter<File>,
    pos: u64,
    len: u64,
    counters: Arc<Counters>,
    fsync: bool,
}

impl SyncFile {
    fn create(path: &Path, counters: Arc<Counters>, fsync: bool) -> Result<Self> {
        let file = File::create(path).map_err(io_error("create", path))?;
        Ok(Self {
            inner: BufWriter::with_capacity(1 << 18, file),
            pos: 0,
            len: 0,
            counters,
            fsync,
        })
    }
}

impl Write for SyncFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.inner.write(buf)?;
        self.pos += n as u64;
        if self.pos > self.len {
            self.counters
                .bytes_written
                .fetch_add(self.pos - self.len, Ordering::Relaxed);
            self.len = self.pos;
        }
        Ok(n)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()?;
        if self.fsync {
            self.inner.get_ref().sync_data()?;
        }
        Ok(())
    }
}

impl Seek for SyncFile {
    fn seek(&mut self, pos: SeekFrom) -> std::io::Result<u64> {
        self.pos = self.inner.seek(pos)?;
        Ok(self.pos)
    }
}

/// The path of part `index` (from 0): `out` itself without splitting, else `<stem>_<index:03>.<ext>`.
pub fn part_path(out: &Path, index: usize, split: bool) -> PathBuf {
    if !split {
        return out.to_path_buf();
    }
    let stem = out
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "recording".into());
    let ext = out
        .extension()
        .map(|e| e.to_string_lossy().into_owned())
        .unwrap_or_else(|| "mcap".into());
    out.with_file_name(format!("{stem}_{index:03}.{ext}"))
}

/// The write side of a recording: the open file and what it takes to start the next one.
pub(crate) struct Sink {
    opts: SinkOptions,
    /// Recorded live roles, in the order of the counters' topics.
    roles: Vec<Role>,
    counters: Arc<Counters>,
    started: Instant,
    /// `None` once finished.
    writer: Option<TrialWriter<SyncFile>>,
    path: PathBuf,
    /// MCAP channel id per counters' topic index.
    channel_ids: Vec<u16>,
    stats_channel: u16,
    stats_sequence: u32,
    part: usize,
    part_start_bytes: u64,
    paths: Vec<PathBuf>,
    newest_log_ns: u64,
    written_total: u64,
}

impl Sink {
    /// Creates the first file and writes its metadata, so an unwritable path fails before recording.
    pub(crate) fn create(
        opts: SinkOptions,
        roles: Vec<Role>,
        counters: Arc<Counters>,
        started: Instant,
    ) -> Result<Self> {
        let path = part_path(&opts.out, 0, opts.split_size_bytes.is_some());
        let (writer, channel_ids, stats_channel) = open_part(&opts, &roles, &path, &counters)?;
        Ok(Self {
            opts,
            roles,
            counters,
            started,
            writer: Some(writer),
            paths: vec![path.clone()],
            path,
            channel_ids,
            stats_channel,
            stats_sequence: 0,
            part: 0,
            part_start_bytes: 0,
            newest_log_ns: 0,
            written_total: 0,
        })
    }

    /// The files written so far.
    pub(crate) fn paths(&self) -> &[PathBuf] {
        &self.paths
    }

    fn write_error(&self) -> impl FnOnce(nullstiff_schemas::SchemaError) -> AcquireError + use<> {
        let path = self.path.clone();
        move |source| AcquireError::Write { path, source }
    }

    fn writer(&mut self) -> Result<&mut TrialWriter<SyncFile>> {
        let path = self.path.clone();
        self.writer.as_mut().ok_or(AcquireError::Write {
            path,
            source: nullstiff_schemas::SchemaError::WriterFinished,
        })
    }

    fn snapshot(&self) -> Snapshot {
        let mut s = self.counters.snapshot();
        s.elapsed_s = self.started.elapsed().as_secs_f64();
        s
    }

    fn write_stats(&mut self) -> Result<()> {
        let stamp_ns = now_ns();
        let stats = RecorderStats::from_topics(stamp_ns, &self.snapshot().topic_stats())?;
        let cdr = encode(&stats)?;
        let seq = self.stats_sequence;
        self.stats_sequence = self.stats_sequence.wrapping_add(1);
        let (channel, write_error) = (self.stats_channel, self.write_error());
        self.writer()?
            .write_to_channel(channel, stamp_ns, stamp_ns, seq, &cdr)
            .map_err(write_error)
    }

    /// Stats message, chunk closed, data synced: everything written so far survives a crash.
    fn flush(&mut self) -> Result<()> {
        self.write_stats()?;
        let write_error = self.write_error();
        self.writer()?.flush().map_err(write_error)?;
        self.counters
            .flushed_messages
            .store(self.written_total, Ordering::Relaxed);
        self.counters
            .flushed_log_ns
            .store(self.newest_log_ns, Ordering::Relaxed);
        Ok(())
    }

    /// The stats message and the summary record, then the summary section and footer.
    fn finish_part(&mut self, stop_reason: StopReason) -> Result<()> {
        self.write_stats()?;
        let snapshot = self.snapshot();
        let summary = RecorderSummary {
            topics: snapshot.topic_stats(),
            stop_reason: stop_reason.as_str().to_owned(),
        };
        let mut record = summary.to_map()?;
        record.insert("part".into(), self.part.to_string());
        record.insert("files".into(), json(&self.paths.len()));
        record.insert("bytes_written".into(), json(&snapshot.bytes_written));
        record.insert("elapsed_s".into(), json(&snapshot.elapsed_s));
        let joined: BTreeMap<&str, u64> = snapshot
            .topics
            .iter()
            .map(|t| (t.topic.as_str(), t.publishers_joined))
            .collect();
        record.insert("publishers_joined".into(), json(&joined));
        let evicted: BTreeMap<&str, u64> = snapshot
            .topics
            .iter()
            .map(|t| (t.topic.as_str(), t.publishers_evicted))
            .collect();
        record.insert("publishers_evicted".into(), json(&evicted));
        let write_error = self.write_error();
        self.writer()?
            .write_metadata_record(nullstiff_schemas::metadata::RECORDER_SUMMARY_RECORD, record)
            .map_err(write_error)?;
        let Some(mut writer) = self.writer.take() else {
            return Ok(());
        };
        writer.finish().map_err(self.write_error())?;
        // The summary section and footer are in the file's buffer: write them out and sync.
        let mut file = writer.into_inner().map_err(self.write_error())?;
        file.flush().map_err(io_error("write", &self.path))?;
        Ok(())
    }

    fn rotate(&mut self) -> Result<()> {
        self.finish_part(StopReason::Split)?;
        self.part += 1;
        let path = part_path(&self.opts.out, self.part, true);
        let (writer, channel_ids, stats_channel) = open_part(&self.opts, &self.roles, &path, &self.counters)?;
        self.writer = Some(writer);
        self.channel_ids = channel_ids;
        self.stats_channel = stats_channel;
        self.path = path.clone();
        self.paths.push(path);
        self.part_start_bytes = self.counters.bytes_written.load(Ordering::Relaxed);
        Ok(())
    }

    /// Writes until the queue is closed and drained, then finishes the file with the flag's reason.
    ///
    /// On a write error it stops the flag with [`StopReason::WriteFailed`] and returns the error; the
    /// file is readable up to the last flush.
    pub(crate) fn run(
        mut self,
        queue: &BatchQueue,
        stop_flag: &StopFlag,
    ) -> Result<(Snapshot, Vec<PathBuf>)> {
        match self.write_all(queue, stop_flag) {
            Ok(()) => {
                self.finish_part(stop_flag.reason())
                    .inspect_err(|_| stop_flag.fail(StopReason::WriteFailed))?;
                Ok((self.snapshot(), self.paths.clone()))
            }
            Err(e) => {
                stop_flag.fail(StopReason::WriteFailed);
                Err(e)
            }
        }
    }

    fn write_all(&mut self, queue: &BatchQueue, stop_flag: &StopFlag) -> Result<()> {
        let mut next_flush = Instant::now() + self.opts.flush_interval;
        let mut per_topic = vec![0u64; self.channel_ids.len()];
        loop {
            let wait = next_flush.saturating_duration_since(Instant::now());
            match queue.pop(wait) {
                Popped::Batch(batch) => {
                    for (entry, cdr) in batch.iter() {
                        let index = usize::from(entry.topic);
                        let Some(&channel) = self.channel_ids.get(index) else {
                            continue;
                        };
                        let write_error = self.write_error();
                        self.writer()?
                            .write_to_channel(channel, entry.publish_ns, entry.log_ns, entry.sequence, cdr)
                            .map_err(write_error)?;
                        per_topic[index] += 1;
                        self.newest_log_ns = self.newest_log_ns.max(entry.log_ns);
                    }
                    self.written_total += batch.len() as u64;
                    queue.recycle(batch);
                    for (count, topic) in per_topic.iter_mut().zip(&self.counters.topics) {
                        if *count > 0 {
                            topic.counters.written.fetch_add(*count, Ordering::Relaxed);
                            *count = 0;
                        }
                    }
                }
                Popped::Timeout => {}
                Popped::Closed => return Ok(()),
            }
            if Instant::now() >= next_flush {
                self.flush()?;
                next_flush = Instant::now() + self.opts.flush_interval;
            }
            let bytes = self.counters.bytes_written.load(Ordering::Relaxed);
            if let Some(max) = self.opts.max_size_bytes
                && bytes >= max
            {
                stop_flag.stop(StopReason::MaxSize);
            }
            if let Some(split) = self.opts.split_size_bytes
                && bytes - self.part_start_bytes >= split
                && stop_flag.is_running()
            {
                self.rotate()?;
                next_flush = Instant::now() + self.opts.flush_interval;
            }
        }
    }
}

fn open_part(
    opts: &SinkOptions,
    recorded: &[Role],
    path: &Path,
    counters: &Arc<Counters>,
) -> Result<(TrialWriter<SyncFile>, Vec<u16>, u16)> {
    let file = SyncFile::create(path, counters.clone(), opts.fsync)?;
    let write_error = |source| AcquireError::Write {
        path: path.to_path_buf(),
        source,
    };
    let mut roles = recorded.to_vec();
    roles.push(Role::RecorderStats);
    let mut writer = TrialWriterOptions::new()
        .compression(opts.compression)
        .compression_threads(opts.compression_threads)
        .chunk_size(Some(opts.chunk_size_bytes))
        .roles(&roles)
        .create(file)
        .map_err(write_error)?;
    let mut channel_ids = Vec::with_capacity(recorded.len());
    for role in recorded {
        let id = writer
            .channel(*role)
            .map(|c| c.channel_id)
            .ok_or(nullstiff_schemas::SchemaError::RoleNotRegistered { role: *role })?;
        channel_ids.push(id);
    }
    let stats_channel = writer.channel(Role::RecorderStats).map(|c| c.channel_id).ok_or(
        nullstiff_schemas::SchemaError::RoleNotRegistered {
            role: Role::RecorderStats,
        },
    )?;
    writer.write_metadata(&opts.trial).map_err(write_error)?;
    for file in &opts.robot {
        writer
            .attach_robot_description(&file.name, &file.media_type, &file.bytes)
            .map_err(write_error)?;
    }
    // On disk now: a file that is readable (and a disk that is writable) from the first second.
    writer.flush().map_err(write_error)?;
    counters.files.fetch_add(1, Ordering::Relaxed);
    Ok((writer, channel_ids, stats_channel))
}

/// A value as JSON text, `null` if it cannot be serialised.
fn json<T: serde::Serialize>(value: &T) -> String {
    serde_json::to_string(value).unwrap_or_else(|_| "null".into())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parts_are_numbered_beside_the_output() {
        let out = Path::new("/data/trial.mcap");
        assert_eq!(part_path(out, 0, false), out);
        assert_eq!(part_path(out, 0, true), Path::new("/data/trial_000.mcap"));
        assert_eq!(part_path(out, 12, true), Path::new("/data/trial_012.mcap"));
    }
}
