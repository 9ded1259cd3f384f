//! `acquire netft`: a gateway from an ATI Net F/T (or Axia) sensor's Raw Data Transfer (RDT) UDP
//! stream to the rig's wrench service.
//!
//! RDT: the gateway sends an 8-byte request to UDP port 49152 of the sensor (uint16 header 0x1234,
//! uint16 command, uint32 sample count, big-endian); the sensor answers with 36-byte big-endian
//! records (uint32 rdt_sequence, uint32 ft_sequence, uint32 status, int32 Fx Fy Fz Tx Ty Tz in counts).
//! In buffered mode one datagram holds several records.
//!
//! * Counts are divided by the calibration factors (counts per N, counts per N·m), from the command
//!   line or from the sensor's `netftapi2.xml` over HTTP.
//! * The published sequence number is the RDT sequence (continued across reconnects, see below), so
//!   lost UDP packets show as sequence gaps in the recording.
//! * A non-zero status word goes into `WrenchSample.status` (the recorder counts it as flagged) and
//!   into the status line.
//! * Datagrams that are not whole records are counted and skipped.
//! * Tare (bias): `--tare N` at start, or `acquire tare` while it runs, through the control service
//!   `nullstiff/<rig>/netft/control` (see [`crate::tare`]); the stream goes on while the mean is
//!   taken, and each tare is published as a trial event.
//! * When the sensor is silent for `timeout`, the gateway re-sends the start request with exponential
//!   backoff. A sensor that restarts its RDT sequence gets an offset, so that the published numbers
//!   keep increasing and the silent interval (at the nominal rate) shows as a gap; the gap is also
//!   published as a trial event.
//! * The socket is bound to the one local address that routes to the sensor, connected to the sensor
//!   (the kernel drops datagrams from anyone else), and sends nowhere else.

use std::io::{Read, Write};
use std::net::{IpAddr, Ipv4Addr, Ipv6Addr, SocketAddr, TcpStream, ToSocketAddrs, UdpSocket};
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use iceoryx2::prelude::{NodeBuilder, ipc};
use nullstiff_schemas::Role;
use nullstiff_schemas::live::{FixedString, TrialEventSample, WrenchSample};
use nullstiff_schemas::service::{ServiceSettings, create_publisher, open_service};
use serde::Serialize;

use crate::error::{AcquireError, Result, ipc_error};
use crate::receive::now_ns;
use crate::tare::{Bias, ControlServer, Tare};

/// The sensor's RDT port.
pub const RDT_PORT: u16 = 49152;
/// Header of every RDT request.
pub const RDT_HEADER: u16 = 0x1234;
/// Bytes of one RDT request.
pub const REQUEST_BYTES: usize = 8;
/// Bytes of one RDT record.
pub const RECORD_BYTES: usize = 36;

/// An RDT command.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Command {
    /// Stop streaming (0x0000).
    Stop,
    /// Start real-time streaming, one record per datagram (0x0002).
    StartRealtime,
    /// Start buffered streaming, several records per datagram (0x0003).
    StartBuffered,
}

impl Command {
    /// The command's code.
    pub const fn code(self) -> u16 {
        match self {
            Self::Stop => 0x0000,
            Self::StartRealtime => 0x0002,
            Self::StartBuffered => 0x0003,
        }
    }

    /// The command of a code.
    pub const fn from_code(code: u16) -> Option<Self> {
        match code {
            0x0000 => Some(Self::Stop),
            0x0002 => Some(Self::StartRealtime),
            0x0003 => Some(Self::StartBuffered),
            _ => None,
        }
    }
}

/// The 8-byte request: header, command, sample count (0 = infinite), big-endian.
pub fn encode_request(command: Command, sample_count: u32) -> [u8; REQUEST_BYTES] {
    let mut out = [0; REQUEST_BYTES];
    out[0..2].copy_from_slice(&RDT_HEADER.to_be_bytes());
    out[2..4].copy_from_slice(&command.code().to_be_bytes());
    out[4..8].copy_from_slice(&sample_count.to_be_bytes());
    out
}

/// A request parsed back (what a simulated sensor does); `None` if it is not one.
pub fn decode_request(bytes: &[u8]) -> Option<(Command, u32)> {
    let bytes: &[u8; REQUEST_BYTES] = bytes.try_into().ok()?;
    if u16::from_be_bytes([bytes[0], bytes[1]]) != RDT_HEADER {
        return None;
    }
    let command = Command::from_code(u16::from_be_bytes([bytes[2], bytes[3]]))?;
    Some((
        command,
        u32::from_be_bytes([bytes[4], bytes[5], bytes[6], bytes[7]]),
    ))
}

