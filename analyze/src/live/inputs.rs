//! The rig's iceoryx2 services, subscribed beside `acquire record`, and the health of each stream.
//!
//! A live view must never cost the recorder a sample. Every subscriber has its own buffer, and a rig
//! driver's publisher that meets a full buffer drops the sample for that subscriber only (see
//! [`nullstiff_schemas::service`]), so a slow view loses its own samples (counted here as gaps) and
//! the recorder none. The view drains its buffers every few milliseconds, far within their 2 s.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use iceoryx2::node::Node;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::ipc;
use iceoryx2::service::port_factory::PortFactory as _;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory;
use nullstiff_schemas::Role;
use nullstiff_schemas::live::{
    JointStateSample, LivePayload, TcpDisplacementSample, TcpPoseSample, TrialEventSample, WrenchSample,
    now_ns,
};
use nullstiff_schemas::ros::{AnyMessage, ToRos};
use nullstiff_schemas::service::{ServiceSettings, create_subscriber, open_existing_service, open_service};
use serde::Serialize;

use super::session::Session;
use crate::error::{AnalyzeError, Result};

/// Most samples taken from one subscriber per round, so one busy stream cannot starve the others.
const ROUND_LIMIT: usize = 1024;
/// Rates are counted over this window.
const RATE_WINDOW: Duration = Duration::from_secs(1);

/// The health of one stream.
#[derive(Debug, Clone, Default, Serialize)]
pub struct StreamHealth {
    /// The role's name (`wrench`, `joint_state`, ...).
    pub role: String,
    /// Samples received.
    pub received: u64,
    /// Samples missing from the publishers' numbering (lost by this view, or by the rig).
    pub gaps: u64,
    /// Samples numbered backwards or repeated.
    pub out_of_order: u64,
    /// Samples the sensor flagged (F/T status word).
    pub flagged: u64,
    /// Samples whose shared-memory contents were invalid (skipped).
    pub invalid: u64,
    /// Publishers connected now.
    pub publishers: usize,
    /// Receive rate over the last second (Hz).
    pub rate_hz: f64,
    /// Time since the last sample (s), if any arrived.
    pub silent_s: Option<f64>,
    #[serde(skip)]
    last: BTreeMap<u128, u64>,
    #[serde(skip)]
    window: Option<(Instant, u64)>,
    #[serde(skip)]
    last_arrival: Option<Instant>,
}

impl StreamHealth {
    /// A stream of `role` with nothing received yet.
    pub fn new(role: Role) -> Self {
        Self {
            role: role.to_string(),
            ..Self::default()
        }
    }

    /// Accounts one sample of `publisher` numbered `sequence`.
    fn observe(&mut self, publisher: u128, sequence: u64, flagged: bool, now: Instant) {
        self.received += 1;
        self.flagged += u64::from(flagged);
        self.last_arrival = Some(now);
        match self.last.insert(publisher, sequence) {
            Some(last) if sequence > last => self.gaps += sequence - last - 1,
            Some(_) => self.out_of_order += 1,
            None => {}
        }
    }

    fn update_rate(&mut self, now: Instant) {
        let (since, count) = *self.window.get_or_insert((now, self.received));
        let elapsed = now.saturating_duration_since(since);
        if elapsed >= RATE_WINDOW {
            self.rate_hz = (self.received - count) as f64 / elapsed.as_secs_f64();
            self.window = Some((now, self.received));
        }
        self.silent_s = self
            .last_arrival
            .map(|t| now.saturating_duration_since(t).as_secs_f64());
    }
}

/// A live payload the view reads.
trait Readable: LivePayload + ToRos {
    fn message(msg: Self::Msg) -> AnyMessage;
    fn flagged(&self) -> bool {
        false
    }
}

impl Readable for JointStateSample {
    fn message(msg: Self::Msg) -> AnyMessage {
        AnyMessage::JointState(msg)
    }
}
impl Readable for WrenchSample {
    fn message(msg: Self::Msg) -> AnyMessage {
        AnyMessage::Wrench(msg)
    }
    fn flagged(&self) -> bool {
        self.is_flagged()
    }
}
impl Readable for TcpPoseSample {
    fn message(msg: Self::Msg) -> AnyMessage {
        AnyMessage::TcpPose(msg)
    }
}
impl Readable for TcpDisplacementSample {
    fn message(msg: Self::Msg) -> AnyMessage {
        AnyMessage::TcpDisplacement(msg)
    }
}
impl Readable for TrialEventSample {
    fn message(msg: Self::Msg) -> AnyMessage {
        AnyMessage::Event(msg)
    }
}

