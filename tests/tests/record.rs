//! `acquire record` against `datasets publish`, both as separate processes over iceoryx2.

use std::time::Duration;

use anyhow::{Result, ensure};
use std::collections::BTreeMap;

use nullstiff_e2e::{
    Msg, Proc, expected_trial, generated_trial, messages_by_topic, rig, start_publisher, start_recorder,
    status_topics,
};
use nullstiff_schemas::file::read_extras;
use nullstiff_schemas::ros::{AnyMessage, decode_any};

const WATCHDOG: Duration = Duration::from_secs(120);

#[test]
fn a_published_trial_arrives_exactly_once_with_its_content_and_stamps() -> Result<()> {
    let rig = rig("complete");
    let dir = tempfile::tempdir()?;
    let out = dir.path().join("trial.mcap");
    let expected = expected_trial(2)?;
    let total: u64 = expected.values().map(|v| v.len() as u64).sum();
    let started_ns = nullstiff_schemas_now();
    let recorder = start_recorder(
        &out,
        &rig,
        &[
            "--robot",
            "mrr-r1",
            "--operator",
            "e2e",
            "--flush-interval",
            "0.2",
            "--status-interval",
            "0.2",
        ],
    )?;
    let publisher = start_publisher(&rig, 2, 0.0, &[])?;
    publish_and_stop(publisher, recorder, total)?;
    let ended_ns = nullstiff_schemas_now();

    let bytes = std::fs::read(&out)?;
    ensure!(mcap::Summary::read(&bytes)?.is_some(), "the file is indexed");
    let got = messages_by_topic(&bytes)?;
    for (topic, want) in &expected {
        let have = got.get(topic).map(Vec::as_slice).unwrap_or_default();
        ensure!(
            have.len() == want.len(),
            "{topic}: {} messages, expected {}",
            have.len(),
            want.len()
        );
        for (h, w) in have.iter().zip(want) {
            ensure!(
                h.sequence == w.sequence,
                "{topic}: sequence {} where {} was expected",
                h.sequence,
                w.sequence
            );
            ensure!(
                h.publish_ns == w.publish_ns,
                "{topic} #{}: publish_time is the source stamp",
                h.sequence
            );
            ensure!(h.data == w.data, "{topic} #{}: content differs", h.sequence);
            ensure!(
                (started_ns..=ended_ns).contains(&h.log_ns),
                "{topic} #{}: log_time {} is not a receive time in this run",
                h.sequence,
                h.log_ns
            );
        }
    }
    ensure!(
        !got.contains_key("/tcp_displacement"),
        "nothing was published there"
    );

    // The stats topic, periodically and at the end, says 0 gaps.
    let stats = got.get("/recorder/stats").map(Vec::as_slice).unwrap_or_default();
    ensure!(stats.len() >= 2, "stats messages: {}", stats.len());
    let Some(last) = stats.last() else { unreachable!() };
    let AnyMessage::RecorderStats(last) = decode_any("nullstiff_msgs/msg/RecorderStats", &last.data)? else {
        anyhow::bail!("not a RecorderStats")
    };
    ensure!(last.sequence_gaps.iter().all(|&g| g == 0) && last.dropped.iter().all(|&d| d == 0));
    ensure!(
        last.received.iter().sum::<u64>() == total,
        "stats topic received {:?}",
        last.received
    );

    let extras = read_extras(&bytes)?;
    let trial = extras.trial().unwrap_or_default();
    ensure!(
        trial.rig == rig && trial.operator == "e2e" && trial.robot_preset == "mrr-r1",
        "{trial:?}"
    );
    ensure!(
        extras
            .robot_description()
            .is_some_and(|a| a.name == "robot_description/mrr-r1.toml"),
        "robot description attached"
    );
    let summary = extras.recorder_summary()?.unwrap_or_default();
    ensure!(summary.stop_reason == "ctrl-c", "{}", summary.stop_reason);
    for t in &summary.topics {
        let want = expected.get(&t.topic).map_or(0, |v| v.len() as u64);
        ensure!(
            t.received == want && t.sequence_gaps == 0 && t.dropped == 0,
            "{t:?}, expected {want}"
        );
    }
    the_robot_is_drawn_as_datasets_draws_it(&got)
}

