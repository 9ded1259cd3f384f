//! A simulated ROS 2 rig (`datasets publish --ros2`) → `acquire ros2` → `acquire record` →
//! `analyze fit`, as separate processes talking real DDS/RTPS on loopback and real iceoryx2; and a
//! Cyclone DDS node (the Python binding of the C library, from PyPI) publishing as a ROS 2 node on
//! rmw_cyclonedds would, so that the bridge is checked against another DDS implementation too.
//!
//! Each test has its own ROS 2 domain, runs with `ROS_LOCALHOST_ONLY=1` and names 127.0.0.1 as a
//! static peer, so discovery needs no multicast (this sandbox's loopback has none).

use std::collections::BTreeMap;
use std::time::Duration;

use anyhow::{Context, Result, ensure};
use nullstiff_datasets::{BASE_FRAME, RobotDescription, Trial, TrialConfig};
use nullstiff_e2e::{
    Msg, Proc, bin, expected_trial, messages_by_topic, rig, start_publisher_with_env, start_recorder,
    status_topics,
};
use nullstiff_schemas::file::read_extras;

const WATCHDOG: Duration = Duration::from_secs(180);
const POSTURES: usize = 2;
const ENV: [(&str, &str); 1] = [("ROS_LOCALHOST_ONLY", "1")];

/// `group_1/joint_1=joint_1,…` for the robot's joints, as MotoROS2 names them.
fn motoros2_joint_map() -> Result<String> {
    let source = RobotDescription::read("mrr-r1")?;
    Ok(source
        .robot()
        .joints()
        .iter()
        .map(|j| format!("group_1/{0}={0}", j.name))
        .collect::<Vec<_>>()
        .join(","))
}

/// Starts `acquire ros2` and waits until it has set up its readers.
fn start_bridge(rig: &str, domain: u16, extra: &[&str]) -> Result<Proc> {
    let domain = domain.to_string();
    let mut args = vec![
        "ros2",
        "--rig",
        rig,
        "--domain-id",
        &domain,
        "--peer",
        "127.0.0.1",
        "--status",
        "json",
        "--status-interval",
        "0.2",
        "--json",
    ];
    args.extend_from_slice(extra);
    let mut proc = Proc::spawn_with_env(&bin("acquire")?, &args, &ENV)?;
    proc.wait_line(Duration::from_secs(60), |l| l.starts_with("ros2: ROS 2 domain"))?;
    Ok(proc)
}

/// Starts `datasets publish --ros2` of the mrr-r1 trial, waiting for the bridge's readers.
fn start_ros2_publisher(rig: &str, domain: u16, speed: f64, extra: &[&str]) -> Result<Proc> {
    let domain = domain.to_string();
    let mut args = vec!["--ros2", "--domain-id", &domain, "--peer", "127.0.0.1"];
    args.extend_from_slice(extra);
    start_publisher_with_env(rig, POSTURES, speed, &args, &ENV)
}

/// Messages per topic of the expected recording.
fn counts(expected: &BTreeMap<String, Vec<Msg>>) -> BTreeMap<String, u64> {
    expected
        .iter()
        .map(|(topic, m)| (topic.clone(), m.len() as u64))
        .collect()
}

/// Waits for the publisher to end and the recorder to have `want` samples on each topic (or its
/// counts to stop growing), then stops the bridge and the recorder with SIGINT. Returns the bridge's
/// final JSON report and the recording's bytes.
fn finish(
    publisher: Proc,
    bridge: Proc,
    mut recorder: Proc,
    out: &std::path::Path,
    want: &BTreeMap<String, u64>,
) -> Result<(serde_json::Value, Vec<u8>)> {
    let (status, published, stderr) = publisher.wait(WATCHDOG)?;
    ensure!(
        status.success(),
        "publish failed:\n{published}\n{}",
        stderr.join("\n")
    );
    // Per topic, since the bridge's own notes add to the events: a total would be reached while
    // the last samples of another topic are still on their way. Where some are lost on purpose,
    // everything that will arrive has arrived once the counts stop growing for 3 s: a reliable
    // writer repairs a datagram the loaded loopback dropped only after its next heartbeat, so a
    // shorter pause (0.9 s, once) stopped the recorder one sample short.
    let (mut last, mut still) = (BTreeMap::new(), 0);
    loop {
        let status = recorder.wait_status(WATCHDOG, |_| true)?;
        let received: BTreeMap<String, u64> = status_topics(&status)
            .into_iter()
            .map(|(topic, (r, _, _))| (topic, r))
            .collect();
        let all = want
            .iter()
            .all(|(topic, &n)| received.get(topic).is_some_and(|&r| r >= n));
        still = if received == last && !received.is_empty() {
            still + 1
        } else {
            0
        };
        if all || still >= 10 {
            break;
        }
        last = received;
        std::thread::sleep(Duration::from_millis(300));
    }
    bridge.signal("INT")?;
    let (status, report, stderr) = bridge.wait(WATCHDOG)?;
    ensure!(status.success(), "bridge failed:\n{}", stderr.join("\n"));
    let report: serde_json::Value =
        serde_json::from_str(&report).with_context(|| format!("bridge report:\n{report}"))?;
    recorder.signal("INT")?;
    let (status, _, stderr) = recorder.wait(WATCHDOG)?;
    ensure!(status.success(), "record failed:\n{}", stderr.join("\n"));
    Ok((report, std::fs::read(out)?))
}

