//! `acquire ros2`: ROS 2 topics (DDS/RTPS, no ROS installation) onto the rig's iceoryx2 services.
//!
//! * One DDS reader per bridged role, on the ROS 2 names of its topic and type
//!   ([`nullstiff_schemas::dds`]). With `--qos auto` a reader is created once discovery has seen a
//!   publisher of the topic, with the reliability it offers (reliable only if every publisher is);
//!   a best-effort publisher that appears beside a reliable reader makes the reader best effort.
//!   Publishers, their QoS and their type are printed when they appear and when they go; a
//!   publisher of another type under the topic's name is named, never bridged.
//! * Sequence numbers come from the DDS writers' own ([`super::sequence`]): lost best-effort samples
//!   are gaps in the recording; a new writer is a counted restart, also published as a trial event.
//! * A payload that does not decode is counted, named in the status line, skipped, and leaves a
//!   hole in the sequence, so the recorder counts it as missing too. A joint list that does not
//!   match the robot stops the bridge with an error, since no later message would map either.
//! * A best-effort reader hands each sample to a listener on RustDDS's event loop, which decodes,
//!   numbers and publishes it there and then (vendored patch 3): no cache, no notification, no
//!   wait for the bridge's loop. Reliable readers keep RustDDS's cache, which orders repaired
//!   samples, and the loop drains them every [`TICK`].
//! * `header.stamp` is the published stamp; the recorder's receive time is the file's `log_time`.
//!   It is a few milliseconds after the datagram's arrival at most: RustDDS's receive coalescing
//!   ([`RECEIVE_COALESCING`]), for reliable topics the bridge's [`TICK`], then the recorder's own
//!   idle sleep.
//! * The iceoryx2 publishers never block (a real-time driver upstream must not wait for a
//!   recorder): a sample no subscriber had room for is counted as `publish_failed`.

use std::io::{IsTerminal as _, Write};
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};
use std::time::{Duration, Instant};

use iceoryx2::port::publisher::Publisher;
use iceoryx2::prelude::{NodeBuilder, ipc_threadsafe};
use nullstiff_schemas::Role;
use nullstiff_schemas::dds::{self, CdrBytes, CdrBytesAdapter, Reliability};
use nullstiff_schemas::live::{FixedString, LivePayload, TrialEventSample};
use nullstiff_schemas::service::{ServiceSettings, create_publisher, open_service};
use rustdds::no_key::SimpleDataReader;
use rustdds::{DomainParticipant, GUID, ReceivedSample, SampleListener, Subscriber, TopicKind};
use serde::Serialize;

use crate::error::{AcquireError, Result, ipc_error};
use crate::now_ns;
use crate::record::StatusMode;
use crate::ros2::decode::{Decoded, Decoder, LiveSample, is_fatal};
use crate::ros2::options::{QosChoice, Ros2Options};
use crate::ros2::sequence::{Sequencer, Step, WriterId};
use crate::stop::{StopFlag, StopReason};

/// Samples a reader's history holds: far more than arrive between two drains.
const READER_DEPTH: i32 = 10_000;
/// How often discovery is looked at for new and lost publishers.
const DISCOVERY_INTERVAL: Duration = Duration::from_millis(200);
/// How often reliable readers are drained. The bridge looks on this tick rather than waiting on
/// their notifications: a wake per sample (or per few) was most of its CPU at lab rates, and since
/// nothing drains those notifications, RustDDS (`vendor/rustdds/PATCH.md`) sends one and then no
/// more. A reliable sample waits at most this long in its reader.
const TICK: Duration = Duration::from_millis(1);
/// How often the loop looks at the stop, discovery and the listeners' notes when every reader is
/// best effort, whose samples are published from RustDDS's event loop as they arrive.
const IDLE_TICK: Duration = Duration::from_millis(10);
/// How long RustDDS's event loop lets datagrams gather after a wake that received some: at 8 kHz of
/// samples, a datagram each, one wake for about eight of them instead of one each; the wakes and
/// their context switches are most of what is left of the bridge's CPU. A sample waits at most this
/// long (half on average) in the socket before RustDDS receives it and the bridge's latency starts,
/// which keeps the median added latency under a millisecond.
const RECEIVE_COALESCING: Duration = Duration::from_millis(1);
/// Latencies kept per topic for the median (the last this many).
const LATENCY_WINDOW: usize = 8192;

