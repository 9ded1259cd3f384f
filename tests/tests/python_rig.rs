//! The Python package `python/` (`nullstiff-rig`) against the Rust side: a Python rig program into a
//! real `acquire record` (beside an `acquire mark`), its layouts against the ones Rust exports, and its
//! input checks.
//!
//! The package is installed with pip into the test venv under the build cache (`nullstiff_e2e::python`:
//! made once from the pins in `tests/python-requirements.txt`, which needs PyPI the first time).
//! Without Python, or PyPI on the first run, these tests fail, saying so.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Mutex;
use std::time::Duration;

use anyhow::{Context, Result, bail, ensure};
use nullstiff_e2e::python::{self, run};
use nullstiff_e2e::{Proc, messages_by_topic, rig, start_recorder, status_topics};
use nullstiff_schemas::Role;
use nullstiff_schemas::ros::{AnyMessage, decode_any};
use serde::Deserialize;

const WATCHDOG: Duration = Duration::from_secs(120);

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The test venv's python with `python/` freshly installed; made once per test process.
fn python() -> Result<PathBuf> {
    static READY: Mutex<Option<PathBuf>> = Mutex::new(None);
    let mut ready = READY.lock().unwrap_or_else(|e| e.into_inner());
    if let Some(path) = ready.as_ref() {
        return Ok(path.clone());
    }
    let python = python::venv(Path::new(env!("CARGO_TARGET_TMPDIR")))?;
    // pip builds in the package's folder (build/, *.egg-info): a copy keeps the source tree clean.
    let package = Path::new(env!("CARGO_TARGET_TMPDIR")).join("nullstiff-rig-src");
    copy_package(&repo().join("python"), &package)?;
    // From the copy alone: its dependency and build backend are pinned in the venv already, so this
    // reaches no registry. The same version number would otherwise keep an older copy of the code.
    run(
        &python,
        &[
            "-m",
            "pip",
            "install",
            "--quiet",
            "--disable-pip-version-check",
            "--no-index",
            "--no-deps",
            "--no-build-isolation",
            "--force-reinstall",
            &package.to_string_lossy(),
        ],
        "pip install ./python",
    )?;
    *ready = Some(python.clone());
    Ok(python)
}

/// `python/`'s `pyproject.toml` and `nullstiff_rig/*.py` into a fresh `to`.
fn copy_package(from: &Path, to: &Path) -> Result<()> {
    if to.exists() {
        std::fs::remove_dir_all(to)?;
    }
    std::fs::create_dir_all(to.join("nullstiff_rig"))?;
    std::fs::copy(from.join("pyproject.toml"), to.join("pyproject.toml"))?;
    for entry in std::fs::read_dir(from.join("nullstiff_rig"))? {
        let path = entry?.path();
        if path.extension().is_some_and(|e| e == "py") {
            let name = path.file_name().context("a file name")?;
            std::fs::copy(&path, to.join("nullstiff_rig").join(name))?;
        }
    }
    Ok(())
}

fn script(name: &str) -> String {
    repo()
        .join("python/tests")
        .join(name)
        .to_string_lossy()
        .into_owned()
}

#[test]
fn python_payloads_match_the_layout_rust_exports() -> Result<()> {
    let python = python()?;
    let dir = tempfile::tempdir()?;
    // The layout of the Rust types as built now, not only the committed file (a schemas test keeps
    // that one equal to this).
    let json = dir.path().join("layout.json");
    std::fs::write(&json, nullstiff_schemas::layout::layout_json())?;
    let out = run(
        &python,
        &[&script("check_layout.py"), &json.to_string_lossy()],
        "the layout check",
    )?;
    ensure!(
        out.contains("5 payloads, 35 fields checked, 0 differences"),
        "{out}"
    );

    // The check can fail: a layout with one offset moved must be refused.
    let moved =
        nullstiff_schemas::layout::layout_json().replacen("\"offset_bytes\": 16", "\"offset_bytes\": 20", 1);
    std::fs::write(&json, moved)?;
    let refused = Command::new(&python)
        .args([&script("check_layout.py"), &*json.to_string_lossy()])
        .output()?;
    ensure!(!refused.status.success(), "a moved field passed the layout check");
    ensure!(
        String::from_utf8_lossy(&refused.stderr)
            .contains("JointStateSample.count offset: Python 16, Rust 20"),
        "{}",
        String::from_utf8_lossy(&refused.stderr)
    );
    Ok(())
}

#[test]
fn the_python_rig_refuses_bad_input_and_reports_samples_nobody_received() -> Result<()> {
    let python = python()?;
    let out = run(
        &python,
        &[&script("check_api.py"), &rig("py-api")],
        "the API check",
    )?;
    ensure!(out.contains(", 0 failures"), "{out}");
    Ok(())
}

/// One sample as `publish_trial.py` sent it.
#[derive(Debug, Deserialize)]
struct Sent {
    role: String,
    sequence: u32,
    stamp_ns: u64,
    /// IEEE 754 bits of the sample's numbers, in the order of [`numbers_and_texts`].
    value_bits: Vec<u64>,
    texts: Vec<String>,
}

