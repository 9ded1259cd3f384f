//! The receive thread: drains the rig's iceoryx2 subscribers, counts sequence gaps per publisher,
//! encodes samples as CDR and queues them for the write thread.
//!
//! It never waits on the disk for long. When the queue is full it stops taking samples, so they wait
//! in the subscribers' shared-memory buffers (sized for a 2 s stall, see
//! [`nullstiff_schemas::service`]); if the queue is still full after `max_queue_wait`, it takes them
//! anyway and counts each one as dropped, so that a slow disk shows as counted losses in the
//! recorder rather than as a blocked or failing rig driver.

use std::sync::atomic::Ordering;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use iceoryx2::node::Node;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::{NodeBuilder, SignalHandlingMode, ipc};
use iceoryx2::service::port_factory::PortFactory as _;
use nullstiff_schemas::Role;
use nullstiff_schemas::live::{
    JointStateSample, LivePayload, TcpDisplacementSample, TcpPoseSample, TrialEventSample, WrenchSample,
};
use nullstiff_schemas::ros::{ToRos, encode_into};
use nullstiff_schemas::service::{
    ServiceSettings, create_subscriber, nominal_rate_hz, open_existing_service, open_service,
};

use crate::error::{Result, ipc_error};
use crate::record::options::ReceiveOptions;
use crate::record::queue::{Batch, BatchQueue};
use crate::record::stats::{Counters, TopicCounters};
use crate::stop::{StopFlag, StopReason};

/// Most samples taken from one subscriber per round, so that one busy topic cannot starve the rest.
const ROUND_LIMIT: usize = 512;
/// Sleep after every round that left no subscriber with more waiting (and the queue with room): far
/// below the subscribers' stall budget, and a lab-rate recording then wakes every 2 ms rather than once
/// per sample or two.
const IDLE_SLEEP: Duration = Duration::from_millis(2);
/// In a burst the receive clock is read for every this many samples (it costs as much as taking one),
/// so a `log_time` is at most this many takes (some 10 µs) earlier than the take itself.
const CLOCK_EVERY: usize = 32;
/// A batch is queued when it holds this many messages...
const PUSH_MESSAGES: usize = 1024;
/// ... or is this old, so the write thread wakes up rarely (it costs CPU at lab rates).
const PUSH_AGE: Duration = Duration::from_millis(10);
/// Publishers remembered per topic for gap accounting.
const MAX_TRACKED_PUBLISHERS: usize = 16;

/// Nanoseconds since the Unix epoch.
pub fn now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0)
}

/// A live payload the recorder can write.
trait Recordable: LivePayload + ToRos {
    /// Whether the sensor flagged this sample.
    fn flagged(&self) -> bool {
        false
    }
}
impl Recordable for JointStateSample {}
impl Recordable for TcpPoseSample {}
impl Recordable for TcpDisplacementSample {}
impl Recordable for TrialEventSample {}
impl Recordable for WrenchSample {
    fn flagged(&self) -> bool {
        self.is_flagged()
    }
}

#[derive(Debug, Clone, Copy)]
struct Track {
    publisher: u128,
    next: u64,
}

/// Sequence accounting of one topic, per publisher.
///
/// Several publishers may share a service (the rig driver and `acquire mark` on the events service),
/// each with its own numbering, so gaps are counted per publisher. A publisher that appears with a
/// sequence number past where an earlier publisher of the topic stopped is taken as that publisher
/// restarted (a driver that keeps its counter): the numbers in between are a gap. A restarted
/// publisher that counts from 0 again leaves no measurable gap; it is still counted as a joined
/// publisher.
#[derive(Debug, Default)]
pub(crate) struct Tracks {
    tracks: Vec<Track>,
    seen_any: bool,
}

impl Tracks {
    /// Accounts one sample; returns the gap it reveals.
    pub(crate) fn observe(&mut self, publisher: u128, sequence: u64, counters: &TopicCounters) -> u64 {
        let mut gap = 0;
        if let Some(track) = self.tracks.iter_mut().find(|t| t.publisher == publisher) {
            if sequence >= track.next {
                gap = sequence - track.next;
                track.next = sequence + 1;
            } else {
                counters.out_of_order.fetch_add(1, Ordering::Relaxed);
            }
        } else {
            if self.seen_any {
                counters.publishers_joined.fetch_add(1, Ordering::Relaxed);
                let continued = (self.tracks.iter().enumerate())
                    .filter(|(_, t)| t.next <= sequence)
                    .max_by_key(|(_, t)| t.next)
                    .map(|(i, _)| i);
                if let Some(i) = continued {
                    gap = sequence - self.tracks[i].next;
                    self.tracks.remove(i);
                }
            }
            if self.tracks.len() >= MAX_TRACKED_PUBLISHERS {
                self.tracks.remove(0);
            }
            self.tracks.push(Track {
                publisher,
                next: sequence + 1,
            });
            self.seen_any = true;
        }
        if gap > 0 {
            counters.sequence_gaps.fetch_add(gap, Ordering::Relaxed);
        }
        gap
    }
}