/// How a bridge ended.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Ros2Report {
    /// Why it stopped (`ctrl-c`, `sigterm`, `duration`).
    #[serde(serialize_with = "reason_str")]
    pub stop_reason: StopReason,
    /// Its final counters.
    pub stats: Ros2Stats,
}

fn reason_str<S: serde::Serializer>(reason: &StopReason, s: S) -> std::result::Result<S::Ok, S::Error> {
    s.serialize_str(reason.as_str())
}

impl Ros2Report {
    /// The final lines as `acquire ros2` prints them, or with `json` one object.
    pub fn print(&self, out: &mut dyn Write, json: bool) -> std::io::Result<()> {
        if json {
            let text = serde_json::to_string_pretty(self).map_err(std::io::Error::other)?;
            writeln!(out, "{text}")
        } else {
            writeln!(
                out,
                "ros2 stopped ({}): {}",
                self.stop_reason,
                self.stats.status_line()
            )
        }
    }
}

/// The bridge's counters, per topic.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Ros2Stats {
    /// Seconds run.
    pub elapsed_s: f64,
    /// One entry per bridged role.
    pub topics: Vec<TopicStats>,
}

/// One bridged topic's counters.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct TopicStats {
    /// The role (`joint_state`, …).
    pub role: String,
    /// The ROS 2 topic.
    pub topic: String,
    /// Its ROS 2 type.
    pub ros_type: String,
    /// The reliability of the reader, once there is one.
    pub qos: Option<String>,
    /// Publishers of the topic discovery knows now.
    pub publishers: usize,
    /// DDS samples taken.
    pub received: u64,
    /// Samples published on the rig's service.
    pub published: u64,
    /// Samples missing by the writers' sequence numbers.
    pub sequence_gaps: u64,
    /// Samples that did not decode (skipped; each leaves a hole in the published numbers).
    pub bad_samples: u64,
    /// Samples repeated or older than one already taken (skipped).
    pub out_of_order: u64,
    /// New writers after another one had delivered (driver restarts).
    pub restarts: u64,
    /// Valid messages without this role's data (`/tf` without the transform).
    pub not_for_us: u64,
    /// Samples no subscriber had room for.
    pub publish_failed: u64,
    /// Why the last bad sample was bad.
    pub last_bad: Option<String>,
    /// Median time from the DDS receive of a sample (RustDDS's receive stamp) to the end of its
    /// iceoryx2 publish (µs), over the last 8192.
    pub latency_median_us: Option<f64>,
    /// Samples published per second over the last status interval.
    pub rate_hz: f64,
}

impl Ros2Stats {
    /// One status line: per role its rate and, where not zero, its losses.
    pub fn status_line(&self) -> String {
        let mut line = format!("ros2 {:7.1} s", self.elapsed_s);
        for t in &self.topics {
            line.push_str(&format!(
                " | {} {:.0} Hz {} samples gaps {}",
                t.role, t.rate_hz, t.published, t.sequence_gaps
            ));
            if t.publishers == 0 {
                line.push_str(" (no publisher)");
            }
            for (what, n) in [
                ("bad", t.bad_samples),
                ("out of order", t.out_of_order),
                ("restarts", t.restarts),
                ("publish failed", t.publish_failed),
            ] {
                if n > 0 {
                    line.push_str(&format!(" {what} {n}"));
                }
            }
        }
        line
    }
}

type Ipc = ipc_threadsafe::Service;

