//! `acquire netft` against a simulated ATI Net F/T on loopback, recorded by `acquire record`.
//!
//! The simulated sensor is [`nullstiff_e2e::netft_sim`], threads of the test process. `acquire tare`
//! runs against the gateway as its own process.

use std::net::TcpListener;
use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context, Result, bail, ensure};
use nullstiff_e2e::netft_sim::{
    COUNTS_PER_FORCE, COUNTS_PER_TORQUE, DRIFT_FX_PER_RECORD, OFFSET_FORCE, OFFSET_TORQUE, Plan,
    STATUS_ERROR, STRAYS_PER_ROUND, http_server, join, offset_stream, ramp, sensor_socket, simulator,
    untared,
};
use nullstiff_e2e::{Proc, bin, messages_by_topic, rig, start_recorder, status_topics};
use nullstiff_schemas::file::read_extras;
use nullstiff_schemas::ros::TopicStats;
use nullstiff_schemas::ros::{AnyMessage, decode_any};

const WATCHDOG: Duration = Duration::from_secs(60);

/// `acquire netft` on the simulator at `port`, with the calibration from the command line
/// ([`COUNTS_PER_FORCE`], [`COUNTS_PER_TORQUE`]).
fn start_gateway(port: u16, rig: &str, extra: &[&str]) -> Result<Proc> {
    let (cpf, cpt) = (COUNTS_PER_FORCE.to_string(), COUNTS_PER_TORQUE.to_string());
    let mut args = vec!["--counts-per-force", &cpf, "--counts-per-torque", &cpt];
    args.extend_from_slice(extra);
    start_gateway_uncalibrated(port, rig, &args)
}

/// `acquire netft` on the simulator at `port`, calibration left to `extra` (or netftapi2.xml).
fn start_gateway_uncalibrated(port: u16, rig: &str, extra: &[&str]) -> Result<Proc> {
    let port = port.to_string();
    let mut args = vec![
        "netft",
        "--host",
        "127.0.0.1",
        "--port",
        &port,
        "--rig",
        rig,
        "--frame",
        "ft_sensor",
        "--rate",
        "1000",
        "--status-interval",
        "0.2",
        "--json",
    ];
    args.extend_from_slice(extra);
    Proc::spawn(&bin("acquire")?, &args)
}

/// A temporary folder under the target folder (tests write nowhere else).
fn scratch() -> Result<tempfile::TempDir> {
    Ok(tempfile::tempdir_in(env!("CARGO_TARGET_TMPDIR"))?)
}

/// A recording of the wrench and events services into `name` in a fresh scratch folder, with
/// frequent status lines and flushes.
struct Recording {
    _dir: tempfile::TempDir,
    out: PathBuf,
    recorder: Proc,
}

fn record_wrench(rig: &str, name: &str) -> Result<Recording> {
    let dir = scratch()?;
    let out = dir.path().join(name);
    let recorder = start_recorder(
        &out,
        rig,
        &[
            "--topics",
            "wrench,events",
            "--status-interval",
            "0.2",
            "--flush-interval",
            "0.2",
        ],
    )?;
    Ok(Recording {
        _dir: dir,
        out,
        recorder,
    })
}

/// The recorder's final counters of `/wrench`.
fn wrench_summary(bytes: &[u8]) -> Result<TopicStats> {
    let summary = read_extras(bytes)?.recorder_summary()?.unwrap_or_default();
    summary
        .topics
        .into_iter()
        .find(|t| t.topic == "/wrench")
        .context("no /wrench in the summary")
}

/// Runs the gateway to its end; returns its final counters and stderr.
fn finish_gateway(gateway: Proc) -> Result<(serde_json::Value, Vec<String>)> {
    let (status, stdout, stderr) = gateway.wait(WATCHDOG)?;
    ensure!(status.success(), "netft failed:\n{}", stderr.join("\n"));
    let json: serde_json::Value =
        serde_json::from_str(&stdout).with_context(|| format!("netft stdout: {stdout}"))?;
    Ok((json["stats"].clone(), stderr))
}