trait Input {
    fn poll(&mut self, session: &mut Session, now: Instant) -> Result<usize>;
    fn publishers(&self) -> usize;
    fn role(&self) -> Role;
    fn health(&mut self) -> &mut StreamHealth;
}

struct Topic<T: Readable> {
    service: PortFactory<ipc::Service, T, ()>,
    subscriber: Subscriber<ipc::Service, T, ()>,
    health: StreamHealth,
}

impl<T: Readable> Input for Topic<T> {
    fn poll(&mut self, session: &mut Session, now: Instant) -> Result<usize> {
        let mut taken = 0;
        let log_ns = now_ns();
        while taken < ROUND_LIMIT {
            let sample = match self.subscriber.receive() {
                Ok(Some(sample)) => sample,
                Ok(None) => break,
                Err(e) => {
                    return Err(AnalyzeError::Live(format!("receive on {}: {e:?}", T::ROLE)));
                }
            };
            taken += 1;
            // Copied out of shared memory once: the publisher (maybe a foreign process) can still
            // write it.
            let payload = sample.payload().snapshot();
            let origin = sample.origin().value();
            drop(sample);
            self.health
                .observe(origin, payload.sequence(), payload.flagged(), now);
            match payload.to_ros() {
                Ok(msg) => session.push(T::message(msg), log_ns, now),
                Err(_) => self.health.invalid += 1,
            }
        }
        Ok(taken)
    }

    fn publishers(&self) -> usize {
        self.service.dynamic_config().number_of_publishers()
    }

    fn role(&self) -> Role {
        T::ROLE
    }

    fn health(&mut self) -> &mut StreamHealth {
        &mut self.health
    }
}

fn topic<T: Readable + 'static>(node: &Node<ipc::Service>, rig: &str) -> Result<Box<dyn Input>> {
    let settings = ServiceSettings::for_role(T::ROLE);
    let service = match open_service::<_, T>(node, rig, &settings) {
        Ok(service) => service,
        // Created by a recorder or a rig with other limits: read with what it has.
        Err(wanted) => open_existing_service::<_, T>(node, rig).map_err(|_| wanted)?,
    };
    let subscriber = create_subscriber(&service, &settings)?;
    Ok(Box::new(Topic {
        service,
        subscriber,
        health: StreamHealth::new(T::ROLE),
    }))
}

/// The subscribers of one rig.
pub struct RigInputs {
    inputs: Vec<Box<dyn Input>>,
    ever_published: bool,
}

impl RigInputs {
    /// Subscribes to every service of `rig` the analysis reads.
    pub fn open(node: &Node<ipc::Service>, rig: &str) -> Result<Self> {
        Ok(Self {
            inputs: vec![
                topic::<WrenchSample>(node, rig)?,
                topic::<JointStateSample>(node, rig)?,
                topic::<TcpPoseSample>(node, rig)?,
                topic::<TcpDisplacementSample>(node, rig)?,
                topic::<TrialEventSample>(node, rig)?,
            ],
            ever_published: false,
        })
    }

    /// Takes what is waiting on every stream into `session`; returns how many samples.
    pub fn poll(&mut self, session: &mut Session) -> Result<usize> {
        let now = Instant::now();
        let mut total = 0;
        for input in &mut self.inputs {
            total += input.poll(session, now)?;
        }
        Ok(total)
    }

    /// Whether the rig has stopped: it published, and no data stream has a publisher any more.
    pub fn rig_gone(&mut self) -> bool {
        let data = self
            .inputs
            .iter()
            .filter(|i| i.role() != Role::Events && i.publishers() > 0)
            .count();
        if data > 0 {
            self.ever_published = true;
            return false;
        }
        std::mem::take(&mut self.ever_published)
    }

    /// The health of every stream, rates updated to `now`.
    pub fn health(&mut self, now: Instant) -> Vec<StreamHealth> {
        self.inputs
            .iter_mut()
            .map(|i| {
                let publishers = i.publishers();
                let h = i.health();
                h.publishers = publishers;
                h.update_rate(now);
                h.clone()
            })
            .collect()
    }
}