/// One RDT record, in counts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RdtRecord {
    /// Sequence number of the RDT record (one per record sent).
    pub rdt_sequence: u32,
    /// Sequence number of the sensor's internal sample.
    pub ft_sequence: u32,
    /// Status word; 0 = ok.
    pub status: u32,
    /// Fx Fy Fz Tx Ty Tz, counts.
    pub counts: [i32; 6],
}

impl RdtRecord {
    /// The 36 big-endian bytes.
    pub fn encode(&self) -> [u8; RECORD_BYTES] {
        let mut out = [0; RECORD_BYTES];
        out[0..4].copy_from_slice(&self.rdt_sequence.to_be_bytes());
        out[4..8].copy_from_slice(&self.ft_sequence.to_be_bytes());
        out[8..12].copy_from_slice(&self.status.to_be_bytes());
        for (i, c) in self.counts.iter().enumerate() {
            out[12 + 4 * i..16 + 4 * i].copy_from_slice(&c.to_be_bytes());
        }
        out
    }

    fn decode(bytes: &[u8; RECORD_BYTES]) -> Self {
        let word = |i: usize| [bytes[4 * i], bytes[4 * i + 1], bytes[4 * i + 2], bytes[4 * i + 3]];
        let mut counts = [0; 6];
        for (i, c) in counts.iter_mut().enumerate() {
            *c = i32::from_be_bytes(word(3 + i));
        }
        Self {
            rdt_sequence: u32::from_be_bytes(word(0)),
            ft_sequence: u32::from_be_bytes(word(1)),
            status: u32::from_be_bytes(word(2)),
            counts,
        }
    }
}

/// Why a datagram was not taken.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum DatagramError {
    /// Fewer bytes than one record.
    #[error("short datagram: {len} bytes, a record has {RECORD_BYTES}")]
    Short {
        /// Its length.
        len: usize,
    },
    /// More bytes than one record in real-time mode.
    #[error("long datagram: {len} bytes, a real-time record has {RECORD_BYTES}")]
    Long {
        /// Its length.
        len: usize,
    },
    /// Not a whole number of records in buffered mode.
    #[error("datagram of {len} bytes is not a whole number of {RECORD_BYTES}-byte records")]
    Misaligned {
        /// Its length.
        len: usize,
    },
}

/// The records of one datagram: exactly one in real-time mode, one or more in buffered mode.
pub fn parse_datagram(bytes: &[u8], buffered: bool) -> Result<Vec<RdtRecord>, DatagramError> {
    let len = bytes.len();
    if len < RECORD_BYTES {
        return Err(DatagramError::Short { len });
    }
    if !buffered && len != RECORD_BYTES {
        return Err(DatagramError::Long { len });
    }
    if !len.is_multiple_of(RECORD_BYTES) {
        return Err(DatagramError::Misaligned { len });
    }
    Ok(bytes
        .chunks_exact(RECORD_BYTES)
        .filter_map(|c| <&[u8; RECORD_BYTES]>::try_from(c).ok())
        .map(RdtRecord::decode)
        .collect())
}

/// Calibration: counts per newton and counts per newton-metre.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Calibration {
    /// Counts per N.
    pub counts_per_force: f64,
    /// Counts per N·m.
    pub counts_per_torque: f64,
}

impl Calibration {
    /// Fails unless both factors are finite and positive.
    pub fn new(counts_per_force: f64, counts_per_torque: f64) -> Result<Self> {
        for (name, v) in [
            ("counts-per-force", counts_per_force),
            ("counts-per-torque", counts_per_torque),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(AcquireError::Config(format!(
                    "--{name} {v}: must be a positive number"
                )));
            }
        }
        Ok(Self {
            counts_per_force,
            counts_per_torque,
        })
    }

    /// Force (N) and torque (N·m) of a record.
    pub fn convert(&self, record: &RdtRecord) -> ([f64; 3], [f64; 3]) {
        let c = record.counts.map(f64::from);
        (
            [c[0], c[1], c[2]].map(|v| v / self.counts_per_force),
            [c[3], c[4], c[5]].map(|v| v / self.counts_per_torque),
        )
    }
}

