//! The recorder's counters, shared by the receive, write and status threads, and their reports.

use std::fmt::Write as _;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use nullstiff_schemas::Role;
use nullstiff_schemas::ros::TopicStats;
use serde::Serialize;

use crate::record::foxglove::FoxgloveSnapshot;

/// Counters of one recorded topic. All monotonic.
#[derive(Debug, Default)]
pub struct TopicCounters {
    /// Samples written to the file (what `RecorderStats.received` reports).
    pub written: AtomicU64,
    /// Samples taken from iceoryx2 (written, queued or dropped).
    pub arrived: AtomicU64,
    /// Samples missing according to the publishers' sequence numbers.
    pub sequence_gaps: AtomicU64,
    /// Samples received but not written (queue full, or invalid contents).
    pub dropped: AtomicU64,
    /// Samples with a non-zero sensor status word.
    pub flagged: AtomicU64,
    /// Publishers that appeared after the first one (restarts, or a second tool such as `acquire mark`).
    pub publishers_joined: AtomicU64,
    /// Samples whose sequence number went backwards on the same publisher or jumped implausibly far
    /// ahead (gap counting then starts again from it).
    pub out_of_order: AtomicU64,
    /// Publishers forgotten to make room for new ones (never one active in the last second); a gap
    /// across a forgotten publisher's restart is not counted.
    pub publishers_evicted: AtomicU64,
}

/// One topic's counters with its name.
#[derive(Debug)]
pub struct Topic {
    /// The role.
    pub role: Role,
    /// The MCAP topic.
    pub topic: String,
    /// Its counters.
    pub counters: TopicCounters,
}

/// Counters of a whole recording.
#[derive(Debug)]
pub struct Counters {
    /// Per recorded topic, in the order of the recorder's roles.
    pub topics: Vec<Topic>,
    /// Bytes written to the output files (all parts).
    pub bytes_written: AtomicU64,
    /// Messages (of all topics) that a completed flush has put on disk.
    pub flushed_messages: AtomicU64,
    /// Log time (ns) of the newest message covered by a completed flush.
    pub flushed_log_ns: AtomicU64,
    /// Files started (1 without splitting).
    pub files: AtomicU64,
}

impl Counters {
    /// Zeroed counters for these roles on these topics.
    pub fn new(topics: impl IntoIterator<Item = (Role, String)>) -> Self {
        Self {
            topics: topics
                .into_iter()
                .map(|(role, topic)| Topic {
                    role,
                    topic,
                    counters: TopicCounters::default(),
                })
                .collect(),
            bytes_written: AtomicU64::new(0),
            flushed_messages: AtomicU64::new(0),
            flushed_log_ns: AtomicU64::new(0),
            files: AtomicU64::new(0),
        }
    }

    /// A consistent-enough copy for reports (each counter is read once).
    pub fn snapshot(&self) -> Snapshot {
        let load = |a: &AtomicU64| a.load(Ordering::Relaxed);
        Snapshot {
            topics: self
                .topics
                .iter()
                .map(|t| TopicSnapshot {
                    role: t.role.name(),
                    topic: t.topic.clone(),
                    received: load(&t.counters.written),
                    arrived: load(&t.counters.arrived),
                    sequence_gaps: load(&t.counters.sequence_gaps),
                    dropped: load(&t.counters.dropped),
                    flagged: load(&t.counters.flagged),
                    publishers_joined: load(&t.counters.publishers_joined),
                    out_of_order: load(&t.counters.out_of_order),
                    publishers_evicted: load(&t.counters.publishers_evicted),
                    rate_hz: 0.0,
                })
                .collect(),
            bytes_written: load(&self.bytes_written),
            flushed_messages: load(&self.flushed_messages),
            flushed_log_ns: load(&self.flushed_log_ns),
            files: load(&self.files),
            elapsed_s: 0.0,
            foxglove: None,
        }
    }
}

