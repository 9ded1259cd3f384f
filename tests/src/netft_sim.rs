//! A simulated ATI Net F/T on loopback, for the end-to-end tests of `acquire netft`.
//!
//! The simulator is a thread: it answers an RDT start request (real-time or buffered, and it checks
//! which) by streaming 36-byte records at a rate, one or several per datagram, with a known force
//! profile, lost records, one non-zero status word, bad and stray datagrams, and RDT sequences that
//! cross the u32 wrap ([`Plan`]); it can stop and come back on the same port. [`http_server`] serves the sensor's `netftapi2.xml` over HTTP. It speaks
//! the protocol from its specification, not through the gateway's code, so the two check each other.

use std::io::{Read, Write};
use std::net::{SocketAddr, TcpListener, UdpSocket};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail, ensure};

/// How long the simulator waits for a start request or an HTTP request before it fails.
const SESSION_WATCHDOG: Duration = Duration::from_secs(60);

/// Counts per N of the simulated sensor (given to the gateway on its command line).
pub const COUNTS_PER_FORCE: f64 = 1e6;
/// Counts per N·m of the simulated sensor.
pub const COUNTS_PER_TORQUE: f64 = 1e4;
/// The non-zero status word of [`Plan::status_at`].
pub const STATUS_ERROR: u32 = 0x8000_0100;

/// RDT start requests as the sensor receives them.
const START_REALTIME: [u8; 8] = [0x12, 0x34, 0x00, 0x02, 0, 0, 0, 0];
const START_BUFFERED: [u8; 8] = [0x12, 0x34, 0x00, 0x03, 0, 0, 0, 0];

/// What one streaming session of the simulator sends.
#[derive(Debug, Clone, Default)]
pub struct Plan {
    /// Records to send, RDT sequence 1 to this.
    pub records: u32,
    /// Records per second.
    pub rate_hz: f64,
    /// RDT sequence numbers never sent.
    pub lose: Vec<u32>,
    /// The record with a non-zero status.
    pub status_at: Option<u32>,
    /// Before this record: a short, a long and a garbage datagram (real-time sessions).
    pub bad_at: Option<u32>,
    /// Records per datagram: 0 is real-time streaming (one each), above 0 buffered, and the session
    /// then only starts on a buffered start request.
    pub buffered: u32,
    /// The tare test's profile ([`offset_counts`]) instead of [`counts`].
    pub offset: bool,
    /// Ends the session early once set.
    pub stop: Option<Arc<AtomicBool>>,
    /// Added (wrapping) to every RDT sequence: record `i` of the plan goes out as RDT sequence
    /// `i + rdt_offset` mod 2³², so that a plan can cross the u32 wrap. `lose`, `status_at` and
    /// `bad_at` count records, not RDT sequences.
    pub rdt_offset: u32,
    /// Before every datagram that holds a record `i` with `i % stray_every == 0` (0: never), the
    /// strays of [`STRAYS_PER_ROUND`]: a 1-byte and a 37-byte datagram, a repeat of record `i - 10`
    /// (stale), and a well-formed record far ahead from another socket (another address).
    pub stray_every: u32,
    /// After the last record, wrong-size datagrams and records from another socket, every 10 ms for
    /// this long (even after the gateway is gone): a sensor that sends nothing the gateway can take.
    pub stray_tail: Duration,
}

/// What one round of [`Plan::stray_every`] sends: a short, a long and a stale datagram from the
/// sensor, and one record from another address.
pub const STRAYS_PER_ROUND: u32 = 4;

/// The known profile, in counts: Fx = rdt mN, Fy = -2 N, Fz = 0.5 N, Tx = rdt mN·m, Ty = -0.1 N·m
/// (at [`COUNTS_PER_FORCE`] and [`COUNTS_PER_TORQUE`]).
/// The RDT sequence is taken as an i32, so the values stay small on both sides of the u32 wrap.
pub fn counts(rdt: u32) -> [i32; 6] {
    let r = rdt as i32;
    [
        r.wrapping_mul(1000),
        -2_000_000,
        500_000,
        r.wrapping_mul(10),
        -1000,
        0,
    ]
}

/// A sensor that is not zeroed: [`OFFSET_COUNTS`] on every axis, and on Fx a drift of 0.1 mN per
/// record, so that the values after a tare show which records it averaged.
pub fn offset_counts(rdt: u32) -> [i32; 6] {
    let mut c = OFFSET_COUNTS;
    c[0] += rdt as i32 * 100;
    c
}