/// The rig's iceoryx2 publishers, one per bridged role. Thread-safe ports, since best-effort samples
/// are published from RustDDS's event loop; the services are the same as those of `ipc` ports.
struct Publishers {
    joint_state: Option<Publisher<Ipc, nullstiff_schemas::live::JointStateSample, ()>>,
    wrench: Option<Publisher<Ipc, nullstiff_schemas::live::WrenchSample, ()>>,
    tcp_pose: Option<Publisher<Ipc, nullstiff_schemas::live::TcpPoseSample, ()>>,
    tcp_displacement: Option<Publisher<Ipc, nullstiff_schemas::live::TcpDisplacementSample, ()>>,
    events: Option<Publisher<Ipc, TrialEventSample, ()>>,
}

fn publisher<T: LivePayload>(
    node: &iceoryx2::node::Node<Ipc>,
    rig: &str,
    wanted: bool,
) -> Result<Option<Publisher<Ipc, T, ()>>> {
    if !wanted {
        return Ok(None);
    }
    let settings = ServiceSettings::for_role(T::ROLE);
    let service = open_service::<_, T>(node, rig, &settings)?;
    Ok(Some(create_publisher(&service, &settings)?))
}

impl Publishers {
    fn open(node: &iceoryx2::node::Node<Ipc>, opts: &Ros2Options) -> Result<Self> {
        let has = |role: Role| opts.topics.iter().any(|b| b.role == role);
        Ok(Self {
            joint_state: publisher(node, &opts.rig, has(Role::JointState))?,
            wrench: publisher(node, &opts.rig, has(Role::Wrench))?,
            tcp_pose: publisher(node, &opts.rig, has(Role::TcpPose))?,
            tcp_displacement: publisher(node, &opts.rig, has(Role::TcpDisplacement))?,
            events: publisher(node, &opts.rig, has(Role::Events))?,
        })
    }

    /// Publishes a sample on its role's service; `Ok(false)` if a subscriber had no room for it.
    fn send(&self, sample: LiveSample) -> Result<bool> {
        fn on<T: LivePayload>(p: &Option<Publisher<Ipc, T, ()>>, s: T) -> Result<bool> {
            match p {
                Some(p) => Ok(p.send_copy(s).is_ok()),
                None => Err(ipc_error(format!("publish on {}", T::ROLE), "no publisher")),
            }
        }
        match sample {
            LiveSample::JointState(s) => on(&self.joint_state, s),
            LiveSample::Wrench(s) => on(&self.wrench, s),
            LiveSample::TcpPose(s) => on(&self.tcp_pose, s),
            LiveSample::TcpDisplacement(s) => on(&self.tcp_displacement, s),
            LiveSample::Event(s) => on(&self.events, s),
        }
    }
}

/// The bridge's own notes (restarts, lost publishers) as trial events, numbered apart from bridged
/// events. Only the bridge's loop publishes them: this publisher may block up to 100 ms.
struct Notes {
    publisher: Publisher<Ipc, TrialEventSample, ()>,
    sequence: u64,
}

impl Notes {
    fn open(node: &iceoryx2::node::Node<Ipc>, rig: &str) -> Result<Self> {
        let mut settings = ServiceSettings::for_role(Role::Events);
        settings.publisher_max_block = Some(Duration::from_millis(100));
        let service = open_service::<_, TrialEventSample>(node, rig, &settings)?;
        Ok(Self {
            publisher: create_publisher(&service, &settings)?,
            sequence: 0,
        })
    }

    /// A trial event with a note from the bridge itself, and the same on stderr.
    fn note(&mut self, text: String) {
        eprintln!("ros2: {text}");
        let event = TrialEventSample {
            stamp_ns: now_ns(),
            sequence: self.sequence,
            posture_index: -1,
            note: FixedString::truncated(&format!("ros2: {text}")),
            ..TrialEventSample::default()
        };
        self.sequence += 1;
        if let Err(e) = self.publisher.send_copy(event) {
            eprintln!("ros2: could not publish the note as a trial event: {e:?}");
        }
    }
}

impl LiveSample {
    fn set_sequence(&mut self, sequence: u64) {
        match self {
            LiveSample::JointState(s) => s.sequence = sequence,
            LiveSample::Wrench(s) => s.sequence = sequence,
            LiveSample::TcpPose(s) => s.sequence = sequence,
            LiveSample::TcpDisplacement(s) => s.sequence = sequence,
            LiveSample::Event(s) => s.sequence = sequence,
        }
    }
}

