//! Segmentation of aligned samples into postures, load plateaus and zero plateaus. It reads no file:
//! `read` hands it the sorted columns of a recording or of a streamed posture, so the tie runs one way.
//!
//! - `align.rs`: each wrench sample with its nearest tracker and joint sample ([`Streams`] in,
//!   [`Aligned`] out), forces rotated into the base frame.
//! - `postures.rs`: where the postures are, from the trial events or from the joints' stationary
//!   clusters, with the thresholds derived from the data.
//! - `plateaus.rs`: each posture's zero and load windows by the force magnitude, its holds and the zero
//!   plateaus they are referenced to.
//! - `settle.rs`: only settled samples: each hold and zero plateau used from where the test of its
//!   displacement against its own noise finds no transient left.

mod align;
mod plateaus;
mod postures;
pub mod settle;
#[cfg(test)]
pub(crate) mod testing;

use nalgebra::DVector;

pub use self::align::{Aligned, JointRows, Streams, align_rows, align_streams, nearest_rows};
pub(crate) use self::plateaus::ZERO_TRIM_DIVISOR;
use self::plateaus::span_of;
pub use self::plateaus::{posture_of_events, posture_of_samples};
#[cfg(test)]
pub(crate) use self::plateaus::{unsettled_posture_of_events, unsettled_posture_of_samples};
pub use self::postures::{
    DEFAULT_POSTURE_TOLERANCE_RAD, DeflectionScan, Deflections, EventWindow, Stationary, TrialEvents,
    automatic_thresholds, event_postures, joint_step, largest_deflection, motion_threshold,
    posture_tolerance, stationary_clusters,
};
pub use self::settle::{PlateauSettling, Settling};
use crate::error::{AnalyzeError, Result};

/// A contiguous run of aligned samples, `[start, end)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Span {
    /// First sample.
    pub start: usize,
    /// One past the last sample.
    pub end: usize,
}

impl Span {
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.end.saturating_sub(self.start)
    }

    /// Whether it holds no sample.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// A load plateau with the zero plateaus around it.
#[derive(Debug, Clone)]
pub struct Plateau {
    /// Load label, e.g. `x+`.
    pub label: String,
    /// Samples of the hold (ramps excluded).
    pub span: Span,
    /// The whole load window: the ramp up, the hold and the ramp down.
    pub window: Span,
    /// Zero plateau before the load.
    pub zero_before: Span,
    /// Zero plateau after the load, if any.
    pub zero_after: Option<Span>,
    /// How the hold and the zero plateaus settled: the spans above start where they had.
    pub settling: PlateauSettling,
}

/// One null-space posture of the trial.
#[derive(Debug, Clone)]
pub struct PostureSegment {
    /// Posture index (from events, or in order of appearance).
    pub index: usize,
    /// Mean joint posture over its zero plateaus (rad).
    pub q_rad: DVector<f64>,
    /// Its load plateaus.
    pub plateaus: Vec<Plateau>,
    /// What its segmentation warns about (a plateau that did not settle).
    pub warnings: Vec<String>,
}

/// Thresholds of automatic segmentation; `None` derives them from the data.
#[derive(Debug, Clone, Copy, Default)]
pub struct SegmentOptions {
    /// Joint speed (rad per joint sample) above which the robot is moving.
    pub motion_threshold_rad: Option<f64>,
    /// Stationary runs closer than this (rad, max over joints) are one posture; without it, twice the
    /// largest joint deflection under load the data show, at least
    /// [`DEFAULT_POSTURE_TOLERANCE_RAD`] ([`posture_tolerance`]).
    pub posture_tolerance_rad: Option<f64>,
    /// Ignore trial events even when present.
    pub ignore_events: bool,
}

/// Where a posture's mean joints are taken from.
#[derive(Debug, Clone, Copy)]
pub enum MeanJoints<'a> {
    /// The aligned samples' own (`Aligned::q_rad`).
    Aligned,
    /// The streams they were aligned from, by their rows ([`align_rows`]).
    Streams(&'a JointRows, &'a Streams<'a>),
}

/// Postures and plateaus from the trial `events` when there are some and `opts` does not ignore them,
/// otherwise from the joints of the streams `a` was aligned from.
pub fn segment(
    s: &Streams<'_>,
    events: Option<&TrialEvents>,
    a: &Aligned,
    opts: &SegmentOptions,
) -> Result<(Vec<PostureSegment>, &'static str)> {
    let segments = match (events, opts.ignore_events) {
        (Some(events), false) => (from_events(events, a)?, "events"),
        _ => (automatic(s, a, opts)?, "automatic"),
    };
    if segments.0.is_empty() {
        return Err(AnalyzeError::Segmentation(
            "no posture with load plateaus was found".into(),
        ));
    }
    Ok(segments)
}