/// The tare test's offset: F = 1.5, -2, 0.5 N, T = 0.1, -0.1, 0.05 N·m.
pub const OFFSET_COUNTS: [i32; 6] = [1_500_000, -2_000_000, 500_000, 1000, -1000, 500];
/// [`OFFSET_COUNTS`] in N.
pub const OFFSET_FORCE: [f64; 3] = [1.5, -2.0, 0.5];
/// [`OFFSET_COUNTS`] in N·m.
pub const OFFSET_TORQUE: [f64; 3] = [0.1, -0.1, 0.05];
/// The Fx drift of [`offset_counts`], N per record.
pub const DRIFT_FX_PER_RECORD: f64 = 1e-4;

fn record(rdt: u32, status: u32, offset: bool) -> Vec<u8> {
    let mut out = Vec::with_capacity(36);
    for word in [rdt, rdt.wrapping_mul(4), status] {
        out.extend_from_slice(&word.to_be_bytes());
    }
    for c in if offset { offset_counts(rdt) } else { counts(rdt) } {
        out.extend_from_slice(&c.to_be_bytes());
    }
    out
}

/// Waits for the start request `expected`; returns the requester. A start request of the other mode
/// fails the session.
fn wait_start(socket: &UdpSocket, expected: [u8; 8]) -> Result<SocketAddr> {
    socket.set_read_timeout(Some(Duration::from_millis(100)))?;
    let deadline = Instant::now() + SESSION_WATCHDOG;
    let mut buf = [0u8; 64];
    while Instant::now() < deadline {
        match socket.recv_from(&mut buf) {
            Ok((8, from)) if buf[..8] == expected => return Ok(from),
            Ok((8, _)) if [START_REALTIME, START_BUFFERED].iter().any(|s| buf[..8] == *s) => {
                bail!(
                    "the simulated sensor expected {expected:02x?}, got {:02x?}",
                    &buf[..8]
                )
            }
            Ok(_) => {}
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) => {}
            Err(e) => return Err(e.into()),
        }
    }
    bail!("watchdog: the simulated sensor got no start request {expected:02x?} within {SESSION_WATCHDOG:?}")
}

/// One session: waits for a start request, streams the plan to the requester; returns the records
/// sent.
fn serve(socket: &UdpSocket, plan: &Plan) -> Result<u64> {
    let expected = if plan.buffered > 0 {
        START_BUFFERED
    } else {
        START_REALTIME
    };
    let to = wait_start(socket, expected)?;
    let started = Instant::now();
    let per_datagram = plan.buffered.max(1);
    let mut sent = 0;
    let mut first = 1;
    while first <= plan.records {
        if plan.stop.as_ref().is_some_and(|s| s.load(Ordering::Relaxed)) {
            break;
        }
        let last = (first + per_datagram - 1).min(plan.records);
        let due = started + Duration::from_secs_f64(f64::from(first - 1) / plan.rate_hz);
        std::thread::sleep(due.saturating_duration_since(Instant::now()));
        if plan.bad_at.is_some_and(|b| (first..=last).contains(&b)) {
            let r = record(first, 0, plan.offset);
            socket.send_to(&[0x12; 10], to)?;
            socket.send_to(&[r.clone(), r].concat(), to)?;
            socket.send_to(b"garbage, not RDT", to)?;
        }
        if plan.stray_every > 0 && (first..=last).any(|i| i % plan.stray_every == 0) {
            let stale = first.saturating_sub(10).max(1).wrapping_add(plan.rdt_offset);
            send_strays(socket, to)?;
            socket.send_to(&record(stale, 0, plan.offset), to)?;
        }
        let mut datagram = Vec::new();
        for i in (first..=last).filter(|r| !plan.lose.contains(r)) {
            let status = if plan.status_at == Some(i) {
                STATUS_ERROR
            } else {
                0
            };
            datagram.extend(record(i.wrapping_add(plan.rdt_offset), status, plan.offset));
            sent += 1;
        }
        if !datagram.is_empty() {
            socket.send_to(&datagram, to)?;
        }
        first = last + 1;
    }
    let tail_end = Instant::now() + plan.stray_tail;
    while Instant::now() < tail_end {
        // The tail may outlast the gateway, whose closed port then refuses: not the test's failure.
        let _ = send_strays(socket, to);
        std::thread::sleep(Duration::from_millis(10));
    }
    Ok(sent)
}

/// A 1-byte and a 37-byte datagram from the sensor, and from another socket on the same host a
/// well-formed record 1000 ahead of anything sent.
fn send_strays(socket: &UdpSocket, to: SocketAddr) -> Result<()> {
    socket.send_to(&[0x12], to)?;
    socket.send_to(&[0x5a; 37], to)?;
    let stranger = UdpSocket::bind((socket.local_addr()?.ip(), 0))?;
    stranger.send_to(&record(u32::MAX / 2, 0, false), to)?;
    Ok(())
}

