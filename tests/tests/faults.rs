//! The recorder under faults: SIGKILL then recover, SIGTERM, a publisher restart, overload, bad paths.

use std::collections::BTreeMap;
use std::process::Command;
use std::time::Duration;

use anyhow::{Result, bail, ensure};
use nullstiff_e2e::{
    Msg, bin, expected_trial, messages_by_topic, rig, start_publisher, start_recorder, status_topics,
};
use nullstiff_schemas::file::read_extras;

const WATCHDOG: Duration = Duration::from_secs(120);

fn arrived(status: &serde_json::Value) -> u64 {
    status["topics"]
        .as_array()
        .map(|ts| ts.iter().map(|t| t["arrived"].as_u64().unwrap_or(0)).sum())
        .unwrap_or(0)
}

/// Per data topic, the sequence numbers must be 0, 1, 2, ... (a prefix of the trial, nothing twice).
fn ensure_prefixes(got: &BTreeMap<String, Vec<Msg>>, expected: &BTreeMap<String, Vec<Msg>>) -> Result<u64> {
    let mut total = 0;
    for (topic, want) in expected {
        let have = got.get(topic).map(Vec::as_slice).unwrap_or_default();
        for (i, (h, w)) in have.iter().zip(want).enumerate() {
            ensure!(
                h.sequence as usize == i && h.data == w.data,
                "{topic}: message {i} is #{}",
                h.sequence
            );
        }
        ensure!(have.len() <= want.len(), "{topic}: more messages than published");
        total += have.len() as u64;
    }
    Ok(total)
}

#[test]
fn sigkill_then_recover_keeps_everything_flushed() -> Result<()> {
    let rig = rig("kill");
    let dir = tempfile::tempdir()?;
    let (out, recovered) = (dir.path().join("killed.mcap"), dir.path().join("recovered.mcap"));
    let expected = expected_trial(2)?;
    let mut recorder = start_recorder(
        &out,
        &rig,
        &["--flush-interval", "0.25", "--status-interval", "0.1"],
    )?;
    let _publisher = start_publisher(&rig, 2, 4.0, &[])?;
    let status = recorder.wait_status(WATCHDOG, |s| s["flushed_messages"].as_u64() > Some(3000))?;
    recorder.child.kill()?;
    let _ = recorder.child.wait();
    let flushed = status["flushed_messages"].as_u64().unwrap_or(0);

    let report = Command::new(bin("acquire")?)
        .args([
            "recover",
            &out.to_string_lossy(),
            &recovered.to_string_lossy(),
            "--json",
        ])
        .output()?;
    ensure!(
        report.status.success(),
        "recover failed: {}",
        String::from_utf8_lossy(&report.stderr)
    );
    let report: serde_json::Value = serde_json::from_slice(&report.stdout)?;
    ensure!(report["complete"] == false, "{report}");
    let bytes = std::fs::read(&recovered)?;
    ensure!(
        mcap::Summary::read(&bytes)?.is_some(),
        "recovered file is indexed"
    );
    let kept = ensure_prefixes(&messages_by_topic(&bytes)?, &expected)?;
    ensure!(
        kept >= flushed,
        "kept {kept} messages, {flushed} had been flushed before the kill"
    );
    let summary = read_extras(&bytes)?.recorder_summary()?.unwrap_or_default();
    ensure!(summary.stop_reason == "recovered", "{summary:?}");
    Ok(())
}

#[test]
fn sigterm_finishes_a_clean_indexed_file() -> Result<()> {
    let rig = rig("term");
    let dir = tempfile::tempdir()?;
    let out = dir.path().join("term.mcap");
    let expected = expected_trial(2)?;
    let mut recorder = start_recorder(&out, &rig, &["--status-interval", "0.1"])?;
    let _publisher = start_publisher(&rig, 2, 4.0, &[])?;
    recorder.wait_status(WATCHDOG, |s| arrived(s) > 2000)?;
    recorder.signal("TERM")?;
    let (status, stdout, stderr) = recorder.wait(WATCHDOG)?;
    ensure!(status.success(), "exit {status}:\n{}", stderr.join("\n"));
    ensure!(stdout.contains("stopped: sigterm"), "{stdout}");
    let bytes = std::fs::read(&out)?;
    let summary = mcap::Summary::read(&bytes)?;
    ensure!(summary.is_some_and(|s| !s.chunk_indexes.is_empty()), "indexed");
    let kept = ensure_prefixes(&messages_by_topic(&bytes)?, &expected)?;
    let record = read_extras(&bytes)?.recorder_summary()?.unwrap_or_default();
    ensure!(record.stop_reason == "sigterm", "{record:?}");
    let received: u64 = record.topics.iter().map(|t| t.received).sum();
    ensure!(received == kept, "summary says {received}, file has {kept}");
    ensure!(
        record
            .topics
            .iter()
            .all(|t| t.sequence_gaps == 0 && t.dropped == 0),
        "{record:?}"
    );
    Ok(())
}