/// The number inside the first `<tag>...</tag>` of an XML text.
fn xml_number(xml: &str, tag: &str) -> Option<f64> {
    let open = format!("<{tag}>");
    let start = xml.find(&open)? + open.len();
    let end = start + xml[start..].find('<')?;
    xml[start..end].trim().parse().ok()
}

/// The calibration in a `netftapi2.xml` (`<cfgcpf>`, `<cfgcpt>`).
pub fn parse_netftapi2(xml: &str) -> Option<Calibration> {
    Calibration::new(xml_number(xml, "cfgcpf")?, xml_number(xml, "cfgcpt")?).ok()
}

/// Reads the calibration from `http://addr/netftapi2.xml` (plain HTTP/1.0 over `TcpStream`).
pub fn fetch_calibration(addr: SocketAddr, timeout: Duration) -> Result<Calibration> {
    let fail = |message: String| AcquireError::Sensor {
        host: addr.to_string(),
        message,
    };
    let mut stream =
        TcpStream::connect_timeout(&addr, timeout).map_err(|e| fail(format!("HTTP connect: {e}")))?;
    stream
        .set_read_timeout(Some(timeout))
        .and_then(|()| stream.set_write_timeout(Some(timeout)))
        .map_err(|e| fail(format!("HTTP: {e}")))?;
    let request = format!(
        "GET /netftapi2.xml HTTP/1.0\r\nHost: {}\r\nConnection: close\r\n\r\n",
        addr.ip()
    );
    stream
        .write_all(request.as_bytes())
        .map_err(|e| fail(format!("HTTP request: {e}")))?;
    let mut body = Vec::new();
    // At most 1 MiB: the file is a few kB.
    (&mut stream)
        .take(1 << 20)
        .read_to_end(&mut body)
        .map_err(|e| fail(format!("HTTP response: {e}")))?;
    let text = String::from_utf8_lossy(&body);
    if !text.starts_with("HTTP/1.") || !text.lines().next().is_some_and(|l| l.contains(" 200")) {
        return Err(fail(format!(
            "HTTP: {}",
            text.lines().next().unwrap_or("no response")
        )));
    }
    parse_netftapi2(&text).ok_or_else(|| fail("netftapi2.xml has no positive <cfgcpf> and <cfgcpt>".into()))
}

/// Where the calibration comes from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CalibrationSource {
    /// Given.
    Fixed(Calibration),
    /// Read from `netftapi2.xml` on this HTTP port of the sensor.
    Http {
        /// The port (80 on a real sensor).
        port: u16,
    },
}

/// Reconnection backoff.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Backoff {
    /// First wait after a timeout.
    pub initial: Duration,
    /// Longest wait.
    pub max: Duration,
}

impl Backoff {
    /// The wait before attempt `n` (0-based): `initial × 2ⁿ`, at most `max`.
    pub fn delay(&self, attempt: u32) -> Duration {
        self.initial.saturating_mul(1u32 << attempt.min(16)).min(self.max)
    }
}

/// What `acquire netft` does.
#[derive(Debug, Clone)]
pub struct NetFtOptions {
    /// The sensor's address.
    pub host: IpAddr,
    /// Its RDT port.
    pub port: u16,
    /// Rig namespace of the services.
    pub rig: String,
    /// Nominal record rate (Hz), used to size gaps across reconnects.
    pub rate_hz: f64,
    /// Counts per unit.
    pub calibration: CalibrationSource,
    /// Frame of the wrench.
    pub frame_id: String,
    /// Buffered streaming instead of real-time.
    pub buffered: bool,
    /// Tare at start from this many samples (0: none). `acquire tare` can ask for more later.
    pub tare_samples: usize,
    /// Stop after this long.
    pub duration: Option<Duration>,
    /// Silence after which the gateway reconnects.
    pub timeout: Duration,
    /// Reconnection backoff.
    pub backoff: Backoff,
    /// Seconds between status lines.
    pub status_interval: Duration,
}

