//! The bounded queue between the receive thread and the write thread.
//!
//! It carries batches of already-encoded messages and is bounded in *messages*, so memory stays
//! bounded by `capacity × largest message` whatever the disk does. There is one producer (the receive
//! thread), which asks for [`BatchQueue::free`] before it takes samples from iceoryx2: free space only
//! grows until its next push, so a batch sized by it always fits and the queue never has to refuse.
//! Emptied batches go back to the producer, so a steady recording allocates nothing.

use std::collections::VecDeque;
use std::sync::{Condvar, Mutex, MutexGuard};
use std::time::Duration;

/// One encoded message in a [`Batch`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Entry {
    /// Index of the topic in the recorder's topic list.
    pub topic: u16,
    /// Source stamp (ns).
    pub publish_ns: u64,
    /// Receive time (ns).
    pub log_ns: u64,
    /// The publisher's sequence number (low 32 bits, as MCAP stores it).
    pub sequence: u32,
    /// End of the message's CDR bytes in [`Batch::data`]; it starts where the previous one ends.
    pub end: usize,
}

/// Encoded messages in receive order, their bytes back to back.
#[derive(Debug, Default)]
pub struct Batch {
    /// CDR bytes of every entry.
    pub data: Vec<u8>,
    /// The messages.
    pub entries: Vec<Entry>,
}

impl Batch {
    /// Appends one message: `encode` appends its bytes to the batch's data (so they are not copied
    /// from a buffer of their own). If it fails, nothing is appended.
    pub fn push_with<E>(
        &mut self,
        topic: u16,
        publish_ns: u64,
        log_ns: u64,
        sequence: u32,
        encode: impl FnOnce(&mut Vec<u8>) -> Result<(), E>,
    ) -> Result<(), E> {
        let start = self.data.len();
        if let Err(e) = encode(&mut self.data) {
            self.data.truncate(start);
            return Err(e);
        }
        self.entries.push(Entry {
            topic,
            publish_ns,
            log_ns,
            sequence,
            end: self.data.len(),
        });
        Ok(())
    }

    /// The messages with their bytes.
    pub fn iter(&self) -> impl Iterator<Item = (&Entry, &[u8])> {
        let mut start = 0;
        self.entries.iter().map(move |e| {
            let bytes = self.data.get(start..e.end).unwrap_or_default();
            start = e.end;
            (e, bytes)
        })
    }

    /// Number of messages.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// Whether it holds no message.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    fn clear(&mut self) {
        self.data.clear();
        self.entries.clear();
    }
}

/// What [`BatchQueue::pop`] found.
#[derive(Debug)]
pub enum Popped {
    /// A batch to write.
    Batch(Batch),
    /// Nothing arrived within the timeout.
    Timeout,
    /// The producer closed the queue and it is empty.
    Closed,
}

#[derive(Debug, Default)]
struct State {
    batches: VecDeque<Batch>,
    queued: usize,
    closed: bool,
    spare: Vec<Batch>,
}

/// A bounded multi-message queue with one producer and one consumer.
#[derive(Debug)]
pub struct BatchQueue {
    capacity: usize,
    state: Mutex<State>,
    ready: Condvar,
}

/// Emptied batches kept for reuse.
const SPARE_BATCHES: usize = 64;

impl BatchQueue {
    /// A queue holding at most `capacity` messages (at least 1).
    pub fn new(capacity: usize) -> Self {
        Self {
            capacity: capacity.max(1),
            state: Mutex::new(State::default()),
            ready: Condvar::new(),
        }
    }

    fn lock(&self) -> MutexGuard<'_, State> {
        // A panic while holding the lock leaves only counters behind; keep going with them.
        self.state.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
    }

    /// Maximum messages queued.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Messages that fit now.
    pub fn free(&self) -> usize {
        self.capacity.saturating_sub(self.lock().queued)
    }

    /// Messages queued now.
    pub fn queued(&self) -> usize {
        self.lock().queued
    }

    /// Queues a batch. Returns it back if it does not fit (the producer sized it wrongly) or the
    /// queue is closed.
    pub fn push(&self, batch: Batch) -> Result<(), Batch> {
        if batch.is_empty() {
            self.recycle(batch);
            return Ok(());
        }
        let mut state = self.lock();
        if state.closed || state.queued + batch.len() > self.capacity {
            return Err(batch);
        }
        state.queued += batch.len();
        state.batches.push_back(batch);
        drop(state);
        self.ready.notify_one();
        Ok(())
    }

    /// Takes the oldest batch, waiting at most `timeout`.
    pub fn pop(&self, timeout: Duration) -> Popped {
        let mut state = self.lock();
        if state.batches.is_empty() && !state.closed {
            state = match self.ready.wait_timeout(state, timeout) {
                Ok((state, _)) => state,
                Err(poisoned) => poisoned.into_inner().0,
            };
        }
        match state.batches.pop_front() {
            Some(batch) => {
                state.queued -= batch.len();
                Popped::Batch(batch)
            }
            None if state.closed => Popped::Closed,
            None => Popped::Timeout,
        }
    }

    /// An empty batch, reused if one is spare.
    pub fn take_empty(&self) -> Batch {
        self.lock().spare.pop().unwrap_or_default()
    }

    /// Gives a written batch back for reuse.
    pub fn recycle(&self, mut batch: Batch) {
        batch.clear();
        let mut state = self.lock();
        if state.spare.len() < SPARE_BATCHES {
            state.spare.push(batch);
        }
    }

    /// No more batches will come; the consumer drains what is queued, then sees [`Popped::Closed`].
    pub fn close(&self) {
        self.lock().closed = true;
        self.ready.notify_all();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn batch(n: usize) -> Batch {
        let mut b = Batch::default();
        for i in 0..n {
            b.push_with(0, i as u64, i as u64, i as u32, |data| {
                data.extend_from_slice(&[i as u8; 3]);
                Ok::<_, ()>(())
            })
            .unwrap();
        }
        b
    }

    #[test]
    fn the_queue_is_bounded_in_messages_and_drains_after_close() {
        let q = BatchQueue::new(5);
        assert!(q.push(batch(3)).is_ok());
        assert_eq!(q.free(), 2);
        let refused = q.push(batch(3)).unwrap_err();
        assert_eq!(refused.len(), 3);
        assert!(q.push(batch(2)).is_ok());
        q.close();
        let Popped::Batch(first) = q.pop(Duration::ZERO) else {
            panic!("expected a batch")
        };
        let bytes: Vec<&[u8]> = first.iter().map(|(_, b)| b).collect();
        assert_eq!(bytes, [&[0u8; 3][..], &[1; 3], &[2; 3]]);
        assert!(matches!(q.pop(Duration::ZERO), Popped::Batch(_)));
        assert!(matches!(q.pop(Duration::ZERO), Popped::Closed));
        assert!(q.push(batch(1)).is_err(), "closed");
    }

    #[test]
    fn a_message_that_fails_to_encode_leaves_no_trace() {
        let mut b = batch(1);
        let failed = b.push_with(0, 9, 9, 9, |data| {
            data.extend_from_slice(b"half a message");
            Err("invalid")
        });
        assert_eq!(failed, Err("invalid"));
        assert_eq!(b.len(), 1);
        assert_eq!(b.data, [0u8; 3]);
    }

    #[test]
    fn pop_times_out_on_an_open_empty_queue() {
        let q = BatchQueue::new(1);
        assert!(matches!(q.pop(Duration::from_millis(1)), Popped::Timeout));
        q.recycle(batch(1));
        assert!(q.take_empty().is_empty());
    }
}
