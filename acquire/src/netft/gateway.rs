//! `acquire netft`: a gateway from an ATI Net F/T (or Axia) sensor's Raw Data Transfer (RDT) UDP
//! stream to the rig's wrench service.
//!
//! The protocol is in [`super::rdt`], the calibration in [`super::calibration`].
//!
//! * Counts are divided by the calibration factors (counts per N, counts per N·m), from the command
//!   line or from the sensor's `netftapi2.xml` over HTTP.
//! * The published sequence number is the RDT sequence extended to 64 bits (continued across the
//!   u32 wrap, about a week at 7 kHz, and across reconnects, see below), so lost UDP packets show as
//!   sequence gaps in the recording. RDT sequences are compared in serial-number arithmetic
//!   (RFC 1982): `0xffff_fffe` → `1` is 3 records forward.
//! * A record at most 2¹⁶ behind the last one is late or repeated: it is skipped and counted as
//!   out of order. A longer jump back (or one forward by more than 2²⁴) is a sensor that restarted
//!   its numbering: the published numbers continue right after the last one, the restart is counted
//!   and said on stderr.
//! * A non-zero status word goes into `WrenchSample.status` (the recorder counts it as flagged) and
//!   into the status line.
//! * Datagrams that are not whole records are counted and skipped; datagrams from any other address
//!   are dropped. Neither, nor skipped records, counts as data: a sensor that sends only those times
//!   out and is reconnected.
//! * Tare (bias): `--tare N` at start, or `acquire tare` while it runs, through the control service
//!   `nullstiff/<rig>/netft/control` (see [`super::control`]); the stream goes on while the mean is
//!   taken, and each tare is published as a trial event.
//! * When the sensor is silent for `timeout`, the gateway re-sends the start request with exponential
//!   backoff. A sensor that restarts its RDT sequence gets an offset, so that the published numbers
//!   keep increasing and the silent interval (at the nominal rate) shows as a gap; the gap is also
//!   published as a trial event.
//! * The socket is bound to the one local address that routes to the sensor, connected to the sensor
//!   (the kernel drops datagrams from anyone else), and sends nowhere else.

use std::io::Write;
use std::net::{IpAddr, Ipv4Addr, Ipv6Addr, SocketAddr, ToSocketAddrs, UdpSocket};
use std::time::{Duration, Instant};

use iceoryx2::prelude::{NodeBuilder, ipc};
use nullstiff_schemas::Role;
use nullstiff_schemas::live::{FixedString, TrialEventSample, WrenchSample};
use nullstiff_schemas::service::{ServiceSettings, create_publisher, open_service};
use serde::Serialize;

use crate::error::{AcquireError, Result, ipc_error};
use crate::netft::calibration::{CalibrationSource, fetch_calibration};
use crate::netft::control::ControlServer;
use crate::netft::rdt::{
    Command, DatagramError, RDT_PORT, REQUEST_BYTES, encode_request, parse_datagram, serial_step,
};
use crate::netft::tare::{Bias, Tare};
use crate::now_ns;
use crate::stop::{StopFlag, StopReason};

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

impl NetFtOptions {
    /// Fails unless the rate is positive and the timeout and the status interval are above 0.
    pub fn check(&self) -> Result<()> {
        if !(self.rate_hz.is_finite() && self.rate_hz > 0.0) {
            return Err(AcquireError::Config(format!(
                "--rate {}: must be positive",
                self.rate_hz
            )));
        }
        if self.timeout.is_zero() || self.status_interval.is_zero() {
            return Err(AcquireError::Config(
                "--timeout and --status-interval must be above 0".into(),
            ));
        }
        Ok(())
    }
}

/// How a gateway ended.
#[derive(Debug, Clone, PartialEq)]
pub struct NetFtReport {
    /// Why it stopped (`ctrl-c`, `sigterm`, `duration`).
    pub stop_reason: StopReason,
    /// Its final counters.
    pub stats: NetFtStats,
}

