//! Where the postures are: the trial events grouped by posture, or without events the stationary
//! clusters of the joints, with the thresholds automatic segmentation derives from the data.

use nalgebra::DVector;

use super::SegmentOptions;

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

/// Trial events as columns, sorted by stamp.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TrialEvents {
    /// Stamps (ns).
    pub t_ns: Vec<i64>,
    /// Posture index of each (negative for events of no posture).
    pub postures: Vec<i32>,
    /// Load-step label of each (`zero`, `move`, `x+`, …).
    pub labels: Vec<String>,
}

/// The stamp windows `[from, to)` of the stationary clusters of joint samples at `t_ns` (one column
/// per joint in `q_rad`), oldest first.
pub fn stationary_clusters(
    t_ns: &[i64],
    q_rad: &[&[f64]],
    threshold_rad: f64,
    tolerance_rad: f64,
) -> Vec<(i64, i64)> {
    let mut sample = Vec::with_capacity(q_rad.len());
    let mut stationary = Stationary::new(threshold_rad, tolerance_rad);
    for (k, &t) in t_ns.iter().enumerate() {
        sample.clear();
        sample.extend(q_rad.iter().map(|c| c[k]));
        stationary.push(t, &sample);
    }
    stationary.finish();
    std::iter::from_fn(|| stationary.next_closed()).collect()
}