/// A simulator thread on `socket` serving `plans` one after the other; between two plans it closes
/// the socket for `down` and binds the same port again (a sensor that restarts). It returns the
/// records sent.
pub fn simulator(socket: UdpSocket, plans: Vec<Plan>, down: Duration) -> JoinHandle<Result<u64>> {
    std::thread::spawn(move || {
        let addr = socket.local_addr()?;
        let mut socket = Some(socket);
        let mut sent = 0;
        for (i, plan) in plans.iter().enumerate() {
            if i > 0 {
                drop(socket.take());
                std::thread::sleep(down);
                socket = Some(UdpSocket::bind(addr).context("rebind the simulated sensor")?);
            }
            sent += serve(socket.as_ref().context("socket")?, plan)?;
        }
        Ok(sent)
    })
}

/// The simulator's (or web server's) result, a panic as an error.
pub fn join<T>(thread: JoinHandle<Result<T>>) -> Result<T> {
    thread.join().map_err(|_| anyhow::anyhow!("simulator panicked"))?
}

/// The sensor's web server for one request: answers `GET /netftapi2.xml` with `xml`; returns the
/// request line it got.
pub fn http_server(listener: TcpListener, xml: &'static str) -> JoinHandle<Result<String>> {
    std::thread::spawn(move || {
        listener.set_nonblocking(true)?;
        let deadline = Instant::now() + SESSION_WATCHDOG;
        let mut stream = loop {
            match listener.accept() {
                Ok((stream, _)) => break stream,
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                    ensure!(
                        Instant::now() < deadline,
                        "watchdog: no HTTP request within {SESSION_WATCHDOG:?}"
                    );
                    std::thread::sleep(Duration::from_millis(10));
                }
                Err(e) => return Err(e.into()),
            }
        };
        stream.set_nonblocking(false)?;
        stream.set_read_timeout(Some(SESSION_WATCHDOG))?;
        let mut request = Vec::new();
        let mut buf = [0u8; 512];
        while !request.windows(4).any(|w| w == b"\r\n\r\n") {
            let n = stream.read(&mut buf)?;
            ensure!(
                n > 0,
                "HTTP request ended early: {:?}",
                String::from_utf8_lossy(&request)
            );
            request.extend_from_slice(&buf[..n]);
        }
        let request = String::from_utf8_lossy(&request).into_owned();
        let line = request.lines().next().unwrap_or_default().to_owned();
        if line.starts_with("GET /netftapi2.xml ") {
            write!(
                stream,
                "HTTP/1.1 200 OK\r\nContent-Type: text/xml\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{xml}",
                xml.len()
            )?;
        } else {
            stream.write_all(b"HTTP/1.1 404 Not Found\r\nConnection: close\r\n\r\n")?;
        }
        Ok(line)
    })
}

/// The simulated sensor's socket on a free loopback port, and the port.
pub fn sensor_socket() -> Result<(UdpSocket, u16)> {
    let socket = UdpSocket::bind("127.0.0.1:0")?;
    let port = socket.local_addr()?.port();
    Ok((socket, port))
}

/// [`counts`] in N and N·m.
pub fn ramp(seq: u32) -> ([f64; 3], [f64; 3]) {
    let c = counts(seq).map(f64::from);
    (
        [c[0], c[1], c[2]].map(|v| v / COUNTS_PER_FORCE),
        [c[3], c[4], c[5]].map(|v| v / COUNTS_PER_TORQUE),
    )
}

/// Sets the flag when dropped: a failing test stops its endless simulator too.
pub struct SetOnDrop(Arc<AtomicBool>);

impl SetOnDrop {
    /// Sets the flag now.
    pub fn set(&self) {
        self.0.store(true, Ordering::Relaxed);
    }
}

impl Drop for SetOnDrop {
    fn drop(&mut self) {
        self.set();
    }
}

/// A simulator of the tare test's profile ([`offset_counts`]) at 1 kHz for up to 50 s; the guard
/// ends it (the tests stop it much earlier, and a failing test stops it by dropping the guard).
pub fn offset_stream() -> Result<(u16, JoinHandle<Result<u64>>, SetOnDrop)> {
    let (socket, port) = sensor_socket()?;
    let stop = Arc::new(AtomicBool::new(false));
    let plan = Plan {
        records: 50_000,
        rate_hz: 1000.0,
        offset: true,
        stop: Some(Arc::clone(&stop)),
        ..Plan::default()
    };
    Ok((
        port,
        simulator(socket, vec![plan], Duration::ZERO),
        SetOnDrop(stop),
    ))
}

/// [`offset_counts`] in N and N·m: what the gateway publishes without a bias.
pub fn untared(seq: u32) -> ([f64; 3], [f64; 3]) {
    let mut f = OFFSET_FORCE;
    f[0] += f64::from(seq) * DRIFT_FX_PER_RECORD;
    (f, OFFSET_TORQUE)
}
