//! Alignment onto the wrench timeline and segmentation into postures, load plateaus and zero plateaus.

use nalgebra::{DVector, Vector3};
use nullstiff_model::Robot;
use polars::prelude::DataFrame;

use crate::columns::{
    DISPLACEMENT_M, FORCE_N, LOAD_STEP, POSITION_M, POSTURE, f64_column, joint_rad, time_column,
};
use crate::error::{AnalyzeError, Result};
use crate::read::Recording;

/// The recording on the wrench timeline: every wrench sample with the nearest tracker and joint sample.
#[derive(Debug, Clone)]
pub struct Aligned {
    /// Wrench stamps (ns).
    pub t_ns: Vec<i64>,
    /// Force in the base frame (N).
    pub force_n: Vec<Vector3<f64>>,
    /// Tracked TCP position or displacement (m).
    pub position_m: Vec<Vector3<f64>>,
    /// Stamp of the tracker sample matched to each wrench sample (ns): repeated values are one sample.
    pub tracker_t_ns: Vec<i64>,
    /// Joint positions matched to each wrench sample (rad), one column per joint; none where only a
    /// posture's mean was needed, taken from the streams ([`align_rows`], [`MeanJoints::Streams`]).
    pub q_rad: Vec<Vec<f64>>,
}

/// What a posture is aligned from: the wrench samples to align, and the tracker and joint streams to
/// match them with, each sorted by stamp. A [`Recording`]'s frames lend them ([`Streams::of`]), and so
/// does a posture of the stream reader, without a frame in between.
#[derive(Debug, Clone)]
pub struct Streams<'a> {
    /// The file, as errors name it.
    pub path: &'a str,
    /// Wrench stamps (ns).
    pub wrench_t_ns: &'a [i64],
    /// Force x, y, z in `wrench_frame` (N).
    pub force_n: [&'a [f64]; 3],
    /// Frame the wrench is expressed in.
    pub wrench_frame: &'a str,
    /// Tracker stamps (ns).
    pub tracker_t_ns: &'a [i64],
    /// Tracked position or displacement x, y, z (m).
    pub position_m: [&'a [f64]; 3],
    /// The tracker's column names, as errors name them.
    pub position_names: [&'static str; 3],
    /// Joint stamps (ns).
    pub joints_t_ns: &'a [i64],
    /// Joint positions (rad), one column per joint in file order.
    pub q_rad: Vec<&'a [f64]>,
    /// Joint names in file order.
    pub joint_names: &'a [String],
}

impl<'a> Streams<'a> {
    /// The streams of a recording's frames; the pose is preferred to the displacement.
    pub fn of(rec: &'a Recording) -> Result<Self> {
        let (tracker, names) = match (&rec.pose, &rec.displacement) {
            (Some(p), _) => (p, POSITION_M),
            (None, Some(d)) => (d, DISPLACEMENT_M),
            (None, None) => {
                return Err(AnalyzeError::MissingRole {
                    role: nullstiff_schemas::Role::TcpPose,
                    path: rec.path.clone(),
                    available: rec.topics.clone(),
                });
            }
        };
        let three = |df: &'a DataFrame, n: [&str; 3]| -> Result<[&'a [f64]; 3]> {
            Ok([
                f64_column(df, n[0])?,
                f64_column(df, n[1])?,
                f64_column(df, n[2])?,
            ])
        };
        Ok(Self {
            path: &rec.path,
            wrench_t_ns: time_column(&rec.wrench)?,
            force_n: three(&rec.wrench, FORCE_N)?,
            wrench_frame: &rec.wrench_frame,
            tracker_t_ns: time_column(tracker)?,
            position_m: three(tracker, names)?,
            position_names: names,
            joints_t_ns: time_column(&rec.joints)?,
            q_rad: (0..rec.joint_names.len())
                .map(|i| f64_column(&rec.joints, &joint_rad(i)))
                .collect::<Result<_>>()?,
            joint_names: &rec.joint_names,
        })
    }
}

/// The row of `right` (sorted stamps) nearest to each of `left` (sorted stamps), as the as-of join
/// this alignment was first written with (polars, strategy nearest, its default of no exact matches)
/// picks it: the last row strictly before, or the last row of the first stamp strictly after,
/// whichever is nearer, the later one on a tie; `None` where neither exists.
pub fn nearest_rows<'s>(left: &'s [i64], right: &'s [i64]) -> impl Iterator<Item = Option<usize>> + 's {
    let n = right.len();
    let (mut before, mut after) = (None::<usize>, 0usize);
    left.iter().map(move |&v| {
        while after < n && right[after] <= v {
            after += 1;
        }
        while after + 1 < n && right[after + 1] == right[after] {
            after += 1;
        }
        let mut cursor = before.unwrap_or(0);
        while cursor < after && right[cursor] < v {
            before = Some(cursor);
            cursor += 1;
        }
        match (before, right.get(after)) {
            (None, None) => None,
            (Some(b), None) => Some(b),
            (None, Some(_)) => Some(after),
            (Some(b), Some(&hi)) => match v.abs_diff(hi) <= v.abs_diff(right[b]) {
                true => Some(after),
                false => Some(b),
            },
        }
    })
}

/// Frames whose forces are already in the base frame.
fn is_base_frame(frame: &str) -> bool {
    matches!(frame, "" | "base_link" | "base" | "world" | "map")
}

/// Aligns tracker and joints onto the wrench timeline (as-of, nearest) and rotates tool- or sensor-frame
/// forces into the base frame with the robot model at the matched posture.
pub fn align(rec: &Recording, robot: &Robot) -> Result<(Aligned, Vec<String>)> {
    align_streams(&Streams::of(rec)?, robot)
}

/// [`align`] from the streams themselves.
pub fn align_streams(s: &Streams<'_>, robot: &Robot) -> Result<(Aligned, Vec<String>)> {
    let (mut aligned, joints, warnings) = align_rows(s, robot)?;
    aligned.q_rad = joints.gather(s);
    Ok((aligned, warnings))
}

/// Which joint sample of the streams is matched to each wrench sample, and which of their joint
/// columns is each of the robot's joints: the joints of [`align`] without copying them, for a reader
/// that needs only a posture's mean ([`JointRows::mean`]).
#[derive(Debug, Clone)]
pub struct JointRows {
    /// The joint sample of each wrench sample.
    rows: Vec<usize>,
    /// The streams' joint column of each of the robot's joints, in the robot's order.
    order: Vec<usize>,
}

impl JointRows {
    /// The streams' joint columns in the robot's order (a column they lack is empty).
    fn columns<'s>(&self, s: &Streams<'s>) -> Vec<&'s [f64]> {
        self.order
            .iter()
            .map(|&c| s.q_rad.get(c).copied().unwrap_or_default())
            .collect()
    }

    /// [`Aligned::q_rad`]: each joint's position at each wrench sample.
    fn gather(&self, s: &Streams<'_>) -> Vec<Vec<f64>> {
        self.columns(s)
            .into_iter()
            .map(|column| self.rows.iter().map(|&r| column[r]).collect())
            .collect()
    }

    /// The mean joint vector over the wrench samples of `spans`, summed as [`mean_q`] sums it.
    pub fn mean(&self, s: &Streams<'_>, spans: &[Span]) -> DVector<f64> {
        let columns = self.columns(s);
        mean_of(columns.len(), spans, |i, sum| {
            let r = self.rows[i];
            for (sum, q) in sum.iter_mut().zip(&columns) {
                *sum += q[r];
            }
        })
    }
}