/// Stops the recorder once it holds `wrenches` wrench samples; returns the file's bytes.
fn finish_recorder(recording: Recording, wrenches: u64) -> Result<Vec<u8>> {
    let Recording {
        _dir,
        out,
        mut recorder,
    } = recording;
    recorder.wait_status(WATCHDOG, |s| wrench_count(s) >= wrenches)?;
    recorder.signal("INT")?;
    let (status, _, stderr) = recorder.wait(WATCHDOG)?;
    ensure!(status.success(), "record failed:\n{}", stderr.join("\n"));
    Ok(std::fs::read(out)?)
}

struct Wrench {
    sequence: u32,
    force: [f64; 3],
    torque: [f64; 3],
}

fn wrenches(bytes: &[u8]) -> Result<Vec<Wrench>> {
    let by_topic = messages_by_topic(bytes)?;
    let mut out = Vec::new();
    for m in by_topic.get("/wrench").map(Vec::as_slice).unwrap_or_default() {
        let AnyMessage::Wrench(w) = decode_any("geometry_msgs/msg/WrenchStamped", &m.data)? else {
            bail!("not a wrench")
        };
        ensure!(w.header.frame_id == "ft_sensor", "frame {}", w.header.frame_id);
        let (f, t) = (w.wrench.force, w.wrench.torque);
        out.push(Wrench {
            sequence: m.sequence,
            force: [f.x, f.y, f.z],
            torque: [t.x, t.y, t.z],
        });
    }
    Ok(out)
}

fn event_notes(bytes: &[u8]) -> Result<Vec<String>> {
    let by_topic = messages_by_topic(bytes)?;
    let mut out = Vec::new();
    for m in by_topic
        .get("/trial/events")
        .map(Vec::as_slice)
        .unwrap_or_default()
    {
        let AnyMessage::Event(e) = decode_any("nullstiff_msgs/msg/TrialEvent", &m.data)? else {
            bail!("not an event")
        };
        out.push(e.note);
    }
    Ok(out)
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() < 1e-9
}

#[test]
fn values_gaps_status_and_bad_datagrams_reach_the_recording() -> Result<()> {
    let rig = rig("netft");
    let recording = record_wrench(&rig, "netft.mcap")?;
    let (socket, port) = sensor_socket()?;
    let plan = Plan {
        records: 400,
        rate_hz: 1000.0,
        lose: vec![50, 51, 52, 200],
        status_at: Some(100),
        bad_at: Some(150),
        ..Plan::default()
    };
    let sim = simulator(socket, vec![plan.clone()], Duration::ZERO);
    let gateway = start_gateway(port, &rig, &["--duration", "3", "--timeout", "10"])?;
    let (stats, stderr) = finish_gateway(gateway)?;
    join(sim)?;

    let sent = u64::from(plan.records) - plan.lose.len() as u64;
    ensure!(stats["published"] == sent, "{stats}");
    ensure!(stats["sequence_gaps"] == 4, "{stats}");
    ensure!(
        stats["flagged"] == 1 && stats["last_status"] == STATUS_ERROR,
        "{stats}"
    );
    ensure!(
        stats["short_datagrams"] == 2 && stats["long_datagrams"] == 1,
        "{stats}"
    );
    ensure!(
        stderr
            .iter()
            .any(|l| l.contains("sensor status 0x80000100 at RDT sequence 100")),
        "status error not surfaced:\n{}",
        stderr.join("\n")
    );
    ensure!(
        stderr.iter().any(|l| l.contains("STATUS 0x80000100")),
        "status line lacks the status:\n{}",
        stderr.join("\n")
    );

    let bytes = finish_recorder(recording, sent)?;
    check_plan_recorded(&bytes, &plan, 4, 1)?;
    Ok(())
}

