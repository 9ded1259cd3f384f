//! The gateway's control service and `acquire tare`, the client that asks a running gateway to tare.
//!
//! The command travels on the iceoryx2 request-response service
//! [`netft_control_service_name`] (`nullstiff/<rig>/netft/control`): the client sends a
//! [`NetFtRequest`], the gateway answers [`NetFtState::Accepted`] at once and [`NetFtState::Done`]
//! with the bias once it is taken, or [`NetFtState::Rejected`] (a tare is already running, a bad
//! request). A client that stops waiting (a timeout, Ctrl-C or SIGTERM, or a kill: the gateway then
//! has iceoryx2 clean up the dead client's node) cancels its tare, and the gateway re-checks that the
//! client still waits right before it commits a bias; a bias whose `Done` cannot be sent is rolled
//! back. So a tare does not land after the operator was told it failed, except in the microseconds
//! between that last check and the client's close.
//!
//! # Who may tare
//!
//! The control service takes requests from any process that can open it: there is no
//! authentication, so any local process that can reach the rig's iceoryx2 services can re-zero
//! the force stream of a running experiment. iceoryx2 0.10 has no per-service access rights
//! (neither its service builders nor its config can restrict who opens a service), so the gateway
//! cannot restrict the tare service beyond what iceoryx2 does for all services: without its
//! `dev_permissions` feature (which nullstiff does not enable), the shared memory of a service is
//! created owner read-write only (0600) and its static config owner read-only, so only processes of
//! the user that runs the gateway, and root, can open it. Run the gateway under a dedicated user
//! where other users of the machine must not tare it.
//!
//! `acquire tare` trusts the gateway's answer only within bounds: the rate it reports, which sizes
//! the deadline, must be within [`TARE_RATE_RANGE_HZ`].

use std::io::Write;
use std::ops::RangeInclusive;
use std::time::{Duration, Instant};

use iceoryx2::active_request::ActiveRequest;
use iceoryx2::node::{Node, NodeWaitFailure};
use iceoryx2::port::server::Server;
use iceoryx2::prelude::{NodeBuilder, ServiceName, ipc};
use iceoryx2::service::port_factory::PortFactory as _;
use iceoryx2::service::port_factory::request_response::PortFactory;
use nullstiff_schemas::control::{NetFtCommand, NetFtRequest, NetFtResponse, NetFtState};
use nullstiff_schemas::live::FixedString;
use nullstiff_schemas::netft_control_service_name;
use serde::Serialize;

use crate::error::{AcquireError, Result, ipc_error};
use crate::netft::tare::{Bias, Tare, TareResult};
use crate::now_ns;

/// The gateway rates (Hz) `acquire tare` accepts in an answer: the Net F/T streams at most 7 kHz,
/// and a rate outside this range (a corrupt or hostile answer) would make its deadline absurd.
pub const TARE_RATE_RANGE_HZ: RangeInclusive<f64> = 0.1..=100_000.0;

/// When a tare of `samples` accepted at `accepted_at` by a gateway at `rate_hz` is given up: `wait`
/// plus the time the samples take. Fails on a rate outside [`TARE_RATE_RANGE_HZ`] (or not a number)
/// and on a deadline past what an [`Instant`] holds, instead of panicking.
fn tare_deadline(
    accepted_at: Instant,
    wait: Duration,
    samples: u32,
    rate_hz: f64,
) -> std::result::Result<Instant, String> {
    if !TARE_RATE_RANGE_HZ.contains(&rate_hz) {
        return Err(format!(
            "the gateway answered with a rate of {rate_hz} Hz, outside the {} to {} Hz a tare accepts; \
             the tare is cancelled",
            TARE_RATE_RANGE_HZ.start(),
            TARE_RATE_RANGE_HZ.end()
        ));
    }
    let too_long =
        || format!("a deadline of --wait {wait:?} plus {samples} samples at {rate_hz} Hz is too far off");
    let samples_take = Duration::try_from_secs_f64(f64::from(samples) / rate_hz).map_err(|_| too_long())?;
    accepted_at
        .checked_add(wait)
        .and_then(|t| t.checked_add(samples_take))
        .ok_or_else(too_long)
}

type ControlFactory = PortFactory<ipc::Service, NetFtRequest, (), NetFtResponse, ()>;
type ControlRequest = ActiveRequest<ipc::Service, NetFtRequest, (), NetFtResponse, ()>;