/// [`align_streams`] but for the joints, which it matches without copying them: the aligned samples'
/// `q_rad` is empty.
pub fn align_rows(s: &Streams<'_>, robot: &Robot) -> Result<(Aligned, JointRows, Vec<String>)> {
    let mut warnings = Vec::new();
    let matched = |right: &[i64], name: &str| -> Result<Vec<usize>> {
        // Pushed into room for them all: collected through `Option` the rows would grow by doubling.
        let mut rows = Vec::with_capacity(s.wrench_t_ns.len());
        for row in nearest_rows(s.wrench_t_ns, right) {
            let row = row.ok_or_else(|| {
                AnalyzeError::Segmentation(format!("no {name} sample near some wrench samples"))
            })?;
            rows.push(row);
        }
        Ok(rows)
    };
    let tracker_rows = matched(s.tracker_t_ns, s.position_names[0])?;
    let mut joints = JointRows {
        rows: Vec::new(),
        order: (0..s.q_rad.len()).collect(),
    };
    if let Some(first) = s.q_rad.first() {
        joints.rows = matched(s.joints_t_ns, &joint_rad(0))?;
        debug_assert_eq!(first.len(), s.joints_t_ns.len());
    }
    // A foreign file may list the robot's joints in another order: take them by name.
    let robot_names: Vec<&str> = robot.joints().iter().map(|j| j.name.as_str()).collect();
    let file_names: Vec<&str> = s.joint_names.iter().map(String::as_str).collect();
    if file_names != robot_names
        && let Some(order) = robot_names
            .iter()
            .map(|name| file_names.iter().position(|n| n == name))
            .collect::<Option<Vec<usize>>>()
        && order.len() == file_names.len()
    {
        joints.order = order;
        warnings.push(format!(
            "the file lists the joints as {}; they were matched to the robot's by name",
            file_names.join(", ")
        ));
    }
    if joints.order.len() != robot.dof() {
        return Err(AnalyzeError::JointCountMismatch {
            robot: robot.name.clone(),
            robot_joints: robot.dof(),
            file_joints: joints.order.len(),
            names: s.joint_names.to_vec(),
        });
    }
    let [fx, fy, fz] = s.force_n;
    let mut force_n: Vec<Vector3<f64>> = (0..s.wrench_t_ns.len())
        .map(|i| Vector3::new(fx[i], fy[i], fz[i]))
        .collect();
    let [x, y, z] = s.position_m;
    let aligned = Aligned {
        t_ns: s.wrench_t_ns.to_vec(),
        force_n: Vec::new(),
        position_m: tracker_rows
            .iter()
            .map(|&r| Vector3::new(x[r], y[r], z[r]))
            .collect(),
        tracker_t_ns: tracker_rows.iter().map(|&r| s.tracker_t_ns[r]).collect(),
        q_rad: Vec::new(),
    };
    if !is_base_frame(s.wrench_frame) {
        if s.wrench_frame.contains("tool")
            || s.wrench_frame.contains("tcp")
            || s.wrench_frame.contains("sensor")
            || s.wrench_frame.contains("flange")
        {
            let columns = joints.columns(s);
            for (f, &r) in force_n.iter_mut().zip(&joints.rows) {
                let q = DVector::from_iterator(columns.len(), columns.iter().map(|c| c[r]));
                let rotation = robot.kinematics(&q)?.base_from_tcp.rotation;
                *f = rotation * *f;
            }
            warnings.push(format!(
                "forces in frame `{}` were rotated into the base frame with the robot model",
                s.wrench_frame
            ));
        } else {
            warnings.push(format!(
                "unknown wrench frame `{}`: taken as the base frame",
                s.wrench_frame
            ));
        }
    }
    Ok((Aligned { force_n, ..aligned }, joints, warnings))
}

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
}