/// The bridge report's entry for a role.
fn topic<'a>(report: &'a serde_json::Value, role: &str) -> Result<&'a serde_json::Value> {
    report["stats"]["topics"]
        .as_array()
        .and_then(|t| t.iter().find(|t| t["role"] == role))
        .with_context(|| format!("no {role} in the bridge report:\n{report:#}"))
}

/// The recorded messages, without the bridge's own notes (restarts, lost publishers).
fn recorded(bytes: &[u8]) -> Result<BTreeMap<String, Vec<Msg>>> {
    let mut got = messages_by_topic(bytes)?;
    if let Some(events) = got.get_mut("/trial/events") {
        events.retain(|m| !String::from_utf8_lossy(&m.data).contains("ros2: "));
    }
    Ok(got)
}

#[test]
fn a_reliable_ros2_rig_arrives_complete_mapped_and_fits_its_ground_truth() -> Result<()> {
    let (rig, domain) = (rig("ros2-reliable"), 61);
    let dir = tempfile::tempdir()?;
    let out = dir.path().join("trial.mcap");
    let expected = expected_trial(POSTURES)?;
    let tf = format!("{BASE_FRAME}:tcp");
    let joint_map = motoros2_joint_map()?;

    let recorder = start_recorder(&out, &rig, &["--robot", "mrr-r1", "--status-interval", "0.2"])?;
    let bridge = start_bridge(
        &rig,
        domain,
        &["--robot", "mrr-r1", "--joint-map", &joint_map, "--tf", &tf],
    )?;
    // MotoROS2's names in reverse order, the pose as one of two transforms on /tf.
    let publisher = start_ros2_publisher(
        &rig,
        domain,
        4.0,
        &["--joint-prefix", "group_1/", "--reverse-joints", "--tf", &tf],
    )?;
    let (report, bytes) = finish(publisher, bridge, recorder, &out, &counts(&expected))?;

    for role in ["joint_state", "wrench", "tcp_pose", "events"] {
        let t = topic(&report, role)?;
        ensure!(t["qos"] == "reliable", "{role}: QoS read from discovery: {t}");
        for zero in [
            "sequence_gaps",
            "bad_samples",
            "out_of_order",
            "restarts",
            "publish_failed",
        ] {
            ensure!(t[zero] == 0, "{role}: {zero} in {t}");
        }
    }
    ensure!(
        topic(&report, "tcp_pose")?["not_for_us"] == 0,
        "every /tf message had the TCP"
    );

    // Every sample once, with the values, the names in the robot's order and the source stamps:
    // byte for byte what the same trial written to a file has.
    let got = recorded(&bytes)?;
    for (name, want) in &expected {
        let have = got.get(name).map(Vec::as_slice).unwrap_or_default();
        ensure!(
            have.len() == want.len(),
            "{name}: {} of {} messages",
            have.len(),
            want.len()
        );
        for (h, w) in have.iter().zip(want) {
            ensure!(
                h.sequence == w.sequence,
                "{name}: sequence {} for {}",
                h.sequence,
                w.sequence
            );
            ensure!(
                h.publish_ns == w.publish_ns,
                "{name} #{}: header.stamp is publish_time",
                h.sequence
            );
            ensure!(h.data == w.data, "{name} #{}: content differs", h.sequence);
            ensure!(
                h.log_ns >= h.publish_ns,
                "{name} #{}: log_time is the receive time",
                h.sequence
            );
        }
    }
    let summary = read_extras(&bytes)?.recorder_summary()?.unwrap_or_default();
    for t in &summary.topics {
        ensure!(t.sequence_gaps == 0 && t.dropped == 0, "{t:?}");
    }

    // The analysis of the recording against the trial's ground truth.
    let fit = std::process::Command::new(bin("analyze")?)
        .args(["fit", &out.to_string_lossy(), "--json"])
        .output()?;
    ensure!(
        fit.status.success(),
        "analyze fit: {}",
        String::from_utf8_lossy(&fit.stderr)
    );
    let fit: serde_json::Value = serde_json::from_slice(&fit.stdout)?;
    let truth = Trial::plan(
        RobotDescription::read("mrr-r1")?.robot().clone(),
        TrialConfig {
            postures: POSTURES,
            ..TrialConfig::default()
        },
    )?
    .ground_truth()?;
    let postures = fit["postures"].as_array().context("postures")?;
    ensure!(
        postures.len() == truth.postures.len(),
        "{} postures fitted",
        postures.len()
    );
    for (p, t) in postures.iter().zip(&truth.postures) {
        let kx: Vec<Vec<f64>> = serde_json::from_value(p["kx"].clone())?;
        let e = nullstiff_e2e::relative_error(&kx, &t.kx_n_per_m);
        ensure!(
            e < 0.01,
            "posture {}: Kx {:.3} % off the truth",
            t.index,
            100.0 * e
        );
    }
    Ok(())
}

