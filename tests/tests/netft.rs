//! `acquire netft` against a simulated ATI Net F/T on loopback, recorded by `acquire record`.
//!
//! The simulator is a thread here: it answers an RDT start request by streaming 36-byte records at a
//! rate, with a known force profile, lost records, one non-zero status word and bad datagrams, and it
//! can stop and come back on the same port.

use std::net::{SocketAddr, UdpSocket};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail, ensure};
use nullstiff_e2e::{Proc, bin, messages_by_topic, rig, start_recorder, status_topics};
use nullstiff_schemas::file::read_extras;
use nullstiff_schemas::ros::{AnyMessage, decode_any};

const WATCHDOG: Duration = Duration::from_secs(60);
const COUNTS_PER_FORCE: f64 = 1e6;
const COUNTS_PER_TORQUE: f64 = 1e4;
const STATUS_ERROR: u32 = 0x8000_0100;

/// What one streaming session of the simulator sends.
#[derive(Debug, Clone, Default)]
struct Plan {
    records: u32,
    rate_hz: f64,
    /// RDT sequence numbers never sent.
    lose: Vec<u32>,
    /// The record with a non-zero status.
    status_at: Option<u32>,
    /// Before this record: a short, a long and a garbage datagram.
    bad_at: Option<u32>,
}

/// The known profile, in counts: Fx = rdt mN, Fy = -2 N, Fz = 0.5 N, Tx = rdt mN·m, Ty = -0.1 N·m.
fn counts(rdt: u32) -> [i32; 6] {
    let r = rdt as i32;
    [r * 1000, -2_000_000, 500_000, r * 10, -1000, 0]
}

fn record(rdt: u32, status: u32) -> Vec<u8> {
    let mut out = Vec::with_capacity(36);
    for word in [rdt, rdt * 4, status] {
        out.extend_from_slice(&word.to_be_bytes());
    }
    for c in counts(rdt) {
        out.extend_from_slice(&c.to_be_bytes());
    }
    out
}

/// Waits for a start request (0x1234, 0x0002, count); returns the requester.
fn wait_start(socket: &UdpSocket) -> Result<SocketAddr> {
    socket.set_read_timeout(Some(Duration::from_millis(100)))?;
    let deadline = Instant::now() + WATCHDOG;
    let mut buf = [0u8; 64];
    while Instant::now() < deadline {
        match socket.recv_from(&mut buf) {
            Ok((8, from)) if buf[..4] == [0x12, 0x34, 0x00, 0x02] => return Ok(from),
            Ok(_) => {}
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) => {}
            Err(e) => return Err(e.into()),
        }
    }
    bail!("watchdog: the simulated sensor got no start request within {WATCHDOG:?}")
}

/// One session: waits for a start request, streams the plan to the requester.
fn serve(socket: &UdpSocket, plan: &Plan) -> Result<()> {
    let to = wait_start(socket)?;
    let started = Instant::now();
    for (i, rdt) in (1..=plan.records).enumerate() {
        let due = started + Duration::from_secs_f64(i as f64 / plan.rate_hz);
        std::thread::sleep(due.saturating_duration_since(Instant::now()));
        if plan.bad_at == Some(rdt) {
            socket.send_to(&[0x12; 10], to)?;
            socket.send_to(&[record(rdt, 0), record(rdt, 0)].concat(), to)?;
            socket.send_to(b"garbage, not RDT", to)?;
        }
        if plan.lose.contains(&rdt) {
            continue;
        }
        let status = if plan.status_at == Some(rdt) {
            STATUS_ERROR
        } else {
            0
        };
        socket.send_to(&record(rdt, status), to)?;
    }
    Ok(())
}

/// A simulator thread on `socket` serving `plans` one after the other; between two plans it closes
/// the socket for `down` and binds the same port again (a sensor that restarts).
fn simulator(socket: UdpSocket, plans: Vec<Plan>, down: Duration) -> JoinHandle<Result<()>> {
    std::thread::spawn(move || {
        let addr = socket.local_addr()?;
        let mut socket = Some(socket);
        for (i, plan) in plans.iter().enumerate() {
            if i > 0 {
                drop(socket.take());
                std::thread::sleep(down);
                socket = Some(UdpSocket::bind(addr).context("rebind the simulated sensor")?);
            }
            serve(socket.as_ref().context("socket")?, plan)?;
        }
        Ok(())
    })
}

