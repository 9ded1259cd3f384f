//! `acquire record`: the recorder's threads and how they stop.
//!
//! * The **receive thread** owns the iceoryx2 node and subscribers. It polls them, accounts sequence
//!   gaps per publisher, encodes each sample as CDR and queues batches (see [`crate::receive`]).
//! * The **write thread** owns the file. It writes batches, and every `flush_interval` writes a
//!   `/recorder/stats` message, closes the chunk and syncs, so a crash loses at most the last interval
//!   (see [`crate::sink`]).
//! * The **calling thread** prints the status line, watches the duration and the stop flag, and joins
//!   the other two. On stop the receive thread takes what the subscribers still hold, closes the
//!   queue; the write thread drains it, writes the summary record and finishes the file.

use std::collections::BTreeMap;
use std::io::{IsTerminal, Write as _};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use nullstiff_model::DescriptionFile;
use nullstiff_schemas::Role;
use nullstiff_schemas::file::Compression;
use nullstiff_schemas::metadata::TrialMetadata;
use nullstiff_schemas::service::{ServiceSettings, nominal_rate_hz};

use crate::error::{AcquireError, Result};
use crate::queue::BatchQueue;
use crate::receive::{ReceiveOptions, receive_loop};
use crate::sink::{Sink, SinkOptions};
use crate::stats::{Counters, Snapshot};
use crate::stop;

/// How the status is shown while recording.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum StatusMode {
    /// One line, redrawn on a terminal, appended otherwise (stderr).
    #[default]
    Text,
    /// One JSON object per line (stderr), for scripts and tests.
    Json,
    /// Nothing until the final summary.
    Off,
}

/// What and how to record.
#[derive(Debug, Clone)]
pub struct RecordOptions {
    /// Output MCAP file.
    pub out: PathBuf,
    /// Rig namespace (`nullstiff/<rig>/...`).
    pub rig: String,
    /// Live roles to record.
    pub roles: Vec<Role>,
    /// Stop after this long.
    pub duration: Option<Duration>,
    /// Stop when the files reach this many bytes.
    pub max_size_bytes: Option<u64>,
    /// Start a new file every this many bytes.
    pub split_size_bytes: Option<u64>,
    /// Close the chunk, write stats and sync at least this often.
    pub flush_interval: Duration,
    /// Publishing rates the rig declared (Hz); roles not in it run at their nominal rate. They size
    /// the subscriber buffers and the default queue for a 2 s stall.
    pub rates: BTreeMap<Role, f64>,
    /// Messages the receive→write queue holds (`None`: 2 s at the roles' rates).
    pub queue_capacity: Option<usize>,
    /// How long a full queue holds samples back in iceoryx2 before they are dropped (and counted).
    pub max_queue_wait: Duration,
    /// Status display.
    pub status: StatusMode,
    /// Time between status lines.
    pub status_interval: Duration,
    /// Trial metadata.
    pub trial: TrialMetadata,
    /// Robot description files.
    pub robot: Vec<DescriptionFile>,
    /// Chunk compression.
    pub compression: Option<Compression>,
    /// zstd worker threads; 0 (the default) compresses on the write thread, which costs less CPU per
    /// message than handing small writes to workers.
    pub compression_threads: u32,
    /// Target uncompressed chunk size (bytes).
    pub chunk_size_bytes: u64,
    /// `fdatasync` at every flush.
    pub fsync: bool,
}

impl RecordOptions {
    /// Defaults: every live role, 1 s flushes, zstd chunks of 1 MiB, fsync, no limits.
    pub fn new(out: impl Into<PathBuf>, rig: impl Into<String>) -> Self {
        let rig = rig.into();
        Self {
            out: out.into(),
            trial: TrialMetadata {
                rig: rig.clone(),
                ..TrialMetadata::default()
            },
            rig,
            roles: Role::LIVE.to_vec(),
            duration: None,
            max_size_bytes: None,
            split_size_bytes: None,
            flush_interval: Duration::from_secs(1),
            rates: BTreeMap::new(),
            queue_capacity: None,
            max_queue_wait: Duration::from_secs(1),
            status: StatusMode::Text,
            status_interval: Duration::from_secs(1),
            robot: Vec::new(),
            compression: Some(Compression::Zstd),
            compression_threads: 0,
            chunk_size_bytes: 1 << 20,
            fsync: true,
        }
    }

    /// The rate a role's publisher runs at: declared, else nominal.
    pub fn rate_hz(&self, role: Role) -> f64 {
        self.rates
            .get(&role)
            .copied()
            .unwrap_or_else(|| nominal_rate_hz(role))
    }

    /// The queue capacity in messages: as set, or the subscribers' stall budget of every role.
    pub fn effective_queue_capacity(&self) -> usize {
        self.queue_capacity.unwrap_or_else(|| {
            self.roles
                .iter()
                .map(|r| ServiceSettings::for_role_at(*r, self.rate_hz(*r)).subscriber_max_buffer_size)
                .sum()
        })
    }
}

/// The outcome of a recording.
#[derive(Debug, Clone)]
pub struct RecordReport {
    /// Final counters.
    pub snapshot: Snapshot,
    /// Files written.
    pub files: Vec<PathBuf>,
    /// Why it stopped (`ctrl-c`, `sigterm`, `duration`, `max-size`).
    pub stop_reason: &'static str,
}