#[test]
fn best_effort_losses_and_bad_payloads_are_counted_as_gaps_and_skipped() -> Result<()> {
    let (rig, domain) = (rig("ros2-lossy"), 62);
    let dir = tempfile::tempdir()?;
    let out = dir.path().join("trial.mcap");
    let expected = expected_trial(POSTURES)?;
    let (drop_every, corrupt_every) = (97u64, 101u64);

    let recorder = start_recorder(&out, &rig, &["--status-interval", "0.2"])?;
    // --qos auto: the readers must turn best effort to match these writers at all.
    let bridge = start_bridge(&rig, domain, &[])?;
    let publisher = start_ros2_publisher(
        &rig,
        domain,
        4.0,
        &[
            "--qos",
            "best-effort",
            "--drop-every",
            &drop_every.to_string(),
            "--corrupt-every",
            &corrupt_every.to_string(),
        ],
    )?;
    let (report, bytes) = finish(publisher, bridge, recorder, &out, &counts(&expected))?;

    let summary = read_extras(&bytes)?.recorder_summary()?.unwrap_or_default();
    for (role, name) in [
        ("joint_state", "/joint_states"),
        ("wrench", "/wrench"),
        ("tcp_pose", "/tcp_pose"),
    ] {
        let sent = expected[name].len() as u64;
        let withheld = sent / drop_every;
        // A withheld last sample has nothing after it to reveal the hole.
        let detectable = withheld - u64::from(sent.is_multiple_of(drop_every));
        let t = topic(&report, role)?;
        ensure!(t["qos"] == "best-effort", "{role}: {t}");
        let gaps = t["sequence_gaps"].as_u64().unwrap_or(0);
        ensure!(
            gaps >= detectable,
            "{role}: {gaps} gaps, {detectable} samples withheld: {t}"
        );
        let corrupted = if role == "wrench" {
            (1..=sent)
                .filter(|k| k % corrupt_every == 0 && k % drop_every != 0)
                .count() as u64
        } else {
            0
        };
        ensure!(
            t["bad_samples"] == corrupted,
            "{role}: {corrupted} truncated payloads: {t}"
        );
        // The recording accounts for every sample: recorded, or counted as a gap.
        let rec = summary
            .topics
            .iter()
            .find(|s| s.topic == name)
            .with_context(|| format!("{name} in {summary:?}"))?;
        ensure!(
            rec.received + rec.sequence_gaps + u64::from(sent.is_multiple_of(drop_every)) == sent,
            "{name}: {} recorded + {} gaps of {sent} sent",
            rec.received,
            rec.sequence_gaps
        );
        ensure!(
            rec.sequence_gaps == gaps + corrupted,
            "{name}: recorder {} vs bridge {gaps} + {corrupted}",
            rec.sequence_gaps
        );
    }
    Ok(())
}

