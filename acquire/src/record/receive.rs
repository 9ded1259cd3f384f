//! The receive thread: drains the rig's iceoryx2 subscribers, counts sequence gaps per publisher,
//! encodes samples as CDR and queues them for the write thread.
//!
//! It never waits on the disk for long. When the queue is full it stops taking samples, so they wait
//! in the subscribers' shared-memory buffers (sized for a 2 s stall, see
//! [`nullstiff_schemas::service`]); if the queue is still full after `max_queue_wait`, it takes them
//! anyway and counts each one as dropped, so that a slow disk shows as counted losses in the
//! recorder rather than as a blocked or failing rig driver.

use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use iceoryx2::node::Node;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::{NodeBuilder, SignalHandlingMode, ipc};
use iceoryx2::service::port_factory::PortFactory as _;
use nullstiff_schemas::Role;
use nullstiff_schemas::live::{
    JointStateSample, LivePayload, TcpDisplacementSample, TcpPoseSample, TrialEventSample, WrenchSample,
    now_ns,
};
use nullstiff_schemas::ros::ToRos;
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
/// Publishers remembered per topic for gap accounting before an idle one is forgotten.
const MAX_TRACKED_PUBLISHERS: usize = 16;
/// Beyond [`MAX_TRACKED_PUBLISHERS`] the table grows only while every publisher in it is active; at
/// this many (far beyond a service's publisher limit) the least recently seen goes regardless.
const HARD_MAX_TRACKED_PUBLISHERS: usize = 64;
/// A publisher seen this recently is active and is never forgotten to make room for another.
const ACTIVE_WITHIN: Duration = Duration::from_secs(1);
/// A publisher may run this much faster than its declared rate before a jump in its numbering is
/// implausible...
const JUMP_RATE_MARGIN: f64 = 2.0;
/// ... plus this long of samples, so a short silence (or a coarse clock) never looks like a jump.
const JUMP_SLACK: Duration = Duration::from_secs(1);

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
    /// The newest sequence number seen (not the next expected one, so `u64::MAX` needs no overflow).
    last: u64,
    last_seen: Instant,
}

/// Sequence accounting of one topic, per publisher.
///
/// Several publishers may share a service (the rig driver and `acquire mark` on the events service),
/// each with its own numbering, so gaps are counted per publisher. A publisher that appears with a
/// sequence number past where an earlier publisher of the topic stopped is taken as that publisher
/// restarted (a driver that keeps its counter): the numbers in between are a gap. A restarted
/// publisher that counts from 0 again leaves no measurable gap; it is still counted as a joined
/// publisher.
///
/// A jump is *implausible* when it goes backwards, or forwards by more than the publisher can have
/// sent since its previous sample: [`JUMP_RATE_MARGIN`] times the declared rate over the time between
/// them plus [`JUMP_SLACK`]. Such a jump (a corrupted or reset counter, say to 2^63) is counted in
/// `out_of_order`, not as a gap, and counting starts again from the new number, so the gaps after it
/// are still counted. A duplicate (the same number again) is out of order but changes nothing.
#[derive(Debug)]
pub(crate) struct Tracks {
    tracks: Vec<Track>,
    seen_any: bool,
    rate_hz: f64,
}

impl Tracks {
    /// Tracks for a topic published at `rate_hz`.
    pub(crate) fn new(rate_hz: f64) -> Self {
        Self {
            tracks: Vec::new(),
            seen_any: false,
            rate_hz,
        }
    }

    /// The largest forward step from `last` seen at `since` to a sample seen at `now` that is a gap
    /// rather than an implausible jump.
    fn max_plausible_step(&self, since: Instant, now: Instant) -> u64 {
        let elapsed = now.saturating_duration_since(since) + JUMP_SLACK;
        let samples = JUMP_RATE_MARGIN * self.rate_hz.max(0.0) * elapsed.as_secs_f64();
        // Float to int saturates; at least 1 so that consecutive numbers are always plausible.
        (samples as u64).max(1)
    }