/// The gateway's counters.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct NetFtStats {
    /// Records published.
    pub published: u64,
    /// Records missing by RDT sequence.
    pub sequence_gaps: u64,
    /// Records with a non-zero status word.
    pub flagged: u64,
    /// Last non-zero status word.
    pub last_status: u32,
    /// Datagrams skipped: too short.
    pub short_datagrams: u64,
    /// Datagrams skipped: too long or not whole records.
    pub long_datagrams: u64,
    /// Records whose RDT sequence went backwards within a connection (skipped).
    pub out_of_order: u64,
    /// Timeouts (the sensor stopped answering).
    pub timeouts: u64,
    /// Start requests sent after the first.
    pub reconnects: u64,
    /// Samples a publish failed for (no room in a subscriber).
    pub publish_failed: u64,
    /// The last tare taken, if any.
    pub tare: Option<Bias>,
    /// Tares taken (at start and on command).
    pub tares: u64,
    /// Seconds run.
    pub elapsed_s: f64,
}

impl NetFtStats {
    /// Datagrams skipped.
    pub fn bad_datagrams(&self) -> u64 {
        self.short_datagrams + self.long_datagrams
    }

    /// One status line.
    pub fn status_line(&self) -> String {
        let mut line = format!(
            "netft {:7.1} s | {} samples | gaps {} | bad datagrams {} (short {}, long {})",
            self.elapsed_s,
            self.published,
            self.sequence_gaps,
            self.bad_datagrams(),
            self.short_datagrams,
            self.long_datagrams
        );
        if self.flagged > 0 {
            line.push_str(&format!(
                " | STATUS 0x{:08x} on {} samples",
                self.last_status, self.flagged
            ));
        }
        if self.timeouts > 0 {
            line.push_str(&format!(
                " | timeouts {} reconnects {}",
                self.timeouts, self.reconnects
            ));
        }
        line
    }
}

/// The local address the kernel would use to reach `host` (only that interface is bound).
fn local_address_for(host: SocketAddr) -> Result<IpAddr> {
    if host.ip().is_loopback() {
        return Ok(host.ip());
    }
    let any: IpAddr = if host.is_ipv4() {
        Ipv4Addr::UNSPECIFIED.into()
    } else {
        Ipv6Addr::UNSPECIFIED.into()
    };
    let probe = UdpSocket::bind((any, 0)).map_err(net_error(host, "bind a probe socket"))?;
    // A UDP connect sends nothing; it only picks the route.
    probe.connect(host).map_err(net_error(host, "find a route"))?;
    Ok(probe.local_addr().map_err(net_error(host, "local address"))?.ip())
}

fn net_error(host: SocketAddr, what: &'static str) -> impl Fn(std::io::Error) -> AcquireError {
    move |e| AcquireError::Sensor {
        host: host.to_string(),
        message: format!("{what}: {e}"),
    }
}

/// Resolves `--host` (an address or a name) to one IP.
pub fn resolve_host(host: &str) -> Result<IpAddr> {
    if let Ok(ip) = host.parse::<IpAddr>() {
        return Ok(ip);
    }
    (host, RDT_PORT)
        .to_socket_addrs()
        .ok()
        .and_then(|mut a| a.next())
        .map(|a| a.ip())
        .ok_or_else(|| AcquireError::Config(format!("--host {host}: not an address or a known name")))
}

/// Maps a sensor's RDT sequence onto the published sequence, across reconnects.
#[derive(Debug, Default)]
struct SequenceMap {
    offset: u64,
    last_rdt: Option<u32>,
    /// Next published number expected.
    next: Option<u64>,
    /// After a reconnect: the number the first record gets if the sensor restarted its numbering.
    restart_at: Option<u64>,
}

impl SequenceMap {
    /// The published number of `rdt`, and the gap before it; `None` if it went backwards.
    fn map(&mut self, rdt: u32) -> Option<(u64, u64)> {
        if let Some(target) = self.restart_at.take() {
            let kept_counting = self.last_rdt.is_some_and(|last| rdt > last);
            if !kept_counting {
                self.offset = target.saturating_sub(u64::from(rdt));
            }
        } else if let Some(last) = self.last_rdt
            && rdt <= last
        {
            return None;
        }
        self.last_rdt = Some(rdt);
        let sequence = self.offset + u64::from(rdt);
        let gap = self.next.map_or(0, |n| sequence.saturating_sub(n));
        self.next = Some(sequence + 1);
        Some((sequence, gap))
    }

    /// After a silence of about `missing` samples: a sensor that restarted its numbering continues
    /// after the last number plus the missing samples; one that kept counting keeps its numbers.
    fn reconnected(&mut self, missing: u64) {
        if let Some(next) = self.next {
            self.restart_at = Some(next + missing);
        }
    }
}