#[test]
fn a_restarted_ros2_driver_is_a_counted_restart_and_not_a_gap() -> Result<()> {
    let (rig, domain) = (rig("ros2-restart"), 63);
    let dir = tempfile::tempdir()?;
    let out = dir.path().join("trial.mcap");
    let expected = expected_trial(POSTURES)?;

    let recorder = start_recorder(&out, &rig, &["--status-interval", "0.2"])?;
    let bridge = start_bridge(&rig, domain, &["--qos", "reliable"])?;
    let publisher = start_ros2_publisher(
        &rig,
        domain,
        4.0,
        &["--restart-after", "3", "--restart-pause", "0.5"],
    )?;
    let (report, bytes) = finish(publisher, bridge, recorder, &out, &counts(&expected))?;

    for role in ["joint_state", "wrench", "tcp_pose"] {
        let t = topic(&report, role)?;
        ensure!(t["restarts"] == 1 && t["sequence_gaps"] == 0, "{role}: {t}");
    }
    let got = messages_by_topic(&bytes)?;
    let notes = got["/trial/events"]
        .iter()
        .filter(|m| String::from_utf8_lossy(&m.data).contains("a new publisher took over"))
        .count();
    ensure!(
        notes >= 3,
        "each restart is a trial event in the recording ({notes})"
    );
    let summary = read_extras(&bytes)?.recorder_summary()?.unwrap_or_default();
    for name in ["/joint_states", "/wrench", "/tcp_pose"] {
        let rec = summary.topics.iter().find(|s| s.topic == name).context(name)?;
        let sent = expected[name].len() as u64;
        ensure!(
            rec.sequence_gaps == 0,
            "{name}: numbering goes on across the restart: {rec:?}"
        );
        // 0.5 s of trial is skipped while the driver is down.
        ensure!(
            rec.received < sent && rec.received > sent * 3 / 4,
            "{name}: {} of {sent}",
            rec.received
        );
    }
    Ok(())
}

/// The test venv (`nullstiff_e2e::python`), which has Cyclone DDS's Python binding.
fn cyclone_python() -> Result<std::path::PathBuf> {
    nullstiff_e2e::python::venv(std::path::Path::new(env!("CARGO_TARGET_TMPDIR")))
}

#[test]
fn a_cyclone_dds_node_is_bridged_like_a_ros_2_node_on_rmw_cyclonedds() -> Result<()> {
    let (rig, domain, count) = (rig("ros2-cyclone"), 64, 500u64);
    let python = cyclone_python()?;
    let dir = tempfile::tempdir()?;
    let out = dir.path().join("trial.mcap");
    let recorder = start_recorder(&out, &rig, &["--status-interval", "0.2", "--topics", "wrench"])?;
    let bridge = start_bridge(&rig, domain, &["--topic", "wrench=/ft/wrench"])?;
    let here = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("cyclone");
    let uri = format!("file://{}", here.join("loopback.xml").display());
    let script = here.join("wrench_publisher.py");
    let publisher = Proc::spawn_with_env(
        &python,
        &[&script.to_string_lossy(), &domain.to_string(), &count.to_string()],
        &[("CYCLONEDDS_URI", &uri)],
    )?;
    let (report, bytes) = finish(
        publisher,
        bridge,
        recorder,
        &out,
        &BTreeMap::from([("/wrench".to_owned(), count)]),
    )?;
    let t = topic(&report, "wrench")?;
    ensure!(
        t["qos"] == "reliable" && t["published"] == count && t["bad_samples"] == 0,
        "{t}"
    );
    let got = messages_by_topic(&bytes)?;
    let wrenches = got.get("/wrench").map(Vec::as_slice).unwrap_or_default();
    ensure!(
        wrenches.len() as u64 == count,
        "{} of {count} recorded",
        wrenches.len()
    );
    for (i, m) in wrenches.iter().enumerate() {
        let w: nullstiff_schemas::ros::WrenchStamped = nullstiff_schemas::ros::decode(&m.data)?;
        let stamp_ns = 1_700_000_000_000_000_000 + i as u64 * 1_000_000;
        ensure!(
            w.wrench.force.x == i as f64 && w.wrench.force.z == -40.0 && w.wrench.torque.z == 0.1,
            "#{i}: {w:?}"
        );
        ensure!(
            m.publish_ns == stamp_ns && w.header.frame_id == "ft_sensor",
            "#{i}: {w:?}"
        );
    }
    Ok(())
}