fn start_gateway(port: u16, rig: &str, extra: &[&str]) -> Result<Proc> {
    let port = port.to_string();
    let (cpf, cpt) = (COUNTS_PER_FORCE.to_string(), COUNTS_PER_TORQUE.to_string());
    let mut args = vec![
        "netft",
        "--host",
        "127.0.0.1",
        "--port",
        &port,
        "--rig",
        rig,
        "--counts-per-force",
        &cpf,
        "--counts-per-torque",
        &cpt,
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

/// Runs the gateway to its end; returns its final counters and stderr.
fn finish_gateway(gateway: Proc) -> Result<(serde_json::Value, Vec<String>)> {
    let (status, stdout, stderr) = gateway.wait(WATCHDOG)?;
    ensure!(status.success(), "netft failed:\n{}", stderr.join("\n"));
    let json: serde_json::Value =
        serde_json::from_str(&stdout).with_context(|| format!("netft stdout: {stdout}"))?;
    Ok((json["stats"].clone(), stderr))
}

/// Stops the recorder once it holds `wrenches` wrench samples; returns the file's bytes.
fn finish_recorder(mut recorder: Proc, out: &std::path::Path, wrenches: u64) -> Result<Vec<u8>> {
    recorder.wait_status(WATCHDOG, |s| {
        status_topics(s).get("/wrench").is_some_and(|t| t.0 >= wrenches)
    })?;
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
    let dir = tempfile::tempdir()?;
    let out = dir.path().join("netft.mcap");
    let recorder = start_recorder(
        &out,
        &rig,
        &[
            "--topics",
            "wrench,events",
            "--status-interval",
            "0.2",
            "--flush-interval",
            "0.2",
        ],
    )?;
    let socket = UdpSocket::bind("127.0.0.1:0")?;
    let port = socket.local_addr()?.port();
    let plan = Plan {
        records: 400,
        rate_hz: 1000.0,
        lose: vec![50, 51, 52, 200],
        status_at: Some(100),
        bad_at: Some(150),
    };
    let sim = simulator(socket, vec![plan.clone()], Duration::ZERO);
    let gateway = start_gateway(port, &rig, &["--duration", "3", "--timeout", "10"])?;
    let (stats, stderr) = finish_gateway(gateway)?;
    sim.join().map_err(|_| anyhow::anyhow!("simulator panicked"))??;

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

    let bytes = finish_recorder(recorder, &out, sent)?;
    let got = wrenches(&bytes)?;
    let want: Vec<u32> = (1..=plan.records).filter(|r| !plan.lose.contains(r)).collect();
    let have: Vec<u32> = got.iter().map(|w| w.sequence).collect();
    ensure!(have == want, "sequences {have:?}");
    for w in &got {
        let r = f64::from(w.sequence);
        let force = [r * 1e-3, -2.0, 0.5];
        let torque = [r * 10.0 / COUNTS_PER_TORQUE, -0.1, 0.0];
        ensure!(
            (0..3).all(|i| close(w.force[i], force[i]) && close(w.torque[i], torque[i])),
            "#{}: {:?} N, {:?} N·m",
            w.sequence,
            w.force,
            w.torque
        );
    }
    let summary = read_extras(&bytes)?.recorder_summary()?.unwrap_or_default();
    let wrench = summary
        .topics
        .iter()
        .find(|t| t.topic == "/wrench")
        .context("no /wrench in the summary")?;
    ensure!(
        wrench.sequence_gaps == 4 && wrench.flagged == 1 && wrench.received == sent,
        "{wrench:?}"
    );
    Ok(())
}

#[test]
fn the_gateway_tares_and_reconnects_to_a_restarted_sensor() -> Result<()> {
    let rig = rig("netft-restart");
    let dir = tempfile::tempdir()?;
    let out = dir.path().join("restart.mcap");
    let recorder = start_recorder(
        &out,
        &rig,
        &[
            "--topics",
            "wrench,events",
            "--status-interval",
            "0.2",
            "--flush-interval",
            "0.2",
        ],
    )?;
    let socket = UdpSocket::bind("127.0.0.1:0")?;
    let port = socket.local_addr()?.port();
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
    sim.join().map_err(|_| anyhow::anyhow!("simulator panicked"))??;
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

    let bytes = finish_recorder(recorder, &out, 600)?;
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
    let summary = read_extras(&bytes)?.recorder_summary()?.unwrap_or_default();
    let wrench = summary
        .topics
        .iter()
        .find(|t| t.topic == "/wrench")
        .context("no /wrench in the summary")?;
    ensure!(u64::from(gap) == wrench.sequence_gaps, "{wrench:?}, gap {gap}");
    Ok(())
}