    /// Accounts one sample seen at `now`; returns the gap it reveals.
    pub(crate) fn observe(
        &mut self,
        publisher: u128,
        sequence: u64,
        now: Instant,
        counters: &TopicCounters,
    ) -> u64 {
        let mut gap = 0;
        if let Some(i) = self.tracks.iter().position(|t| t.publisher == publisher) {
            let Some(track) = self.tracks.get(i).copied() else {
                return 0;
            };
            let max_step = self.max_plausible_step(track.last_seen, now);
            match sequence.checked_sub(track.last) {
                Some(step) if step > 0 && step <= max_step => gap = step - 1,
                // A duplicate, backwards, or too far ahead: count the event and count gaps from
                // the new number on.
                _ => {
                    counters.out_of_order.fetch_add(1, Ordering::Relaxed);
                }
            }
            if let Some(track) = self.tracks.get_mut(i) {
                track.last = sequence;
                track.last_seen = now;
            }
        } else {
            if self.seen_any {
                counters.publishers_joined.fetch_add(1, Ordering::Relaxed);
                let continued = (self.tracks.iter().enumerate())
                    .filter(|(_, t)| {
                        t.last < sequence && sequence - t.last <= self.max_plausible_step(t.last_seen, now)
                    })
                    .max_by_key(|(_, t)| t.last)
                    .map(|(i, t)| (i, sequence - t.last - 1));
                if let Some((i, missing)) = continued {
                    gap = missing;
                    self.tracks.remove(i);
                }
            }
            if self.tracks.len() >= MAX_TRACKED_PUBLISHERS {
                self.evict_one(now, counters);
            }
            self.tracks.push(Track {
                publisher,
                last: sequence,
                last_seen: now,
            });
            self.seen_any = true;
        }
        if gap > 0 {
            counters.sequence_gaps.fetch_add(gap, Ordering::Relaxed);
        }
        gap
    }

    /// Forgets the least recently seen publisher if it is idle (or the table is at its hard limit).
    fn evict_one(&mut self, now: Instant, counters: &TopicCounters) {
        let oldest = (self.tracks.iter().enumerate())
            .min_by_key(|(_, t)| t.last_seen)
            .map(|(i, t)| (i, now.saturating_duration_since(t.last_seen)));
        if let Some((i, idle)) = oldest
            && (idle >= ACTIVE_WITHIN || self.tracks.len() >= HARD_MAX_TRACKED_PUBLISHERS)
        {
            self.tracks.remove(i);
            counters.publishers_evicted.fetch_add(1, Ordering::Relaxed);
        }
    }
}

/// What one round of polling may do.
struct Round<'a> {
    batch: &'a mut Batch,
    /// Samples that may still be queued this round.
    room: usize,
    /// Take samples even without room, counting them as dropped.
    drop_excess: bool,
    /// When the round started: what the sequence tracking takes as the samples' arrival (a round
    /// lasts far less than the plausibility slack).
    now: Instant,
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
            self.tracks.observe(origin, payload.sequence(), round.now, c);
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
                |data| payload.encode_ros_into(data),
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
        tracks: Tracks::new(rate_hz),
        warned_invalid: false,
    }))
}

/// The node and the subscribers it owns.
type Inputs = (Node<ipc::Service>, Vec<Box<dyn Input>>);

/// Closes the queue however the receive thread ends, so the write thread always finishes (and
/// indexes) the file. A panic also stops the recording as failed: nothing fills the queue any more.
struct CloseOnExit<'a> {
    queue: &'a BatchQueue,
    stop: &'a StopFlag,
}

