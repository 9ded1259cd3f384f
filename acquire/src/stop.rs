//! How a recording or a gateway is told to stop, and why it stopped.
//!
//! One [`StopFlag`] is shared by the threads of a command and by the signal handlers. It holds the
//! first [`StopReason`] that stopped it, except that a failure replaces the reason stopping began
//! with (a write that fails while the recording drains after Ctrl-C is what the file must say).

use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};

use crate::error::{Result, io_error};

/// Why a recording, one file of it, or a gateway ended: the `stop_reason` of the
/// `nullstiff.recorder_summary` record and of the reports, as [`StopReason::as_str`] spells it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum StopReason {
    /// Nothing stopped it yet (or its threads ended on their own, as when the subscribers could not
    /// be set up before the flag said so): `running`.
    Running,
    /// SIGINT: `ctrl-c`.
    CtrlC,
    /// SIGTERM: `sigterm`.
    Sigterm,
    /// `--duration` elapsed: `duration`.
    Duration,
    /// `--max-size` reached: `max-size`.
    MaxSize,
    /// Writing failed: `write-failed`.
    WriteFailed,
    /// The subscribers could not be set up: `setup-failed`.
    SetupFailed,
    /// Receiving from iceoryx2 failed: `receive-failed`.
    ReceiveFailed,
    /// The file reached `--split-size` and the recording goes on in the next one: `split`.
    Split,
    /// The file was salvaged by `acquire recover`: `recovered`.
    Recovered,
}

impl StopReason {
    /// Every reason, at the index of its code in a [`StopFlag`].
    const ALL: [Self; 10] = [
        Self::Running,
        Self::CtrlC,
        Self::Sigterm,
        Self::Duration,
        Self::MaxSize,
        Self::WriteFailed,
        Self::SetupFailed,
        Self::ReceiveFailed,
        Self::Split,
        Self::Recovered,
    ];

    /// The text written as `stop_reason` and printed.
    pub const fn as_str(self) -> &'static str {
        match self {
            Self::Running => "running",
            Self::CtrlC => "ctrl-c",
            Self::Sigterm => "sigterm",
            Self::Duration => "duration",
            Self::MaxSize => "max-size",
            Self::WriteFailed => "write-failed",
            Self::SetupFailed => "setup-failed",
            Self::ReceiveFailed => "receive-failed",
            Self::Split => "split",
            Self::Recovered => "recovered",
        }
    }

    /// The reason's code in a [`StopFlag`] (0 is running).
    const fn code(self) -> usize {
        self as usize
    }
}

impl std::fmt::Display for StopReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// The stop flag of one command, shared by its threads (clones share it) and its signal handlers.
#[derive(Debug, Clone, Default)]
pub struct StopFlag(Arc<AtomicUsize>);

impl StopFlag {
    /// A flag that says running.
    pub fn new() -> Self {
        Self::default()
    }

    /// Makes SIGINT and SIGTERM stop the flag ([`StopReason::CtrlC`], [`StopReason::Sigterm`])
    /// instead of killing the process, so the recording is finished and indexed.
    pub fn stop_on_signals(&self) -> Result<()> {
        for (signal, reason) in [
            (signal_hook::consts::SIGINT, StopReason::CtrlC),
            (signal_hook::consts::SIGTERM, StopReason::Sigterm),
        ] {
            signal_hook::flag::register_usize(signal, Arc::clone(&self.0), reason.code())
                .map_err(io_error("install signal handler for", format!("signal {signal}")))?;
        }
        Ok(())
    }

    /// Whether nothing has stopped it yet (one relaxed load: cheap enough for every polling round).
    #[inline]
    pub fn is_running(&self) -> bool {
        self.0.load(Ordering::Relaxed) == StopReason::Running.code()
    }

    /// Stops for `reason`, unless something stopped it before.
    pub fn stop(&self, reason: StopReason) {
        let _ = self.0.compare_exchange(
            StopReason::Running.code(),
            reason.code(),
            Ordering::Relaxed,
            Ordering::Relaxed,
        );
    }

    /// Stops for `reason`, replacing the reason it stopped for: a failure outranks why stopping began.
    pub fn fail(&self, reason: StopReason) {
        self.0.store(reason.code(), Ordering::Relaxed);
    }

    /// Why it stopped ([`StopReason::Running`] while it runs).
    pub fn reason(&self) -> StopReason {
        // Only `stop`, `fail` and the signal handlers store, all with a reason's code.
        StopReason::ALL
            .get(self.0.load(Ordering::Relaxed))
            .copied()
            .unwrap_or(StopReason::Running)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_first_reason_stays_unless_a_failure_replaces_it() {
        let flag = StopFlag::new();
        assert!(flag.is_running());
        assert_eq!(flag.reason(), StopReason::Running);
        flag.stop(StopReason::Duration);
        flag.clone().stop(StopReason::MaxSize);
        assert!(!flag.is_running());
        assert_eq!(flag.reason(), StopReason::Duration, "the first reason wins");
        flag.fail(StopReason::WriteFailed);
        assert_eq!(flag.reason(), StopReason::WriteFailed);
    }

    #[test]
    fn reasons_keep_their_codes_and_names() {
        let names: Vec<&str> = StopReason::ALL.iter().map(|r| r.as_str()).collect();
        assert_eq!(
            names,
            [
                "running",
                "ctrl-c",
                "sigterm",
                "duration",
                "max-size",
                "write-failed",
                "setup-failed",
                "receive-failed",
                "split",
                "recovered"
            ]
        );
        for (code, reason) in StopReason::ALL.iter().enumerate() {
            assert_eq!(reason.code(), code);
            assert_eq!(reason.to_string(), reason.as_str());
        }
    }
}