#[test]
fn the_rdt_sequence_wraps_without_gaps_and_stray_datagrams_do_not_stop_the_gateway() -> Result<()> {
    let rig = rig("netft-wrap");
    let recording = record_wrench(&rig, "wrap.mcap")?;
    let (socket, port) = sensor_socket()?;
    // Records 1..=200 are RDT sequences 2^32 - 200 ..= 2^32 - 1, records 201..=400 are 0..=199.
    let plan = Plan {
        records: 400,
        rate_hz: 1000.0,
        rdt_offset: u32::MAX - 200,
        stray_every: 50,
        ..Plan::default()
    };
    let sim = simulator(socket, vec![plan.clone()], Duration::ZERO);
    let gateway = start_gateway(port, &rig, &["--duration", "3", "--timeout", "10"])?;
    let (stats, stderr) = finish_gateway(gateway)?;
    join(sim)?;

    // Eight rounds of strays (before records 50, 100, ..., 400): each a short, a long and a stale
    // datagram from the sensor; the record from another address never reaches the gateway.
    let rounds = u64::from(plan.records / plan.stray_every);
    ensure!(STRAYS_PER_ROUND == 4 && rounds == 8);
    ensure!(
        stats["published"] == 400
            && stats["sequence_gaps"] == 0
            && stats["out_of_order"] == rounds
            && stats["short_datagrams"] == rounds
            && stats["long_datagrams"] == rounds
            && stats["restarts"] == 0
            && stats["timeouts"] == 0,
        "{stats}"
    );
    ensure!(
        stderr
            .iter()
            .any(|l| l.contains(&format!("| out of order {rounds} |"))),
        "the status line lacks the out-of-order count:\n{}",
        stderr.join("\n")
    );

    let bytes = finish_recorder(recording, 400)?;
    let got = wrenches(&bytes)?;
    // MCAP keeps 32 bits of the sequence; the recorder counted gaps on all 64.
    let have: Vec<u32> = got.iter().map(|w| w.sequence).collect();
    let want: Vec<u32> = (1..=plan.records)
        .map(|i| i.wrapping_add(plan.rdt_offset))
        .collect();
    ensure!(have == want, "sequences {:?} .. {:?}", have.first(), have.last());
    check_values(&got, ramp)?;
    let wrench = wrench_summary(&bytes)?;
    ensure!(
        wrench.sequence_gaps == 0 && wrench.received == 400,
        "the recorder saw the wrap as a gap: {wrench:?}"
    );
    Ok(())
}

#[test]
fn a_sensor_that_sends_only_strays_times_out_and_is_reconnected() -> Result<()> {
    let rig = rig("netft-strays");
    let (socket, port) = sensor_socket()?;
    // 200 good records, then, until after the gateway has ended, only datagrams it must not take,
    // every 10 ms: more often than its socket's receive times out, so only the strays keep it busy.
    let plan = Plan {
        records: 200,
        rate_hz: 1000.0,
        stray_tail: Duration::from_secs(4),
        ..Plan::default()
    };
    let sim = simulator(socket, vec![plan], Duration::ZERO);
    let gateway = start_gateway(
        port,
        &rig,
        &[
            "--duration",
            "2.5",
            "--timeout",
            "0.3",
            "--backoff",
            "0.05",
            "--max-backoff",
            "0.2",
        ],
    )?;
    let (stats, stderr) = finish_gateway(gateway)?;
    join(sim)?;
    ensure!(
        stats["published"] == 200
            && stats["timeouts"] == 1
            && stats["reconnects"].as_u64() >= Some(2)
            && stats["short_datagrams"].as_u64() >= Some(50)
            && stats["long_datagrams"].as_u64() >= Some(50),
        "{stats}"
    );
    ensure!(
        stderr.iter().any(|l| l.contains("reconnecting")),
        "no timeout reported:\n{}",
        stderr.join("\n")
    );
    Ok(())
}