impl Drop for CloseOnExit<'_> {
    fn drop(&mut self) {
        if std::thread::panicking() {
            self.stop.fail(StopReason::ReceiveFailed);
        }
        self.queue.close();
    }
}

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
    let _close = CloseOnExit { queue, stop };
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
                now: Instant::now(),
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
    use crate::record::queue::Popped;

    /// Observes with the clock at `at_ms` after `t0`.
    fn at(t: &mut Tracks, t0: Instant, at_ms: u64, publisher: u128, sequence: u64, c: &TopicCounters) -> u64 {
        t.observe(publisher, sequence, t0 + Duration::from_millis(at_ms), c)
    }

    #[test]
    fn a_panicking_receive_thread_still_closes_the_queue_and_fails_the_run() {
        let (queue, stop) = (BatchQueue::new(4), StopFlag::new());
        let panicked = std::thread::scope(|s| {
            s.spawn(|| {
                let _close = CloseOnExit {
                    queue: &queue,
                    stop: &stop,
                };
                panic!("a bug in the receive thread");
            })
            .join()
            .is_err()
        });
        assert!(panicked);
        assert!(
            matches!(queue.pop(Duration::ZERO), Popped::Closed),
            "the writer finishes"
        );
        assert_eq!(stop.reason(), StopReason::ReceiveFailed);

        // Ending normally closes it too, and leaves the reason alone.
        let (queue, stop) = (BatchQueue::new(4), StopFlag::new());
        stop.stop(StopReason::Duration);
        drop(CloseOnExit {
            queue: &queue,
            stop: &stop,
        });
        assert!(matches!(queue.pop(Duration::ZERO), Popped::Closed));
        assert_eq!(stop.reason(), StopReason::Duration);
    }

    #[test]
    fn gaps_are_counted_per_publisher_and_across_restarts() {
        let c = TopicCounters::default();
        let mut t = Tracks::new(1000.0);
        let t0 = Instant::now();
        // The recording may start mid-stream: no gap before the first sample.
        assert_eq!(at(&mut t, t0, 0, 1, 10, &c), 0);
        assert_eq!(at(&mut t, t0, 1, 1, 11, &c), 0);
        assert_eq!(at(&mut t, t0, 4, 1, 14, &c), 2);
        // A second publisher on the same topic (acquire mark) numbers from 0: not a gap.
        assert_eq!(at(&mut t, t0, 4, 2, 0, &c), 0);
        assert_eq!(at(&mut t, t0, 5, 1, 15, &c), 0);
        // Publisher 1 restarts as publisher 3 and keeps its numbering: 16..=19 are missing.
        assert_eq!(at(&mut t, t0, 10, 3, 20, &c), 4);
        assert_eq!(at(&mut t, t0, 11, 3, 21, &c), 0);
        assert_eq!(at(&mut t, t0, 11, 3, 21, &c), 0, "a duplicate is not a gap");
        assert_eq!(c.sequence_gaps.load(Ordering::Relaxed), 6);
        assert_eq!(c.publishers_joined.load(Ordering::Relaxed), 2);
        assert_eq!(c.out_of_order.load(Ordering::Relaxed), 1);
    }

    #[test]
    fn a_jump_to_2_pow_63_re_baselines_and_gaps_are_still_counted() {
        let c = TopicCounters::default();
        let mut t = Tracks::new(1000.0);
        let t0 = Instant::now();
        assert_eq!(at(&mut t, t0, 0, 1, 100, &c), 0);
        assert_eq!(at(&mut t, t0, 1, 1, 1u64 << 63, &c), 0, "not a gap of 2^63");
        assert_eq!(c.out_of_order.load(Ordering::Relaxed), 1);
        assert_eq!(c.sequence_gaps.load(Ordering::Relaxed), 0);
        // Counting goes on from the new number.
        assert_eq!(at(&mut t, t0, 2, 1, (1u64 << 63) + 1, &c), 0);
        assert_eq!(at(&mut t, t0, 5, 1, (1u64 << 63) + 4, &c), 2);
        // Back down again (the counter was reset): one more event, and gaps from there.
        assert_eq!(at(&mut t, t0, 6, 1, 0, &c), 0);
        assert_eq!(at(&mut t, t0, 8, 1, 3, &c), 2);
        assert_eq!(c.out_of_order.load(Ordering::Relaxed), 2);
        assert_eq!(c.sequence_gaps.load(Ordering::Relaxed), 4);
    }

    #[test]
    fn a_long_silence_allows_a_long_gap_and_no_more() {
        let c = TopicCounters::default();
        let mut t = Tracks::new(1000.0);
        let t0 = Instant::now();
        at(&mut t, t0, 0, 1, 0, &c);
        // 10 s silent at 1 kHz: 10 000 missing is plausible (2 × 1 kHz × 11 s allows 22 000).
        assert_eq!(at(&mut t, t0, 10_000, 1, 10_001, &c), 10_000);
        // 100 000 ahead 10 ms later is not: the publisher cannot have sent them.
        assert_eq!(at(&mut t, t0, 10_010, 1, 110_001, &c), 0);
        assert_eq!(c.out_of_order.load(Ordering::Relaxed), 1);
        assert_eq!(at(&mut t, t0, 10_011, 1, 110_003, &c), 1);
        assert_eq!(c.sequence_gaps.load(Ordering::Relaxed), 10_001);
    }

    #[test]
    fn u64_max_needs_no_overflow() {
        let c = TopicCounters::default();
        let mut t = Tracks::new(1000.0);
        let t0 = Instant::now();
        assert_eq!(at(&mut t, t0, 0, 1, u64::MAX - 2, &c), 0);
        assert_eq!(at(&mut t, t0, 1, 1, u64::MAX, &c), 1);
        assert_eq!(at(&mut t, t0, 2, 1, u64::MAX, &c), 0, "a duplicate at the top");
        // Wrapping to 0 goes backwards: counted once, then counting goes on.
        assert_eq!(at(&mut t, t0, 3, 1, 0, &c), 0);
        assert_eq!(at(&mut t, t0, 4, 1, 2, &c), 1);
        // A new publisher at u64::MAX does not continue anything past the top.
        assert_eq!(at(&mut t, t0, 5, 2, u64::MAX, &c), 0);
        assert_eq!(at(&mut t, t0, 6, 3, u64::MAX, &c), 0);
        assert_eq!(c.sequence_gaps.load(Ordering::Relaxed), 2);
        assert_eq!(c.out_of_order.load(Ordering::Relaxed), 2);
    }

    #[test]
    fn a_seventeenth_publisher_never_evicts_the_active_driver() {
        let c = TopicCounters::default();
        let mut t = Tracks::new(1000.0);
        let t0 = Instant::now();
        // The driver came first, so it is the oldest entry; 15 short-lived tools (acquire mark)
        // follow, each numbering from 0.
        at(&mut t, t0, 0, 1, 0, &c);
        for tool in 0..15u64 {
            at(&mut t, t0, tool, 100 + u128::from(tool), 0, &c);
        }
        // Much later the driver still publishes; one more tool arrives.
        at(&mut t, t0, 5_000, 1, 5_000, &c);
        at(&mut t, t0, 5_001, 999, 0, &c);
        assert_eq!(
            c.publishers_evicted.load(Ordering::Relaxed),
            1,
            "one idle tool forgotten"
        );
        // The driver's gaps are still counted as its own.
        assert_eq!(at(&mut t, t0, 5_004, 1, 5_004, &c), 3);
        assert_eq!(c.sequence_gaps.load(Ordering::Relaxed), 4_999 + 3);
        assert_eq!(c.publishers_joined.load(Ordering::Relaxed), 16);

        // When all 16 are active, none is forgotten: the table grows instead.
        let c = TopicCounters::default();
        let mut t = Tracks::new(1000.0);
        // Each numbers below the others, so none is taken as another's restart.
        for p in 0..17u128 {
            at(&mut t, t0, 0, p, 10_000_000 - 1_000 * p as u64, &c);
        }
        assert_eq!(c.publishers_evicted.load(Ordering::Relaxed), 0);
        assert_eq!(t.tracks.len(), 17);
        assert_eq!(
            at(&mut t, t0, 1, 0, 10_000_002, &c),
            1,
            "the first one is still tracked"
        );
    }
}