/// Opens (or creates) the control service; the gateway and `acquire tare` use the same settings, so
/// either may come first.
fn open_control(node: &Node<ipc::Service>, rig: &str) -> Result<(String, ControlFactory)> {
    let name = netft_control_service_name(rig)?;
    let service_name = ServiceName::new(&name).map_err(|e| ipc_error(format!("name service {name}"), e))?;
    let service = node
        .service_builder(&service_name)
        .request_response::<NetFtRequest, NetFtResponse>()
        .enable_safe_overflow_for_requests(false)
        .enable_safe_overflow_for_responses(false)
        .enable_fire_and_forget_requests(false)
        .max_active_requests_per_client(2)
        .max_response_buffer_size(4)
        // One gateway per rig: a second one is refused its server instead of answering too.
        .max_servers(1)
        .max_clients(8)
        .max_nodes(16)
        .open_or_create()
        .map_err(|e| ipc_error(format!("open service {name}"), e))?;
    Ok((name, service))
}

fn response(state: NetFtState, samples: usize, rate_hz: f64, message: &str) -> NetFtResponse {
    NetFtResponse {
        stamp_ns: now_ns(),
        state: state.code(),
        samples: u32::try_from(samples).unwrap_or(u32::MAX),
        rate_hz,
        message: FixedString::truncated(message),
        ..NetFtResponse::default()
    }
}

/// How often the gateway has iceoryx2 remove dead nodes while a tare waits: a client killed with
/// SIGKILL never closes its request, which then stays "connected" until its node is cleaned up.
const DEAD_CLIENT_CHECK: Duration = Duration::from_secs(1);

/// The gateway's side of the control service.
pub(crate) struct ControlServer {
    name: String,
    // Kept alive with the server.
    _service: ControlFactory,
    server: Server<ipc::Service, NetFtRequest, (), NetFtResponse, ()>,
    /// The request whose tare is running.
    waiting: Option<ControlRequest>,
    rate_hz: f64,
    /// A receive error was reported (it is printed once, not on every poll).
    receive_warned: bool,
    next_dead_client_check: Instant,
}

impl ControlServer {
    /// Serves `nullstiff/<rig>/netft/control` on `node`.
    pub(crate) fn create(node: &Node<ipc::Service>, rig: &str, rate_hz: f64) -> Result<Self> {
        let (name, service) = open_control(node, rig)?;
        let server = service.server_builder().create().map_err(|e| {
            ipc_error(
                format!("create the server of {name} (is another `acquire netft` running for this rig?)"),
                e,
            )
        })?;
        Ok(Self {
            name,
            _service: service,
            server,
            waiting: None,
            rate_hz,
            receive_warned: false,
            next_dead_client_check: Instant::now(),
        })
    }

    /// The service name.
    pub(crate) fn name(&self) -> &str {
        &self.name
    }

    /// Sends `reply` to `request`; `false` (and logged) if it could not be sent.
    fn answer(&self, request: &ControlRequest, reply: NetFtResponse) -> bool {
        match request.send_copy(reply) {
            Ok(()) => true,
            Err(e) => {
                eprintln!("netft: answering on {}: {e:?}", self.name);
                false
            }
        }
    }

    /// Cancels the running tare if its requester stopped waiting.
    fn cancel_abandoned(&mut self, tare: &mut Tare) {
        if self.waiting.as_ref().is_some_and(|r| !r.is_connected()) {
            self.waiting = None;
            if tare.is_running() {
                tare.cancel();
                eprintln!("netft: tare cancelled: `acquire tare` stopped waiting");
            }
        }
    }

    /// Takes new requests (starting a tare when one is asked for and none runs) and cancels a tare
    /// whose requester stopped waiting or died.
    pub(crate) fn poll(&mut self, node: &Node<ipc::Service>, tare: &mut Tare) {
        if self.waiting.is_some() && Instant::now() >= self.next_dead_client_check {
            node.try_cleanup_dead_nodes();
            self.next_dead_client_check = Instant::now() + DEAD_CLIENT_CHECK;
        }
        self.cancel_abandoned(tare);
        loop {
            let request = match self.server.receive() {
                Ok(Some(request)) => request,
                Ok(None) => break,
                Err(e) => {
                    // The stream matters more than the control channel: report once, keep streaming.
                    if !self.receive_warned {
                        eprintln!("netft: receiving on {}: {e:?} (reported once)", self.name);
                        self.receive_warned = true;
                    }
                    break;
                }
            };
            let asked = *request.payload();
            let samples = asked.samples as usize;
            let refusal = match NetFtCommand::from_code(asked.command) {
                None => Some(format!("unknown command {}", asked.command)),
                Some(NetFtCommand::Tare) if samples == 0 => Some("a tare needs at least 1 sample".into()),
                Some(NetFtCommand::Tare) if tare.is_running() => Some("a tare is already running".into()),
                Some(NetFtCommand::Tare) => None,
            };
            if let Some(reason) = refusal {
                eprintln!("netft: tare request refused: {reason}");
                self.answer(
                    &request,
                    response(NetFtState::Rejected, samples, self.rate_hz, &reason),
                );
                continue;
            }
            tare.start(samples);
            eprintln!("netft: tare requested from the next {samples} samples");
            self.answer(
                &request,
                response(NetFtState::Accepted, samples, self.rate_hz, ""),
            );
            self.waiting = Some(request);
        }
    }

