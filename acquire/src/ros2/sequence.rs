//! The published sequence numbers of a bridged topic, from the DDS writers' own.
//!
//! Every DDS writer numbers its samples 1, 2, 3, … (RTPS sequence numbers). A best-effort sample that
//! is lost leaves a hole in them, so the bridge publishes `next + (dds − last_dds − 1)`: the recorder
//! sees the hole as a sequence gap of the same size. A writer not seen before after another one
//! delivered (a driver restart: new GUID, numbers from 1 again) is a counted restart, and the
//! published numbers simply go on, rather than jumping or counting millions of gaps.
//!
//! A message that is consumed but not published (`/tf` without the transform asked for) advances the
//! writer's numbers without leaving a gap; one that does not decode does leave one, so the recording
//! shows that a sample is missing.

use std::collections::HashMap;

/// A DDS writer, as its 16-byte GUID.
pub type WriterId = [u8; 16];

/// What [`Sequencer::accept`] decided for one DDS sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Step {
    /// Publish with this sequence number; `lost` samples of the writer were missing before it, and
    /// `restart` says it is the first sample of a new writer after another.
    Publish {
        /// The sequence number to publish.
        sequence: u64,
        /// Samples of this writer missing before this one.
        lost: u64,
        /// Whether a new writer took over.
        restart: bool,
    },
    /// A repeated or older sample of the writer: skip it.
    Stale,
}

/// The numbering of one bridged topic.
#[derive(Debug, Default)]
pub struct Sequencer {
    /// Last DDS sequence number seen per writer.
    writers: HashMap<WriterId, i64>,
    /// The writer whose samples were published last.
    current: Option<WriterId>,
    /// The next sequence number to publish.
    next: u64,
}

impl Sequencer {
    /// Accounts DDS sample `dds_sequence` of `writer`; `publish` says whether it will be published
    /// (a sample that is consumed without being published advances the writer without a gap).
    pub fn accept(&mut self, writer: WriterId, dds_sequence: i64, publish: bool) -> Step {
        let last = self.writers.get(&writer).copied();
        if last.is_some_and(|last| dds_sequence <= last) {
            return Step::Stale;
        }
        self.writers.insert(writer, dds_sequence);
        // A writer first seen mid-stream: the samples before it were never this bridge's to lose.
        let lost = last.map_or(0, |last| (dds_sequence - last - 1).max(0) as u64);
        if !publish {
            // The hole before a message that is not published is still lost data of this topic.
            self.next = self.next.saturating_add(lost);
            return Step::Publish {
                sequence: self.next,
                lost,
                restart: false,
            };
        }
        let restart = self.current.is_some_and(|c| c != writer) && last.is_none();
        self.current = Some(writer);
        let sequence = self.next.saturating_add(lost);
        self.next = sequence.saturating_add(1);
        Step::Publish {
            sequence,
            lost,
            restart,
        }
    }

    /// Leaves a hole of one: a sample that was received but could not be published (it did not
    /// decode), so the recorder counts it as missing.
    pub fn skip_one(&mut self) {
        self.next = self.next.saturating_add(1);
    }

    /// Forgets a writer that discovery lost, so that its map stays bounded over many restarts.
    pub fn forget(&mut self, writer: &WriterId) {
        self.writers.remove(writer);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn published(step: Step) -> (u64, u64, bool) {
        match step {
            Step::Publish {
                sequence,
                lost,
                restart,
            } => (sequence, lost, restart),
            Step::Stale => panic!("stale"),
        }
    }

    #[test]
    fn holes_become_gaps_of_the_same_size_and_a_new_writer_is_a_restart() {
        let (a, b) = ([1; 16], [2; 16]);
        let mut s = Sequencer::default();
        // The bridge starts mid-stream: writer a's first sample is number 500.
        assert_eq!(published(s.accept(a, 500, true)), (0, 0, false));
        assert_eq!(published(s.accept(a, 501, true)), (1, 0, false));
        assert_eq!(published(s.accept(a, 504, true)), (4, 2, false));
        assert_eq!(s.accept(a, 503, true), Step::Stale);
        assert_eq!(s.accept(a, 504, true), Step::Stale);
        // The driver restarts: a new writer numbers from 1; the published numbers go on.
        assert_eq!(published(s.accept(b, 1, true)), (5, 0, true));
        assert_eq!(published(s.accept(b, 2, true)), (6, 0, false));
        // A message that is consumed without being published leaves no hole; a lost one before it does.
        assert_eq!(published(s.accept(b, 3, false)).1, 0);
        assert_eq!(published(s.accept(b, 4, true)), (7, 0, false));
        assert_eq!(published(s.accept(b, 6, false)).1, 1);
        assert_eq!(published(s.accept(b, 7, true)), (9, 0, false));
        // A sample that does not decode leaves a hole of one.
        s.skip_one();
        assert_eq!(published(s.accept(b, 9, true)), (12, 1, false));
        s.forget(&a);
        assert!(!s.writers.contains_key(&a));
    }
}