/// Runs the gateway until `stop` is set or the duration ends; returns the counters.
pub fn run_gateway(opts: &NetFtOptions, stop: Arc<AtomicUsize>) -> Result<NetFtStats> {
    let sensor = SocketAddr::new(opts.host, opts.port);
    let calibration = match opts.calibration {
        CalibrationSource::Fixed(c) => c,
        CalibrationSource::Http { port } => fetch_calibration(SocketAddr::new(opts.host, port), opts.timeout)
            .map_err(|e| AcquireError::Sensor {
                host: sensor.to_string(),
                message: format!(
                    "{e}; pass --counts-per-force and --counts-per-torque (from the sensor's calibration sheet)"
                ),
            })?,
    };
    eprintln!(
        "netft: {sensor}, {} counts/N, {} counts/N·m",
        calibration.counts_per_force, calibration.counts_per_torque
    );

    let node = NodeBuilder::new()
        .create::<ipc::Service>()
        .map_err(|e| ipc_error("create node", e))?;
    let wrench_settings = ServiceSettings::for_role(Role::Wrench);
    let wrench_service = open_service::<_, WrenchSample>(&node, &opts.rig, &wrench_settings)?;
    let wrench = create_publisher(&wrench_service, &wrench_settings)?;
    let mut event_settings = ServiceSettings::for_role(Role::Events);
    event_settings.publisher_max_block = Some(Duration::from_millis(100));
    let event_service = open_service::<_, TrialEventSample>(&node, &opts.rig, &event_settings)?;
    let events = create_publisher(&event_service, &event_settings)?;
    let mut event_sequence = 0;
    let mut publish_event = |note: String| {
        let mut event = TrialEventSample {
            stamp_ns: now_ns(),
            sequence: event_sequence,
            posture_index: -1,
            ..TrialEventSample::default()
        };
        event_sequence += 1;
        event.frame_id = FixedString::truncated(&opts.frame_id);
        event.note = FixedString::truncated(&note);
        if let Err(e) = events.send_copy(event) {
            eprintln!("netft: could not publish the event {note:?}: {e:?}");
        }
    };
    let frame = FixedString::new(&opts.frame_id)?;
    let mut control = ControlServer::create(&node, &opts.rig, opts.rate_hz)?;

    let local = local_address_for(sensor)?;
    let socket = UdpSocket::bind((local, 0)).map_err(net_error(sensor, "bind"))?;
    socket.connect(sensor).map_err(net_error(sensor, "connect"))?;
    let poll = Duration::from_millis(50).min(opts.timeout);
    socket
        .set_read_timeout(Some(poll))
        .map_err(net_error(sensor, "set timeout"))?;
    let start = encode_request(
        if opts.buffered {
            Command::StartBuffered
        } else {
            Command::StartRealtime
        },
        0,
    );
    let send = |request: &[u8; REQUEST_BYTES]| -> Result<()> {
        match socket.send(request) {
            Ok(_) => Ok(()),
            // ICMP port unreachable from an earlier send: the sensor is not there (yet).
            Err(e) if e.kind() == std::io::ErrorKind::ConnectionRefused => Ok(()),
            Err(e) => Err(net_error(sensor, "send request")(e)),
        }
    };
    send(&start)?;
    eprintln!(
        "netft: streaming from {sensor} via {}, publishing on {}, tare on {}",
        socket.local_addr().map_err(net_error(sensor, "local address"))?,
        Role::Wrench.service_name(&opts.rig)?,
        control.name()
    );

    let began = Instant::now();
    let mut stats = NetFtStats::default();
    let mut sequences = SequenceMap::default();
    let mut last_data = Instant::now();
    let mut silent_since: Option<Instant> = None;
    let mut attempt = 0u32;
    let mut next_attempt = Instant::now() + opts.timeout;
    let mut next_status = Instant::now() + opts.status_interval;
    let mut next_control = Instant::now();
    let mut tare = Tare::default();
    tare.start(opts.tare_samples);
    let mut buf = [0u8; 2048];
    let mut seen_status = 0u32;

    while stop.load(Ordering::Relaxed) == crate::stop::RUNNING {
        if opts.duration.is_some_and(|d| began.elapsed() >= d) {
            stop.store(crate::stop::DURATION, Ordering::Relaxed);
            break;
        }
        let now = Instant::now();
        if now >= next_status {
            stats.elapsed_s = began.elapsed().as_secs_f64();
            eprintln!("{}", stats.status_line());
            next_status = now + opts.status_interval;
        }
        // Often enough that a tare starts within a few records at 1 kHz, rarely enough to cost
        // nothing next to the datagrams.
        if now >= next_control {
            control.poll(&node, &mut tare);
            next_control = now + Duration::from_millis(10);
        }
        let len = match socket.recv(&mut buf) {
            Ok(len) => len,
            // Ctrl-C or SIGTERM: a socket with a receive timeout is not restarted (signal(7)); the
            // loop condition sees the stop.
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock
                        | std::io::ErrorKind::TimedOut
                        | std::io::ErrorKind::ConnectionRefused
                ) =>
            {
                if now.duration_since(last_data) >= opts.timeout && now >= next_attempt {
                    if silent_since.is_none() {
                        silent_since = Some(last_data);
                        stats.timeouts += 1;
                        eprintln!(
                            "netft: no data from {sensor} for {:.1} s; reconnecting",
                            now.duration_since(last_data).as_secs_f64()
                        );
                    }
                    // A network that is down now may come back: report, keep trying.
                    if let Err(e) = send(&encode_request(Command::Stop, 0)).and_then(|()| send(&start)) {
                        eprintln!("netft: {e}; retrying");
                    }
                    stats.reconnects += 1;
                    next_attempt = now + opts.backoff.delay(attempt);
                    attempt = attempt.saturating_add(1);
                }
                continue;
            }
            Err(e) => return Err(net_error(sensor, "receive")(e)),
        };
        let records = match parse_datagram(&buf[..len], opts.buffered) {
            Ok(records) => records,
            Err(DatagramError::Short { .. }) => {
                stats.short_datagrams += 1;
                continue;
            }
            Err(_) => {
                stats.long_datagrams += 1;
                continue;
            }
        };
        last_data = Instant::now();
        next_attempt = last_data + opts.timeout;
        attempt = 0;
        if let Some(since) = silent_since.take() {
            let silence = since.elapsed();
            let missing = (silence.as_secs_f64() * opts.rate_hz).round() as u64;
            sequences.reconnected(missing);
            eprintln!(
                "netft: {sensor} answers again after {:.2} s (about {missing} samples missing)",
                silence.as_secs_f64()
            );
            publish_event(format!(
                "netft gap {:.3} s, about {missing} samples, reconnected",
                silence.as_secs_f64()
            ));
        }
        for record in records {
            let Some((sequence, gap)) = sequences.map(record.rdt_sequence) else {
                stats.out_of_order += 1;
                continue;
            };
            stats.sequence_gaps += gap;
            let (raw_force, raw_torque) = calibration.convert(&record);
            let (force, torque, tared) = control.apply(&mut tare, raw_force, raw_torque);
            if let Some(result) = tared {
                eprintln!(
                    "netft: tare from {} samples: force {:?} N, torque {:?} N·m",
                    result.samples, result.bias.force_n, result.bias.torque_nm
                );
                publish_event(result.note());
                stats.tare = Some(result.bias);
                stats.tares += 1;
            }
            if record.status != 0 {
                stats.flagged += 1;
                stats.last_status = record.status;
                if record.status != seen_status {
                    eprintln!(
                        "netft: sensor status 0x{:08x} at RDT sequence {}",
                        record.status, record.rdt_sequence
                    );
                }
            }
            seen_status = record.status;
            let sample = WrenchSample {
                stamp_ns: now_ns(),
                sequence,
                force_n: force,
                torque_nm: torque,
                status: record.status,
                reserved: 0,
                frame_id: frame,
            };
            match wrench.send_copy(sample) {
                Ok(_) => stats.published += 1,
                Err(_) => stats.publish_failed += 1,
            }
        }
    }
    // Best effort: the process is ending either way.
    let _ = socket.send(&encode_request(Command::Stop, 0));
    stats.elapsed_s = began.elapsed().as_secs_f64();
    Ok(stats)
}

