//! The recorder: iceoryx2 services of a rig into lossless, self-describing MCAP files.
//!
//! # Main items
//!
//! * [`record::record`] with [`record::RecordOptions`]: `acquire record`. A receive thread drains
//!   the rig's subscribers and counts sequence gaps per publisher; a write thread writes zstd chunks,
//!   flushing (chunk closed, `/recorder/stats` message, `fdatasync`) at least once a second; a
//!   bounded queue between them keeps memory bounded and counts every sample it cannot hold.
//! * [`mark::mark`]: `acquire mark`, one trial event into a running recording.
//! * [`netft::run_gateway`]: `acquire netft`, an ATI Net F/T sensor's RDT stream onto the wrench service.
//! * [`tare::tare`]: `acquire tare`, asks a running `acquire netft` to tare from its next N samples.
//! * [`recover::recover`]: `acquire recover`, a truncated or damaged file into a valid, indexed one.
//! * [`stats`]: the counters behind the status line, the stats topic and the
//!   `nullstiff.recorder_summary` record.
//! * [`AcquireError`]: the one error type.
//!
//! Files follow [`nullstiff_schemas::file`]: `publish_time` is the source stamp, `log_time` the receive
//! time, `sequence` the publisher's sequence number (low 32 bits).
//!
//! # Example
//!
//! ```no_run
//! use std::sync::{Arc, atomic::AtomicUsize};
//! use std::time::Duration;
//! use nullstiff_acquire::record::{RecordOptions, install_signal_handlers, record};
//!
//! # fn main() -> Result<(), nullstiff_acquire::AcquireError> {
//! let mut opts = RecordOptions::new("trial.mcap", "lab1");
//! opts.duration = Some(Duration::from_secs(60));
//! let stop = Arc::new(AtomicUsize::new(0));
//! install_signal_handlers(&stop)?;
//! let report = record(&opts, stop)?;
//! println!("{}", report.snapshot.summary_table());
//! # Ok(())
//! # }
//! ```

#![warn(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

pub mod cli;
mod error;
pub mod mark;
pub mod netft;
pub mod queue;
mod receive;
pub mod record;
pub mod recover;
mod sink;
pub mod stats;
pub mod tare;

pub use error::{AcquireError, Result};
pub use receive::now_ns;
pub use sink::part_path;

/// Stop codes of the recorder's stop flag, and their names in `stop_reason`.
pub mod stop {
    /// Still recording.
    pub const RUNNING: usize = 0;
    /// SIGINT.
    pub const CTRL_C: usize = 1;
    /// SIGTERM.
    pub const SIGTERM: usize = 2;
    /// `--duration` elapsed.
    pub const DURATION: usize = 3;
    /// `--max-size` reached.
    pub const MAX_SIZE: usize = 4;
    /// Writing failed.
    pub const WRITE_FAILED: usize = 5;
    /// The subscribers could not be set up.
    pub const SETUP_FAILED: usize = 6;
    /// Receiving from iceoryx2 failed.
    pub const RECEIVE_FAILED: usize = 7;

    /// The `stop_reason` text of a code.
    pub fn reason(code: usize) -> &'static str {
        match code {
            RUNNING => "running",
            CTRL_C => "ctrl-c",
            SIGTERM => "sigterm",
            DURATION => "duration",
            MAX_SIZE => "max-size",
            WRITE_FAILED => "write-failed",
            SETUP_FAILED => "setup-failed",
            RECEIVE_FAILED => "receive-failed",
            _ => "unknown",
        }
    }
}
