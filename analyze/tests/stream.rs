//! The posture-by-posture reader against the whole-file reader: the same fits to the last bit, memory
//! that does not grow with the trial, and the whole-file reader for whatever the stream cannot be
//! sure of.

mod common;

use std::path::{Path, PathBuf};

use common::{keep, trial_file};
use nullstiff_analyze::analysis::{AnalysisOptions, fit_file, fit_recording, fit_streamed};
use nullstiff_analyze::read::{PostureStream, StreamSegmentation, Streamed, TopicMap, read_recording};
use nullstiff_analyze::segment::SegmentOptions;
use nullstiff_datasets::{Sample, TrialConfig};

fn sample(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../datasets/samples")
        .join(name)
}

/// Segmented by the trial events, or by the joints' motion.
fn options(events: bool) -> AnalysisOptions {
    AnalysisOptions {
        segment: SegmentOptions {
            ignore_events: !events,
            ..SegmentOptions::default()
        },
        ..AnalysisOptions::default()
    }
}

/// The whole-file reader's fit, as JSON.
fn whole(path: &Path, opts: &AnalysisOptions) -> String {
    let rec = read_recording(path, &opts.topics).unwrap();
    serde_json::to_string(&fit_recording(&rec, opts).unwrap().0).unwrap()
}

/// The stream's fit, as JSON; `None` if the stream handed the file to the whole-file reader, or
/// stopped at an error.
fn streamed(path: &Path, opts: &AnalysisOptions) -> Option<String> {
    let stream = PostureStream::open(path, &opts.topics).ok()??;
    let (fit, _) = fit_streamed(stream, opts).ok()??;
    Some(serde_json::to_string(&fit).unwrap())
}

#[test]
fn the_committed_samples_stream_to_the_whole_file_fits_exactly_by_events_and_by_motion() {
    for name in ["sia10f.mcap", "sia10f-planar.mcap", "mrr-r1.mcap"] {
        let path = sample(name);
        for events in [true, false] {
            let opts = options(events);
            let fit = streamed(&path, &opts).unwrap_or_else(|| panic!("{name} was not streamed"));
            assert_eq!(fit, whole(&path, &opts), "{name}, events {events}");
            assert!(fit.contains(if events { "\"events\"" } else { "\"automatic\"" }));
            let via_fit_file = serde_json::to_string(&fit_file(&path, &opts).unwrap().0).unwrap();
            assert_eq!(via_fit_file, fit, "{name}, events {events}");
        }
    }
}

/// The rows of every stream held at once while streaming `path`.
fn peak_rows(path: &Path, segmentation: StreamSegmentation) -> usize {
    let stream = PostureStream::open(path, &TopicMap::default()).unwrap().unwrap();
    let mut postures = 0;
    let Streamed::Done(end) = stream
        .run(segmentation, |rows| {
            assert!(!rows.streams.wrench_t_ns.is_empty());
            postures += 1;
            Ok(())
        })
        .unwrap()
    else {
        panic!("{} was not streamed", path.display());
    };
    assert!(postures >= 2);
    end.peak_rows
}

#[test]
fn the_rows_held_grow_with_the_longest_posture_not_with_the_trial() {
    let config = |postures| TrialConfig {
        postures,
        seed: 7,
        ..TrialConfig::default()
    };
    let (short, _) = trial_file("stream-short", "sia10f-planar", config(2), keep);
    let (long, _) = trial_file("stream-long", "sia10f-planar", config(6), keep);
    let whole_long = read_recording(&long, &TopicMap::default()).unwrap();
    let all_rows = whole_long.wrench.height() + whole_long.joints.height();
    let automatic = StreamSegmentation::Automatic(SegmentOptions::default());
    for segmentation in [StreamSegmentation::Events, automatic] {
        let (a, b) = (peak_rows(&short, segmentation), peak_rows(&long, segmentation));
        // A posture and the motion to the next one (by motion, two postures: a cluster is known to be
        // over when the next one is), with a few chunks decoded ahead: not the trial.
        assert!(b < all_rows / 2, "{segmentation:?}: {b} rows held of {all_rows}");
        assert!(
            (b as f64) < 1.3 * a as f64,
            "{segmentation:?}: 2 postures {a} rows, 6 postures {b}"
        );
    }
    for events in [true, false] {
        assert_eq!(
            streamed(&long, &options(events)).unwrap(),
            whole(&long, &options(events))
        );
    }
}