/// A publisher of a bridged topic, as discovery describes it.
#[derive(Debug, Clone, PartialEq, Eq)]
struct Writer {
    guid: GUID,
    type_name: String,
    reliability: Reliability,
}

/// One bridged role as the bridge's loop sees it: its topic, its reader and the publishers
/// discovery reports. What happens to its samples is its [`Flow`], `core.flows[self.flow]`.
struct Channel {
    role: Role,
    topic_name: String,
    ros_type: String,
    dds_topic: String,
    dds_type: String,
    topic: rustdds::Topic,
    flow: usize,
    reader: Option<SimpleDataReader<CdrBytes, CdrBytesAdapter>>,
    reliability: Option<Reliability>,
    writers: Vec<Writer>,
    warned_types: Vec<GUID>,
    published_at_status: u64,
}

/// A role's samples from DDS to the rig's service: decoding, numbering, counters.
struct Flow {
    decoder: Decoder,
    sequencer: Sequencer,
    stats: TopicStats,
    latencies: Latencies,
}

/// What the bridge's loop and RustDDS's event loop share. A best-effort reader hands each sample to
/// its listener on the event loop's thread, which publishes it at once: no cache, no notification
/// and no wait for the loop's tick. Reliable readers keep RustDDS's cache, which puts repaired
/// samples back in order, and are drained by the loop.
struct Core {
    flows: Vec<Flow>,
    publishers: Publishers,
    /// Notes for the loop to publish (the listener must not block on them).
    notes: Vec<String>,
    /// An error that ends the bridge, for the loop to return.
    fatal: Option<AcquireError>,
    /// Set at the stop: what arrives later is not the bridge's any more, as before a reader exists.
    closed: bool,
}

/// One DDS sample, however it was taken.
struct Taken<'a> {
    writer: WriterId,
    dds_sequence: i64,
    received_ns: u64,
    payload: &'a [u8],
}

impl Core {
    fn lock(core: &Mutex<Core>) -> MutexGuard<'_, Core> {
        // A panic while holding it would already have ended the bridge; the counters stay usable.
        core.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// Decodes, numbers and publishes one sample of `flow`; a fatal error is kept for the loop.
    fn take(&mut self, flow: usize, sample: Taken<'_>) {
        if self.closed {
            return;
        }
        let Core {
            flows,
            publishers,
            notes,
            fatal,
            ..
        } = self;
        if let Err(e) = flows[flow].take(sample, publishers, notes) {
            fatal.get_or_insert(e);
        }
    }
}

impl Flow {
    fn take(&mut self, sample: Taken<'_>, publishers: &Publishers, notes: &mut Vec<String>) -> Result<()> {
        self.stats.received += 1;
        let Taken {
            writer,
            dds_sequence,
            received_ns,
            payload,
        } = sample;
        match self.decoder.decode(payload, 0) {
            Ok(Decoded::Sample(mut live)) => match self.sequencer.accept(writer, dds_sequence, true) {
                Step::Stale => self.stats.out_of_order += 1,
                Step::Publish {
                    sequence,
                    lost,
                    restart,
                } => {
                    self.stats.sequence_gaps += lost;
                    if restart {
                        self.stats.restarts += 1;
                        notes.push(format!(
                            "a new publisher took over {} (driver restart); numbering goes on",
                            self.stats.topic
                        ));
                    }
                    live.set_sequence(sequence);
                    if publishers.send(live)? {
                        self.stats.published += 1;
                    } else {
                        self.stats.publish_failed += 1;
                    }
                    self.latencies
                        .record(Duration::from_nanos(now_ns().saturating_sub(received_ns)));
                }
            },
            Ok(Decoded::NotForUs) => {
                self.stats.not_for_us += 1;
                match self.sequencer.accept(writer, dds_sequence, false) {
                    Step::Publish { lost, .. } => self.stats.sequence_gaps += lost,
                    Step::Stale => self.stats.out_of_order += 1,
                }
            }
            Err(e) if is_fatal(&e) => return Err(e),
            Err(e) => {
                if self.stats.bad_samples == 0 {
                    eprintln!(
                        "ros2: a sample on {} does not decode as {}: {e} (counted and skipped)",
                        self.stats.topic, self.stats.ros_type
                    );
                }
                self.stats.bad_samples += 1;
                self.stats.last_bad = Some(e.to_string());
                if let Step::Publish { lost, .. } = self.sequencer.accept(writer, dds_sequence, false) {
                    self.stats.sequence_gaps += lost;
                    self.sequencer.skip_one();
                }
            }
        }
        Ok(())
    }

