//! The analysis beside the run (`--loads live`, `--verify-kxd`): `analyze live` as a child process on
//! the rig's services, its `--json` events read back as the results' own type ([`LiveEvent`]).
//!
//! acquire does not link the analysis (polars); a child runs the one live segmentation and fit there
//! is, on the same streams the recorder records. It decides when a load's hold and the zero plateau
//! after it have been seen, identifies the joint stiffness from the planned postures, finds the
//! optimum for Kxd and verifies the posture measured there.

use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::mpsc::{Receiver, RecvTimeoutError, channel};
use std::time::{Duration, Instant};

use nullstiff_schemas::results::LiveEvent;

use crate::error::{AcquireError, Result};

/// What the child says on stderr once it watches the rig.
const READY: &str = "watching nullstiff/";

/// `analyze live` on the rig, and what it has said.
pub(crate) struct LiveAnalysis {
    child: Child,
    events: Receiver<std::result::Result<LiveEvent, String>>,
}

/// One line of the child's stdout as an event; a line that is not one is an error naming it.
fn parse(line: &str) -> std::result::Result<LiveEvent, String> {
    serde_json::from_str(line).map_err(|e| {
        let start: String = line.chars().take(120).collect();
        format!("analyze live wrote a line that is not an event ({e}): {start}")
    })
}

/// The `analyze` beside this `acquire`, as `./run` and `cargo install` put them; else the `PATH`'s.
fn analyze_binary() -> PathBuf {
    std::env::current_exe()
        .ok()
        .and_then(|exe| {
            let sibling = exe.with_file_name(format!("analyze{}", std::env::consts::EXE_SUFFIX));
            sibling.is_file().then_some(sibling)
        })
        .unwrap_or_else(|| PathBuf::from("analyze"))
}

impl LiveAnalysis {
    /// Starts `analyze live` for `robot` (a preset or robot file, with its tip link) on `rig`, and
    /// waits until it watches the rig, at most `timeout`; with `kxd`, postures from `verify_from` on
    /// are verified against the identification before them.
    pub(crate) fn start(
        rig: &str,
        robot: &str,
        tip_link: Option<&str>,
        kxd: Option<&str>,
        verify_from: usize,
        timeout: Duration,
    ) -> Result<Self> {
        let binary = analyze_binary();
        let mut command = Command::new(&binary);
        command.args(["live", "--json", "--rig", rig, "--robot", robot]);
        if let Some(tip) = tip_link {
            command.args(["--tip", tip]);
        }
        if let Some(kxd) = kxd {
            command.args(["--kxd", kxd, "--verify-from", &verify_from.to_string()]);
        }
        let mut child = command
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| {
                AcquireError::Run(format!(
                    "cannot start {} for the live analysis: {e} (is it built beside acquire, or on \
                     PATH?)",
                    binary.display()
                ))
            })?;
        let (stdout, stderr) = match (child.stdout.take(), child.stderr.take()) {
            (Some(stdout), Some(stderr)) => (stdout, stderr),
            _ => return Err(AcquireError::Run("the live analysis has no output pipes".into())),
        };
        let (ready_tx, ready_rx) = channel::<std::result::Result<(), String>>();
        std::thread::spawn(move || {
            // Its log goes on to the operator; its last words say why it stopped.
            let mut last = String::new();
            let mut ready = Some(ready_tx);
            for line in BufReader::new(stderr).lines().map_while(std::result::Result::ok) {
                eprintln!("analyze live: {line}");
                if line.starts_with(READY)
                    && let Some(tx) = ready.take()
                {
                    let _ = tx.send(Ok(()));
                }
                last = line;
            }
            if let Some(tx) = ready {
                let _ = tx.send(Err(last));
            }
        });
        let (events_tx, events) = channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines().map_while(std::result::Result::ok) {
                if events_tx.send(parse(&line)).is_err() {
                    break;
                }
            }
        });
        let analysis = Self { child, events };
        match ready_rx.recv_timeout(timeout) {
            Ok(Ok(())) => Ok(analysis),
            Ok(Err(last)) => Err(AcquireError::Run(format!(
                "the live analysis stopped before it watched the rig: {last}"
            ))),
            Err(_) => Err(AcquireError::Run(format!(
                "the live analysis did not watch nullstiff/{rig} within {:.0} s",
                timeout.as_secs_f64()
            ))),
        }
    }

    /// The next event, if one comes within `timeout`; warnings are passed on to the operator here.
    pub(crate) fn next(&mut self, timeout: Duration) -> Result<Option<LiveEvent>> {
        match self.events.recv_timeout(timeout) {
            Ok(Ok(LiveEvent::Warning { message, .. })) => {
                eprintln!("analyze live: warning: {message}");
                Ok(None)
            }
            Ok(Ok(event)) => Ok(Some(event)),
            Ok(Err(why)) => Err(AcquireError::Run(why)),
            Err(RecvTimeoutError::Timeout) => Ok(None),
            Err(RecvTimeoutError::Disconnected) => {
                let status = self.child.wait().map(|s| s.to_string()).unwrap_or_default();
                Err(AcquireError::Run(format!(
                    "the live analysis stopped ({status}); its log above says why"
                )))
            }
        }
    }

    /// Waits for the first event `pick` takes, at most `timeout`, calling `between` (the run's
    /// safety checks) between looks.
    pub(crate) fn wait_for<T>(
        &mut self,
        timeout: Duration,
        what: &str,
        mut between: impl FnMut() -> Result<()>,
        mut pick: impl FnMut(LiveEvent) -> Option<T>,
    ) -> Result<T> {
        let until = Instant::now() + timeout;
        while Instant::now() < until {
            between()?;
            if let Some(found) = self.next(Duration::from_millis(10))?.and_then(&mut pick) {
                return Ok(found);
            }
        }
        Err(AcquireError::Run(format!(
            "the live analysis has not seen {what} within {:.0} s",
            timeout.as_secs_f64()
        )))
    }
}

impl Drop for LiveAnalysis {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_line_of_analyze_live_is_read_back_as_its_event_and_anything_else_is_an_error() {
        let line = r#"{"event":"load_done","posture":1,"label":"x+","hold_s":1.25}"#;
        assert_eq!(
            parse(line),
            Ok(LiveEvent::LoadDone {
                posture: 1,
                label: "x+".into(),
                hold_s: 1.25
            })
        );
        let err = parse("Kx 12000 N/m").unwrap_err();
        assert!(err.contains("not an event") && err.contains("Kx 12000"), "{err}");
    }
}