#[test]
fn a_publisher_restart_is_picked_up_and_its_gap_counted() -> Result<()> {
    let rig = rig("restart");
    let dir = tempfile::tempdir()?;
    let out = dir.path().join("restart.mcap");
    let expected = expected_trial(2)?;
    let mut recorder = start_recorder(&out, &rig, &["--status-interval", "0.1"])?;
    let publisher = start_publisher(&rig, 2, 0.0, &["--restart-after", "5", "--restart-pause", "1"])?;
    let (status, _, stderr) = publisher.wait(WATCHDOG)?;
    ensure!(status.success(), "publish failed:\n{}", stderr.join("\n"));
    ensure!(
        stderr.iter().any(|l| l.contains("restarted the publishers")),
        "{stderr:?}"
    );
    let total: u64 = expected.values().map(|v| v.len() as u64).sum();
    // Everything published after the restart arrives; the outage shows as gaps.
    recorder.wait_status(WATCHDOG, |s| {
        status_topics(s).values().map(|(r, g, d)| r + g + d).sum::<u64>() >= total
    })?;
    recorder.signal("INT")?;
    let (status, _, stderr) = recorder.wait(WATCHDOG)?;
    ensure!(status.success(), "record failed:\n{}", stderr.join("\n"));
    let bytes = std::fs::read(&out)?;
    let got = messages_by_topic(&bytes)?;
    let summary = read_extras(&bytes)?.recorder_summary()?.unwrap_or_default();
    for topic in ["/joint_states", "/wrench", "/tcp_pose"] {
        let Some(t) = summary.topics.iter().find(|t| t.topic == topic) else {
            bail!("{topic} missing from the summary")
        };
        let want = expected[topic].len() as u64;
        ensure!(t.sequence_gaps > 0, "{topic}: the outage must be a gap: {t:?}");
        ensure!(
            t.received + t.sequence_gaps == want,
            "{topic}: {t:?}, {want} published"
        );
        let have = &got[topic];
        ensure!(have.len() as u64 == t.received, "{topic}: file and summary agree");
        ensure!(
            have.windows(2).all(|w| w[0].sequence < w[1].sequence),
            "{topic}: in order, once"
        );
        ensure!(
            have.last().map(|m| m.sequence as u64) == Some(want - 1),
            "{topic}: recorded to the end"
        );
    }
    Ok(())
}

