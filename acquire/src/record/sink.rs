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
use nullstiff_schemas::ros::{JointState, PoseStamped, RecorderStats, decode, encode};
use nullstiff_schemas::viewer::{Frames, ViewerChannels};

use crate::error::{AcquireError, Result, io_error};
use crate::now_ns;
use crate::record::foxglove::{LiveTap, LiveTopic};
use crate::record::options::SinkOptions;
use crate::record::queue::{Batch, BatchQueue, Popped};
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
    /// Creates `path`; unless `overwrite`, only if nothing is there (`O_EXCL`, so a file that appears
    /// between any check and this call is not overwritten either).
    fn create(path: &Path, counters: Arc<Counters>, fsync: bool, overwrite: bool) -> Result<Self> {
        let file = if overwrite {
            File::create(path)
        } else {
            File::options().write(true).create_new(true).open(path)
        };
        let file = file.map_err(|e| match e.kind() {
            std::io::ErrorKind::AlreadyExists => AcquireError::OutputExists {
                path: path.to_path_buf(),
            },
            _ => io_error("create", path)(e),
        })?;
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

/// Refuses to start when a file the recording would write exists already (unless `force`): `out`
/// itself, or with splitting any part `<stem>_<digits>.<ext>` beside it, since later parts would
/// overwrite them.
fn check_outputs_absent(opts: &SinkOptions) -> Result<()> {
    if opts.force {
        return Ok(());
    }
    let split = opts.split_size_bytes.is_some();
    let first = part_path(&opts.out, 0, split);
    if std::fs::symlink_metadata(&first).is_ok() {
        return Err(AcquireError::OutputExists { path: first });
    }
    if !split {
        return Ok(());
    }
    let part0 = first
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    // `<stem>_000.<ext>` → prefix `<stem>_`, suffix `.<ext>`.
    let Some((prefix, suffix)) = part0
        .split_once("_000.")
        .map(|(p, s)| (format!("{p}_"), format!(".{s}")))
    else {
        return Ok(());
    };
    let dir = match first.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    // A directory that cannot be listed holds no part we could see; creating part 0 reports why.
    let Ok(entries) = std::fs::read_dir(&dir) else {
        return Ok(());
    };
    for entry in entries.flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        let is_part = name
            .strip_prefix(&prefix)
            .and_then(|rest| rest.strip_suffix(&suffix))
            .is_some_and(|digits| digits.len() >= 3 && digits.bytes().all(|b| b.is_ascii_digit()));
        if is_part {
            return Err(AcquireError::OutputExists { path: dir.join(name) });
        }
    }
    Ok(())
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
    /// Per counters' topic, messages written when the last flush completed: what is safely on disk.
    flushed_per_topic: Vec<u64>,
    /// The robot's viewer topics, drawn from the joint states and the tracker's poses.
    viewer: Option<Viewer>,
    /// `--foxglove`: copies of what is written, for the live view; never waited on.
    live: Option<LiveTap>,
}

/// `/tf` from what is recorded: the topics it is drawn from, and the current file's channels.
struct Viewer {
    frames: Frames,
    channels: ViewerChannels,
    joint_topic: Option<usize>,
    pose_topic: Option<usize>,
}

impl Viewer {
    /// The `/tf` message of a recorded message on topic `index`, if it is drawn from and due. A
    /// message that does not decode draws nothing: it is recorded as it came.
    fn frames_of(&mut self, index: usize, publish_ns: u64, cdr: &[u8]) -> Option<Vec<u8>> {
        // Only what is due is decoded: at lab rates most samples are not.
        let tf = if Some(index) == self.joint_topic && self.frames.joints_due(publish_ns) {
            let joints: JointState = decode(cdr).ok()?;
            self.frames.of_joints(publish_ns, &joints)
        } else if Some(index) == self.pose_topic && self.frames.tcp_due(publish_ns) {
            let pose: PoseStamped = decode(cdr).ok()?;
            self.frames.of_measured_tcp(publish_ns, &pose)
        } else {
            return None;
        };
        encode(&tf.ok()??).ok()
    }
}