impl NetFtReport {
    /// The final line as `acquire netft` prints it, or with `json` one object (`stop_reason`, `stats`).
    pub fn print(&self, out: &mut dyn Write, json: bool) -> std::io::Result<()> {
        if json {
            let json = serde_json::json!({ "stop_reason": self.stop_reason.as_str(), "stats": self.stats });
            writeln!(out, "{json:#}")
        } else {
            writeln!(
                out,
                "netft stopped ({}): {}",
                self.stop_reason,
                self.stats.status_line()
            )
        }
    }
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
    /// Records late or repeated by RDT sequence, at most 2¹⁶ back (skipped).
    pub out_of_order: u64,
    /// Times the sensor restarted its RDT numbering within a connection (a longer jump back).
    pub restarts: u64,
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
            "netft {:7.1} s | {} samples | gaps {} | out of order {} | bad datagrams {} (short {}, long {})",
            self.elapsed_s,
            self.published,
            self.sequence_gaps,
            self.out_of_order,
            self.bad_datagrams(),
            self.short_datagrams,
            self.long_datagrams
        );
        if self.restarts > 0 {
            line.push_str(&format!(" | sequence restarts {}", self.restarts));
        }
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

/// Backwards steps of at most this many records are late or repeated datagrams (dropped and counted
/// as out of order); a longer step back is a sensor that restarted its numbering. 2¹⁶ records are
/// 9 s at the Net F/T's fastest 7 kHz, far more than any reordering on a LAN.
const REORDER_WINDOW: i64 = 1 << 16;

/// Forward steps above this many records within one connection are a restart too: at 7 kHz they
/// are 40 minutes of records, and a silence that long times out (and reconnects) first.
const MAX_FORWARD_STEP: i64 = 1 << 24;

/// What became of one record's RDT sequence.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Step {
    /// Published as `sequence`, with `gap` records missing before it.
    Accepted {
        /// The published number.
        sequence: u64,
        /// Records missing before it.
        gap: u64,
    },
    /// The sensor restarted its numbering within a connection (a long jump back or an absurd one
    /// forward): published as `sequence`, right after the last one, since nothing says how many
    /// records the restart lost.
    Restarted {
        /// The published number.
        sequence: u64,
        /// The last RDT sequence before the restart.
        from_rdt: u32,
    },
    /// Late or repeated (at most [`REORDER_WINDOW`] back): dropped.
    Stale,
}

/// Maps a sensor's 32-bit RDT sequence onto the published 64-bit sequence: across its wrap at 2³²
/// (serial-number arithmetic, [`serial_step`]), across restarts of its numbering and across
/// reconnects.
#[derive(Debug, Default)]
struct SequenceMap {
    /// The last accepted RDT sequence and the number it was published as.
    last: Option<(u32, u64)>,
    /// After a reconnect: the number the first record gets if the sensor restarted its numbering.
    restart_at: Option<u64>,
}

impl SequenceMap {
    /// The published number of `rdt`, or why it has none.
    fn map(&mut self, rdt: u32) -> Step {
        let Some((last_rdt, last_sequence)) = self.last else {
            self.last = Some((rdt, u64::from(rdt)));
            return Step::Accepted {
                sequence: u64::from(rdt),
                gap: 0,
            };
        };
        let step = serial_step(rdt, last_rdt);
        let next = last_sequence.saturating_add(1);
        let forward = (1..=MAX_FORWARD_STEP).contains(&step);
        if let Some(target) = self.restart_at.take() {
            // A sensor that kept counting through the silence keeps its numbers; one that restarted
            // continues after the silence, sized at the nominal rate.
            let sequence = if forward {
                last_sequence.saturating_add(step.unsigned_abs())
            } else {
                target
            };
            self.last = Some((rdt, sequence));
            return Step::Accepted {
                sequence,
                gap: sequence.saturating_sub(next),
            };
        }
        if forward {
            let sequence = last_sequence.saturating_add(step.unsigned_abs());
            self.last = Some((rdt, sequence));
            Step::Accepted {
                sequence,
                gap: sequence.saturating_sub(next),
            }
        } else if (-REORDER_WINDOW..=0).contains(&step) {
            Step::Stale
        } else {
            self.last = Some((rdt, next));
            Step::Restarted {
                sequence: next,
                from_rdt: last_rdt,
            }
        }
    }