#[test]
fn an_overloaded_queue_counts_and_reports_its_losses() -> Result<()> {
    let rig = rig("overload");
    let dir = tempfile::tempdir()?;
    let out = dir.path().join("overload.mcap");
    let expected = expected_trial(2)?;
    let total: u64 = expected.values().map(|v| v.len() as u64).sum();
    let args = [
        "--queue-capacity",
        "8",
        "--queue-wait",
        "0",
        "--flush-interval",
        "0.05",
        "--chunk-size",
        "16KiB",
        "--status-interval",
        "0.1",
    ];
    let mut recorder = start_recorder(&out, &rig, &args)?;
    let publisher = start_publisher(&rig, 2, 0.0, &[])?;
    let (status, published, stderr) = publisher.wait(WATCHDOG)?;
    ensure!(status.success(), "publish failed:\n{}", stderr.join("\n"));
    ensure!(
        !published.contains("reached no subscriber"),
        "a short queue starves no topic: {published}"
    );
    let live = recorder.wait_status(WATCHDOG, |s| arrived(s) >= total)?;
    recorder.signal("INT")?;
    let (status, stdout, stderr) = recorder.wait(WATCHDOG)?;
    ensure!(status.success(), "record failed:\n{}", stderr.join("\n"));

    let dropped_live: u64 = status_topics(&live).values().map(|(_, _, d)| d).sum();
    ensure!(
        dropped_live > 0,
        "a queue of 8 cannot hold a burst of {total}: losses must show live"
    );
    ensure!(
        stdout.contains("samples lost") && !stdout.contains(" 0 samples lost"),
        "{stdout}"
    );
    let bytes = std::fs::read(&out)?;
    let got = messages_by_topic(&bytes)?;
    let summary = read_extras(&bytes)?.recorder_summary()?.unwrap_or_default();
    let mut dropped = 0;
    for (topic, want) in &expected {
        let Some(t) = summary.topics.iter().find(|t| &t.topic == topic) else {
            bail!("{topic} missing from the summary")
        };
        let have = got.get(topic).map_or(0, Vec::len) as u64;
        ensure!(have == t.received, "{topic}: file has {have}, summary {t:?}");
        ensure!(
            t.received + t.dropped == want.len() as u64,
            "{topic}: every sample is written or counted: {t:?}"
        );
        ensure!(
            t.sequence_gaps == 0,
            "{topic}: the loss is in the recorder, not at the publisher"
        );
        dropped += t.dropped;
    }
    ensure!(dropped > 0);
    Ok(())
}

#[test]
fn an_unwritable_path_or_a_full_disk_is_a_clear_error() -> Result<()> {
    let acquire = bin("acquire")?;
    let run = |out: &str| -> Result<String> {
        let output = Command::new(&acquire)
            .args([
                "record",
                "--out",
                out,
                "--rig",
                &rig("badpath"),
                "--duration",
                "5",
            ])
            .output()?;
        ensure!(!output.status.success(), "recording into {out} must fail");
        Ok(String::from_utf8_lossy(&output.stderr).into_owned())
    };
    let missing = run("/nonexistent-nullstiff/trial.mcap")?;
    ensure!(
        missing.contains("create /nonexistent-nullstiff/trial.mcap") && missing.contains("No such file"),
        "{missing}"
    );
    if std::path::Path::new("/dev/full").exists() {
        // It exists, so only --force records into it.
        let refused = run("/dev/full")?;
        ensure!(refused.contains("/dev/full exists already"), "{refused}");
        let output = Command::new(&acquire)
            .args([
                "record",
                "--out",
                "/dev/full",
                "--force",
                "--rig",
                &rig("badpath"),
                "--duration",
                "5",
            ])
            .output()?;
        ensure!(!output.status.success(), "recording into /dev/full must fail");
        let full = String::from_utf8_lossy(&output.stderr).into_owned();
        ensure!(
            full.contains("writing /dev/full") && full.contains("No space left"),
            "{full}"
        );
    }
    Ok(())
}

#[test]
fn an_existing_output_or_part_is_left_byte_identical_unless_forced() -> Result<()> {
    let acquire = bin("acquire")?;
    let rig = rig("exists");
    let dir = tempfile::tempdir()?;
    let out = dir.path().join("trial.mcap");
    let precious = b"an earlier trial, not to be lost".to_vec();
    std::fs::write(&out, &precious)?;
    let record = |extra: &[&str]| -> Result<std::process::Output> {
        let out = out.to_string_lossy();
        let mut args = vec![
            "record",
            "--out",
            &out,
            "--rig",
            &rig,
            "--duration",
            "0.5",
            "--status",
            "off",
        ];
        args.extend_from_slice(extra);
        Ok(Command::new(&acquire).args(&args).output()?)
    };

    let refused = record(&[])?;
    let stderr = String::from_utf8_lossy(&refused.stderr);
    ensure!(
        refused.status.code() == Some(1),
        "exit status {:?}: {stderr}",
        refused.status
    );
    ensure!(
        stderr.contains("trial.mcap exists already") && stderr.contains("--force"),
        "{stderr}"
    );
    ensure!(std::fs::read(&out)? == precious, "the existing file changed");

    // Split, a part it would write later counts as much as the first.
    let part = dir.path().join("trial_003.mcap");
    std::fs::write(&part, &precious)?;
    let refused = record(&["--split-size", "64K"])?;
    let stderr = String::from_utf8_lossy(&refused.stderr);
    ensure!(
        refused.status.code() == Some(1),
        "exit status {:?}: {stderr}",
        refused.status
    );
    ensure!(stderr.contains("trial_003.mcap exists already"), "{stderr}");
    ensure!(std::fs::read(&part)? == precious, "the existing part changed");
    ensure!(!dir.path().join("trial_000.mcap").exists(), "nothing was started");

    let forced = record(&["--force"])?;
    ensure!(
        forced.status.success(),
        "with --force it records: {}",
        String::from_utf8_lossy(&forced.stderr)
    );
    let bytes = std::fs::read(&out)?;
    ensure!(
        bytes != precious && mcap::Summary::read(&bytes)?.is_some(),
        "a new indexed file"
    );
    Ok(())
}