/// Issue 33: a recording of a robot draws it for viewers as `datasets` does for the same trial: the
/// same URDF, the same fixed frames, and `/tf` at the same stamps (100 Hz of the joint states' and of
/// the tracker's) with the same transforms. The recorder writes them in the order the samples
/// arrived, so they are compared as sets.
fn the_robot_is_drawn_as_datasets_draws_it(got: &BTreeMap<String, Vec<Msg>>) -> Result<()> {
    use nullstiff_schemas::ros::{TfMessage, decode};
    use nullstiff_schemas::viewer::{
        ROBOT_DESCRIPTION_TOPIC, TCP_FRAME, TCP_MEASURED_FRAME, TF_STATIC_TOPIC, TF_TOPIC,
    };

    let generated = generated_trial(2)?;
    let topic = |files: &BTreeMap<String, Vec<Msg>>, t: &str| files.get(t).cloned().unwrap_or_default();
    let (urdf, want_urdf) = (
        topic(got, ROBOT_DESCRIPTION_TOPIC),
        topic(&generated, ROBOT_DESCRIPTION_TOPIC),
    );
    ensure!(
        urdf.len() == 1 && urdf[0].data == want_urdf[0].data,
        "{ROBOT_DESCRIPTION_TOPIC}: {} messages",
        urdf.len()
    );
    // Each transform with its stamp; the fixed frames are stamped when their file started.
    let transforms = |msgs: &[Msg], stamped: bool| -> Result<Vec<(u64, String)>> {
        let mut out = Vec::new();
        for m in msgs {
            let tf: TfMessage = decode(&m.data)?;
            for t in tf.transforms {
                let stamp = if stamped { m.publish_ns } else { 0 };
                out.push((
                    stamp,
                    format!("{} in {}: {:?}", t.child_frame_id, t.header.frame_id, t.transform),
                ));
            }
        }
        out.sort();
        Ok(out)
    };
    let fixed = transforms(&topic(got, TF_STATIC_TOPIC), false)?;
    ensure!(
        fixed == transforms(&topic(&generated, TF_STATIC_TOPIC), false)?,
        "{TF_STATIC_TOPIC} differs"
    );
    let tf = topic(got, TF_TOPIC);
    ensure!(
        transforms(&tf, true)? == transforms(&topic(&generated, TF_TOPIC), true)?,
        "{TF_TOPIC} differs"
    );
    let frames: Vec<TfMessage> = tf.iter().map(|m| decode(&m.data)).collect::<Result<_, _>>()?;
    let measured = frames
        .iter()
        .filter(|f| {
            f.transforms
                .iter()
                .any(|t| t.child_frame_id == TCP_MEASURED_FRAME)
        })
        .count();
    // At 100 Hz of the joint states' stamps, and of the tracker's.
    let span_s = |t: &str| {
        let stamps: Vec<u64> = got
            .get(t)
            .map(|m| m.iter().map(|m| m.publish_ns).collect())
            .unwrap_or_default();
        (stamps.iter().max().unwrap_or(&0) - stamps.iter().min().unwrap_or(&0)) as f64 * 1e-9
    };
    let near =
        |count: usize, span_s: f64| (count as f64 - 100.0 * span_s).abs() <= 0.02 * 100.0 * span_s + 2.0;
    ensure!(
        near(tf.len() - measured, span_s("/joint_states")) && near(measured, span_s("/tcp_pose")),
        "{} /tf messages, {measured} of the measured TCP, over {:.1} s",
        tf.len(),
        span_s("/joint_states")
    );
    let fixed_tcp = decode::<TfMessage>(&topic(got, TF_STATIC_TOPIC)[0].data)?;
    ensure!(
        fixed_tcp.transforms.iter().any(|t| t.child_frame_id == TCP_FRAME),
        "no {TCP_FRAME} frame"
    );
    Ok(())
}