#[test]
fn the_gateway_tares_and_reconnects_to_a_restarted_sensor() -> Result<()> {
    let rig = rig("netft-restart");
    let recording = record_wrench(&rig, "restart.mcap")?;
    let (socket, port) = sensor_socket()?;
    let plan = Plan {
        records: 300,
        rate_hz: 1000.0,
        ..Plan::default()
    };
    let sim = simulator(socket, vec![plan.clone(), plan], Duration::from_millis(800));
    let gateway = start_gateway(
        port,
        &rig,
        &[
            "--duration",
            "4",
            "--timeout",
            "0.3",
            "--backoff",
            "0.05",
            "--max-backoff",
            "0.2",
            "--tare",
            "10",
        ],
    )?;
    let (stats, stderr) = finish_gateway(gateway)?;
    join(sim)?;
    ensure!(stats["published"] == 600, "{stats}");
    ensure!(
        stats["timeouts"].as_u64() >= Some(1) && stats["reconnects"].as_u64() >= Some(1),
        "{stats}"
    );
    ensure!(
        stderr.iter().any(|l| l.contains("reconnecting"))
            && stderr.iter().any(|l| l.contains("answers again")),
        "reconnection not reported:\n{}",
        stderr.join("\n")
    );

    let bytes = finish_recorder(recording, 600)?;
    let got = wrenches(&bytes)?;
    ensure!(got.len() == 600, "{} wrenches", got.len());
    ensure!(
        got.windows(2).all(|w| w[0].sequence < w[1].sequence),
        "sequences keep increasing across the restart"
    );
    let gap = got[300].sequence - got[299].sequence - 1;
    ensure!(gap > 0, "the silence shows as a gap");
    // Tare: the mean of records 1..=10 (Fx 5.5 mN, Tx 5.5 mN·m) is subtracted from then on.
    let bias_fx = 5.5e-3;
    ensure!(
        close(got[4].force[0], 5e-3),
        "before the tare: {:?}",
        got[4].force
    );
    ensure!(
        close(got[19].force[0], 20e-3 - bias_fx),
        "after the tare: {:?}",
        got[19].force
    );
    ensure!(
        close(got[19].force[1], 0.0) && close(got[19].torque[1], 0.0),
        "{:?}",
        got[19].torque
    );
    ensure!(
        close(got[300].force[0], 1e-3 - bias_fx),
        "after the restart: {:?}",
        got[300].force
    );

    let notes = event_notes(&bytes)?;
    ensure!(
        notes.iter().any(|n| n.starts_with("tare n=10")),
        "events {notes:?}"
    );
    ensure!(
        notes.iter().any(|n| n.starts_with("netft gap")),
        "events {notes:?}"
    );
    let wrench = wrench_summary(&bytes)?;
    ensure!(u64::from(gap) == wrench.sequence_gaps, "{wrench:?}, gap {gap}");
    Ok(())
}

fn wrench_count(status: &serde_json::Value) -> u64 {
    status_topics(status).get("/wrench").map_or(0, |t| t.0)
}

/// Every wrench has the values `want(sequence)` (N, N·m).
fn check_values(got: &[Wrench], want: impl Fn(u32) -> ([f64; 3], [f64; 3])) -> Result<()> {
    for w in got {
        let (force, torque) = want(w.sequence);
        ensure!(
            (0..3).all(|i| close(w.force[i], force[i]) && close(w.torque[i], torque[i])),
            "#{}: {:?} N, {:?} N·m; expected {force:?} N, {torque:?} N·m",
            w.sequence,
            w.force,
            w.torque
        );
    }
    Ok(())
}