    /// A sample the reader's cache could not hand over (the adapter cannot fail, so this is the
    /// cache itself): counted, and a hole in the numbers.
    fn lost_in_cache(&mut self, e: impl std::fmt::Display) {
        self.stats.received += 1;
        self.stats.bad_samples += 1;
        self.stats.last_bad = Some(e.to_string());
        self.sequencer.skip_one();
    }
}

/// The last [`LATENCY_WINDOW`] latencies of a topic, for their median.
#[derive(Debug, Default)]
struct Latencies {
    ns: Vec<u32>,
    next: usize,
}

impl Latencies {
    fn record(&mut self, elapsed: Duration) {
        let ns = u32::try_from(elapsed.as_nanos()).unwrap_or(u32::MAX);
        if self.ns.len() < LATENCY_WINDOW {
            self.ns.push(ns);
        } else {
            self.ns[self.next] = ns;
        }
        self.next = (self.next + 1) % LATENCY_WINDOW;
    }

    fn median_us(&self) -> Option<f64> {
        if self.ns.is_empty() {
            return None;
        }
        let mut sorted = self.ns.clone();
        let mid = sorted.len() / 2;
        let (_, median, _) = sorted.select_nth_unstable(mid);
        Some(f64::from(*median) * 1e-3)
    }
}