#[test]
fn stamps_of_one_clock_with_repeats_stream_to_the_whole_file_fits_exactly() {
    // A controller that stamps everything on one 2 ms grid: pairs of wrench samples share a stamp,
    // tracker and joint stamps fall on wrench stamps, and the tracker repeats each of its stamps
    // (an 8 ms grid), so that ties and equal stamps meet at posture and chunk boundaries.
    let grid = |t: u64, step: u64| t - t % step;
    let (path, _) = trial_file(
        "stream-one-clock",
        "sia10f-planar",
        TrialConfig {
            postures: 3,
            ..TrialConfig::default()
        },
        |s| match s {
            Sample::Wrench(mut w) => {
                w.stamp_ns = grid(w.stamp_ns, 2_000_000);
                Some(Sample::Wrench(w))
            }
            Sample::JointState(mut j) => {
                j.stamp_ns = grid(j.stamp_ns, 2_000_000);
                Some(Sample::JointState(j))
            }
            Sample::TcpPose(mut p) => {
                p.stamp_ns = grid(p.stamp_ns, 8_000_000);
                Some(Sample::TcpPose(p))
            }
            // Postures then begin and end on stamps that the streams have too.
            Sample::Event(mut e) => {
                e.stamp_ns = grid(e.stamp_ns, 8_000_000);
                Some(Sample::Event(e))
            }
        },
    );
    for events in [true, false] {
        let opts = options(events);
        let fit = streamed(&path, &opts).expect("the file was streamed");
        assert_eq!(fit, whole(&path, &opts), "events {events}");
    }
}

/// `bytes` (an MCAP file) written again with the mcap writer, its metadata and attachments first,
/// and one more metadata record after `at` messages, between two chunks.
fn rewritten_with_metadata_after(bytes: &[u8], at: usize) -> Vec<u8> {
    let summary = mcap::Summary::read(bytes).unwrap().unwrap();
    let mut out = std::io::Cursor::new(Vec::new());
    let mut w = mcap::WriteOptions::new().create(&mut out).unwrap();
    for index in &summary.metadata_indexes {
        w.write_metadata(&mcap::read::metadata(bytes, index).unwrap())
            .unwrap();
    }
    for index in &summary.attachment_indexes {
        w.attach(&mcap::read::attachment(bytes, index).unwrap()).unwrap();
    }
    for (k, message) in mcap::MessageStream::new(bytes).unwrap().enumerate() {
        if k == at {
            let note = mcap::records::Metadata {
                name: "lab.note".into(),
                metadata: [("operator".to_string(), "a".to_string())].into(),
            };
            w.write_metadata(&note).unwrap();
        }
        w.write(&message.unwrap()).unwrap();
    }
    w.finish().unwrap();
    drop(w);
    out.into_inner()
}

#[test]
fn metadata_between_the_chunks_is_left_to_the_whole_file_reader_which_takes_it() {
    let bytes = std::fs::read(sample("sia10f-planar.mcap")).unwrap();
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"));
    let opts = AnalysisOptions::default();
    // Early, among the records a writer puts before its messages; and in the middle of the trial.
    let n = mcap::MessageStream::new(&bytes).unwrap().count();
    for (at, streams) in [(0, true), (n / 2, false)] {
        let path = dir.join(format!("metadata-{at}-{}.mcap", std::process::id()));
        std::fs::write(&path, rewritten_with_metadata_after(&bytes, at)).unwrap();
        assert_eq!(
            streamed(&path, &opts).is_some(),
            streams,
            "metadata after {at} messages"
        );
        let (fit, _) = fit_file(&path, &opts).unwrap();
        assert_eq!(serde_json::to_string(&fit).unwrap(), whole(&path, &opts));
        let rec = read_recording(&path, &opts.topics).unwrap();
        assert_eq!(rec.extras.metadata["lab.note"]["operator"], "a");
        std::fs::remove_file(&path).unwrap();
    }
}