fn from_events(events: &TrialEvents, a: &Aligned) -> Result<Vec<PostureSegment>> {
    let end_of_data = a.t_ns.last().copied().unwrap_or(0).saturating_add(1);
    event_postures(&events.t_ns, &events.postures, &events.labels, end_of_data)
        .into_iter()
        .map(|(p, windows)| posture_of_events(p, &windows, a, MeanJoints::Aligned))
        .filter(|r| r.as_ref().map_or(true, |s| !s.plateaus.is_empty()))
        .collect()
}

/// Automatic segmentation: stationary clusters of joint positions, then load and zero plateaus of the
/// force magnitude within each.
fn automatic(s: &Streams<'_>, a: &Aligned, opts: &SegmentOptions) -> Result<Vec<PostureSegment>> {
    let (jt, cols) = (s.joints_t_ns, &s.q_rad);
    let sample = |k: usize| -> Vec<f64> { cols.iter().map(|c| c[k]).collect() };
    let (threshold, tolerance) = automatic_thresholds(
        opts,
        || {
            (1..jt.len())
                .map(|k| joint_step(&sample(k - 1), &sample(k)))
                .collect()
        },
        || largest_deflection(s.wrench_t_ns, s.force_n, jt, cols),
    );
    let mut out = Vec::new();
    for (from, to) in stationary_clusters(jt, cols, threshold, tolerance) {
        let span = span_of(&a.t_ns, from, to);
        if let Some(segment) = posture_of_samples(out.len(), a, span, MeanJoints::Aligned)? {
            out.push(segment);
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use nalgebra::Vector3;
    use nullstiff_model::Robot;

    use super::align::mean_q;
    use super::plateaus::{force_windows, posture_from_windows, settled};
    use super::testing::{HOLD, RAMP, ZERO, aligned, posture_forces, zero_span};
    use super::*;

    /// The rows [`nearest_rows`]'s rule picks, by brute force: the last row at or before each stamp
    /// or the last row of the first stamp strictly after it, the nearer, the later one on a tie.
    fn brute_force_rows(left: &[i64], right: &[i64]) -> Vec<Option<usize>> {
        left.iter()
            .map(|&v| {
                let before = right.iter().rposition(|&r| r <= v);
                let after = right
                    .iter()
                    .find(|&&r| r > v)
                    .and_then(|&first| right.iter().rposition(|&r| r == first));
                match (before, after) {
                    (Some(b), Some(a)) if v.abs_diff(right[b]) < v.abs_diff(right[a]) => Some(b),
                    (_, Some(a)) => Some(a),
                    (b, None) => b,
                }
            })
            .collect()
    }

    #[test]
    fn the_nearest_rows_follow_the_as_of_rule() {
        use rand::{RngExt, SeedableRng};
        // Stamps from a few values, so that ties, repeats and exact matches are common.
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(18);
        for case in 0..400 {
            let mut stamps = |n: usize, span: i64| {
                let mut t: Vec<i64> = (0..n).map(|_| rng.random_range(0..span)).collect();
                t.sort_unstable();
                t
            };
            let (left, right) = (stamps(case % 23, 12 + case as i64 % 7), stamps(case % 17, 12));
            assert_eq!(
                nearest_rows(&left, &right).collect::<Vec<_>>(),
                brute_force_rows(&left, &right),
                "{left:?} {right:?}"
            );
        }
        // A row of the same stamp is the nearest (the last of them), and only nothing at all is none.
        let rows = |l: &[i64], r: &[i64]| nearest_rows(l, r).collect::<Vec<_>>();
        assert_eq!(rows(&[10, 20], &[10, 20, 30]), vec![Some(0), Some(1)]);
        assert_eq!(rows(&[5], &[5, 5]), vec![Some(1)]);
        assert_eq!(rows(&[5], &[]), vec![None]);
    }

    /// Sensors on one clock: a tracker at a quarter of the wrench's rate, each of its stamps a wrench
    /// stamp. Each tracker sample is matched to one run of wrench samples, in order, the one of its own
    /// stamp among them, so that the runs of one stamp count the tracker's samples. Without exact
    /// matches the rows went 1, 0, 1, 1, 2, 1, 2, 2, …: three runs a sample.
    #[test]
    fn sensors_on_one_clock_match_each_wrench_sample_to_a_tracker_sample_in_order() {
        let wrench: Vec<i64> = (0..400).map(|k| k * 1_000_000).collect();
        let tracker: Vec<i64> = (0..100).map(|k| k * 4_000_000).collect();
        let matched: Vec<usize> = nearest_rows(&wrench, &tracker).map(Option::unwrap).collect();
        assert_eq!(&matched[..9], &[0, 0, 1, 1, 1, 1, 2, 2, 2]);
        assert!(matched.windows(2).all(|w| w[0] <= w[1]), "{matched:?}");
        let runs = matched.chunk_by(|a, b| a == b).count();
        assert_eq!(runs, tracker.len());
        for (k, &t) in tracker.iter().enumerate() {
            assert_eq!(matched[(t / 1_000_000) as usize], k);
        }
    }

    #[test]
    fn events_that_run_backwards_or_to_the_end_of_time_give_empty_spans_not_inverted_ones() {
        let t = [0, 10, 20, 30, i64::MAX];
        let backwards = span_of(&t, 25, 5);
        assert_eq!((backwards.start, backwards.end), (3, 3));
        assert!(backwards.is_empty());
        let to_the_end = span_of(&t, 15, i64::MAX.saturating_add(1));
        assert_eq!((to_the_end.start, to_the_end.end), (2, 4));
        assert!(settled(backwards).is_empty());
    }

    #[test]
    fn the_streams_mean_joints_and_rotated_forces_are_the_aligned_samples_to_the_bit_in_either_order() {
        let robot = Robot::preset("sia10f-planar").unwrap();
        let names: Vec<String> = robot.joints().iter().map(|j| j.name.clone()).collect();
        let n = 50;
        let t: Vec<i64> = (0..n as i64).map(|i| i * 1_000_000).collect();
        let q: Vec<Vec<f64>> = (0..3)
            .map(|j| {
                (0..n)
                    .map(|i| 0.3 + 0.01 * (i as f64 * (j + 1) as f64).sin())
                    .collect()
            })
            .collect();
        let spans = [Span { start: 3, end: 17 }, Span { start: 30, end: 41 }];
        let mut means = Vec::new();
        for reversed in [false, true] {
            let mut joint_names = names.clone();
            if reversed {
                joint_names.reverse();
            }
            let (force, position) = (
                [1.0, 0.0, 0.0].map(|f| vec![f; n]),
                [0.5, 0.1, 0.0].map(|x| vec![x; n]),
            );
            let s = Streams {
                path: "test",
                wrench_t_ns: &t,
                force_n: [&force[0], &force[1], &force[2]],
                wrench_frame: "tool0",
                tracker_t_ns: &t,
                position_m: [&position[0], &position[1], &position[2]],
                position_names: crate::columns::POSITION_M,
                joints_t_ns: &t,
                q_rad: q.iter().map(Vec::as_slice).collect(),
                joint_names: &joint_names,
            };
            let (whole, whole_warnings) = align_streams(&s, &robot).unwrap();
            let (lean, rows, lean_warnings) = align_rows(&s, &robot).unwrap();
            assert_eq!(whole_warnings, lean_warnings);
            assert_eq!(whole_warnings.iter().any(|w| w.contains("by name")), reversed);
            assert!(lean.q_rad.is_empty() && whole.q_rad.len() == 3);
            assert_eq!(lean.force_n, whole.force_n);
            let bits = |v: DVector<f64>| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            let mean = rows.mean(&s, &spans);
            assert_eq!(bits(mean.clone()), bits(mean_q(&whole, &spans)));
            means.push(mean);
        }
        // Reversed names take the columns in reverse.
        assert_eq!(means[1][0], means[0][2]);
        assert_ne!(means[0][0], means[0][2]);
    }

    /// Link-side joints under load: the deflection is the shift at load from the last sample at rest
    /// force, a move at rest force is none, and streams handed over in parts give what they give whole.
    #[test]
    fn the_largest_deflection_is_the_shift_at_load_and_not_a_move_at_rest() {
        let loads = [Vector3::new(10.0, 0.0, 0.0), Vector3::new(0.0, -10.0, 0.0)];
        let (mut force, _) = posture_forces(0, &loads);
        let moving = 30;
        force.extend(vec![Vector3::zeros(); moving]);
        let (second, _) = posture_forces(0, &loads);
        force.extend(second);
        let n = force.len();
        let first = n - ZERO - 2 * (ZERO + 2 * RAMP + HOLD) - moving;
        // Joints sampled at every other wrench sample, deflected by 3 mrad per 10 N; a move of 0.2 rad.
        let t: Vec<i64> = (0..n as i64).map(|k| k * 1_000_000).collect();
        let joints_t: Vec<i64> = t.iter().step_by(2).map(|t| t + 1).collect();
        let q: Vec<f64> = joints_t
            .iter()
            .map(|&tj| {
                let k = (tj / 1_000_000) as usize;
                let place = if k < first {
                    0.0
                } else {
                    0.2 * ((k - first) as f64 / moving as f64).min(1.0)
                };
                place + 3e-4 * force[k].norm()
            })
            .collect();
        let other = vec![0.5; joints_t.len()];
        let force_n: [Vec<f64>; 3] = std::array::from_fn(|a| force.iter().map(|f| f[a]).collect());
        let forces = [&force_n[0][..], &force_n[1], &force_n[2]];
        let whole = largest_deflection(&t, forces, &joints_t, &[&q, &other]);
        // The holds ripple by ±1 %.
        assert!((whole - 3e-3).abs() < 0.011 * 3e-3, "{whole}");
        assert!((posture_tolerance(whole) - 0.01).abs() < 1e-12);
        assert!((posture_tolerance(0.02) - 0.04).abs() < 1e-12);
        // In parts of 37 wrench and 23 joint samples, the joints' parts running ahead.
        let mut scan = DeflectionScan::default();
        let (mut w, mut j) = (0, 0);
        while w < t.len() || j < joints_t.len() {
            let j_end = (j + 23).min(joints_t.len());
            scan.joints(&joints_t[j..j_end], &[&q[j..j_end], &other[j..j_end]]);
            j = j_end;
            let w_end = (w + 37).min(t.len());
            scan.wrench(&t[w..w_end], forces.map(|f| &f[w..w_end]));
            w = w_end;
        }
        assert_eq!(scan.finish().to_bits(), whole.to_bits());
    }

    #[test]
    fn load_plateaus_are_found_by_force_magnitude_with_ramps_excluded_and_zeros_around() {
        let loads = [Vector3::new(10.0, 0.0, 0.0), Vector3::new(0.0, -10.0, 0.0)];
        let (f, holds) = posture_forces(0, &loads);
        let n = f.len();
        let a = aligned(f, vec![vec![0.3; n]]);
        let windows = force_windows(&a, Span { start: 0, end: n });
        let labels: Vec<&str> = windows.iter().map(|(l, _)| l.as_str()).collect();
        assert_eq!(labels, ["zero", "x+", "zero", "y-", "zero"]);
        let segment = posture_from_windows(4, &windows, &a, MeanJoints::Aligned).unwrap();
        assert_eq!(segment.index, 4);
        assert!((segment.q_rad[0] - 0.3).abs() < 1e-12);
        assert_eq!(segment.plateaus.len(), 2);
        for (k, p) in segment.plateaus.iter().enumerate() {
            assert_eq!(p.span, holds[k], "{}", p.label);
            assert_eq!(p.zero_before, zero_span(0, k));
            assert_eq!(p.zero_after, Some(zero_span(0, k + 1)));
        }
    }

    /// A slow ramp in the F/T noise crosses a single threshold many times; each crossing used to open a
    /// load window of its own (loads of 4 N and 0.2 N in a ±40 N trial), which biased Kx by up to 2 %.
    #[test]
    fn slow_ramps_in_sensor_noise_give_one_window_per_load() {
        use rand::SeedableRng;
        use rand_distr::{Distribution, Normal};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let noise = Normal::new(0.0, 0.05).unwrap();
        // 40 N loads, ramps of 5000 samples (5 s at 1 kHz), holds of 2000, zeros of 2000.
        let loads = [Vector3::new(40.0, 0.0, 0.0), Vector3::new(0.0, -40.0, 0.0)];
        let (zero, ramp, hold) = (2000, 5000, 2000);
        let mut f: Vec<Vector3<f64>> = vec![Vector3::zeros(); zero];
        for load in &loads {
            f.extend((1..=ramp).map(|k| load * (k as f64 / ramp as f64)));
            f.extend(vec![*load; hold]);
            f.extend((0..ramp).rev().map(|k| load * (k as f64 / ramp as f64)));
            f.extend(vec![Vector3::zeros(); zero]);
        }
        let f: Vec<Vector3<f64>> = f
            .into_iter()
            .map(|v| v + Vector3::from_fn(|_, _| noise.sample(&mut rng)))
            .collect();
        let n = f.len();
        let a = aligned(f, vec![vec![0.3; n]]);
        let windows = force_windows(&a, Span { start: 0, end: n });
        let labels: Vec<&str> = windows.iter().map(|(l, _)| l.as_str()).collect();
        assert_eq!(labels, ["zero", "x+", "zero", "y-", "zero"]);
        // The zero windows hold no more of the ramps than their first 3 % (1.2 N), noise aside.
        for (_, s) in windows.iter().filter(|(l, _)| l == "zero") {
            assert!((s.start..s.end).all(|i| a.force_n[i].norm() < 1.5), "{s:?}");
        }
    }
}