/// The recording holds the plan's records (all but the lost ones, in order) with the [`ramp`]
/// values, and the recorder counted `gaps` missing and `flagged` flagged records.
fn check_plan_recorded(bytes: &[u8], plan: &Plan, gaps: u64, flagged: u64) -> Result<()> {
    let got = wrenches(bytes)?;
    let want: Vec<u32> = (1..=plan.records).filter(|r| !plan.lose.contains(r)).collect();
    let have: Vec<u32> = got.iter().map(|w| w.sequence).collect();
    ensure!(have == want, "sequences {have:?}");
    check_values(&got, ramp)?;
    let wrench = wrench_summary(bytes)?;
    ensure!(
        wrench.sequence_gaps == gaps && wrench.flagged == flagged && wrench.received == want.len() as u64,
        "{wrench:?}"
    );
    Ok(())
}

#[test]
fn a_tare_on_command_removes_the_offset_while_the_stream_goes_on() -> Result<()> {
    let rig = rig("netft-tare");
    let mut recording = record_wrench(&rig, "tare.mcap")?;
    let (port, sim, stop) = offset_stream()?;
    let gateway = start_gateway(port, &rig, &["--timeout", "10"])?;
    // Untared records first.
    let before = 200;
    recording
        .recorder
        .wait_status(WATCHDOG, |s| wrench_count(s) >= before)?;

    let tare = Proc::spawn(
        &bin("acquire")?,
        &["tare", "--rig", &rig, "--samples", "50", "--wait", "30", "--json"],
    )?;
    let (status, stdout, stderr) = tare.wait(WATCHDOG)?;
    ensure!(status.success(), "acquire tare failed:\n{}", stderr.join("\n"));
    let report: serde_json::Value =
        serde_json::from_str(&stdout).with_context(|| format!("tare stdout: {stdout}"))?;
    ensure!(
        report["service"] == format!("nullstiff/{rig}/netft/control") && report["samples"] == 50,
        "{report}"
    );
    let reported = |key: &str| -> Result<[f64; 3]> {
        let v: Vec<f64> = report[key]
            .as_array()
            .context("no bias")?
            .iter()
            .filter_map(serde_json::Value::as_f64)
            .collect();
        v.try_into().map_err(|v| anyhow::anyhow!("{key}: {v:?}"))
    };
    let (bias_force, bias_torque) = (reported("force_n")?, reported("torque_nm")?);
    ensure!(
        close(bias_force[1], OFFSET_FORCE[1])
            && close(bias_force[2], OFFSET_FORCE[2])
            && (0..3).all(|i| close(bias_torque[i], OFFSET_TORQUE[i])),
        "the reported bias is not the offset: {report}"
    );

    // Tared records after it, then the end of the stream.
    let now = wrench_count(&recording.recorder.wait_status(WATCHDOG, |_| true)?);
    recording
        .recorder
        .wait_status(WATCHDOG, |s| wrench_count(s) >= now + 200)?;
    stop.set();
    let sent = join(sim)?;
    gateway.signal("INT")?;
    let (stats, stderr) = finish_gateway(gateway)?;
    ensure!(
        stats["published"] == sent && stats["sequence_gaps"] == 0 && stats["tares"] == 1,
        "{stats}"
    );
    ensure!(
        stats["tare"]["force_n"][1]
            .as_f64()
            .is_some_and(|v| close(v, OFFSET_FORCE[1])),
        "{stats}"
    );
    ensure!(
        stderr
            .iter()
            .any(|l| l.contains("tare requested from the next 50 samples")),
        "{}",
        stderr.join("\n")
    );

    let bytes = finish_recorder(recording, sent)?;
    let got = wrenches(&bytes)?;
    let have: Vec<u32> = got.iter().map(|w| w.sequence).collect();
    let sent = u32::try_from(sent)?;
    ensure!(
        have == (1..=sent).collect::<Vec<_>>(),
        "the stream has gaps or stops: {} records of {sent}",
        have.len()
    );
    let first_tared = got
        .iter()
        .position(|w| close(w.force[1], 0.0))
        .context("no tared record in the recording")?;
    ensure!(first_tared >= before as usize, "tared at record {first_tared}");
    // The tare averaged the 50 records up to and including the first tared one.
    let r = f64::from(got[first_tared].sequence);
    let bias_fx = OFFSET_FORCE[0] + (r - 24.5) * DRIFT_FX_PER_RECORD;
    ensure!(
        close(bias_force[0], bias_fx),
        "reported Fx bias {}, the records say {bias_fx}",
        bias_force[0]
    );
    check_values(&got[..first_tared], untared)?;
    check_values(&got[first_tared..], |seq| {
        let (f, t) = untared(seq);
        (
            std::array::from_fn(|i| f[i] - bias_force[i]),
            std::array::from_fn(|i| t[i] - bias_torque[i]),
        )
    })?;

    // One event, `tare n=50 F=[fx,fy,fz] T=[tx,ty,tz]`, with the bias to its 4 (5) decimals.
    let notes = event_notes(&bytes)?;
    let [note] = notes.as_slice() else {
        bail!("events {notes:?}")
    };
    let (force, torque) = note_bias(note).with_context(|| format!("event {note:?}"))?;
    ensure!(
        note.starts_with("tare n=50 ")
            && (0..3).all(|i| (force[i] - bias_force[i]).abs() <= 0.5e-4 + 1e-12)
            && (0..3).all(|i| (torque[i] - bias_torque[i]).abs() <= 0.5e-5 + 1e-12),
        "event {note:?}, bias {bias_force:?} N, {bias_torque:?} N·m"
    );
    Ok(())
}