/// Thresholds of automatic segmentation; `None` derives them from the data.
#[derive(Debug, Clone, Copy, Default)]
pub struct SegmentOptions {
    /// Joint speed (rad per joint sample) above which the robot is moving.
    pub motion_threshold_rad: Option<f64>,
    /// Stationary runs closer than this (rad, max over joints) are one posture.
    pub posture_tolerance_rad: Option<f64>,
    /// Ignore trial events even when present.
    pub ignore_events: bool,
}

/// The samples in `[from, to)`; empty, never inverted, when a foreign file's events run backwards.
fn span_of(t: &[i64], from: i64, to: i64) -> Span {
    let start = t.partition_point(|&x| x < from);
    Span {
        start,
        end: t.partition_point(|&x| x < to).max(start),
    }
}

/// Postures and plateaus from trial events when present, otherwise from the data.
pub fn segment(
    rec: &Recording,
    a: &Aligned,
    opts: &SegmentOptions,
) -> Result<(Vec<PostureSegment>, &'static str)> {
    let segments = match (&rec.events, opts.ignore_events) {
        (Some(events), false) => (from_events(events, a)?, "events"),
        _ => (automatic(rec, a, opts)?, "automatic"),
    };
    if segments.0.is_empty() {
        return Err(AnalyzeError::Segmentation(
            "no posture with load plateaus was found".into(),
        ));
    }
    Ok(segments)
}

/// One trial event's load step, from its stamp to the next event's (ns).
#[derive(Debug, Clone, PartialEq)]
pub struct EventWindow {
    /// The event's load step (`zero`, `x+`, …).
    pub label: String,
    /// Its stamp.
    pub from_ns: i64,
    /// The next event's stamp, or `end_ns` for the last one.
    pub to_ns: i64,
}

/// Trial events (sorted by stamp) grouped into postures as the trial ran them: each run of events of
/// one posture, `move` events and those of no posture left out, gives that posture's windows. The last
/// event's window ends at `end_ns`. Every group but the last is final once its events are known: a
/// later event cannot change it.
pub fn event_postures(
    t: &[i64],
    postures: &[i32],
    labels: &[String],
    end_ns: i64,
) -> Vec<(usize, Vec<EventWindow>)> {
    let mut out: Vec<(usize, Vec<EventWindow>)> = Vec::new();
    for i in 0..t.len().min(postures.len()).min(labels.len()) {
        let to_ns = t.get(i + 1).copied().unwrap_or(end_ns);
        let label = labels[i].as_str();
        if label == "move" || postures[i] < 0 {
            continue;
        }
        let p = postures[i] as usize;
        if out.last().is_none_or(|(q, _)| *q != p) {
            out.push((p, Vec::new()));
        }
        if let Some((_, windows)) = out.last_mut() {
            windows.push(EventWindow {
                label: label.to_string(),
                from_ns: t[i],
                to_ns,
            });
        }
    }
    out
}

/// Posture `index` of an event segmentation: its windows on the samples of `a`, which must hold them.
pub fn posture_of_events(
    index: usize,
    windows: &[EventWindow],
    a: &Aligned,
    joints: MeanJoints<'_>,
) -> Result<PostureSegment> {
    let spans: Vec<(String, Span)> = windows
        .iter()
        .map(|w| (w.label.clone(), span_of(&a.t_ns, w.from_ns, w.to_ns)))
        .collect();
    posture_from_windows(index, &spans, a, joints)
}