/// Counters of one topic at one moment.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TopicSnapshot {
    /// Role name.
    pub role: &'static str,
    /// MCAP topic.
    pub topic: String,
    /// Samples written.
    pub received: u64,
    /// Samples taken from iceoryx2.
    pub arrived: u64,
    /// Samples missing by sequence number.
    pub sequence_gaps: u64,
    /// Samples received but not written.
    pub dropped: u64,
    /// Samples the sensor flagged.
    pub flagged: u64,
    /// Publishers that joined after the first.
    pub publishers_joined: u64,
    /// Samples whose sequence went backwards or jumped implausibly far.
    pub out_of_order: u64,
    /// Publishers forgotten to make room for new ones.
    pub publishers_evicted: u64,
    /// Written samples per second since the previous status.
    pub rate_hz: f64,
}

/// Counters of a recording at one moment: what the status line, the stats topic and the summary show.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Snapshot {
    /// Per topic.
    pub topics: Vec<TopicSnapshot>,
    /// Bytes written.
    pub bytes_written: u64,
    /// Messages a completed flush has put on disk.
    pub flushed_messages: u64,
    /// Log time (ns) of the newest flushed message.
    pub flushed_log_ns: u64,
    /// Files started.
    pub files: u64,
    /// Seconds since the recording started.
    pub elapsed_s: f64,
    /// `--foxglove`: the live view's clients and what they lost (never part of the file).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub foxglove: Option<FoxgloveSnapshot>,
}

impl Snapshot {
    /// The counters as `RecorderStats` columns.
    pub fn topic_stats(&self) -> Vec<TopicStats> {
        self.topics
            .iter()
            .map(|t| TopicStats {
                topic: t.topic.clone(),
                received: t.received,
                sequence_gaps: t.sequence_gaps,
                dropped: t.dropped,
                flagged: t.flagged,
                out_of_order: t.out_of_order,
            })
            .collect()
    }

    /// Samples lost in all (gaps plus dropped).
    pub fn lost(&self) -> u64 {
        self.topics.iter().map(|t| t.sequence_gaps + t.dropped).sum()
    }

    /// Fills `rate_hz` from the previous snapshot, `interval` earlier.
    pub fn with_rates(mut self, previous: Option<&Snapshot>, interval: Duration) -> Self {
        let dt = interval.as_secs_f64();
        if let Some(previous) = previous
            && dt > 0.0
        {
            for (now, before) in self.topics.iter_mut().zip(&previous.topics) {
                now.rate_hz = now.received.saturating_sub(before.received) as f64 / dt;
            }
        }
        self
    }

    /// One status line: elapsed time, per-topic rate, gaps and drops, bytes written.
    pub fn status_line(&self) -> String {
        let mut line = format!("{:7.1} s", self.elapsed_s);
        for t in &self.topics {
            let _ = write!(line, " | {} {:.0}/s", t.role, t.rate_hz);
            if t.sequence_gaps > 0 {
                let _ = write!(line, " gaps {}", t.sequence_gaps);
            }
            if t.dropped > 0 {
                let _ = write!(line, " DROPPED {}", t.dropped);
            }
            if t.out_of_order > 0 {
                let _ = write!(line, " out-of-order {}", t.out_of_order);
            }
        }
        let _ = write!(line, " | {}", human_bytes(self.bytes_written));
        if self.lost() > 0 {
            let _ = write!(line, " | LOST {}", self.lost());
        }
        if let Some(f) = &self.foxglove {
            let connected = f.clients.iter().filter(|c| c.connected).count();
            let _ = write!(line, " | foxglove {connected} client{}", plural(connected));
            for c in f.clients.iter().filter(|c| c.dropped > 0) {
                let _ = write!(line, " #{} DROPPED {}", c.client, c.dropped);
            }
            if f.queue_dropped > 0 {
                let _ = write!(line, " queue DROPPED {}", f.queue_dropped);
            }
        }
        line
    }