#[test]
fn a_stream_out_of_stamp_order_is_read_whole_and_gives_the_whole_files_fit() {
    // Every 1000th wrench sample stamped 3 ms early: the whole-file reader sorts, the stream cannot.
    let late = std::cell::Cell::new(0u64);
    let (path, _) = trial_file(
        "stream-unsorted",
        "sia10f-planar",
        TrialConfig::default(),
        |s| match s {
            Sample::Wrench(mut w) => {
                late.set(late.get() + 1);
                if late.get().is_multiple_of(1000) {
                    w.stamp_ns -= 3_000_000;
                }
                Some(Sample::Wrench(w))
            }
            other => Some(other),
        },
    );
    assert!(late.get() > 1000);
    let opts = AnalysisOptions::default();
    assert_eq!(streamed(&path, &opts), None, "the stream saw the disorder");
    let via_fit_file = serde_json::to_string(&fit_file(&path, &opts).unwrap().0).unwrap();
    assert_eq!(via_fit_file, whole(&path, &opts));
}

#[test]
fn a_flipped_byte_anywhere_gives_the_whole_file_readers_answer() {
    let bytes = std::fs::read(sample("mrr-r1.mcap")).unwrap();
    let n = bytes.len();
    // Across the file, and closely in its header and in its summary at the end.
    let spread = (0..24).map(|k| k * n / 24 + 17);
    let ends = (0..8).map(|k| 9 + k * 97).chain((0..8).map(|k| n - 30 - k * 211));
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"));
    let opts = AnalysisOptions::default();
    let outcome = |r: nullstiff_analyze::Result<(nullstiff_analyze::analysis::FileFit, _)>| match r {
        Ok((fit, _)) => serde_json::to_string(&fit).unwrap(),
        Err(e) => format!("error: {e}"),
    };
    let mut streamed_anyway = 0;
    for at in spread.chain(ends) {
        let mut flipped = bytes.clone();
        flipped[at] ^= 0x55;
        let path = dir.join(format!("flipped-{}-{at}.mcap", std::process::id()));
        std::fs::write(&path, &flipped).unwrap();
        let whole = read_recording(&path, &opts.topics).and_then(|rec| fit_recording(&rec, &opts));
        assert_eq!(
            outcome(fit_file(&path, &opts)),
            outcome(whole),
            "byte {at} of {n}"
        );
        streamed_anyway += usize::from(streamed(&path, &opts).is_some());
        std::fs::remove_file(&path).unwrap();
    }
    // A flip in message data fails its chunk's CRC, one in the framing the walk: those are read whole.
    assert!(streamed_anyway < 40, "every flipped file was streamed");
}

#[test]
fn a_non_finite_value_the_stream_does_not_keep_still_gives_the_whole_file_readers_answer() {
    // The stream keeps the force and the position only; a NaN torque or orientation must still hand
    // the file to the whole-file reader, which decides what it means.
    let opts = AnalysisOptions::default();
    for part in ["torque", "orientation"] {
        let (path, _) = trial_file(
            &format!("stream-nan-{part}"),
            "mrr-r1",
            TrialConfig {
                postures: 2,
                ..TrialConfig::default()
            },
            |s| match s {
                Sample::Wrench(mut w) if part == "torque" && w.sequence == 500 => {
                    w.torque_nm[2] = f64::NAN;
                    Some(Sample::Wrench(w))
                }
                Sample::TcpPose(mut p) if part == "orientation" && p.sequence == 300 => {
                    p.orientation_xyzw[1] = f64::INFINITY;
                    Some(Sample::TcpPose(p))
                }
                other => Some(other),
            },
        );
        assert_eq!(streamed(&path, &opts), None, "the stream saw the {part}");
        let outcome = |r: nullstiff_analyze::Result<(nullstiff_analyze::analysis::FileFit, _)>| match r {
            Ok((fit, _)) => serde_json::to_string(&fit).unwrap(),
            Err(e) => format!("error: {e}"),
        };
        let whole = read_recording(&path, &opts.topics).and_then(|rec| fit_recording(&rec, &opts));
        assert_eq!(outcome(fit_file(&path, &opts)), outcome(whole), "{part}");
    }
}