/// Starts `acquire tare --rig rig --samples N` and waits until the gateway took its request.
fn start_tare(gateway: &mut Proc, rig: &str, samples: u32) -> Result<Proc> {
    let n = samples.to_string();
    let tare = Proc::spawn(
        &bin("acquire")?,
        &["tare", "--rig", rig, "--samples", &n, "--wait", "30", "--json"],
    )?;
    let accepted = format!("tare requested from the next {samples} samples");
    gateway.wait_line(WATCHDOG, |l| l.contains(&accepted))?;
    Ok(tare)
}

/// `acquire tare` ended by `signal` while its tare of 3000 samples (3 s) runs: the gateway cancels
/// it, and well after it would have landed the stream, the events and the counters show no tare.
fn an_abandoned_tare_changes_nothing(tag: &str, signal: &str) -> Result<Vec<String>> {
    let rig = rig(tag);
    let mut recording = record_wrench(&rig, "abandoned.mcap")?;
    let (port, sim, stop) = offset_stream()?;
    let mut gateway = start_gateway(port, &rig, &["--timeout", "10"])?;
    recording
        .recorder
        .wait_status(WATCHDOG, |s| wrench_count(s) >= 200)?;
    let tare = start_tare(&mut gateway, &rig, 3000)?;
    tare.signal(signal)?;
    let (status, stdout, tare_stderr) = tare.wait(WATCHDOG)?;
    ensure!(
        !status.success(),
        "the tare succeeded after SIG{signal}: {stdout}"
    );
    gateway.wait_line(WATCHDOG, |l| {
        l.contains("tare cancelled: `acquire tare` stopped waiting")
    })?;
    // Past the time the 3000 samples took, with a margin.
    let now = wrench_count(&recording.recorder.wait_status(WATCHDOG, |_| true)?);
    recording
        .recorder
        .wait_status(WATCHDOG, |s| wrench_count(s) >= now + 3500)?;
    stop.set();
    let sent = join(sim)?;
    gateway.signal("INT")?;
    let (stats, stderr) = finish_gateway(gateway)?;
    ensure!(
        stats["published"] == sent && stats["tares"] == 0 && stats["tare"].is_null(),
        "{stats}"
    );
    ensure!(
        !stderr.iter().any(|l| l.contains("tare from")),
        "the gateway took a tare:\n{}",
        stderr.join("\n")
    );
    let bytes = finish_recorder(recording, sent)?;
    let got = wrenches(&bytes)?;
    ensure!(got.len() as u64 == sent, "{} wrenches of {sent}", got.len());
    check_values(&got, untared)?;
    let notes = event_notes(&bytes)?;
    ensure!(notes.is_empty(), "events {notes:?}");
    Ok(tare_stderr)
}