    /// The final summary, a small table.
    pub fn summary_table(&self) -> String {
        let mut out = format!(
            "{:<20} {:>10} {:>8} {:>8} {:>8} {:>12} {:>6}\n",
            "topic", "received", "gaps", "dropped", "flagged", "out_of_order", "joins"
        );
        for t in &self.topics {
            let _ = writeln!(
                out,
                "{:<20} {:>10} {:>8} {:>8} {:>8} {:>12} {:>6}",
                t.topic,
                t.received,
                t.sequence_gaps,
                t.dropped,
                t.flagged,
                t.out_of_order,
                t.publishers_joined
            );
        }
        let _ = write!(
            out,
            "{:.1} s, {} in {} file{}, {} samples lost",
            self.elapsed_s,
            human_bytes(self.bytes_written),
            self.files,
            if self.files == 1 { "" } else { "s" },
            self.lost()
        );
        if let Some(f) = &self.foxglove {
            let _ = write!(
                out,
                "\nfoxglove {}: {} messages served, {} dropped before the server",
                f.url, f.served, f.queue_dropped
            );
            for c in &f.clients {
                let _ = write!(
                    out,
                    "\n  client #{} {}: {} sent, {} dropped",
                    c.client, c.peer, c.sent, c.dropped
                );
            }
        }
        out
    }
}

fn plural(n: usize) -> &'static str {
    if n == 1 { "" } else { "s" }
}

/// `1.2 MiB`-style sizes.
pub fn human_bytes(bytes: u64) -> String {
    const UNITS: [&str; 5] = ["B", "KiB", "MiB", "GiB", "TiB"];
    let mut value = bytes as f64;
    let mut unit = 0;
    while value >= 1024.0 && unit + 1 < UNITS.len() {
        value /= 1024.0;
        unit += 1;
    }
    if unit == 0 {
        format!("{bytes} B")
    } else {
        format!("{value:.1} {}", UNITS[unit])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn status_line_shows_losses_and_rates() {
        let counters = Counters::new([(Role::Wrench, "/wrench".to_owned())]);
        counters.topics[0].counters.written.store(100, Ordering::Relaxed);
        let before = counters.snapshot();
        counters.topics[0].counters.written.store(1100, Ordering::Relaxed);
        counters.topics[0].counters.dropped.store(3, Ordering::Relaxed);
        counters.topics[0]
            .counters
            .out_of_order
            .store(2, Ordering::Relaxed);
        counters.bytes_written.store(3 << 20, Ordering::Relaxed);
        let now = counters
            .snapshot()
            .with_rates(Some(&before), Duration::from_secs(1));
        assert_eq!(now.topics[0].rate_hz, 1000.0);
        let line = now.status_line();
        assert!(line.contains("wrench 1000/s"), "{line}");
        assert!(line.contains("DROPPED 3"), "{line}");
        assert!(line.contains("3.0 MiB"), "{line}");
        assert!(line.contains("out-of-order 2"), "{line}");
        let table = now.summary_table();
        assert!(table.contains("3 samples lost"), "{table}");
        assert!(table.contains("out_of_order"), "{table}");
        assert_eq!(now.topic_stats()[0].out_of_order, 2);
        assert_eq!(human_bytes(17), "17 B");
    }

    #[test]
    fn the_status_line_shows_each_foxglove_clients_losses_apart_from_the_recorders() {
        use crate::record::foxglove::{ClientSnapshot, FoxgloveSnapshot};
        let counters = Counters::new([(Role::Wrench, "/wrench".to_owned())]);
        let mut now = counters.snapshot();
        let client = |client, connected, dropped| ClientSnapshot {
            client,
            peer: "127.0.0.1:50000".into(),
            connected,
            sent: 10,
            dropped,
        };
        now.foxglove = Some(FoxgloveSnapshot {
            url: "ws://127.0.0.1:8765".into(),
            served: 30,
            queue_dropped: 0,
            clients: vec![client(1, false, 0), client(2, true, 7)],
        });
        let line = now.status_line();
        assert!(line.contains("foxglove 1 client #2 DROPPED 7"), "{line}");
        assert!(!line.contains("LOST"), "the recorder lost nothing: {line}");
        let table = now.summary_table();
        assert!(table.contains("0 samples lost"), "{table}");
        assert!(
            table.contains("client #2 127.0.0.1:50000: 10 sent, 7 dropped"),
            "{table}"
        );
        let json = serde_json::to_value(&now).unwrap();
        assert_eq!(json["foxglove"]["clients"][1]["dropped"], 7);
        assert!(
            serde_json::to_value(counters.snapshot())
                .unwrap()
                .get("foxglove")
                .is_none()
        );
    }
}