/// A tmpfs mounted for the life of the value (the test needs root; without it the test says so and
/// passes, as there is no full disk to be had).
struct TinyDisk(std::path::PathBuf);

impl TinyDisk {
    fn mount(dir: &std::path::Path, size: &str) -> Result<Option<Self>> {
        let status = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(dir)
            .status();
        Ok(match status {
            Ok(s) if s.success() => Some(Self(dir.to_path_buf())),
            _ => None,
        })
    }
}

impl Drop for TinyDisk {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).status();
    }
}

#[test]
fn after_a_full_disk_every_received_message_is_on_disk_or_counted_as_dropped() -> Result<()> {
    let rig = rig("enospc");
    let dir = tempfile::tempdir()?;
    let disk = dir.path().join("disk");
    std::fs::create_dir(&disk)?;
    let Some(_mounted) = TinyDisk::mount(&disk, "2m")? else {
        eprintln!("skipped: cannot mount a tmpfs here (not root?)");
        return Ok(());
    };
    let out = disk.join("full.mcap");
    let recorder = start_recorder(
        &out,
        &rig,
        &[
            // Uncompressed small chunks fill the disk in a few flush intervals, so some are on disk.
            "--compression",
            "none",
            "--chunk-size",
            "64KiB",
            "--flush-interval",
            "0.1",
            "--status-interval",
            "0.1",
        ],
    )?;
    let _publisher = start_publisher(&rig, 2, 4.0, &[])?;
    let (status, _, stderr) = recorder.wait(WATCHDOG)?;
    ensure!(
        status.code() == Some(1),
        "a full disk fails the run: {status:?}\n{}",
        stderr.join("\n")
    );
    ensure!(
        stderr.iter().any(|l| l.contains("No space left")),
        "the cause is told:\n{}",
        stderr.join("\n")
    );
    let Some(line) = stderr.iter().find(|l| l.starts_with("write failed: ")) else {
        bail!("no loss accounting:\n{}", stderr.join("\n"));
    };
    // `write failed: N messages safely on disk (flushed), D dropped, R received; final stats ...`
    let numbers: Vec<u64> = line
        .split(|c: char| !c.is_ascii_digit())
        .filter_map(|w| w.parse().ok())
        .collect();
    let [on_disk, dropped, received] = numbers[..] else {
        bail!("unexpected accounting: {line}");
    };
    ensure!(on_disk > 0 && dropped > 0, "{line}");
    ensure!(received == on_disk + dropped, "the counts do not add up: {line}");

    // What it says is on disk is there: recovered into a disk with room.
    let recovered = dir.path().join("recovered.mcap");
    let report = Command::new(bin("acquire")?)
        .args([
            "recover",
            &out.to_string_lossy(),
            &recovered.to_string_lossy(),
            "--json",
        ])
        .output()?;
    ensure!(
        report.status.success(),
        "recover failed: {}",
        String::from_utf8_lossy(&report.stderr)
    );
    let expected = expected_trial(2)?;
    let kept = ensure_prefixes(&messages_by_topic(&std::fs::read(&recovered)?)?, &expected)?;
    ensure!(
        kept >= on_disk,
        "{kept} messages recovered, {on_disk} said to be on disk"
    );
    Ok(())
}
