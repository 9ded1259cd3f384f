//! Shared helpers for the end-to-end tests: the workspace binaries, processes under watchdogs, and the
//! messages a synthetic trial must produce.
//!
//! The binaries are looked up next to the test executable (`target/<profile>/datasets`,
//! `target/<profile>/acquire`); `cargo test --workspace` builds them.

use std::collections::BTreeMap;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::mpsc::{Receiver, RecvTimeoutError, channel};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail, ensure};

pub mod netft_sim;
pub mod python;

/// A workspace binary, e.g. `acquire` or `datasets`, from the target folder of the running test.
pub fn bin(name: &str) -> Result<PathBuf> {
    let exe = std::env::current_exe()?;
    // target/<profile>/deps/<test> → target/<profile>/<name>
    let profile_dir = exe
        .parent()
        .and_then(Path::parent)
        .context("test executable has no target/<profile> folder")?;
    let path = profile_dir.join(format!("{name}{}", std::env::consts::EXE_SUFFIX));
    ensure!(
        path.is_file(),
        "binary {} is missing: build it first (`cargo test --workspace` does, or `cargo build {}-p {}`)",
        path.display(),
        if profile_dir.ends_with("release") {
            "--release "
        } else {
            ""
        },
        match name {
            "acquire" => "nullstiff-acquire",
            "datasets" => "nullstiff-datasets",
            other => other,
        }
    );
    Ok(path)
}

/// A rig name unique to this test process and tag, so tests can run in parallel.
pub fn rig(tag: &str) -> String {
    format!("e2e-{tag}-{}", std::process::id())
}

/// A child process whose stderr lines are collected by a thread.
pub struct Proc {
    /// The process.
    pub child: Child,
    lines: Receiver<String>,
    /// Every stderr line seen so far.
    pub stderr: Vec<String>,
    name: String,
}

impl Proc {
    /// Starts `program args...` with stdout and stderr piped.
    pub fn spawn(program: &Path, args: &[&str]) -> Result<Self> {
        Self::spawn_with_env(program, args, &[])
    }

    /// [`Proc::spawn`] with further environment variables.
    pub fn spawn_with_env(program: &Path, args: &[&str], env: &[(&str, &str)]) -> Result<Self> {
        let mut child = Command::new(program)
            .args(args)
            .envs(env.iter().copied())
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .with_context(|| format!("spawn {}", program.display()))?;
        let (tx, lines) = channel();
        let stderr = child.stderr.take().context("stderr")?;
        std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines() {
                let Ok(line) = line else { break };
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        Ok(Self {
            child,
            lines,
            stderr: Vec::new(),
            name: program
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default(),
        })
    }

    /// Waits for a stderr line that satisfies `pred`, at most `timeout`; returns it.
    pub fn wait_line(&mut self, timeout: Duration, mut pred: impl FnMut(&str) -> bool) -> Result<String> {
        let deadline = Instant::now() + timeout;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.lines.recv_timeout(left) {
                Ok(line) => {
                    self.stderr.push(line.clone());
                    if pred(&line) {
                        return Ok(line);
                    }
                }
                Err(RecvTimeoutError::Timeout) => bail!(
                    "watchdog: {} printed no expected line within {timeout:?}; stderr so far:\n{}",
                    self.name,
                    self.stderr.join("\n")
                ),
                Err(RecvTimeoutError::Disconnected) => bail!(
                    "{} closed stderr before the expected line; stderr:\n{}",
                    self.name,
                    self.stderr.join("\n")
                ),
            }
        }
    }

    /// The next JSON status line (`acquire record --status json`) that satisfies `pred`.
    pub fn wait_status(
        &mut self,
        timeout: Duration,
        mut pred: impl FnMut(&serde_json::Value) -> bool,
    ) -> Result<serde_json::Value> {
        let line = self.wait_line(timeout, |line| {
            serde_json::from_str::<serde_json::Value>(line).is_ok_and(|v| v.is_object() && pred(&v))
        })?;
        Ok(serde_json::from_str(&line)?)
    }

    /// Sends a signal by name (`TERM`, `INT`, `KILL`).
    pub fn signal(&self, signal: &str) -> Result<()> {
        let status = Command::new("kill")
            .args([format!("-{signal}"), self.child.id().to_string()])
            .status()?;
        ensure!(status.success(), "kill -{signal} failed");
        Ok(())
    }

