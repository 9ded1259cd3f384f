//! Issue 33: `acquire record --foxglove` serves the rig live over the Foxglove WebSocket protocol, to
//! Python clients (`tests/foxglove/live_client.py`, on `websockets`) as the Foxglove app connects,
//! while `datasets publish` runs a trial at full speed.

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::mpsc::Receiver;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail, ensure};
use nullstiff_e2e::{expected_trial, messages_by_topic, python, rig, start_publisher, start_recorder};
use nullstiff_schemas::Role;
use nullstiff_schemas::ros::{WrenchStamped, decode};
use nullstiff_schemas::schema::{STRING_FULL, TF_MESSAGE_FULL, schema_text};
use serde_json::Value;

const WATCHDOG: Duration = Duration::from_secs(120);

/// A client that reads along sees every channel with its schema and decodes the messages; one that
/// stops reading loses only its own messages, counted as it got them, and the recording is exactly
/// the one without a client.
#[test]
fn foxglove_clients_see_the_trial_live_and_a_stalled_one_costs_the_recorder_nothing() -> Result<()> {
    let python = python::venv(Path::new(env!("CARGO_TARGET_TMPDIR")))?;
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("foxglove/live_client.py");
    let rig = rig("foxglove");
    let dir = tempfile::tempdir()?;
    let out = dir.path().join("trial.mcap");
    let expected = expected_trial(2)?;
    let total: u64 = expected.values().map(|v| v.len() as u64).sum();

    let mut recorder = start_recorder(
        &out,
        &rig,
        &[
            "--robot",
            "mrr-r1",
            "--foxglove",
            "127.0.0.1:0",
            "--status-interval",
            "0.2",
            "--json",
        ],
    )?;
    let serving = recorder.wait_line(WATCHDOG, |l| l.starts_with("serving the rig to Foxglove on "))?;
    let url = serving
        .split_whitespace()
        .find(|w| w.starts_with("ws://"))
        .context("no ws:// address")?
        .to_owned();

    let (reads_json, stalls_json) = (dir.path().join("reads.json"), dir.path().join("stalls.json"));
    let go = dir.path().join("go");
    let reads = client(&python, &script, &url, &reads_json, None)?;
    let stalls = client(&python, &script, &url, &stalls_json, Some(&go))?;

    let publisher = start_publisher(&rig, 2, 0.0, &[])?;
    let (status, _, stderr) = publisher.wait(WATCHDOG)?;
    ensure!(status.success(), "publish failed:\n{}", stderr.join("\n"));
    // The stalled client's losses, as the status line shows them while it stalls.
    let shown = recorder.wait_status(WATCHDOG, |s| {
        received(s) >= total && client_counts(s, 2).is_some_and(|(_, dropped)| dropped > 0)
    })?;
    // It reads again, and once it has caught up the recorder stops; both read until it closes them.
    std::fs::write(&go, b"")?;
    stalls
        .1
        .recv_timeout(WATCHDOG)
        .ok()
        .filter(|l| l == "caught up")
        .context("the stalled client")?;
    recorder.signal("INT")?;
    let (status, stdout, stderr) = recorder.wait(WATCHDOG)?;
    let reads = finish(reads.0, &reads_json)?;
    let stalls = finish(stalls.0, &stalls_json)?;
    ensure!(status.success(), "record failed:\n{}", stderr.join("\n"));
    let report: Value = serde_json::from_str(&stdout).context("the --json summary")?;
    let summary = &report["summary"];

    // The recorder's counts and the file are exactly those without a client.
    for t in summary["topics"].as_array().context("topics")? {
        let want = expected
            .get(t["topic"].as_str().unwrap_or_default())
            .map_or(0, |v| v.len() as u64);
        ensure!(
            t["received"] == want && t["sequence_gaps"] == 0 && t["dropped"] == 0,
            "{t}, expected {want} received and nothing lost"
        );
    }
    let bytes = std::fs::read(&out)?;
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
                (h.sequence, h.publish_ns, &h.data) == (w.sequence, w.publish_ns, &w.data),
                "{topic} #{}: not as published",
                w.sequence
            );
        }
    }

    // Every channel advertised as the file has it, and every channel with messages heard.
    ensure!(
        reads["subprotocol"] == "foxglove.sdk.v1",
        "{}",
        reads["subprotocol"]
    );
    ensure!(reads["server_info"]["op"] == "serverInfo", "no serverInfo");
    let channels = &reads["channels"];
    let mut schemas: Vec<(&str, &str, &str)> = [Role::JointState, Role::Wrench, Role::TcpPose]
        .into_iter()
        .chain([Role::TcpDisplacement, Role::Events, Role::RecorderStats])
        .map(|r| (r.default_topic(), r.ros_type(), schema_text(r)))
        .collect();
    schemas.push(("/robot_description", "std_msgs/msg/String", STRING_FULL));
    schemas.push(("/tf_static", "tf2_msgs/msg/TFMessage", TF_MESSAGE_FULL));
    schemas.push(("/tf", "tf2_msgs/msg/TFMessage", TF_MESSAGE_FULL));
    for (topic, name, text) in &schemas {
        let c = &channels[*topic];
        ensure!(
            c["encoding"] == "cdr"
                && c["schemaEncoding"] == "ros2msg"
                && c["schemaName"] == *name
                && c["schema"] == *text,
            "{topic} advertised as {c}"
        );
    }
    for (topic, messages) in &got {
        let heard = reads["counts"][topic].as_u64().unwrap_or(0);
        ensure!(
            heard > 0 || messages.is_empty(),
            "{topic}: {} in the file, none heard live",
            messages.len()
        );
    }
    // Decoded with the advertised schemas: the wrench as in the file, the frames, the URDF.
    let wrench = &reads["decoded"]["/wrench"][0];
    let raw = hex(reads["raw"]["/wrench"][0].as_str().unwrap_or_default())?;
    let in_file = got["/wrench"]
        .iter()
        .find(|m| m.data == raw)
        .context("a live /wrench not in the file")?;
    let file_wrench: WrenchStamped = decode(&in_file.data)?;
    let force = wrench["force"].as_array().context("force")?;
    ensure!(
        force.first().and_then(Value::as_f64) == Some(file_wrench.wrench.force.x)
            && wrench["frame_id"] == file_wrench.header.frame_id.as_str(),
        "live {wrench} against the file's {file_wrench:?}"
    );
    let frames = reads["decoded"]["/tf"][0]["frames"]
        .as_array()
        .context("/tf frames")?;
    ensure!(!frames.is_empty(), "an empty /tf");
    let fixed = reads["decoded"]["/tf_static"][0]["frames"]
        .as_array()
        .context("/tf_static")?;
    ensure!(fixed.iter().any(|f| f[1] == "tcp"), "no tcp frame in {fixed:?}");
    let urdf = reads["decoded"]["/robot_description"][0]["urdf"]
        .as_str()
        .unwrap_or_default();
    ensure!(urdf.contains("<robot"), "not a URDF: {:.80}", urdf);

    // Each client's count is what it got; the stalled one lost, and only it.
    let clients = summary["foxglove"]["clients"]
        .as_array()
        .context("foxglove clients")?;
    ensure!(clients.len() == 2, "{clients:?}");
    let heard = |r: &Value| {
        r["counts"]
            .as_object()
            .map_or(0, |c| c.values().filter_map(Value::as_u64).sum::<u64>())
    };
    let (reads_sent, _) = client_counts(summary, 1).context("client 1")?;
    let (stalls_sent, stalls_dropped) = client_counts(summary, 2).context("client 2")?;
    ensure!(
        reads_sent == heard(&reads),
        "client 1 was sent {reads_sent}, heard {}",
        heard(&reads)
    );
    ensure!(
        stalls_sent == heard(&stalls) && stalls_dropped > 0,
        "client 2: sent {stalls_sent}, dropped {stalls_dropped}, heard {}",
        heard(&stalls)
    );
    // Every message is sent or dropped, none lost unseen. The viewer thread may fall behind on a
    // loaded machine, and what its queue then drops is counted before the server. Both clients
    // subscribed before the trial, so each was offered every message of it the server got (the
    // latched two sent on top).
    let trial: u64 = ["/joint_states", "/wrench", "/tcp_pose", "/trial/events", "/tf"]
        .iter()
        .map(|t| got.get(*t).map_or(0, |m| m.len() as u64))
        .sum();
    let served = summary["foxglove"]["served"].as_u64().context("served")?;
    let queue_dropped = summary["foxglove"]["queue_dropped"]
        .as_u64()
        .context("queue_dropped")?;
    let offered = trial.saturating_sub(queue_dropped);
    for n in [1, 2] {
        let (sent, dropped) = client_counts(summary, n).context("client")?;
        ensure!(
            (offered..=served + 2).contains(&(sent + dropped)),
            "client {n}: {sent} sent + {dropped} dropped, {trial} in the trial, {queue_dropped} \
             dropped before the server, {served} served"
        );
    }
    let (_, shown_dropped) = client_counts(&shown, 2).context("shown")?;
    ensure!(
        shown_dropped <= stalls_dropped && client_counts(&shown, 1).is_some(),
        "the status line showed {shown_dropped} dropped, the summary {stalls_dropped}"
    );
    Ok(())
}

