//! The read path (`read_bytes`: MCAP walk, decoding, frames) on a synthetic 7-DOF trial held in memory,
//! and the per-posture fit (`fit_posture`) on one of its segmented postures.
//!
//! Run: `cargo bench -p nullstiff-analyze --bench read_fit`. Medians of two runs on the 2-core shared
//! Xeon sandbox (2026-12-16, other builds running, so ±10 %): read_bytes of the default `sia10f` trial
//! (4 postures, 106 s, 159 055 messages, 11.8 MB) 163 / 170 ms, about 1 M messages/s, the same as the
//! single-file reader before the split (criterion: no significant change); fit_posture of one posture
//! (6 loads, 12 173 wrench samples) 4.19 / 4.10 ms. `bench/analyze.sh` times `analyze fit` on one hour.
#![allow(clippy::unwrap_used)]

use std::hint::black_box;
use std::io::Cursor;

use criterion::{Criterion, criterion_group, criterion_main};
use nullstiff_analyze::fit::{fit_posture, task_components};
use nullstiff_analyze::read::{TopicMap, align, read_bytes, segment};
use nullstiff_analyze::segment::SegmentOptions;
use nullstiff_datasets::write::write_trial;
use nullstiff_datasets::{RobotDescription, Trial, TrialConfig};

/// The default synthetic trial of the 7-DOF arm, as the bytes of an MCAP file.
fn trial_bytes() -> Vec<u8> {
    let source = RobotDescription::read("sia10f").unwrap();
    let trial = Trial::plan(source.robot().clone(), TrialConfig::default()).unwrap();
    let (_, file) = write_trial(&trial, &source, Cursor::new(Vec::new()), || {}).unwrap();
    file.into_inner()
}

fn read(c: &mut Criterion) {
    let bytes = trial_bytes();
    let topics = TopicMap::default();
    let mut group = c.benchmark_group("read");
    group.sample_size(20);
    group.bench_function("read_bytes_7dof_default_trial", |b| {
        b.iter(|| black_box(read_bytes(black_box(&bytes), "bench", &topics).unwrap()))
    });
    group.finish();
}

fn fit(c: &mut Criterion) {
    let rec = read_bytes(&trial_bytes(), "bench", &TopicMap::default()).unwrap();
    let robot = nullstiff_model::Robot::preset("sia10f").unwrap();
    let components = task_components(&robot).unwrap();
    let (aligned, _) = align(&rec, &robot).unwrap();
    let (segments, _) = segment(&rec, &aligned, &SegmentOptions::default()).unwrap();
    let posture = &segments[0];
    c.bench_function("fit_posture_7dof_one_posture", |b| {
        b.iter(|| black_box(fit_posture(black_box(&aligned), posture, &components).unwrap()))
    });
}

criterion_group!(benches, read, fit);
criterion_main!(benches);