/// Makes SIGINT and SIGTERM set `stop` (to [`stop::CTRL_C`], [`stop::SIGTERM`]) instead of killing the
/// process, so the recording is finished and indexed.
pub fn install_signal_handlers(stop_flag: &Arc<AtomicUsize>) -> Result<()> {
    for (signal, code) in [
        (signal_hook::consts::SIGINT, stop::CTRL_C),
        (signal_hook::consts::SIGTERM, stop::SIGTERM),
    ] {
        signal_hook::flag::register_usize(signal, stop_flag.clone(), code).map_err(
            crate::error::io_error("install signal handler for", format!("signal {signal}")),
        )?;
    }
    Ok(())
}

/// Records until `stop` becomes non-zero (a signal, see [`install_signal_handlers`]), the duration
/// ends or the size limit is reached.
pub fn record(opts: &RecordOptions, stop_flag: Arc<AtomicUsize>) -> Result<RecordReport> {
    if opts.roles.is_empty() {
        return Err(AcquireError::Config("no topics to record".into()));
    }
    for role in &opts.roles {
        role.service_name(&opts.rig)?;
    }
    let counters = Arc::new(Counters::new(
        opts.roles.iter().map(|r| (*r, r.default_topic().to_owned())),
    ));
    let queue = Arc::new(BatchQueue::new(opts.effective_queue_capacity()));
    let started = Instant::now();
    let sink = Sink::create(
        SinkOptions {
            out: opts.out.clone(),
            split_size: opts.split_size_bytes,
            max_size: opts.max_size_bytes,
            flush_interval: opts.flush_interval,
            compression: opts.compression,
            compression_threads: opts.compression_threads,
            chunk_size: opts.chunk_size_bytes,
            fsync: opts.fsync,
            trial: opts.trial.clone(),
            robot: opts.robot.clone(),
            roles: opts.roles.clone(),
        },
        counters.clone(),
        started,
    )?;
    let first_file = sink.paths().first().cloned().unwrap_or_else(|| opts.out.clone());

    let receive_opts = ReceiveOptions {
        rig: opts.rig.clone(),
        roles: opts.roles.clone(),
        rates: opts.roles.iter().map(|r| opts.rate_hz(*r)).collect(),
        max_queue_wait: opts.max_queue_wait,
    };
    let (ready_tx, ready_rx) = std::sync::mpsc::sync_channel(1);
    let receiver = {
        let (queue, counters, stop_flag) = (queue.clone(), counters.clone(), stop_flag.clone());
        std::thread::Builder::new()
            .name("acquire-receive".into())
            .spawn(move || {
                receive_loop(&receive_opts, &queue, &counters, &stop_flag, |r| {
                    let _ = ready_tx.send(r);
                })
            })
            .map_err(crate::error::io_error("spawn", "receive thread"))?
    };
    let writer = {
        let (queue, stop_flag) = (queue.clone(), stop_flag.clone());
        std::thread::Builder::new()
            .name("acquire-write".into())
            .spawn(move || sink.run(&queue, &stop_flag))
            .map_err(crate::error::io_error("spawn", "write thread"))?
    };

    let setup = ready_rx
        .recv()
        .unwrap_or(Err(AcquireError::ThreadPanicked { thread: "receive" }));
    if let Err(e) = setup {
        stop_flag.store(stop::SETUP_FAILED, Ordering::Relaxed);
        let _ = receiver.join();
        let _ = writer.join();
        return Err(e);
    }
    if opts.status != StatusMode::Off {
        eprintln!(
            "recording nullstiff/{}/{{{}}} into {}",
            opts.rig,
            opts.roles.iter().map(|r| r.name()).collect::<Vec<_>>().join(","),
            first_file.display()
        );
    }

    watch(opts, &counters, &stop_flag, started);

    let received = receiver
        .join()
        .map_err(|_| AcquireError::ThreadPanicked { thread: "receive" })?;
    let written = writer
        .join()
        .map_err(|_| AcquireError::ThreadPanicked { thread: "write" })?;
    if opts.status == StatusMode::Text && std::io::stderr().is_terminal() {
        eprintln!();
    }
    let (snapshot, files) = written?;
    received?;
    Ok(RecordReport {
        snapshot,
        files,
        stop_reason: stop::reason(stop_flag.load(Ordering::Relaxed)),
    })
}

/// The calling thread's part: status lines and the duration, until something sets `stop`.
fn watch(opts: &RecordOptions, counters: &Counters, stop_flag: &AtomicUsize, started: Instant) {
    let tty = std::io::stderr().is_terminal();
    let mut previous = (counters.snapshot(), started);
    let mut next_status = started + opts.status_interval;
    while stop_flag.load(Ordering::Relaxed) == 0 {
        std::thread::sleep(Duration::from_millis(20));
        let now = Instant::now();
        if let Some(duration) = opts.duration
            && now.duration_since(started) >= duration
        {
            let _ = stop_flag.compare_exchange(0, stop::DURATION, Ordering::Relaxed, Ordering::Relaxed);
        }
        if now < next_status || opts.status == StatusMode::Off {
            continue;
        }
        next_status = now + opts.status_interval;
        let mut snapshot = counters.snapshot();
        snapshot.elapsed_s = now.duration_since(started).as_secs_f64();
        let snapshot = snapshot.with_rates(Some(&previous.0), now.duration_since(previous.1));
        let mut err = std::io::stderr().lock();
        let _ = match opts.status {
            StatusMode::Json => writeln!(err, "{}", serde_json::to_string(&snapshot).unwrap_or_default()),
            StatusMode::Text if tty => write!(err, "\r\x1b[2K{}", snapshot.status_line()),
            _ => writeln!(err, "{}", snapshot.status_line()),
        };
        let _ = err.flush();
        previous = (snapshot, now);
    }
}