/// Starts a client and waits until it has subscribed; its further lines come on the receiver.
fn client(
    python: &Path,
    script: &Path,
    url: &str,
    out: &Path,
    stall_until: Option<&Path>,
) -> Result<(Child, Receiver<String>)> {
    let mut cmd = Command::new(python);
    cmd.arg(script).arg(url).arg(out);
    if let Some(go) = stall_until {
        cmd.arg("--stall-until").arg(go);
    }
    let mut child = cmd.stdin(Stdio::null()).stdout(Stdio::piped()).spawn()?;
    let stdout = child.stdout.take().context("stdout")?;
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            let _ = tx.send(line);
        }
    });
    match rx.recv_timeout(Duration::from_secs(60)) {
        Ok(line) if line == "subscribed" => Ok((child, rx)),
        other => {
            let _ = child.kill();
            bail!("client did not subscribe: {other:?}")
        }
    }
}

/// Waits for a client to end, and reads what it wrote.
fn finish(mut child: Child, out: &Path) -> Result<Value> {
    let deadline = Instant::now() + WATCHDOG;
    loop {
        if let Some(status) = child.try_wait()? {
            ensure!(status.success(), "client failed: {status}");
            return Ok(serde_json::from_slice(&std::fs::read(out)?)?);
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            bail!("watchdog: client did not end");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn received(status: &Value) -> u64 {
    nullstiff_e2e::status_topics(status)
        .values()
        .map(|(r, _, _)| r)
        .sum()
}

/// Client `n`'s (sent, dropped) in a status or summary.
fn client_counts(status: &Value, n: u64) -> Option<(u64, u64)> {
    let c = status["foxglove"]["clients"]
        .as_array()?
        .iter()
        .find(|c| c["client"] == n)?;
    Some((c["sent"].as_u64()?, c["dropped"].as_u64()?))
}

fn hex(s: &str) -> Result<Vec<u8>> {
    (0..s.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(s.get(i..i + 2).unwrap_or("zz"), 16).context("hex"))
        .collect()
}