/// Where a posture's mean joints are taken from.
#[derive(Debug, Clone, Copy)]
pub enum MeanJoints<'a> {
    /// The aligned samples' own (`Aligned::q_rad`).
    Aligned,
    /// The streams they were aligned from, by their rows ([`align_rows`]).
    Streams(&'a JointRows, &'a Streams<'a>),
}

fn from_events(events: &DataFrame, a: &Aligned) -> Result<Vec<PostureSegment>> {
    let t = time_column(events)?;
    let postures: Vec<i32> = events.column(POSTURE)?.i32()?.into_no_null_iter().collect();
    let label_column = events.column(LOAD_STEP)?.str()?;
    let labels: Vec<String> = (0..label_column.len())
        .map(|i| label_column.get(i).unwrap_or("").to_string())
        .collect();
    let end_of_data = a.t_ns.last().copied().unwrap_or(0).saturating_add(1);
    event_postures(t, &postures, &labels, end_of_data)
        .into_iter()
        .map(|(p, windows)| posture_of_events(p, &windows, a, MeanJoints::Aligned))
        .filter(|r| r.as_ref().map_or(true, |s| !s.plateaus.is_empty()))
        .collect()
}

fn is_zero_label(label: &str) -> bool {
    label.is_empty() || label == "zero"
}

/// Trims a zero window to its settled part (drops the first and last 10 %).
fn settled(span: Span) -> Span {
    let trim = span.len() / 10;
    Span {
        start: span.start + trim,
        end: span.end - trim,
    }
}

/// The hold of a load window: samples at ≥ 97 % of the window's 90th-percentile force magnitude.
fn hold_of(window: Span, a: &Aligned) -> Option<Span> {
    let mags: Vec<f64> = (window.start..window.end).map(|i| a.force_n[i].norm()).collect();
    if mags.len() < 3 {
        return None;
    }
    let mut sorted = mags.clone();
    let level = *sorted
        .select_nth_unstable_by((mags.len() * 9) / 10, f64::total_cmp)
        .1;
    let first = mags.iter().position(|&m| m >= 0.97 * level)?;
    let last = mags.iter().rposition(|&m| m >= 0.97 * level)?;
    (last > first).then_some(Span {
        start: window.start + first,
        end: window.start + last + 1,
    })
}

fn posture_from_windows(
    index: usize,
    windows: &[(String, Span)],
    a: &Aligned,
    joints: MeanJoints<'_>,
) -> Result<PostureSegment> {
    let mut plateaus = Vec::new();
    let mut zeros = Vec::new();
    for (k, (label, span)) in windows.iter().enumerate() {
        if span.is_empty() {
            continue;
        }
        if is_zero_label(label) {
            zeros.push(settled(*span));
            continue;
        }
        let before = windows[..k]
            .iter()
            .rev()
            .find(|(l, s)| is_zero_label(l) && !s.is_empty())
            .map(|(_, s)| settled(*s));
        let after = windows[k + 1..]
            .iter()
            .find(|(l, s)| is_zero_label(l) && !s.is_empty())
            .map(|(_, s)| settled(*s));
        let (Some(zero_before), Some(hold)) = (before.or(after), hold_of(*span, a)) else {
            continue;
        };
        plateaus.push(Plateau {
            label: label.clone(),
            span: hold,
            window: *span,
            zero_before,
            zero_after: after.filter(|_| before.is_some()),
        });
    }
    Ok(PostureSegment {
        index,
        q_rad: match joints {
            MeanJoints::Aligned => mean_q(a, &zeros),
            MeanJoints::Streams(rows, streams) => rows.mean(streams, &zeros),
        },
        plateaus,
    })
}

fn mean_q(a: &Aligned, spans: &[Span]) -> DVector<f64> {
    mean_of(a.q_rad.len(), spans, |i, sum| {
        for (sum, q) in sum.iter_mut().zip(&a.q_rad) {
            *sum += q[i];
        }
    })
}

/// The mean of `n` values over the samples of `spans`, each sample's added to the sums by `add`.
fn mean_of(n: usize, spans: &[Span], mut add: impl FnMut(usize, &mut DVector<f64>)) -> DVector<f64> {
    let mut sum = DVector::zeros(n);
    let mut count = 0usize;
    for s in spans {
        for i in s.start..s.end {
            add(i, &mut sum);
            count += 1;
        }
    }
    if count > 0 {
        sum / count as f64
    } else {
        DVector::zeros(n)
    }
}