impl Channel {
    /// Creates (or replaces) the reader with `reliability`: a best-effort one hands its samples to
    /// the flow as they arrive, a reliable one keeps them for [`Channel::drain`].
    fn open_reader(
        &mut self,
        subscriber: &Subscriber,
        reliability: Reliability,
        core: &Arc<Mutex<Core>>,
    ) -> Result<()> {
        let qos = Some(dds::qos(reliability, READER_DEPTH));
        let reader = match reliability {
            Reliability::Reliable => {
                subscriber.create_simple_datareader_no_key::<CdrBytes, CdrBytesAdapter>(&self.topic, qos)
            }
            Reliability::BestEffort => {
                let (core, flow) = (Arc::clone(core), self.flow);
                let listener: SampleListener = Box::new(move |s: ReceivedSample<'_>| {
                    let sample = Taken {
                        writer: s.writer_guid.to_bytes(),
                        dds_sequence: i64::from(s.sequence_number),
                        received_ns: rtps_ns(s.receive_timestamp),
                        payload: s.serialized_payload,
                    };
                    Core::lock(&core).take(flow, sample);
                });
                subscriber.create_simple_datareader_no_key_with_listener::<CdrBytes, CdrBytesAdapter>(
                    &self.topic,
                    qos,
                    listener,
                )
            }
        }
        .map_err(|e| dds_error(format!("create a reader on {}", self.topic_name), e))?;
        self.reader = Some(reader);
        self.reliability = Some(reliability);
        Core::lock(core).flows[self.flow].stats.qos = Some(reliability.as_str().to_owned());
        Ok(())
    }

    /// Whether the loop has samples of this channel to take.
    fn drains(&self) -> bool {
        self.reader.is_some() && self.reliability == Some(Reliability::Reliable)
    }

    /// Takes every sample a reliable reader holds, publishing what decodes.
    fn drain(&self, core: &mut Core) {
        let (Some(reader), Some(Reliability::Reliable)) = (&self.reader, self.reliability) else {
            return;
        };
        loop {
            match reader.try_take_one() {
                Ok(Some(change)) => {
                    let (writer, dds_sequence) = (change.writer_guid.to_bytes(), change.sequence_number);
                    let received_ns = rtps_ns(change.receive_instant);
                    let payload = change.into_value();
                    let sample = Taken {
                        writer,
                        dds_sequence: i64::from(dds_sequence),
                        received_ns,
                        payload: &payload.0,
                    };
                    core.take(self.flow, sample);
                }
                Ok(None) => return,
                Err(e) => {
                    // Try again at the next tick rather than spin.
                    core.flows[self.flow].lost_in_cache(e);
                    return;
                }
            }
        }
    }

    /// Compares discovery's publishers of this topic with the last look; prints what changed and
    /// creates or adapts the reader.
    fn rediscover(
        &mut self,
        found: Vec<Writer>,
        qos: QosChoice,
        subscriber: &Subscriber,
        notes: &mut Notes,
        core: &Arc<Mutex<Core>>,
    ) -> Result<()> {
        for w in found
            .iter()
            .filter(|w| !self.writers.iter().any(|o| o.guid == w.guid))
        {
            if w.type_name != self.dds_type {
                if !self.warned_types.contains(&w.guid) {
                    self.warned_types.push(w.guid);
                    eprintln!(
                        "ros2: a publisher on {} offers type {} but {} needs {}: it is not bridged",
                        self.topic_name,
                        dds::ros_type_of(&w.type_name).unwrap_or_else(|| w.type_name.clone()),
                        self.role,
                        self.ros_type
                    );
                }
                continue;
            }
            eprintln!(
                "ros2: publisher {} on {} ({}, {})",
                guid_text(&w.guid),
                self.topic_name,
                self.ros_type,
                w.reliability
            );
        }
        for w in self
            .writers
            .iter()
            .filter(|o| !found.iter().any(|w| w.guid == o.guid))
        {
            Core::lock(core).flows[self.flow]
                .sequencer
                .forget(&w.guid.to_bytes());
            if w.type_name == self.dds_type {
                eprintln!(
                    "ros2: publisher {} on {} is gone",
                    guid_text(&w.guid),
                    self.topic_name
                );
            }
        }
        let ours: Vec<Reliability> = found
            .iter()
            .filter(|w| w.type_name == self.dds_type)
            .map(|w| w.reliability)
            .collect();
        let had = self
            .writers
            .iter()
            .filter(|w| w.type_name == self.dds_type)
            .count();
        if had > 0 && ours.is_empty() {
            notes.note(format!(
                "no publisher on {} any more; waiting for it to come back",
                self.topic_name
            ));
        }
        Core::lock(core).flows[self.flow].stats.publishers = ours.len();
        self.writers = found;

        let wanted = match qos {
            QosChoice::Fixed(r) => Some(r),
            QosChoice::Auto if ours.is_empty() => None,
            QosChoice::Auto if ours.iter().all(|r| *r == Reliability::Reliable) => {
                // Once best effort, stay so: switching back would lose what the new reader misses.
                match self.reliability {
                    Some(Reliability::BestEffort) => Some(Reliability::BestEffort),
                    _ => Some(Reliability::Reliable),
                }
            }
            QosChoice::Auto => Some(Reliability::BestEffort),
        };
        if let Some(wanted) = wanted.filter(|w| self.reliability != Some(*w)) {
            if self.reliability.is_some() {
                eprintln!(
                    "ros2: a best-effort publisher joined {}: its reader is now best effort",
                    self.topic_name
                );
            }
            self.open_reader(subscriber, wanted, core)?;
        }
        Ok(())
    }
}

/// An RTPS timestamp (seconds and 2⁻³² fractions since the Unix epoch) in ns since the epoch.
fn rtps_ns(t: rustdds::Timestamp) -> u64 {
    let ticks = t.to_ticks();
    (ticks >> 32) * 1_000_000_000 + (((ticks & 0xffff_ffff) * 1_000_000_000) >> 32)
}

fn guid_text(guid: &GUID) -> String {
    guid.to_bytes().iter().map(|b| format!("{b:02x}")).collect()
}