    /// After a silence of about `missing` samples: a sensor that restarted its numbering continues
    /// after the last number plus the missing samples; one that kept counting keeps its numbers.
    fn reconnected(&mut self, missing: u64) {
        if let Some((_, last_sequence)) = self.last {
            self.restart_at = Some(last_sequence.saturating_add(1).saturating_add(missing));
        }
    }
}

/// Runs the gateway until `stop` stops or the duration ends; returns why, and the counters.
pub fn run_gateway(opts: &NetFtOptions, stop: &StopFlag) -> Result<NetFtReport> {
    opts.check()?;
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
    // The largest UDP payload: no datagram is ever cut, so a long one is seen as long.
    let mut buf = vec![0u8; 65_536];
    let mut seen_status = 0u32;

    while stop.is_running() {
        if opts.duration.is_some_and(|d| began.elapsed() >= d) {
            stop.stop(StopReason::Duration);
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
        // Checked on every turn, not only when the socket is quiet: a stream of datagrams none of
        // which is accepted (stray, stale) is a silent sensor too.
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
        let len = match socket.recv_from(&mut buf) {
            // The socket is connected, so the kernel drops other senders' datagrams; one that was
            // queued before the connect is dropped here.
            Ok((_, from)) if from != sensor => continue,
            Ok((len, _)) => len,
            Err(e)
                if matches!(
                    e.kind(),
                    // Ctrl-C or SIGTERM: a socket with a receive timeout is not restarted (signal(7));
                    // the loop condition sees the stop.
                    std::io::ErrorKind::Interrupted
                        | std::io::ErrorKind::WouldBlock
                        | std::io::ErrorKind::TimedOut
                        // ICMP port unreachable from an earlier send: the sensor is not there (yet).
                        | std::io::ErrorKind::ConnectionRefused
                ) =>
            {
                continue;
            }
            Err(e) => return Err(net_error(sensor, "receive")(e)),
        };
        let records = match parse_datagram(buf.get(..len).unwrap_or_default(), opts.buffered) {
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
        let mut accepted = false;
        for record in records {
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
            let sequence = match sequences.map(record.rdt_sequence) {
                Step::Accepted { sequence, gap } => {
                    stats.sequence_gaps += gap;
                    sequence
                }
                Step::Restarted { sequence, from_rdt } => {
                    stats.restarts += 1;
                    eprintln!(
                        "netft: RDT sequence went from {from_rdt} back to {}: the sensor restarted its \
                         numbering; published numbers continue at {sequence}",
                        record.rdt_sequence
                    );
                    sequence
                }
                Step::Stale => {
                    stats.out_of_order += 1;
                    continue;
                }
            };
            accepted = true;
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
        // Only accepted records show the sensor is alive: stale ones must not hold off a timeout.
        if accepted {
            last_data = Instant::now();
            next_attempt = last_data + opts.timeout;
            attempt = 0;
        }
    }
    // Best effort: the process is ending either way.
    let _ = socket.send(&encode_request(Command::Stop, 0));
    stats.elapsed_s = began.elapsed().as_secs_f64();
    Ok(NetFtReport {
        stop_reason: stop.reason(),
        stats,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn accepted(sequence: u64, gap: u64) -> Step {
        Step::Accepted { sequence, gap }
    }

    #[test]
    fn sequences_continue_across_a_restarted_sensor() {
        let mut map = SequenceMap::default();
        assert_eq!(map.map(1), accepted(1, 0));
        assert_eq!(map.map(2), accepted(2, 0));
        assert_eq!(map.map(5), accepted(5, 2));
        assert_eq!(map.map(4), Step::Stale);
        assert_eq!(map.map(5), Step::Stale, "a repeat");
        // 10 samples missed, then the sensor restarts at 1.
        map.reconnected(10);
        assert_eq!(map.map(1), accepted(16, 10));
        assert_eq!(map.map(2), accepted(17, 0));
        // A sensor that kept counting through a silence keeps its numbers.
        map.reconnected(3);
        assert_eq!(map.map(6), accepted(21, 3));
        let backoff = Backoff {
            initial: Duration::from_millis(100),
            max: Duration::from_secs(1),
        };
        assert_eq!(backoff.delay(0), Duration::from_millis(100));
        assert_eq!(backoff.delay(2), Duration::from_millis(400));
        assert_eq!(backoff.delay(30), Duration::from_secs(1));
    }

    #[test]
    fn sequences_continue_past_the_u32_wrap() {
        let mut map = SequenceMap::default();
        assert_eq!(map.map(u32::MAX - 1), accepted((1 << 32) - 2, 0));
        // Two records (2^32 - 1 and 0) lost across the wrap.
        assert_eq!(map.map(1), accepted((1 << 32) + 1, 2));
        assert_eq!(map.map(2), accepted((1 << 32) + 2, 0));
        // Late records from before the wrap are stale, not a restart.
        assert_eq!(map.map(u32::MAX), Step::Stale);
        assert_eq!(map.map(3), accepted((1 << 32) + 3, 0));

        let mut map = SequenceMap::default();
        let published: Vec<Step> = (u32::MAX - 2..=u32::MAX)
            .chain(0..3)
            .map(|r| map.map(r))
            .collect();
        let want: Vec<Step> = ((1u64 << 32) - 3..(1 << 32) + 3)
            .map(|s| accepted(s, 0))
            .collect();
        assert_eq!(published, want);
    }

    #[test]
    fn a_long_jump_back_is_a_restart_and_keeps_the_numbers_going() {
        let mut map = SequenceMap::default();
        assert_eq!(map.map(100_000), accepted(100_000, 0));
        assert_eq!(map.map(100_000 - 65_536), Step::Stale, "within the window");
        assert_eq!(
            map.map(1),
            Step::Restarted {
                sequence: 100_001,
                from_rdt: 100_000
            }
        );
        assert_eq!(map.map(2), accepted(100_002, 0));
        assert_eq!(map.map(1), Step::Stale);
        // An absurd step forward is a restart too.
        assert_eq!(
            map.map(2 + (1 << 25)),
            Step::Restarted {
                sequence: 100_003,
                from_rdt: 2
            }
        );
        assert_eq!(map.map(3 + (1 << 25)), accepted(100_004, 0));
    }

    #[test]
    fn the_status_line_shows_out_of_order_records_and_restarts() {
        let stats = NetFtStats {
            published: 10,
            out_of_order: 3,
            restarts: 1,
            ..NetFtStats::default()
        };
        let line = stats.status_line();
        assert!(line.contains("| out of order 3 |"), "{line}");
        assert!(line.contains("| sequence restarts 1"), "{line}");
        let json = serde_json::to_value(&stats).unwrap();
        assert_eq!(
            (json["out_of_order"].as_u64(), json["restarts"].as_u64()),
            (Some(3), Some(1))
        );
    }

    #[test]
    fn options_need_a_positive_rate_a_timeout_and_a_status_interval() {
        let opts = NetFtOptions {
            host: resolve_host("127.0.0.1").unwrap(),
            port: RDT_PORT,
            rig: "sim".into(),
            rate_hz: 1000.0,
            calibration: CalibrationSource::Http { port: 80 },
            frame_id: "ft_sensor".into(),
            buffered: false,
            tare_samples: 0,
            duration: None,
            timeout: Duration::from_secs(1),
            backoff: Backoff {
                initial: Duration::from_millis(200),
                max: Duration::from_secs(5),
            },
            status_interval: Duration::from_secs(1),
        };
        assert!(opts.check().is_ok());
        for bad in [
            NetFtOptions {
                rate_hz: 0.0,
                ..opts.clone()
            },
            NetFtOptions {
                rate_hz: f64::NAN,
                ..opts.clone()
            },
            NetFtOptions {
                timeout: Duration::ZERO,
                ..opts.clone()
            },
            NetFtOptions {
                status_interval: Duration::ZERO,
                ..opts.clone()
            },
        ] {
            let err = bad.check().unwrap_err();
            assert!(err.is_usage(), "{err}");
        }
        assert!(resolve_host("localhost").unwrap().is_loopback());
    }
}