/// The motion threshold automatic segmentation derives from the joint steps (rad, the largest over
/// the joints from one joint sample to the next, in order): 20 times their median, at least 1e-5.
/// At rest the step is encoder noise or deflection under load; moving is orders of magnitude more.
pub fn motion_threshold(mut steps: Vec<f64>) -> f64 {
    let median = if steps.is_empty() {
        0.0
    } else {
        let mid = steps.len() / 2;
        *steps.select_nth_unstable_by(mid, f64::total_cmp).1
    };
    (20.0 * median).max(1e-5)
}

/// The largest step over the joints between two joint samples (rad).
pub fn joint_step(before: &[f64], after: &[f64]) -> f64 {
    before
        .iter()
        .zip(after)
        .map(|(b, a)| (a - b).abs())
        .fold(0.0, f64::max)
}

/// Stationary runs shorter than this many joint samples are motion.
const MIN_RUN: usize = 10;

/// Automatic segmentation's postures, found as the joint samples arrive: runs of samples whose steps
/// stay below the motion threshold, neighbouring runs of one posture merged (deflection under load
/// moves link-side encoders a little). The file's analysis and the posture-by-posture stream both
/// feed every joint sample through it.
#[derive(Debug, Clone)]
pub struct Stationary {
    threshold_rad: f64,
    tolerance_rad: f64,
    previous: Vec<f64>,
    /// The run in progress: its first and last stamp, the sum of its samples, their number.
    run: (i64, i64, Vec<f64>, usize),
    /// The cluster in progress: first and last stamp, and its first run's mean.
    cluster: Option<(i64, i64, DVector<f64>)>,
    /// Clusters complete, as stamp windows `[from, to)`, oldest first.
    closed: std::collections::VecDeque<(i64, i64)>,
}

impl Stationary {
    /// With the motion threshold (rad per joint sample) and the posture tolerance (rad).
    pub fn new(threshold_rad: f64, tolerance_rad: f64) -> Self {
        Self {
            threshold_rad,
            tolerance_rad,
            previous: Vec::new(),
            run: (0, 0, Vec::new(), 0),
            cluster: None,
            closed: Default::default(),
        }
    }

    /// The next joint sample, stamped `t_ns`.
    pub fn push(&mut self, t_ns: i64, q_rad: &[f64]) {
        if !self.previous.is_empty() && joint_step(&self.previous, q_rad) > self.threshold_rad {
            self.end_run();
        }
        self.previous.clear();
        self.previous.extend_from_slice(q_rad);
        let (first, last, sum, n) = &mut self.run;
        if *n == 0 {
            *first = t_ns;
            sum.clear();
            sum.resize(q_rad.len(), 0.0);
        }
        *last = t_ns;
        for (s, q) in sum.iter_mut().zip(q_rad) {
            *s += q;
        }
        *n += 1;
    }

    /// The end of the data: the run and the cluster in progress are complete.
    pub fn finish(&mut self) {
        self.end_run();
        if let Some((first, last, _)) = self.cluster.take() {
            self.closed.push_back((first, last.saturating_add(1)));
        }
    }

    /// The oldest complete cluster's stamp window `[from, to)`, taken.
    pub fn next_closed(&mut self) -> Option<(i64, i64)> {
        self.closed.pop_front()
    }

    /// [`Stationary::next_closed`], left in place.
    pub fn peek_closed(&self) -> Option<(i64, i64)> {
        self.closed.front().copied()
    }

    fn end_run(&mut self) {
        let (first, last, sum, n) = std::mem::take(&mut self.run);
        if n < MIN_RUN {
            self.run.2 = sum;
            return;
        }
        let mean = DVector::from_iterator(sum.len(), sum.iter().map(|s| s / n as f64));
        match &mut self.cluster {
            Some((_, end, q)) if (&mean - &*q).amax() < self.tolerance_rad => *end = last,
            cluster => {
                if let Some((from, to, _)) = cluster.replace((first, last, mean)) {
                    self.closed.push_back((from, to.saturating_add(1)));
                }
            }
        }
        self.run.2 = sum;
    }
}

/// The motion threshold and posture tolerance of `opts`, the threshold derived from `steps` (see
/// [`motion_threshold`]) unless given.
pub fn automatic_thresholds(opts: &SegmentOptions, steps: impl FnOnce() -> Vec<f64>) -> (f64, f64) {
    let threshold = opts
        .motion_threshold_rad
        .unwrap_or_else(|| motion_threshold(steps()));
    (threshold, opts.posture_tolerance_rad.unwrap_or(0.01))
}