    /// Waits for exit at most `timeout` (then kills it and fails); returns the status and stdout.
    pub fn wait(mut self, timeout: Duration) -> Result<(ExitStatus, String, Vec<String>)> {
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(status) = self.child.try_wait()? {
                let mut stdout = String::new();
                if let Some(mut out) = self.child.stdout.take() {
                    std::io::Read::read_to_string(&mut out, &mut stdout)?;
                }
                // Collect the rest of stderr (the thread ends when the pipe closes).
                while let Ok(line) = self.lines.recv_timeout(Duration::from_secs(5)) {
                    self.stderr.push(line);
                }
                return Ok((status, stdout, std::mem::take(&mut self.stderr)));
            }
            if Instant::now() >= deadline {
                let _ = self.child.kill();
                bail!(
                    "watchdog: {} did not exit within {timeout:?}; stderr:\n{}",
                    self.name,
                    self.stderr.join("\n")
                );
            }
            while let Ok(line) = self.lines.try_recv() {
                self.stderr.push(line);
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        // A failing test must not leave a recorder or a rig running.
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// Starts `acquire record` with JSON status and waits until it reports that it records.
pub fn start_recorder(out: &Path, rig: &str, extra: &[&str]) -> Result<Proc> {
    let out = out.to_string_lossy().into_owned();
    let mut args = vec!["record", "--out", &out, "--rig", rig, "--status", "json"];
    args.extend_from_slice(extra);
    let mut proc = Proc::spawn(&bin("acquire")?, &args)?;
    proc.wait_line(Duration::from_secs(60), |l| l.starts_with("recording "))?;
    Ok(proc)
}

/// Starts `datasets publish --robot mrr-r1 --postures N` on `rig`, waiting for subscribers.
pub fn start_publisher(rig: &str, postures: usize, speed: f64, extra: &[&str]) -> Result<Proc> {
    start_publisher_with_env(rig, postures, speed, extra, &[])
}

/// [`start_publisher`] with further environment variables.
pub fn start_publisher_with_env(
    rig: &str,
    postures: usize,
    speed: f64,
    extra: &[&str],
    env: &[(&str, &str)],
) -> Result<Proc> {
    let (postures, speed) = (postures.to_string(), speed.to_string());
    let mut args = vec![
        "publish",
        "--robot",
        "mrr-r1",
        "--postures",
        &postures,
        "--speed",
        &speed,
        "--wait-for-subscribers",
        "60",
        "--rig",
        rig,
    ];
    args.extend_from_slice(extra);
    Proc::spawn_with_env(&bin("datasets")?, &args, env)
}

/// One message as the file has it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Msg {
    /// MCAP sequence.
    pub sequence: u32,
    /// Source stamp.
    pub publish_ns: u64,
    /// Receive time.
    pub log_ns: u64,
    /// CDR bytes.
    pub data: Vec<u8>,
}

/// The topics a recording draws the robot with (see `nullstiff_schemas::viewer`).
pub const VIEWER_TOPICS: [&str; 3] = [
    nullstiff_schemas::viewer::ROBOT_DESCRIPTION_TOPIC,
    nullstiff_schemas::viewer::TF_STATIC_TOPIC,
    nullstiff_schemas::viewer::TF_TOPIC,
];

/// Messages per topic, in file order; each trial message is decoded, the viewer topics' only kept.
pub fn messages_by_topic(bytes: &[u8]) -> Result<BTreeMap<String, Vec<Msg>>> {
    let mut out: BTreeMap<String, Vec<Msg>> = BTreeMap::new();
    for message in mcap::MessageStream::new(bytes)? {
        let message = message?;
        if !VIEWER_TOPICS.contains(&message.channel.topic.as_str()) {
            nullstiff_schemas::file::decode_message(&message)
                .with_context(|| format!("decode {} #{}", message.channel.topic, message.sequence))?;
        }
        out.entry(message.channel.topic.clone()).or_default().push(Msg {
            sequence: message.sequence,
            publish_ns: message.publish_time,
            log_ns: message.log_time,
            data: message.data.into_owned(),
        });
    }
    Ok(out)
}

/// The messages `datasets publish --robot mrr-r1 --postures N` sends, per topic in sequence order:
/// the same trial written to a file in-process, without the viewer topics (a recorder given no robot
/// draws none).
pub fn expected_trial(postures: usize) -> Result<BTreeMap<String, Vec<Msg>>> {
    let mut messages = generated_trial(postures)?;
    messages.retain(|topic, _| !VIEWER_TOPICS.contains(&topic.as_str()));
    Ok(messages)
}

/// [`expected_trial`] with the viewer topics `datasets` draws for the robot.
pub fn generated_trial(postures: usize) -> Result<BTreeMap<String, Vec<Msg>>> {
    use nullstiff_datasets::{RobotDescription, Trial, TrialConfig, write::write_trial};
    let source = RobotDescription::read("mrr-r1")?;
    let trial = Trial::plan(
        source.robot().clone(),
        TrialConfig {
            postures,
            ..TrialConfig::default()
        },
    )?;
    let (_, cursor) = write_trial(&trial, &source, std::io::Cursor::new(Vec::new()), || {})?;
    messages_by_topic(&cursor.into_inner())
}

/// The `topics` of a JSON status or summary, as topic → (received, sequence_gaps, dropped).
pub fn status_topics(status: &serde_json::Value) -> BTreeMap<String, (u64, u64, u64)> {
    let mut out = BTreeMap::new();
    if let Some(topics) = status["topics"].as_array() {
        for t in topics {
            let n = |k: &str| t[k].as_u64().unwrap_or(0);
            out.insert(
                t["topic"].as_str().unwrap_or_default().to_owned(),
                (n("received"), n("sequence_gaps"), n("dropped")),
            );
        }
    }
    out
}

/// The Frobenius-norm error of a matrix relative to the true one, ‖a − truth‖ / ‖truth‖.
pub fn relative_error(a: &[Vec<f64>], truth: &[Vec<f64>]) -> f64 {
    let (mut num, mut den) = (0.0, 0.0);
    for (row, true_row) in a.iter().zip(truth) {
        for (x, x_true) in row.iter().zip(true_row) {
            num += (x - x_true).powi(2);
            den += x_true.powi(2);
        }
    }
    (num / den).sqrt()
}