    /// [`Tare::apply`], and the answer to the requester of a tare it completes. The bias is committed
    /// only if the requester (if any) still waits right before and its `Done` could be sent;
    /// otherwise the old bias stays and no tare is returned, so the gateway's log, events and
    /// counters never show a tare the client was not told about.
    pub(crate) fn apply(
        &mut self,
        tare: &mut Tare,
        force_n: [f64; 3],
        torque_nm: [f64; 3],
    ) -> ([f64; 3], [f64; 3], Option<TareResult>) {
        if tare.completes_with_next() {
            self.cancel_abandoned(tare);
        }
        let before = tare.bias;
        let (force, torque, done) = tare.apply(force_n, torque_nm);
        let Some(result) = done else {
            return (force, torque, None);
        };
        let Some(request) = self.waiting.take() else {
            // The start-up tare: nobody to tell.
            return (force, torque, Some(result));
        };
        let mut reply = response(NetFtState::Done, result.samples, self.rate_hz, "");
        reply.force_n = result.bias.force_n;
        reply.torque_nm = result.bias.torque_nm;
        if self.answer(&request, reply) {
            return (force, torque, Some(result));
        }
        tare.bias = before;
        eprintln!("netft: tare rolled back: `acquire tare` could not be told; the bias is unchanged");
        let (force, torque, _) = tare.apply(force_n, torque_nm);
        (force, torque, None)
    }
}

/// What `acquire tare` asks.
#[derive(Debug, Clone)]
pub struct TareOptions {
    /// Rig namespace of the gateway.
    pub rig: String,
    /// Records to average (at least 1).
    pub samples: u32,
    /// How long to wait for a gateway to answer; the tare itself gets this plus the time its samples
    /// take at the gateway's rate.
    pub wait: Duration,
}

/// The tare a gateway took.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TareReport {
    /// The control service.
    pub service: String,
    /// Records averaged.
    pub samples: u32,
    /// The bias now subtracted (`force_n`, `torque_nm` in JSON).
    #[serde(flatten)]
    pub bias: Bias,
    /// When the gateway took it (ns since the Unix epoch).
    pub stamp_ns: u64,
}

impl TareReport {
    /// The bias as `acquire tare` prints it (N, N·m), or with `json` as a JSON object.
    pub fn print(&self, out: &mut dyn Write, json: bool) -> std::io::Result<()> {
        if json {
            writeln!(out, "{}", serde_json::to_string_pretty(self).unwrap_or_default())
        } else {
            let (f, t) = (self.bias.force_n, self.bias.torque_nm);
            writeln!(
                out,
                "tared on {} from {} samples: force {:.4} {:.4} {:.4} N, torque {:.5} {:.5} {:.5} N·m",
                self.service, self.samples, f[0], f[1], f[2], t[0], t[1], t[2]
            )
        }
    }
}

/// Waits `cycle` on `node`; `true` if SIGINT or SIGTERM came (iceoryx2's handler, installed by the
/// first wait, records them; any other signal only cuts the wait short).
fn signalled(node: &Node<ipc::Service>, cycle: Duration) -> bool {
    match node.wait(cycle) {
        Ok(()) => false,
        Err(NodeWaitFailure::TerminationRequest) => true,
        // Some signal ended the sleep; a zero wait says whether it was a termination request.
        Err(NodeWaitFailure::Interrupt) => node.wait(Duration::ZERO).is_err(),
    }
}