/// Automatic segmentation: stationary clusters of joint positions, then load and zero plateaus of the
/// force magnitude within each.
fn automatic(rec: &Recording, a: &Aligned, opts: &SegmentOptions) -> Result<Vec<PostureSegment>> {
    let jt = time_column(&rec.joints)?;
    let cols: Vec<&[f64]> = (0..rec.joint_names.len())
        .map(|i| f64_column(&rec.joints, &joint_rad(i)))
        .collect::<Result<_>>()?;
    let sample = |k: usize| -> Vec<f64> { cols.iter().map(|c| c[k]).collect() };
    let (threshold, tolerance) = automatic_thresholds(opts, || {
        (1..jt.len())
            .map(|k| joint_step(&sample(k - 1), &sample(k)))
            .collect()
    });
    let mut stationary = Stationary::new(threshold, tolerance);
    for (k, &t) in jt.iter().enumerate() {
        stationary.push(t, &sample(k));
    }
    stationary.finish();
    let mut out = Vec::new();
    while let Some((from, to)) = stationary.next_closed() {
        let span = span_of(&a.t_ns, from, to);
        if let Some(segment) = posture_of_samples(out.len(), a, span, MeanJoints::Aligned)? {
            out.push(segment);
        }
    }
    Ok(out)
}

/// Posture `index` of automatic segmentation over the samples `span` of `a`: its load and zero
/// plateaus found by the force magnitude; `None` if it has no load plateau.
pub fn posture_of_samples(
    index: usize,
    a: &Aligned,
    span: Span,
    joints: MeanJoints<'_>,
) -> Result<Option<PostureSegment>> {
    let windows = force_windows(a, span);
    let segment = posture_from_windows(index, &windows, a, joints)?;
    Ok((!segment.plateaus.is_empty()).then_some(segment))
}

/// Splits a posture's samples into zero and load windows by the force magnitude. A slow ramp crosses
/// any one threshold many times in the sensor's noise, and each crossing would open a window of its
/// own; so the magnitude must rise above 15 % of the peak to start a load and fall below 5 % to end it.
/// A zero window then keeps only the samples between its first and last below 3 % of the peak, so
/// the tails of slow ramps stay out of the zero plateaus.
fn force_windows(a: &Aligned, span: Span) -> Vec<(String, Span)> {
    let mags: Vec<f64> = (span.start..span.end).map(|i| a.force_n[i].norm()).collect();
    if mags.is_empty() {
        return Vec::new();
    }
    let mut sorted = mags.clone();
    let peak = *sorted
        .select_nth_unstable_by((mags.len() * 99) / 100, f64::total_cmp)
        .1;
    let (enter, leave, rest) = (0.15 * peak, 0.05 * peak, 0.03 * peak);
    let mut loaded = Vec::with_capacity(mags.len());
    let mut state = mags[0] > enter;
    for &m in &mags {
        state = if state { m >= leave } else { m > enter };
        loaded.push(state);
    }
    let mut windows: Vec<(String, Span)> = Vec::new();
    let mut k = 0;
    while k < mags.len() {
        let state = loaded[k];
        let mut j = k;
        while j < mags.len() && loaded[j] == state {
            j += 1;
        }
        let (mut from, mut to) = (k, j);
        if !state {
            from = (k..j).find(|&i| mags[i] < rest).unwrap_or(j);
            to = (from..j)
                .rposition(|i| mags[i] < rest)
                .map_or(from, |r| from + r + 1);
        }
        let s = Span {
            start: span.start + from,
            end: span.start + to,
        };
        if s.len() >= 5 {
            let label = if state {
                direction_label(a, s)
            } else {
                "zero".to_string()
            };
            windows.push((label, s));
        }
        k = j;
    }
    windows
}

/// `x+`, `y-`, … from the dominant component of the mean force.
fn direction_label(a: &Aligned, s: Span) -> String {
    let mean: Vector3<f64> = (s.start..s.end).map(|i| a.force_n[i]).sum::<Vector3<f64>>() / s.len() as f64;
    let (axis, value) = mean
        .iter()
        .enumerate()
        .max_by(|x, y| x.1.abs().total_cmp(&y.1.abs()))
        .map(|(i, v)| (i, *v))
        .unwrap_or((0, 0.0));
    format!(
        "{}{}",
        ["x", "y", "z"][axis],
        if value >= 0.0 { "+" } else { "-" }
    )
}

#[cfg(test)]
mod tests {
    use nullstiff_schemas::file::FileExtras;
    use polars::prelude::{Column, DataFrame, NamedFrom, Series};

    use super::*;
    use crate::columns::{ORIENTATION_XYZW, T_NS, TORQUE_NM};