/// A recorded message's numbers and strings, in the order `publish_trial.py` prints them.
fn numbers_and_texts(role: Role, data: &[u8]) -> Result<(Vec<f64>, Vec<String>)> {
    Ok(match decode_any(role.ros_type(), data)? {
        AnyMessage::JointState(m) => {
            ensure!(m.header.frame_id == "link_side" && m.effort.is_empty(), "{m:?}");
            ([m.position, m.velocity].concat(), m.name)
        }
        AnyMessage::Wrench(m) => {
            let (f, t) = (m.wrench.force, m.wrench.torque);
            (vec![f.x, f.y, f.z, t.x, t.y, t.z], vec![m.header.frame_id])
        }
        AnyMessage::TcpPose(m) => {
            let (p, q) = (m.pose.position, m.pose.orientation);
            (vec![p.x, p.y, p.z, q.x, q.y, q.z, q.w], vec![m.header.frame_id])
        }
        AnyMessage::TcpDisplacement(m) => {
            let v = m.vector;
            (vec![v.x, v.y, v.z], vec![m.header.frame_id])
        }
        AnyMessage::Event(m) => {
            let f = m.commanded_force;
            (
                vec![f64::from(m.posture_index), f.x, f.y, f.z],
                vec![m.load_step, m.note],
            )
        }
        other => bail!("{role}: a {} message is not a rig's", other.role()),
    })
}

#[test]
fn a_python_rig_program_is_recorded_once_with_its_values() -> Result<()> {
    let python = python()?;
    let rig = rig("py-trial");
    let dir = tempfile::tempdir()?;
    let out = dir.path().join("python.mcap");
    let mut recorder = start_recorder(
        &out,
        &rig,
        &["--flush-interval", "0.2", "--status-interval", "0.2"],
    )?;
    // What it sent goes into a file: on a pipe, that much output would block it until it exits.
    let sent_path = dir.path().join("sent.jsonl");
    let publisher = Proc::spawn(
        &python,
        &[&script("publish_trial.py"), &rig, &sent_path.to_string_lossy()],
    )?;
    let (status, _, stderr) = publisher.wait(WATCHDOG)?;
    ensure!(
        status.success(),
        "publish_trial.py failed:\n{}",
        stderr.join("\n")
    );
    let sent = std::fs::read_to_string(&sent_path)?
        .lines()
        .map(serde_json::from_str::<Sent>)
        .collect::<Result<Vec<_>, _>>()
        .context("publish_trial.py's output")?;
    ensure!(sent.len() > 400, "{} samples sent", sent.len());

    // An operator's mark, a second publisher on the events service, lands beside the program's
    // events, numbered on its own.
    let mark = Command::new(nullstiff_e2e::bin("acquire")?)
        .args([
            "mark",
            "--rig",
            &rig,
            "--posture",
            "9",
            "--note",
            "operator mark",
            "--wait",
            "30",
        ])
        .output()?;
    ensure!(
        mark.status.success(),
        "mark failed: {}",
        String::from_utf8_lossy(&mark.stderr)
    );
    recorder.wait_status(WATCHDOG, |s| {
        status_topics(s)
            .values()
            .map(|(received, _, _)| received)
            .sum::<u64>()
            > sent.len() as u64
    })?;
    recorder.signal("INT")?;
    let (status, summary, stderr) = recorder.wait(WATCHDOG)?;
    ensure!(status.success(), "record failed:\n{}", stderr.join("\n"));
    ensure!(summary.contains("0 samples lost"), "final summary:\n{summary}");

    let got = messages_by_topic(&std::fs::read(&out)?)?;
    let roles = Role::LIVE;
    for role in roles {
        let want: Vec<&Sent> = sent.iter().filter(|s| s.role == role.name()).collect();
        let have = got
            .get(role.default_topic())
            .map(Vec::as_slice)
            .unwrap_or_default();
        let have = if role == Role::Events {
            let Some((mark, program)) = have.split_last() else {
                bail!("no events recorded")
            };
            let AnyMessage::Event(mark_event) = decode_any(role.ros_type(), &mark.data)? else {
                bail!("the last event is not a TrialEvent")
            };
            ensure!(
                mark_event.note == "operator mark" && mark_event.posture_index == 9 && mark.sequence == 0,
                "the mark is recorded last, as #0 of its publisher: {mark_event:?} #{}",
                mark.sequence
            );
            program
        } else {
            have
        };
        ensure!(
            !want.is_empty() && have.len() == want.len(),
            "{role}: {} recorded, {} sent",
            have.len(),
            want.len()
        );
        for (h, w) in have.iter().zip(want) {
            ensure!(
                h.sequence == w.sequence,
                "{role}: #{} where #{} was sent",
                h.sequence,
                w.sequence
            );
            ensure!(
                h.publish_ns == w.stamp_ns,
                "{role} #{}: the stamp is the publish time",
                w.sequence
            );
            let (numbers, texts) = numbers_and_texts(role, &h.data)?;
            let bits: Vec<u64> = numbers.iter().map(|v| v.to_bits()).collect();
            ensure!(
                bits == w.value_bits,
                "{role} #{}: recorded {numbers:?}, sent {:?}",
                w.sequence,
                w.value_bits
                    .iter()
                    .map(|&b| f64::from_bits(b))
                    .collect::<Vec<_>>()
            );
            ensure!(
                texts == w.texts,
                "{role} #{}: recorded {texts:?}, sent {:?}",
                w.sequence,
                w.texts
            );
        }
    }
    Ok(())
}