#[cfg(test)]
mod tests {
    use std::net::TcpListener;

    use super::*;

    #[test]
    fn requests_are_eight_big_endian_bytes() {
        assert_eq!(
            encode_request(Command::StartRealtime, 0),
            [0x12, 0x34, 0, 2, 0, 0, 0, 0]
        );
        assert_eq!(
            encode_request(Command::StartBuffered, 10),
            [0x12, 0x34, 0, 3, 0, 0, 0, 10]
        );
        assert_eq!(encode_request(Command::Stop, 0), [0x12, 0x34, 0, 0, 0, 0, 0, 0]);
        assert_eq!(
            decode_request(&encode_request(Command::StartBuffered, 7)),
            Some((Command::StartBuffered, 7))
        );
        assert_eq!(decode_request(&[0x43, 0x21, 0, 2, 0, 0, 0, 0]), None);
        assert_eq!(decode_request(&[0x12, 0x34, 0, 2]), None);
    }

    #[test]
    fn records_parse_and_bad_datagrams_are_errors() {
        let record = RdtRecord {
            rdt_sequence: 7,
            ft_sequence: 70,
            status: 0x8000_0000,
            counts: [1_000_000, -2_000_000, 3, -4, 5, i32::MIN],
        };
        let bytes = record.encode();
        assert_eq!(&bytes[0..4], &[0, 0, 0, 7]);
        assert_eq!(&bytes[8..12], &[0x80, 0, 0, 0]);
        assert_eq!(parse_datagram(&bytes, false).unwrap(), [record]);
        assert_eq!(
            parse_datagram(&bytes[..35], false),
            Err(DatagramError::Short { len: 35 })
        );
        assert_eq!(
            parse_datagram(b"garbage", false),
            Err(DatagramError::Short { len: 7 })
        );
        let two = [bytes, bytes].concat();
        assert_eq!(parse_datagram(&two, false), Err(DatagramError::Long { len: 72 }));
        assert_eq!(parse_datagram(&two, true).unwrap(), [record, record]);
        assert_eq!(
            parse_datagram(&two[..40], true),
            Err(DatagramError::Misaligned { len: 40 })
        );
        let cal = Calibration::new(1e6, 1e6).unwrap();
        let (f, t) = cal.convert(&record);
        assert_eq!(f, [1.0, -2.0, 3e-6]);
        assert_eq!(t[0], -4e-6);
        assert!(Calibration::new(0.0, 1.0).is_err());
    }