fn dds_error(operation: impl Into<String>, e: impl std::fmt::Display) -> AcquireError {
    AcquireError::Dds {
        operation: operation.into(),
        message: e.to_string(),
    }
}

/// The publishers of every user topic discovery knows, by DDS topic name.
fn discovered(participant: &DomainParticipant) -> Vec<(String, Writer)> {
    participant
        .discovered_writers()
        .into_iter()
        .map(|d| {
            let t = d.publication_topic_data;
            (
                t.topic_name,
                Writer {
                    guid: t.key,
                    type_name: t.type_name,
                    reliability: Reliability::of(t.reliability),
                },
            )
        })
        .collect()
}

/// Runs the bridge until `stop` is set (or `--duration` elapses).
pub fn run_bridge(opts: &Ros2Options, stop: &StopFlag) -> Result<Ros2Report> {
    let node = NodeBuilder::new()
        .create::<Ipc>()
        .map_err(|e| ipc_error("create node", e))?;
    let mut notes = Notes::open(&node, &opts.rig)?;

    let participant = opts.discovery.participant_coalescing(RECEIVE_COALESCING)?;
    let subscriber = participant
        .create_subscriber(&dds::qos(Reliability::BestEffort, READER_DEPTH))
        .map_err(|e| dds_error("create a subscriber", e))?;
    let mut channels = Vec::new();
    let mut flows = Vec::new();
    for bridged in &opts.topics {
        let tf = (bridged.role == Role::TcpPose).then(|| opts.tf.clone()).flatten();
        let decoder = Decoder::new(bridged.role, tf, opts.joints.clone())?;
        let ros_type = decoder.ros_type();
        let dds_topic = dds::topic_name(&bridged.topic)?;
        let dds_type = dds::type_name(ros_type)?;
        let topic = participant
            .create_topic(
                dds_topic.clone(),
                dds_type.clone(),
                &dds::qos(Reliability::BestEffort, READER_DEPTH),
                TopicKind::NoKey,
            )
            .map_err(|e| dds_error(format!("create topic {}", bridged.topic), e))?;
        channels.push(Channel {
            role: bridged.role,
            topic_name: bridged.topic.clone(),
            ros_type: ros_type.to_owned(),
            dds_topic,
            dds_type,
            topic,
            flow: flows.len(),
            reader: None,
            reliability: None,
            writers: Vec::new(),
            warned_types: Vec::new(),
            published_at_status: 0,
        });
        flows.push(Flow {
            decoder,
            sequencer: Sequencer::default(),
            stats: TopicStats {
                role: bridged.role.name().to_owned(),
                topic: bridged.topic.clone(),
                ros_type: ros_type.to_owned(),
                ..TopicStats::default()
            },
            latencies: Latencies::default(),
        });
        eprintln!(
            "ros2: {} ({}) → {}",
            bridged.topic,
            ros_type,
            bridged.role.service_name(&opts.rig)?
        );
    }
    let core = Arc::new(Mutex::new(Core {
        flows,
        publishers: Publishers::open(&node, opts)?,
        notes: Vec::new(),
        fatal: None,
        closed: false,
    }));
    if let QosChoice::Fixed(r) = opts.qos {
        for channel in &mut channels {
            channel.open_reader(&subscriber, r, &core)?;
        }
    }
    eprintln!("ros2: {}", opts.discovery.describe());

    let began = Instant::now();
    let mut next_discovery = Instant::now();
    let mut next_status = Instant::now() + opts.status_interval;
    let mut last_status = Instant::now();
    let redraw = opts.status == StatusMode::Text && std::io::stderr().is_terminal();
    let stats = |core: &Core, elapsed: Duration| Ros2Stats {
        elapsed_s: elapsed.as_secs_f64(),
        topics: core
            .flows
            .iter()
            .map(|f| TopicStats {
                latency_median_us: f.latencies.median_us(),
                ..f.stats.clone()
            })
            .collect(),
    };
    while stop.is_running() {
        if opts.duration.is_some_and(|d| began.elapsed() >= d) {
            stop.stop(StopReason::Duration);
            break;
        }
        let tick = Instant::now();
        let pending = {
            let mut core = Core::lock(&core);
            for channel in &channels {
                channel.drain(&mut core);
            }
            if let Some(e) = core.fatal.take() {
                return Err(e);
            }
            std::mem::take(&mut core.notes)
        };
        for text in pending {
            notes.note(text);
        }
        let period = if channels.iter().any(Channel::drains) {
            TICK
        } else {
            IDLE_TICK
        };
        std::thread::sleep(period.saturating_sub(tick.elapsed()));
        let now = Instant::now();
        if now >= next_discovery {
            let all = discovered(&participant);
            for channel in &mut channels {
                let found = all
                    .iter()
                    .filter(|(topic, _)| *topic == channel.dds_topic)
                    .map(|(_, w)| w.clone())
                    .collect();
                channel.rediscover(found, opts.qos, &subscriber, &mut notes, &core)?;
            }
            next_discovery = now + DISCOVERY_INTERVAL;
        }
        if now >= next_status {
            let interval = now.duration_since(last_status).as_secs_f64().max(1e-9);
            let snapshot = {
                let mut core = Core::lock(&core);
                for channel in &mut channels {
                    let stats = &mut core.flows[channel.flow].stats;
                    stats.rate_hz = (stats.published - channel.published_at_status) as f64 / interval;
                    channel.published_at_status = stats.published;
                }
                stats(&core, began.elapsed())
            };
            match opts.status {
                StatusMode::Text if redraw => eprint!("\r\x1b[2K{}", snapshot.status_line()),
                StatusMode::Text => eprintln!("{}", snapshot.status_line()),
                StatusMode::Json => match serde_json::to_string(&snapshot) {
                    Ok(line) => eprintln!("{line}"),
                    Err(e) => eprintln!("ros2: status: {e}"),
                },
                StatusMode::Off => {}
            }
            last_status = now;
            next_status = now + opts.status_interval;
        }
    }
    // What arrived before the stop is still published; what arrives after is not the bridge's.
    let report = {
        let mut core = Core::lock(&core);
        for channel in &channels {
            channel.drain(&mut core);
        }
        core.closed = true;
        if let Some(e) = core.fatal.take() {
            return Err(e);
        }
        stats(&core, began.elapsed())
    };
    if redraw {
        eprintln!();
    }
    Ok(Ros2Report {
        stop_reason: stop.reason(),
        stats: report,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rtps_stamps_convert_to_ns_and_latencies_give_their_median() {
        let t = rustdds::Timestamp::from_ticks((5 << 32) + (1 << 31));
        assert_eq!(rtps_ns(t), 5_500_000_000);
        let mut l = Latencies::default();
        assert_eq!(l.median_us(), None);
        for us in [9, 1, 5] {
            l.record(Duration::from_micros(us));
        }
        assert_eq!(l.median_us(), Some(5.0));
        // The window keeps the last LATENCY_WINDOW only.
        for _ in 0..LATENCY_WINDOW {
            l.record(Duration::from_micros(2));
        }
        assert_eq!(l.median_us(), Some(2.0));
    }

    #[test]
    fn the_status_line_names_what_is_missing_and_lost() {
        let stats = Ros2Stats {
            elapsed_s: 3.0,
            topics: vec![
                TopicStats {
                    role: "wrench".into(),
                    published: 7000,
                    rate_hz: 7000.0,
                    publishers: 1,
                    sequence_gaps: 4,
                    bad_samples: 2,
                    ..TopicStats::default()
                },
                TopicStats {
                    role: "tcp_pose".into(),
                    ..TopicStats::default()
                },
            ],
        };
        let line = stats.status_line();
        assert!(
            line.contains("wrench 7000 Hz 7000 samples gaps 4 bad 2"),
            "{line}"
        );
        assert!(
            line.contains("tcp_pose 0 Hz 0 samples gaps 0 (no publisher)"),
            "{line}"
        );
    }
}