/// Asks the gateway on `opts.rig` to tare from its next `opts.samples` records and waits for the
/// bias. Fails with [`AcquireError::NoGateway`] if no gateway serves the rig within `opts.wait`,
/// [`AcquireError::GatewaySilent`] if one got the request but did not answer, and
/// [`AcquireError::TareFailed`] if the tare was refused, timed out or interrupted (Ctrl-C or SIGTERM
/// close the request, which cancels the tare).
pub fn tare(opts: &TareOptions) -> Result<TareReport> {
    if opts.samples == 0 {
        return Err(AcquireError::Config(
            "--samples 0: a tare needs at least 1 sample".into(),
        ));
    }
    let node = NodeBuilder::new()
        .create::<ipc::Service>()
        .map_err(|e| ipc_error("create node", e))?;
    let (service_name, service) = open_control(&node, &opts.rig)?;
    let failed = |message: &str| AcquireError::TareFailed {
        service: service_name.clone(),
        message: message.to_owned(),
    };
    // Installs the signal handler before anything is asked, so that a Ctrl-C from here on ends a
    // wait below (and drops the request) instead of killing the process with the request open.
    if signalled(&node, Duration::ZERO) {
        return Err(failed("interrupted: no tare asked"));
    }
    let started = Instant::now();
    let no_gateway = || AcquireError::NoGateway {
        service: service_name.clone(),
        waited_s: started.elapsed().as_secs_f64(),
    };
    while service.dynamic_config().number_of_servers() == 0 {
        if started.elapsed() >= opts.wait {
            return Err(no_gateway());
        }
        if signalled(&node, Duration::from_millis(10)) {
            return Err(failed("interrupted: no tare asked"));
        }
    }
    let client = service
        .client_builder()
        .create()
        .map_err(|e| ipc_error(format!("create a client of {service_name}"), e))?;
    let pending = client
        .send_copy(NetFtRequest::tare(now_ns(), opts.samples))
        .map_err(|e| ipc_error(format!("send on {service_name}"), e))?;
    if pending.number_of_server_connections() == 0 {
        return Err(no_gateway());
    }
    let mut deadline = started
        .checked_add(opts.wait)
        .ok_or_else(|| AcquireError::Config(format!("--wait {:?}: too long", opts.wait)))?;
    // The gateway's rate, once it accepted.
    let mut accepted_at_hz = None;
    let mut interrupted = false;
    loop {
        let answer = pending
            .receive()
            .map_err(|e| ipc_error(format!("receive on {service_name}"), e))?
            .map(|r| *r.payload());
        let Some(answer) = answer else {
            if interrupted {
                // Closing the request is what cancels the tare on the gateway.
                drop(pending);
                return Err(failed("interrupted: tare cancelled"));
            }
            if !pending.is_connected() && !pending.has_response() {
                return Err(failed(
                    "the gateway ended the request before the tare was taken; the bias is unchanged",
                ));
            }
            if Instant::now() >= deadline {
                return Err(match accepted_at_hz {
                    Some(rate_hz) => failed(&format!(
                        "no tare within {:.1} s of the request (the deadline assumes the gateway's \
                         --rate of {rate_hz} Hz): is the sensor streaming at that rate?",
                        started.elapsed().as_secs_f64()
                    )),
                    None => AcquireError::GatewaySilent {
                        service: service_name.clone(),
                        waited_s: started.elapsed().as_secs_f64(),
                    },
                });
            }
            // After a signal, one more look: a Done already here means the tare was taken.
            interrupted = signalled(&node, Duration::from_millis(5));
            continue;
        };
        match NetFtState::from_code(answer.state) {
            Some(NetFtState::Accepted) => {
                // Dropping the request on the error cancels the tare on the gateway.
                deadline = tare_deadline(Instant::now(), opts.wait, opts.samples, answer.rate_hz)
                    .map_err(|message| failed(&message))?;
                accepted_at_hz = Some(answer.rate_hz);
            }
            Some(NetFtState::Done) => {
                return Ok(TareReport {
                    service: service_name.clone(),
                    samples: answer.samples,
                    bias: Bias {
                        force_n: answer.force_n,
                        torque_nm: answer.torque_nm,
                    },
                    stamp_ns: answer.stamp_ns,
                });
            }
            Some(NetFtState::Rejected) => {
                let reason = answer
                    .message
                    .copy_str()
                    .unwrap_or_else(|_| "(unreadable reason)".into());
                return Err(failed(&format!("refused: {reason}")));
            }
            None => return Err(failed(&format!("unknown answer state {}", answer.state))),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn states(pending: &PendingControl) -> Vec<Option<NetFtState>> {
        std::iter::from_fn(|| pending.receive().unwrap().map(|r| r.payload().state))
            .map(NetFtState::from_code)
            .collect()
    }

    type PendingControl =
        iceoryx2::pending_response::PendingResponse<ipc::Service, NetFtRequest, (), NetFtResponse, ()>;

    #[test]
    fn a_tare_is_committed_only_while_its_client_still_waits() {
        let rig = format!("unit-tare-{}", std::process::id());
        let node = NodeBuilder::new().create::<ipc::Service>().unwrap();
        let mut server = ControlServer::create(&node, &rig, 1000.0).unwrap();
        let (_, service) = open_control(&node, &rig).unwrap();
        let client = service.client_builder().create().unwrap();
        let mut tare = Tare::default();

        let leaving = client.send_copy(NetFtRequest::tare(0, 2)).unwrap();
        server.poll(&node, &mut tare);
        assert!(tare.is_running());
        let second = client.send_copy(NetFtRequest::tare(0, 5)).unwrap();
        server.poll(&node, &mut tare);
        assert_eq!(
            states(&second),
            [Some(NetFtState::Rejected)],
            "one tare at a time"
        );
        let (f, _, done) = server.apply(&mut tare, [1.0; 3], [0.0; 3]);
        assert_eq!((f, done), ([1.0; 3], None));
        // The client leaves between two polls: the completing record must not commit the bias.
        drop(leaving);
        let (f, _, done) = server.apply(&mut tare, [3.0; 3], [0.0; 3]);
        assert_eq!((f, done), ([3.0; 3], None), "cancelled, not committed");
        assert!(!tare.is_running());
        assert_eq!(tare.bias, Bias::default());

        let waiting = client.send_copy(NetFtRequest::tare(0, 1)).unwrap();
        server.poll(&node, &mut tare);
        let (f, _, done) = server.apply(&mut tare, [2.0; 3], [0.5; 3]);
        assert_eq!(f, [0.0; 3]);
        assert_eq!(done.map(|d| d.bias.force_n), Some([2.0; 3]));
        assert_eq!(
            states(&waiting),
            [Some(NetFtState::Accepted), Some(NetFtState::Done)]
        );
    }

    #[test]
    fn the_tare_deadline_refuses_absurd_rates_instead_of_panicking() {
        let now = Instant::now();
        let wait = Duration::from_secs(5);
        assert_eq!(
            tare_deadline(now, wait, 1000, 1000.0),
            Ok(now + Duration::from_secs(6))
        );
        assert_eq!(
            tare_deadline(now, wait, 10, 0.1),
            Ok(now + Duration::from_secs(105)),
            "the range's low end is in it"
        );
        assert!(tare_deadline(now, wait, u32::MAX, 100_000.0).is_ok());
        for rate_hz in [
            0.0,
            -1.0,
            1e-300,
            0.09,
            100_001.0,
            f64::MAX,
            f64::INFINITY,
            f64::NAN,
        ] {
            let err = tare_deadline(now, wait, u32::MAX, rate_hz).unwrap_err();
            assert!(err.contains("outside the 0.1 to 100000 Hz"), "{rate_hz}: {err}");
        }
        // A --wait that an Instant cannot add is an error, not a panic.
        let err = tare_deadline(now, Duration::MAX, 1, 1000.0).unwrap_err();
        assert!(err.contains("too far off"), "{err}");
    }

    #[test]
    fn a_silent_or_starved_gateway_fails_naming_what_was_assumed() {
        // A server that gets the request and never answers.
        let rig = format!("unit-tare-silent-{}", std::process::id());
        let node = NodeBuilder::new().create::<ipc::Service>().unwrap();
        let (_, service) = open_control(&node, &rig).unwrap();
        let _server = service.server_builder().create().unwrap();
        let opts = |rig: &str| TareOptions {
            rig: rig.to_owned(),
            samples: 5,
            wait: Duration::from_millis(300),
        };
        let err = tare(&opts(&rig)).unwrap_err();
        assert!(matches!(err, AcquireError::GatewaySilent { .. }), "{err}");
        assert!(err.to_string().contains("did not answer within"), "{err}");

        // A gateway that accepts but gets no records: the deadline came from its rate.
        let rig = format!("unit-tare-starved-{}", std::process::id());
        let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let (ready_tx, ready) = std::sync::mpsc::channel();
        let gateway = std::thread::spawn({
            let (rig, stop) = (rig.clone(), std::sync::Arc::clone(&stop));
            move || {
                let node = NodeBuilder::new().create::<ipc::Service>().unwrap();
                let mut server = ControlServer::create(&node, &rig, 50.0).unwrap();
                ready_tx.send(()).unwrap();
                let mut tare = Tare::default();
                while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                    server.poll(&node, &mut tare);
                    std::thread::sleep(Duration::from_millis(5));
                }
            }
        });
        ready.recv_timeout(Duration::from_secs(30)).unwrap();
        let err = tare(&opts(&rig)).unwrap_err();
        stop.store(true, std::sync::atomic::Ordering::Relaxed);
        gateway.join().unwrap();
        assert!(
            err.to_string().contains("assumes the gateway's --rate of 50 Hz"),
            "{err}"
        );
    }
}