    #[test]
    fn sequences_continue_across_a_restarted_sensor() {
        let mut map = SequenceMap::default();
        assert_eq!(map.map(1), Some((1, 0)));
        assert_eq!(map.map(2), Some((2, 0)));
        assert_eq!(map.map(5), Some((5, 2)));
        assert_eq!(map.map(4), None);
        // 10 samples missed, then the sensor restarts at 1.
        map.reconnected(10);
        assert_eq!(map.map(1), Some((16, 10)));
        assert_eq!(map.map(2), Some((17, 0)));
        let backoff = Backoff {
            initial: Duration::from_millis(100),
            max: Duration::from_secs(1),
        };
        assert_eq!(backoff.delay(0), Duration::from_millis(100));
        assert_eq!(backoff.delay(2), Duration::from_millis(400));
        assert_eq!(backoff.delay(30), Duration::from_secs(1));
    }

    #[test]
    fn calibration_comes_from_netftapi2_over_http() {
        let xml = "<netft><cfgcpf>1000000</cfgcpf><cfgcpt> 1000000.5 </cfgcpt></netft>";
        assert_eq!(
            parse_netftapi2(xml),
            Some(Calibration::new(1e6, 1_000_000.5).unwrap())
        );
        assert_eq!(parse_netftapi2("<netft></netft>"), None);

        let listener = TcpListener::bind("127.0.0.1:0").unwrap();
        let addr = listener.local_addr().unwrap();
        let server = std::thread::spawn(move || {
            let (mut s, _) = listener.accept().unwrap();
            let mut req = [0u8; 512];
            let n = s.read(&mut req).unwrap();
            assert!(String::from_utf8_lossy(&req[..n]).starts_with("GET /netftapi2.xml "));
            s.write_all(b"HTTP/1.0 200 OK\r\nContent-Type: text/xml\r\n\r\n<netft><cfgcpf>1000000</cfgcpf><cfgcpt>2000</cfgcpt></netft>")
                .unwrap();
        });
        let cal = fetch_calibration(addr, Duration::from_secs(10)).unwrap();
        server.join().unwrap();
        assert_eq!(cal, Calibration::new(1e6, 2000.0).unwrap());
        // Nothing listening: an error, not a hang.
        let closed = TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap();
        assert!(fetch_calibration(closed, Duration::from_secs(2)).is_err());
    }
}