#[test]
fn a_rig_that_started_first_with_smaller_buffers_is_recorded_and_the_shortfall_told() -> Result<()> {
    use iceoryx2::prelude::{NodeBuilder, ipc};
    use nullstiff_schemas::live::WrenchSample;
    use nullstiff_schemas::service::open_existing_service;

    let rig = rig("first");
    let dir = tempfile::tempdir()?;
    let out = dir.path().join("late.mcap");
    let expected = expected_trial(1)?;
    let total: u64 = expected.values().map(|v| v.len() as u64).sum();
    // The simulated rig creates its services (nominal buffers: 2 s at 7 kHz of wrenches) and waits.
    let publisher = start_publisher(&rig, 1, 0.0, &[])?;
    let node = NodeBuilder::new().create::<ipc::Service>()?;
    let deadline = std::time::Instant::now() + WATCHDOG;
    while open_existing_service::<_, WrenchSample>(&node, &rig).is_err() {
        ensure!(
            std::time::Instant::now() < deadline,
            "the publisher created no wrench service"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    // The recorder was told the sensor runs at 50 kHz: it wants a 100 016-sample buffer.
    let recorder = start_recorder(
        &out,
        &rig,
        &["--rate", "wrench=50000", "--status-interval", "0.2"],
    )?;
    let stderr = publish_and_stop(publisher, recorder, total)?;
    ensure!(
        stderr.iter().any(|l| l.contains(
            "wrench: its publisher created the service with a 14016-sample buffer, 0.28 s at 50000 Hz"
        )),
        "the smaller buffer is told:\n{}",
        stderr.join("\n")
    );
    ensure!(
        !stderr.iter().any(|l| l.contains("joint_state: its publisher")),
        "roles at their nominal rates need no warning:\n{}",
        stderr.join("\n")
    );
    let got = messages_by_topic(&std::fs::read(&out)?)?;
    for (topic, want) in &expected {
        let have = got.get(topic).map_or(0, Vec::len);
        ensure!(
            have == want.len(),
            "{topic}: {have} messages, expected {}",
            want.len()
        );
    }
    Ok(())
}

/// Waits for `publisher` to end and `recorder` to report `total` samples received, stops the recorder
/// with SIGINT and checks that it lost none; returns its stderr.
fn publish_and_stop(publisher: Proc, mut recorder: Proc, total: u64) -> Result<Vec<String>> {
    let (status, published, stderr) = publisher.wait(WATCHDOG)?;
    ensure!(status.success(), "publish failed:\n{}", stderr.join("\n"));
    ensure!(
        !published.contains("reached no subscriber"),
        "every sample had a subscriber: {published}"
    );
    recorder.wait_status(WATCHDOG, |s| {
        status_topics(s)
            .values()
            .map(|(received, _, _)| received)
            .sum::<u64>()
            >= total
    })?;
    recorder.signal("INT")?;
    let (status, stdout, stderr) = recorder.wait(WATCHDOG)?;
    ensure!(status.success(), "record failed:\n{}", stderr.join("\n"));
    ensure!(stdout.contains("0 samples lost"), "final summary:\n{stdout}");
    Ok(stderr)
}

fn nullstiff_schemas_now() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0)
}

#[test]
fn a_mark_from_a_second_process_lands_in_the_recording() -> Result<()> {
    let rig = rig("mark");
    let dir = tempfile::tempdir()?;
    let out = dir.path().join("marked.mcap");
    // Rates below the nominal ones (a 1 kHz sensor, a few events) must not lock the rig's nominal
    // publishers, `acquire mark` here, out of the services the recorder creates.
    let recorder = start_recorder(
        &out,
        &rig,
        &["--topics", "events,wrench", "--rate", "events=5,wrench=1000"],
    )?;
    let acquire = nullstiff_e2e::bin("acquire")?;
    let mark = std::process::Command::new(&acquire)
        .args([
            "mark",
            "--rig",
            &rig,
            "--posture",
            "3",
            "--load-step",
            "step_1",
            "--force",
            "1,-2,3",
        ])
        .args(["--note", "operator pushed", "--wait", "30"])
        .output()?;
    ensure!(
        mark.status.success(),
        "mark failed: {}",
        String::from_utf8_lossy(&mark.stderr)
    );
    recorder.signal("TERM")?;
    let (status, _, stderr) = recorder.wait(WATCHDOG)?;
    ensure!(status.success(), "record failed:\n{}", stderr.join("\n"));
    let got = messages_by_topic(&std::fs::read(&out)?)?;
    let events = got.get("/trial/events").map(Vec::as_slice).unwrap_or_default();
    ensure!(events.len() == 1, "{} events", events.len());
    let AnyMessage::Event(event) = decode_any("nullstiff_msgs/msg/TrialEvent", &events[0].data)? else {
        anyhow::bail!("not a TrialEvent")
    };
    ensure!(event.posture_index == 3 && event.load_step == "step_1" && event.note == "operator pushed");
    ensure!(event.commanded_force.y == -2.0);

    // Without a recorder, mark says so instead of pretending.
    let lonely = std::process::Command::new(&acquire)
        .args(["mark", "--rig", &format!("{rig}-none"), "--wait", "0.2"])
        .output()?;
    ensure!(!lonely.status.success());
    ensure!(String::from_utf8_lossy(&lonely.stderr).contains("is `acquire record` running"));
    Ok(())
}