impl Sink {
    /// Creates the first file and writes its metadata, so an unwritable path fails before recording.
    pub(crate) fn create(
        opts: SinkOptions,
        roles: Vec<Role>,
        counters: Arc<Counters>,
        started: Instant,
    ) -> Result<Self> {
        check_outputs_absent(&opts)?;
        let mut opts = opts;
        let mut frames = opts.frames.take();
        let path = part_path(&opts.out, 0, opts.split_size_bytes.is_some());
        let Part {
            writer,
            channel_ids,
            stats_channel,
            viewer_channels,
        } = open_part(&opts, &roles, &path, &counters, frames.as_mut())?;
        let flushed_per_topic = vec![0; counters.topics.len()];
        let viewer = frames.zip(viewer_channels).map(|(frames, channels)| Viewer {
            frames,
            channels,
            joint_topic: roles.iter().position(|r| *r == Role::JointState),
            pose_topic: roles.iter().position(|r| *r == Role::TcpPose),
        });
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
            flushed_per_topic,
            viewer,
            live: None,
        })
    }

    /// Hands a copy of every message written to the live view too.
    pub(crate) fn with_live(mut self, live: Option<LiveTap>) -> Self {
        self.live = live;
        self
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
            .map_err(write_error)?;
        if let Some(live) = &self.live {
            live.offer(LiveTopic::Stats, stamp_ns, &cdr);
        }
        Ok(())
    }

    /// Stats message, chunk closed, data synced: everything written so far survives a crash.
    fn flush(&mut self) -> Result<()> {
        self.write_stats()?;
        let write_error = self.write_error();
        self.writer()?.flush().map_err(write_error)?;
        self.mark_flushed();
        Ok(())
    }

    /// Everything written so far is on disk.
    fn mark_flushed(&mut self) {
        self.counters
            .flushed_messages
            .store(self.written_total, Ordering::Relaxed);
        self.counters
            .flushed_log_ns
            .store(self.newest_log_ns, Ordering::Relaxed);
        for (flushed, topic) in self.flushed_per_topic.iter_mut().zip(&self.counters.topics) {
            *flushed = topic.counters.written.load(Ordering::Relaxed);
        }
    }

    /// After a write error: what no completed flush covers may be lost, so it moves from written to
    /// dropped, and the queue (with what the receive thread still drains, at most 2 s) is taken and
    /// counted as dropped until the receive thread closes it. Then written is what is safely on disk,
    /// and taken from iceoryx2 = written + dropped again.
    fn count_losses_after_write_error(&mut self, queue: &BatchQueue) {
        loop {
            match queue.pop(std::time::Duration::from_millis(100)) {
                Popped::Batch(batch) => {
                    for entry in &batch.entries {
                        self.count_dropped(entry.topic, 1);
                    }
                    queue.recycle(batch);
                }
                Popped::Timeout => {}
                Popped::Closed => break,
            }
        }
        for (flushed, topic) in self.flushed_per_topic.iter().zip(&self.counters.topics) {
            let written = topic.counters.written.load(Ordering::Relaxed);
            let unflushed = written.saturating_sub(*flushed);
            topic.counters.written.fetch_sub(unflushed, Ordering::Relaxed);
            topic.counters.dropped.fetch_add(unflushed, Ordering::Relaxed);
        }
    }

    fn count_dropped(&self, topic: u16, n: u64) {
        if let Some(t) = self.counters.topics.get(usize::from(topic)) {
            t.counters.dropped.fetch_add(n, Ordering::Relaxed);
        }
    }

    /// Writes one batch; on an error the messages not written are counted as dropped.
    fn write_batch(&mut self, batch: &Batch, per_topic: &mut [u64]) -> Result<()> {
        for (i, (entry, cdr)) in batch.iter().enumerate() {
            let index = usize::from(entry.topic);
            let Some(&channel) = self.channel_ids.get(index) else {
                continue;
            };
            let write_error = self.write_error();
            let written = self.writer().and_then(|w| {
                w.write_to_channel(channel, entry.publish_ns, entry.log_ns, entry.sequence, cdr)
                    .map_err(write_error)
            });
            if let Err(e) = written {
                for rest in batch.entries.get(i..).unwrap_or_default() {
                    self.count_dropped(rest.topic, 1);
                }
                return Err(e);
            }
            if let Some(count) = per_topic.get_mut(index) {
                *count += 1;
            }
            self.written_total += 1;
            self.newest_log_ns = self.newest_log_ns.max(entry.log_ns);
            if let Some(live) = &self.live {
                live.offer(LiveTopic::Role(index), entry.log_ns, cdr);
            }
            if let Some(viewer) = &mut self.viewer
                && let Some(tf) = viewer.frames_of(index, entry.publish_ns, cdr)
            {
                let (channel, sequence) = (viewer.channels.tf, viewer.frames.next_sequence());
                let write_error = self.write_error();
                self.writer()?
                    .write_to_channel(channel, entry.publish_ns, entry.log_ns, sequence, &tf)
                    .map_err(write_error)?;
                if let Some(live) = &self.live {
                    live.offer(LiveTopic::Tf, entry.log_ns, &tf);
                }
            }
        }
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
        self.mark_flushed();
        self.part += 1;
        let path = part_path(&self.opts.out, self.part, true);
        let frames = self.viewer.as_mut().map(|v| &mut v.frames);
        let Part {
            writer,
            channel_ids,
            stats_channel,
            viewer_channels,
        } = open_part(&self.opts, &self.roles, &path, &self.counters, frames)?;
        if let (Some(viewer), Some(channels)) = (&mut self.viewer, viewer_channels) {
            viewer.channels = channels;
        }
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
        let failed = match self.write_all(queue, stop_flag) {
            Ok(()) => match self.finish_part(stop_flag.reason()) {
                Ok(()) => {
                    self.mark_flushed();
                    return Ok((self.snapshot(), self.paths.clone()));
                }
                Err(e) => e,
            },
            Err(e) => e,
        };
        stop_flag.fail(StopReason::WriteFailed);
        self.count_losses_after_write_error(queue);
        // The final stats and summary, if the file still takes them (a full disk may have room
        // again for a few bytes; a dead device does not): `acquire recover` needs neither.
        let finished = self.writer.is_some() && self.finish_part(StopReason::WriteFailed).is_ok();
        let s = self.snapshot();
        let dropped: u64 = s.topics.iter().map(|t| t.dropped).sum();
        let arrived: u64 = s.topics.iter().map(|t| t.arrived).sum();
        eprintln!(
            "write failed: {} messages safely on disk (flushed), {dropped} dropped, {arrived} received; \
             final stats {}",
            s.flushed_messages,
            if finished { "written" } else { "not written" }
        );
        Err(failed)
    }

    fn write_all(&mut self, queue: &BatchQueue, stop_flag: &StopFlag) -> Result<()> {
        let mut next_flush = Instant::now() + self.opts.flush_interval;
        let mut per_topic = vec![0u64; self.channel_ids.len()];
        loop {
            let wait = next_flush.saturating_duration_since(Instant::now());
            match queue.pop(wait) {
                Popped::Batch(batch) => {
                    let result = self.write_batch(&batch, &mut per_topic);
                    queue.recycle(batch);
                    for (count, topic) in per_topic.iter_mut().zip(&self.counters.topics) {
                        if *count > 0 {
                            topic.counters.written.fetch_add(*count, Ordering::Relaxed);
                            *count = 0;
                        }
                    }
                    result?;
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

/// A file just opened: its writer and its channels.
struct Part {
    writer: TrialWriter<SyncFile>,
    /// MCAP channel id per counters' topic index.
    channel_ids: Vec<u16>,
    stats_channel: u16,
    viewer_channels: Option<ViewerChannels>,
}

fn open_part(
    opts: &SinkOptions,
    recorded: &[Role],
    path: &Path,
    counters: &Arc<Counters>,
    frames: Option<&mut Frames>,
) -> Result<Part> {
    let file = SyncFile::create(path, counters.clone(), opts.fsync, opts.force)?;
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
    let viewer_channels = frames
        .map(|f| f.start_file(&mut writer, crate::now_ns()))
        .transpose()
        .map_err(write_error)?;
    // On disk now: a file that is readable (and a disk that is writable) from the first second.
    writer.flush().map_err(write_error)?;
    counters.files.fetch_add(1, Ordering::Relaxed);
    Ok(Part {
        writer,
        channel_ids,
        stats_channel,
        viewer_channels,
    })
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

    #[test]
    fn existing_outputs_and_parts_are_refused_unless_forced() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("trial.mcap");
        let mut opts = crate::record::RecordOptions::new(&out, "sim").sink;
        assert!(check_outputs_absent(&opts).is_ok());
        std::fs::write(&out, b"precious").unwrap();
        let err = check_outputs_absent(&opts).unwrap_err();
        assert!(
            matches!(&err, AcquireError::OutputExists { path } if path == &out),
            "{err}"
        );
        // Split, the output itself is not written; a later part would be.
        opts.split_size_bytes = Some(1 << 20);
        assert!(check_outputs_absent(&opts).is_ok());
        std::fs::write(dir.path().join("trial_x.mcap"), b"").unwrap();
        std::fs::write(dir.path().join("trial_01.mcap"), b"").unwrap();
        assert!(check_outputs_absent(&opts).is_ok(), "not a part name");
        let part = dir.path().join("trial_007.mcap");
        std::fs::write(&part, b"").unwrap();
        let err = check_outputs_absent(&opts).unwrap_err();
        assert!(
            matches!(&err, AcquireError::OutputExists { path } if path == &part),
            "{err}"
        );
        opts.force = true;
        assert!(check_outputs_absent(&opts).is_ok());

        // The create itself refuses too (a file that appeared after the check), and keeps it.
        let counters = Arc::new(Counters::new([]));
        let err = SyncFile::create(&out, counters.clone(), false, false)
            .err()
            .unwrap();
        assert!(matches!(err, AcquireError::OutputExists { .. }), "{err}");
        assert_eq!(std::fs::read(&out).unwrap(), b"precious");
        assert!(SyncFile::create(&out, counters, false, true).is_ok());
        assert_eq!(std::fs::read(&out).unwrap(), b"", "forced: replaced");
    }
}
