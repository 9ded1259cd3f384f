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
//! * [`netft::tare()`]: `acquire tare`, asks a running `acquire netft` to tare from its next N samples.
//! * [`ros2::run_bridge`]: `acquire ros2`, ROS 2 topics (DDS, no ROS install) onto the rig's services.
//! * [`run::run_plan`]: `acquire run`, the robot driven through a plan over ROS 2.
//! * [`recover::recover`]: `acquire recover`, a truncated or damaged file into a valid, indexed one.
//! * [`record::stats`]: the counters behind the status line, the stats topic and the
//!   `nullstiff.recorder_summary` record.
//! * [`stop`]: the flag that stops a recording or a gateway, and [`stop::StopReason`], why it stopped.
//! * [`AcquireError`]: the one error type.
//!
//! Files follow [`nullstiff_schemas::file`]: `publish_time` is the source stamp, `log_time` the receive
//! time, `sequence` the publisher's sequence number (low 32 bits).
//!
//! # Example
//!
//! ```no_run
//! use std::time::Duration;
//! use nullstiff_acquire::record::{RecordOptions, record};
//! use nullstiff_acquire::stop::StopFlag;
//!
//! # fn main() -> Result<(), nullstiff_acquire::AcquireError> {
//! let mut opts = RecordOptions::new("trial.mcap", "lab1");
//! opts.duration = Some(Duration::from_secs(60));
//! let stop = StopFlag::new();
//! stop.stop_on_signals()?;
//! let report = record(&opts, &stop)?;
//! println!("{}", report.snapshot.summary_table());
//! # Ok(())
//! # }
//! ```

#![warn(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod error;
pub mod mark;
pub mod netft;
pub mod record;
pub mod recover;
pub mod ros2;
pub mod run;
pub mod stop;

pub use error::{AcquireError, Result};
pub use nullstiff_schemas::live::now_ns;
pub use record::part_path;

/// `s` seconds as a duration; the error names the command-line flag.
pub fn seconds(flag: &str, s: f64) -> Result<std::time::Duration> {
    std::time::Duration::try_from_secs_f64(s)
        .map_err(|_| AcquireError::Config(format!("--{flag} {s}: not a duration in seconds")))
}
