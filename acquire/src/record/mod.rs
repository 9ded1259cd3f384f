//! `acquire record`: the recorder's threads and how they stop.
//!
//! What to record and how is [`RecordOptions`] (in [`options`], with the config file and the
//! command-line values it is made from).
//!
//! * The **receive thread** owns the iceoryx2 node and subscribers. It polls them, accounts sequence
//!   gaps per publisher, encodes each sample as CDR and queues batches (see [`receive`]).
//! * The **write thread** owns the file. It writes batches, and every `flush_interval` writes a
//!   `/recorder/stats` message, closes the chunk and syncs, so a crash loses at most the last interval
//!   (see [`sink`]).
//! * The **calling thread** prints the status line, watches the duration and the stop flag, and joins
//!   the other two. On stop the receive thread takes what the subscribers still hold, closes the
//!   queue; the write thread drains it, writes the summary record and finishes the file.
//! * With `--foxglove`, the **viewer thread** takes copies of what the write thread wrote (never
//!   waited on) into the Foxglove server (see [`foxglove`]).

use std::io::{IsTerminal, Write};
use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

use crate::error::{AcquireError, Result};
use crate::stop::{StopFlag, StopReason};

pub mod foxglove;
pub mod options;
pub mod queue;
pub(crate) mod receive;
mod sink;
pub mod stats;

use queue::BatchQueue;
use receive::receive_loop;
use sink::Sink;
use stats::{Counters, Snapshot};

pub use options::{ReceiveOptions, RecordConfig, RecordFlags, RecordOptions, SinkOptions, StatusMode};
pub use sink::part_path;

/// The outcome of a recording.
#[derive(Debug, Clone)]
pub struct RecordReport {
    /// Final counters.
    pub snapshot: Snapshot,
    /// Files written.
    pub files: Vec<PathBuf>,
    /// Why it stopped (`ctrl-c`, `sigterm`, `duration`, `max-size`, ...).
    pub stop_reason: StopReason,
}

impl RecordReport {
    /// The final summary as `acquire record` prints it: the files, why it stopped and the table, or
    /// with `json` one object (`files`, `stop_reason`, `summary`).
    pub fn print(&self, out: &mut dyn Write, json: bool) -> std::io::Result<()> {
        if json {
            let json = serde_json::json!({
                "files": self.files,
                "stop_reason": self.stop_reason.as_str(),
                "summary": self.snapshot,
            });
            writeln!(out, "{json:#}")
        } else {
            let files: Vec<String> = self.files.iter().map(|p| p.display().to_string()).collect();
            writeln!(
                out,
                "recorded {} (stopped: {})",
                files.join(", "),
                self.stop_reason
            )?;
            writeln!(out, "{}", self.snapshot.summary_table())
        }
    }
}

/// Records until `stop_flag` stops (a signal, see [`StopFlag::stop_on_signals`]), the duration ends
/// or the size limit is reached.
pub fn record(opts: &RecordOptions, stop_flag: &StopFlag) -> Result<RecordReport> {
    if opts.roles.is_empty() {
        return Err(AcquireError::Config("no topics to record".into()));
    }
    for role in &opts.roles {
        role.service_name(opts.rig())?;
    }
    let counters = Arc::new(Counters::new(
        opts.roles.iter().map(|r| (*r, r.default_topic().to_owned())),
    ));
    let queue = Arc::new(BatchQueue::new(opts.effective_queue_capacity()));
    // Before the file: an address that cannot be served leaves nothing behind.
    let mut live = opts
        .foxglove
        .map(|addr| foxglove::Foxglove::start(addr, &opts.roles, opts.sink.frames.as_ref()))
        .transpose()?;
    let started = Instant::now();
    let sink = Sink::create(opts.sink.clone(), opts.roles.clone(), counters.clone(), started)?
        .with_live(live.as_ref().and_then(|l| l.take_tap()));
    let first_file = (sink.paths().first().cloned()).unwrap_or_else(|| opts.sink.out.clone());

    let (receive_opts, roles) = (opts.receive.clone(), opts.roles.clone());
    let (ready_tx, ready_rx) = std::sync::mpsc::sync_channel(1);
    let receiver = {
        let (queue, counters, stop_flag) = (queue.clone(), counters.clone(), stop_flag.clone());
        std::thread::Builder::new()
            .name("acquire-receive".into())
            .spawn(move || {
                receive_loop(&receive_opts, &roles, &queue, &counters, &stop_flag, |r| {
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
        stop_flag.fail(StopReason::SetupFailed);
        let _ = receiver.join();
        let _ = writer.join();
        return Err(e);
    }
    if opts.status != StatusMode::Off {
        eprintln!(
            "recording nullstiff/{}/{{{}}} into {}",
            opts.rig(),
            opts.roles.iter().map(|r| r.name()).collect::<Vec<_>>().join(","),
            first_file.display()
        );
        if let Some(live) = &live {
            eprintln!("serving the rig to Foxglove on {} (Open connection)", live.url());
        }
    }

    watch(opts, &counters, live.as_ref(), stop_flag, started);

    // Both are joined before either result counts: a receive thread that panicked has closed the
    // queue (see `receive`), and the writer must still finish and index the file.
    let received = receiver.join();
    let written = writer.join();
    if opts.status == StatusMode::Text && std::io::stderr().is_terminal() {
        eprintln!();
    }
    let written = written.map_err(|_| AcquireError::ThreadPanicked { thread: "write" })?;
    let received = received.map_err(|_| AcquireError::ThreadPanicked { thread: "receive" });
    let (mut snapshot, files) = written?;
    snapshot.foxglove = live.as_mut().map(|l| l.stop());
    received??;
    Ok(RecordReport {
        snapshot,
        files,
        stop_reason: stop_flag.reason(),
    })
}

/// The calling thread's part: status lines and the duration, until something sets `stop`.
fn watch(
    opts: &RecordOptions,
    counters: &Counters,
    live: Option<&foxglove::Foxglove>,
    stop_flag: &StopFlag,
    started: Instant,
) {
    let tty = std::io::stderr().is_terminal();
    let mut previous = (counters.snapshot(), started);
    let mut next_status = started + opts.status_interval;
    while stop_flag.is_running() {
        std::thread::sleep(Duration::from_millis(20));
        let now = Instant::now();
        if let Some(duration) = opts.duration
            && now.duration_since(started) >= duration
        {
            stop_flag.stop(StopReason::Duration);
        }
        if now < next_status || opts.status == StatusMode::Off {
            continue;
        }
        next_status = now + opts.status_interval;
        let mut snapshot = counters.snapshot();
        snapshot.elapsed_s = now.duration_since(started).as_secs_f64();
        snapshot.foxglove = live.map(|l| l.snapshot());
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