#[test]
fn ctrl_c_on_acquire_tare_cancels_its_tare() -> Result<()> {
    let stderr = an_abandoned_tare_changes_nothing("netft-tare-int", "INT")?;
    ensure!(
        stderr.iter().any(|l| l.contains("interrupted: tare cancelled")),
        "{}",
        stderr.join("\n")
    );
    Ok(())
}

#[test]
fn a_killed_acquire_tare_cancels_its_tare() -> Result<()> {
    an_abandoned_tare_changes_nothing("netft-tare-kill", "KILL")?;
    Ok(())
}

#[test]
fn a_second_tare_while_one_runs_is_refused() -> Result<()> {
    let rig = rig("netft-tare-twice");
    let (port, sim, stop) = offset_stream()?;
    let mut gateway = start_gateway(port, &rig, &["--timeout", "10"])?;
    let first = start_tare(&mut gateway, &rig, 1000)?;
    let second = Proc::spawn(
        &bin("acquire")?,
        &["tare", "--rig", &rig, "--samples", "10", "--wait", "30"],
    )?;
    let (status, stdout, stderr) = second.wait(WATCHDOG)?;
    ensure!(!status.success(), "the second tare succeeded: {stdout}");
    let want = format!("tare on nullstiff/{rig}/netft/control: refused: a tare is already running");
    ensure!(stderr.iter().any(|l| l.contains(&want)), "{}", stderr.join("\n"));
    let (status, stdout, stderr) = first.wait(WATCHDOG)?;
    ensure!(status.success(), "the first tare failed:\n{}", stderr.join("\n"));
    let report: serde_json::Value =
        serde_json::from_str(&stdout).with_context(|| format!("tare stdout: {stdout}"))?;
    ensure!(report["samples"] == 1000, "{report}");
    stop.set();
    join(sim)?;
    gateway.signal("INT")?;
    let (stats, stderr) = finish_gateway(gateway)?;
    ensure!(stats["tares"] == 1, "{stats}");
    ensure!(
        stderr
            .iter()
            .any(|l| l.contains("tare request refused: a tare is already running")),
        "{}",
        stderr.join("\n")
    );
    Ok(())
}

/// The force and torque of a `tare n=N F=[fx,fy,fz] T=[tx,ty,tz]` note.
fn note_bias(note: &str) -> Result<([f64; 3], [f64; 3])> {
    let triple = |key: &str| -> Result<[f64; 3]> {
        let start = note.find(key).context("no such part")? + key.len();
        let end = start + note[start..].find(']').context("no ]")?;
        let values: Vec<f64> = note[start..end]
            .split(',')
            .map(str::parse)
            .collect::<Result<_, _>>()?;
        values.try_into().map_err(|v| anyhow::anyhow!("{key} {v:?}"))
    };
    Ok((triple("F=[")?, triple("T=[")?))
}

#[test]
fn a_tare_without_a_gateway_fails_clearly_within_its_wait() -> Result<()> {
    let rig = rig("netft-nogateway");
    let tare = Proc::spawn(&bin("acquire")?, &["tare", "--rig", &rig, "--wait", "0.5"])?;
    let (status, stdout, stderr) = tare.wait(WATCHDOG)?;
    ensure!(!status.success(), "tare succeeded without a gateway: {stdout}");
    let want = format!("no netft gateway on nullstiff/{rig}/netft/control");
    ensure!(
        stderr
            .iter()
            .any(|l| l.contains(&want) && l.contains("start `acquire netft` first")),
        "{}",
        stderr.join("\n")
    );
    Ok(())
}