    /// The rows [`nearest_rows`]'s rule picks, by brute force: the last row strictly before each stamp
    /// or the last row of the first stamp strictly after it, the nearer, the later one on a tie.
    fn brute_force_rows(left: &[i64], right: &[i64]) -> Vec<Option<usize>> {
        left.iter()
            .map(|&v| {
                let before = right.iter().rposition(|&r| r < v);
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
        // Exact matches are not taken (the join's default), and a stamp with nothing else has none.
        let rows = |l: &[i64], r: &[i64]| nearest_rows(l, r).collect::<Vec<_>>();
        assert_eq!(rows(&[10, 20], &[10, 20, 30]), vec![Some(1), Some(2)]);
        assert_eq!(rows(&[5], &[5]), vec![None]);
    }

    fn frame(cols: Vec<(&str, Vec<f64>)>, t: Vec<i64>) -> DataFrame {
        let mut c: Vec<Column> = vec![Series::new(T_NS.into(), t).into()];
        c.extend(cols.into_iter().map(|(n, v)| Series::new(n.into(), v).into()));
        DataFrame::new_infer_height(c).unwrap()
    }

    fn constant(names: &[&'static str], values: &[f64], n: usize) -> Vec<(&'static str, Vec<f64>)> {
        names.iter().zip(values).map(|(&c, &v)| (c, vec![v; n])).collect()
    }

    /// A recording with constant wrench and pose and the joint positions `q_rad` (one vector per joint)
    /// at stamps `t`.
    fn recording_with(wrench_frame: &str, t: Vec<i64>, q_rad: Vec<Vec<f64>>) -> Recording {
        let n = t.len();
        let joint_cols: Vec<String> = (0..q_rad.len()).map(joint_rad).collect();
        let joints = joint_cols.iter().map(String::as_str).zip(q_rad).collect();
        let mut wrench = constant(&FORCE_N, &[1.0, 0.0, 0.0], n);
        wrench.extend(constant(&TORQUE_NM, &[0.0; 3], n));
        let mut pose = constant(&POSITION_M, &[0.5, 0.1, 0.0], n);
        pose.extend(constant(&ORIENTATION_XYZW, &[0.0, 0.0, 0.0, 1.0], n));
        Recording {
            path: "test".into(),
            wrench: frame(wrench, t.clone()),
            wrench_frame: wrench_frame.into(),
            joint_names: joint_cols.iter().map(|c| format!("joint {c}")).collect(),
            joints: frame(joints, t.clone()),
            joint_side: nullstiff_schemas::live::PositionSide::Link,
            pose: Some(frame(pose, t)),
            displacement: None,
            events: None,
            extras: FileExtras::default(),
            warnings: vec![],
            topics: vec![],
        }
    }

    fn recording(wrench_frame: &str) -> Recording {
        recording_with(wrench_frame, vec![0, 1_000_000, 2_000_000], vec![vec![0.5; 3]; 3])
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
    fn tool_frame_forces_are_rotated_into_the_base_frame_and_base_forces_are_not() {
        let robot = Robot::preset("sia10f-planar").unwrap();
        // The planar tool frame is rotated by q0 + q1 + q2 = 1.5 rad about z.
        let (a, warnings) = align(&recording("tool0"), &robot).unwrap();
        let expected = Vector3::new(1.5f64.cos(), 1.5f64.sin(), 0.0);
        assert!((a.force_n[1] - expected).norm() < 1e-12, "{}", a.force_n[1]);
        assert!(warnings[0].contains("rotated"));
        let (a, warnings) = align(&recording("base_link"), &robot).unwrap();
        assert_eq!(a.force_n[1], Vector3::new(1.0, 0.0, 0.0));
        assert!(warnings.is_empty());
    }

    #[test]
    fn the_streams_mean_joints_and_rotated_forces_are_the_aligned_samples_to_the_bit_in_either_order() {
        let robot = Robot::preset("sia10f-planar").unwrap();
        let names: Vec<String> = robot.joints().iter().map(|j| j.name.clone()).collect();
        let n = 50;
        let t: Vec<i64> = (0..n).map(|i| i * 1_000_000).collect();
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
            let mut rec = recording_with("tool0", t.clone(), q.clone());
            rec.joint_names = names.clone();
            if reversed {
                rec.joint_names.reverse();
            }
            let s = Streams::of(&rec).unwrap();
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

    const ZERO: usize = 40;
    const RAMP: usize = 4;
    const HOLD: usize = 60;

    /// One posture's force: zero, then per load a ramp up, a hold, a ramp down and zero again; with a
    /// ripple of ±1 % on the holds. Returns the forces and the hold spans.
    fn posture_forces(start: usize, loads: &[Vector3<f64>]) -> (Vec<Vector3<f64>>, Vec<Span>) {
        let mut f = vec![Vector3::zeros(); ZERO];
        let mut holds = Vec::new();
        for load in loads {
            f.extend((1..=RAMP).map(|k| load * (k as f64 / (RAMP + 1) as f64)));
            let from = start + f.len();
            f.extend((0..HOLD).map(|k| load * (1.0 + 0.01 * (k as f64).sin())));
            holds.push(Span {
                start: from,
                end: from + HOLD,
            });
            f.extend((1..=RAMP).rev().map(|k| load * (k as f64 / (RAMP + 1) as f64)));
            f.extend(vec![Vector3::zeros(); ZERO]);
        }
        (f, holds)
    }

    fn aligned(force_n: Vec<Vector3<f64>>, q_rad: Vec<Vec<f64>>) -> Aligned {
        let t_ns: Vec<i64> = (0..force_n.len() as i64).map(|k| k * 1_000_000).collect();
        Aligned {
            position_m: vec![Vector3::zeros(); force_n.len()],
            tracker_t_ns: t_ns.clone(),
            t_ns,
            force_n,
            q_rad,
        }
    }

    /// The settled part of the zero plateau `k` of a posture starting at `start` (10 % trimmed).
    fn zero_span(start: usize, k: usize) -> Span {
        let from = start + k * (ZERO + 2 * RAMP + HOLD);
        Span {
            start: from + ZERO / 10,
            end: from + ZERO - ZERO / 10,
        }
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

    #[test]
    fn automatic_segmentation_splits_postures_where_the_joints_move() {
        let loads = [
            Vector3::new(10.0, 0.0, 0.0),
            Vector3::new(0.0, 10.0, 0.0),
            Vector3::new(-10.0, 0.0, 0.0),
        ];
        let (first, holds_first) = posture_forces(0, &loads);
        let moving = 20;
        let second_start = first.len() + moving;
        let (second, holds_second) = posture_forces(second_start, &loads);
        let (q_first, q_second) = (0.2, 0.7);
        let mut force = first.clone();
        force.extend(vec![Vector3::zeros(); moving]);
        force.extend(second.iter().copied());
        let q: Vec<f64> = (0..force.len())
            .map(|k| match k {
                k if k < first.len() => q_first,
                k if k < second_start => {
                    q_first + (q_second - q_first) * (k - first.len() + 1) as f64 / (moving + 1) as f64
                }
                _ => q_second,
            })
            .collect();
        let q_rad = vec![q.clone(), q.iter().map(|x| -x).collect()];
        let a = aligned(force, q_rad.clone());
        let rec = recording_with("base_link", a.t_ns.clone(), q_rad);
        let (postures, how) = segment(&rec, &a, &SegmentOptions::default()).unwrap();
        assert_eq!(how, "automatic");
        assert_eq!(postures.len(), 2);
        for (p, (q, holds, start)) in postures.iter().zip([
            (q_first, &holds_first, 0),
            (q_second, &holds_second, second_start),
        ]) {
            assert!((p.q_rad[0] - q).abs() < 1e-12 && (p.q_rad[1] + q).abs() < 1e-12);
            let labels: Vec<&str> = p.plateaus.iter().map(|l| l.label.as_str()).collect();
            assert_eq!(labels, ["x+", "y+", "x-"]);
            let spans: Vec<Span> = p.plateaus.iter().map(|l| l.span).collect();
            assert_eq!(&spans, holds);
            assert_eq!(p.plateaus[1].zero_before, zero_span(start, 1));
        }
    }

    #[test]
    fn events_give_the_windows_and_labels_when_present() {
        let loads = [Vector3::new(0.0, 0.0, 5.0), Vector3::new(0.0, 0.0, -5.0)];
        let (f, holds) = posture_forces(0, &loads);
        let n = f.len();
        let a = aligned(f, vec![vec![0.1; n]]);
        // Each event opens its window at the start of its section: zero, load (ramp included), zero, ….
        let period = ZERO + 2 * RAMP + HOLD;
        let mut t = Vec::new();
        let mut labels = Vec::new();
        for k in 0..loads.len() {
            t.extend([k * period, k * period + ZERO]);
            labels.extend(["zero", if k == 0 { "up" } else { "down" }]);
        }
        t.push(loads.len() * period);
        labels.push("zero");
        let t_ns: Vec<i64> = t.iter().map(|&k| a.t_ns[k]).collect();
        let mut rec = recording_with("base_link", a.t_ns.clone(), vec![vec![0.1; n]]);
        let events = DataFrame::new_infer_height(vec![
            Series::new(T_NS.into(), t_ns).into(),
            Series::new(POSTURE.into(), vec![0i32; labels.len()]).into(),
            Series::new(LOAD_STEP.into(), labels).into(),
        ])
        .unwrap();
        rec.events = Some(events);
        let (postures, how) = segment(&rec, &a, &SegmentOptions::default()).unwrap();
        assert_eq!(how, "events");
        assert_eq!(postures.len(), 1);
        let labels: Vec<&str> = postures[0].plateaus.iter().map(|l| l.label.as_str()).collect();
        assert_eq!(labels, ["up", "down"]);
        for (k, p) in postures[0].plateaus.iter().enumerate() {
            assert_eq!(p.span, holds[k]);
            assert_eq!(p.zero_before, zero_span(0, k));
        }
        let ignored = SegmentOptions {
            ignore_events: true,
            ..SegmentOptions::default()
        };
        assert_eq!(segment(&rec, &a, &ignored).unwrap().1, "automatic");
    }
}