/// What one round of polling may do.
struct Round<'a> {
    batch: &'a mut Batch,
    /// Samples that may still be queued this round.
    room: usize,
    /// Take samples even without room, counting them as dropped.
    drop_excess: bool,
}

trait Input {
    /// Takes up to [`ROUND_LIMIT`] samples; returns how many it took.
    fn poll(&mut self, round: &mut Round<'_>, counters: &Counters) -> Result<usize>;
}

struct TopicInput<T: Recordable> {
    index: u16,
    subscriber: Subscriber<ipc::Service, T, ()>,
    tracks: Tracks,
    warned_invalid: bool,
}

impl<T: Recordable> Input for TopicInput<T> {
    fn poll(&mut self, round: &mut Round<'_>, counters: &Counters) -> Result<usize> {
        let Some(topic) = counters.topics.get(usize::from(self.index)) else {
            return Ok(0);
        };
        let c = &topic.counters;
        let (mut taken, mut log_ns) = (0, 0);
        while taken < ROUND_LIMIT && (round.room > 0 || round.drop_excess) {
            let sample = match self.subscriber.receive() {
                Ok(Some(sample)) => sample,
                Ok(None) => break,
                Err(e) => return Err(ipc_error(format!("receive on {}", T::ROLE), e)),
            };
            if taken % CLOCK_EVERY == 0 {
                log_ns = now_ns();
            }
            // Copied out of shared memory once, since the publisher (maybe a foreign process) can
            // still write it: the checks in `to_ros` and the encoding then see the same values.
            let payload = sample.payload().snapshot();
            let origin = sample.origin().value();
            taken += 1;
            c.arrived.fetch_add(1, Ordering::Relaxed);
            self.tracks.observe(origin, payload.sequence(), c);
            if payload.flagged() {
                c.flagged.fetch_add(1, Ordering::Relaxed);
            }
            if round.room == 0 {
                c.dropped.fetch_add(1, Ordering::Relaxed);
                continue;
            }
            // MCAP sequence numbers are 32 bits; gaps were counted on all 64 above.
            let encoded = round.batch.push_with(
                self.index,
                payload.stamp_ns(),
                log_ns,
                payload.sequence() as u32,
                |data| payload.to_ros().and_then(|msg| encode_into(&msg, data)),
            );
            match encoded {
                Ok(()) => round.room -= 1,
                Err(e) => {
                    c.dropped.fetch_add(1, Ordering::Relaxed);
                    if !self.warned_invalid {
                        self.warned_invalid = true;
                        eprintln!(
                            "warning: {}: dropping a sample with invalid contents (counted as dropped): {e}",
                            T::ROLE
                        );
                    }
                }
            }
        }
        Ok(taken)
    }
}

fn open_input<T: Recordable>(
    node: &Node<ipc::Service>,
    rig: &str,
    index: u16,
    rate_hz: f64,
) -> Result<Box<dyn Input>> {
    // Never below the nominal buffer, which every nullstiff publisher asks for when it opens the
    // service: a recorder that starts first with a low declared rate must not lock the rig out.
    let settings = ServiceSettings::for_role_at(T::ROLE, rate_hz.max(nominal_rate_hz(T::ROLE)));
    let service = match open_service::<_, T>(node, rig, &settings) {
        Ok(service) => service,
        // A publisher created it with smaller buffers (or other limits) than this rate needs: record
        // with what it has, and say what that means, rather than not at all.
        Err(wanted) => open_existing_service::<_, T>(node, rig).map_err(|_| wanted)?,
    };
    let buffer = service.static_config().subscriber_max_buffer_size();
    if buffer < settings.subscriber_max_buffer_size {
        eprintln!(
            "warning: {}: its publisher created the service with a {buffer}-sample buffer, {:.2} s at \
             {rate_hz} Hz (2 s wanted); a longer stall of the recorder loses samples (counted as gaps). \
             Start `acquire record` before the rig to get the full buffer.",
            T::ROLE,
            buffer as f64 / rate_hz.max(1e-9),
        );
    }
    let subscriber = create_subscriber(&service, &settings)?;
    Ok(Box::new(TopicInput {
        index,
        subscriber,
        tracks: Tracks::default(),
        warned_invalid: false,
    }))
}

/// The node and the subscribers it owns.
type Inputs = (Node<ipc::Service>, Vec<Box<dyn Input>>);

/// Receives until `stop` stops, then takes what the subscribers still hold and closes the queue.
///
/// `ready` is called once the subscribers exist (with the error if they could not be created), so the
/// caller can fail before it reports that recording started.
pub(crate) fn receive_loop(
    opts: &ReceiveOptions,
    roles: &[Role],
    queue: &BatchQueue,
    counters: &Counters,
    stop: &StopFlag,
    ready: impl FnOnce(Result<()>),
) -> Result<()> {
    let setup = || -> Result<Inputs> {
        let node = NodeBuilder::new()
            // The recorder handles SIGINT/SIGTERM itself (to finish the file).
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(|e| ipc_error("create node", e))?;
        let mut inputs = Vec::with_capacity(roles.len());
        for (i, &role) in roles.iter().enumerate() {
            let (rig, index, rate) = (opts.rig.as_str(), i as u16, opts.rate_hz(role));
            let input = match role {
                Role::JointState => open_input::<JointStateSample>(&node, rig, index, rate)?,
                Role::Wrench => open_input::<WrenchSample>(&node, rig, index, rate)?,
                Role::TcpPose => open_input::<TcpPoseSample>(&node, rig, index, rate)?,
                Role::TcpDisplacement => open_input::<TcpDisplacementSample>(&node, rig, index, rate)?,
                Role::Events => open_input::<TrialEventSample>(&node, rig, index, rate)?,
                Role::RecorderStats => continue,
            };
            inputs.push(input);
        }
        Ok((node, inputs))
    };
    let (_node, mut inputs) = match setup() {
        Ok(ok) => {
            ready(Ok(()));
            ok
        }
        Err(e) => {
            // The caller reports it; this thread just ends.
            ready(Err(e));
            queue.close();
            return Ok(());
        }
    };

    let result = (|| -> Result<()> {
        let mut full_since: Option<Instant> = None;
        let mut stopping_since: Option<Instant> = None;
        let mut batch = queue.take_empty();
        let mut batch_since = Instant::now();
        loop {
            let stopping = !stop.is_running();
            if stopping && stopping_since.is_none() {
                stopping_since = Some(Instant::now());
            }
            let room = queue.free().saturating_sub(batch.len());
            let drop_excess = match (room, full_since) {
                (0, None) => {
                    full_since = Some(Instant::now());
                    opts.max_queue_wait.is_zero()
                }
                (0, Some(since)) => since.elapsed() >= opts.max_queue_wait,
                _ => {
                    full_since = None;
                    false
                }
            };
            let mut round = Round {
                batch: &mut batch,
                room,
                drop_excess,
            };
            let (mut taken, mut more_waiting) = (0, false);
            for input in &mut inputs {
                let n = input.poll(&mut round, counters)?;
                taken += n;
                more_waiting |= n == ROUND_LIMIT;
            }
            // Stopped by the queue's room rather than by empty subscribers: look again at once (a
            // full queue then drops and counts after `max_queue_wait`, instead of the sleep hiding
            // an overload behind a publisher that waits).
            more_waiting |= taken > 0 && round.room == 0 && !round.drop_excess;
            // Whoever came first may have used up the room: start the next round with the next
            // topic, so a short queue cannot starve the last one (its publisher would then see a
            // subscriber that never takes anything).
            inputs.rotate_left(1);
            let due = batch.len() >= PUSH_MESSAGES
                || batch_since.elapsed() >= PUSH_AGE
                || stopping_since.is_some()
                || round_room_exhausted(room, taken);
            if batch.is_empty() {
                batch_since = Instant::now();
            } else if due {
                push(queue, std::mem::replace(&mut batch, queue.take_empty()), counters);
                batch_since = Instant::now();
            }
            if let Some(since) = stopping_since {
                // Take what the publishers had sent before the stop, within a bound: a publisher that
                // keeps sending must not keep the recorder alive.
                let drained = taken == 0 && room > 0;
                if drained || since.elapsed() > Duration::from_secs(2) {
                    return Ok(());
                }
            }
            if !more_waiting {
                std::thread::sleep(IDLE_SLEEP);
            }
        }
    })();
    if result.is_err() {
        // The write thread finishes the file and the caller stops watching; the error goes up.
        stop.stop(StopReason::ReceiveFailed);
    }
    queue.close();
    result
}

/// Whether the queue's free space is used up by what is pending (so it must go now).
fn round_room_exhausted(room: usize, taken: usize) -> bool {
    room <= taken
}

fn push(queue: &BatchQueue, batch: Batch, counters: &Counters) {
    if let Err(batch) = queue.push(batch) {
        // Cannot happen with one producer that sizes batches by the free space; count rather than
        // lose silently.
        for entry in &batch.entries {
            if let Some(t) = counters.topics.get(usize::from(entry.topic)) {
                t.counters.dropped.fetch_add(1, Ordering::Relaxed);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gaps_are_counted_per_publisher_and_across_restarts() {
        let c = TopicCounters::default();
        let mut t = Tracks::default();
        // The recording may start mid-stream: no gap before the first sample.
        assert_eq!(t.observe(1, 10, &c), 0);
        assert_eq!(t.observe(1, 11, &c), 0);
        assert_eq!(t.observe(1, 14, &c), 2);
        // A second publisher on the same topic (acquire mark) numbers from 0: not a gap.
        assert_eq!(t.observe(2, 0, &c), 0);
        assert_eq!(t.observe(1, 15, &c), 0);
        // Publisher 1 restarts as publisher 3 and keeps its numbering: 16..=19 are missing.
        assert_eq!(t.observe(3, 20, &c), 4);
        assert_eq!(t.observe(3, 21, &c), 0);
        assert_eq!(t.observe(3, 21, &c), 0, "a duplicate is not a gap");
        assert_eq!(c.sequence_gaps.load(Ordering::Relaxed), 6);
        assert_eq!(c.publishers_joined.load(Ordering::Relaxed), 2);
        assert_eq!(c.out_of_order.load(Ordering::Relaxed), 1);
    }
}