#[test]
fn buffered_streaming_is_requested_and_keeps_values_and_gaps() -> Result<()> {
    let rig = rig("netft-buffered");
    let recording = record_wrench(&rig, "buffered.mcap")?;
    let (socket, port) = sensor_socket()?;
    let plan = Plan {
        // 50 full datagrams of 8 records and a last one of 4.
        records: 404,
        rate_hz: 1000.0,
        buffered: 8,
        // A whole datagram (records 81..=88) and one record inside another.
        lose: (81..=88).chain([200]).collect(),
        status_at: Some(300),
        ..Plan::default()
    };
    // The simulator fails if the start request is not the buffered one.
    let sim = simulator(socket, vec![plan.clone()], Duration::ZERO);
    let gateway = start_gateway(port, &rig, &["--buffered", "--duration", "3", "--timeout", "10"])?;
    let (stats, _) = finish_gateway(gateway)?;
    let sent = join(sim)?;
    ensure!(sent == 395, "the simulator sent {sent}");
    ensure!(
        stats["published"] == sent
            && stats["sequence_gaps"] == 9
            && stats["flagged"] == 1
            && stats["short_datagrams"] == 0
            && stats["long_datagrams"] == 0,
        "{stats}"
    );

    let bytes = finish_recorder(recording, sent)?;
    check_plan_recorded(&bytes, &plan, 9, 1)?;
    Ok(())
}

/// A `netftapi2.xml` as a Net F/T serves it, cut to a few elements; the calibration differs from
/// the command-line one of the other tests.
const NETFTAPI2: &str = r#"<?xml version="1.0" encoding="utf-8"?>
<netft>
<setserial>FT24092</setserial>
<cfgcalsel>0</cfgcalsel>
<cfgfu>2</cfgfu>
<cfgtu>3</cfgtu>
<cfgcpf>250000</cfgcpf>
<cfgcpt>4000</cfgcpt>
<comrdtrate>1000</comrdtrate>
</netft>
"#;

#[test]
fn the_calibration_comes_from_the_sensors_netftapi2_xml() -> Result<()> {
    let rig = rig("netft-xml");
    let recording = record_wrench(&rig, "xml.mcap")?;
    let listener = TcpListener::bind("127.0.0.1:0")?;
    let http_port = listener.local_addr()?.port().to_string();
    let http = http_server(listener, NETFTAPI2);
    let (socket, port) = sensor_socket()?;
    let plan = Plan {
        records: 300,
        rate_hz: 1000.0,
        ..Plan::default()
    };
    let sim = simulator(socket, vec![plan], Duration::ZERO);
    let gateway = start_gateway_uncalibrated(
        port,
        &rig,
        &["--http-port", &http_port, "--duration", "3", "--timeout", "10"],
    )?;
    let (stats, stderr) = finish_gateway(gateway)?;
    let request = join(http)?;
    let sent = join(sim)?;
    ensure!(request == "GET /netftapi2.xml HTTP/1.0", "request {request:?}");
    ensure!(stats["published"] == sent && sent == 300, "{stats}");
    ensure!(
        stderr
            .iter()
            .any(|l| l.contains("250000 counts/N, 4000 counts/N·m")),
        "{}",
        stderr.join("\n")
    );

    let bytes = finish_recorder(recording, sent)?;
    let got = wrenches(&bytes)?;
    ensure!(got.len() == 300, "{} wrenches", got.len());
    // counts(): Fx = 1000 r, Fy = -2e6, Fz = 5e5; Tx = 10 r, Ty = -1000 counts.
    check_values(&got, |seq| {
        let r = f64::from(seq);
        ([r * 4e-3, -8.0, 2.0], [r * 2.5e-3, -0.25, 0.0])
    })?;
    Ok(())
}
