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

/// The posture tolerance of automatic segmentation when neither `--posture-tolerance` nor the data
/// say more (rad): stationary runs closer than this are one posture.
pub const DEFAULT_POSTURE_TOLERANCE_RAD: f64 = 0.01;

/// The posture tolerance for the largest joint deflection under load the data show (rad, see
/// [`Deflections`]): twice that deflection, so that a hold's stationary run stays with its posture
/// however soft the arm, and at least [`DEFAULT_POSTURE_TOLERANCE_RAD`]. Postures closer than that
/// cannot be told from a load's deflection by the joints alone.
pub fn posture_tolerance(largest_deflection_rad: f64) -> f64 {
    (2.0 * largest_deflection_rad).max(DEFAULT_POSTURE_TOLERANCE_RAD)
}

/// The motion threshold and posture tolerance of `opts`: the threshold derived from `steps` (see
/// [`motion_threshold`]) and the tolerance from the largest deflection (see [`posture_tolerance`])
/// unless given.
pub fn automatic_thresholds(
    opts: &SegmentOptions,
    steps: impl FnOnce() -> Vec<f64>,
    largest_deflection_rad: impl FnOnce() -> f64,
) -> (f64, f64) {
    let threshold = opts
        .motion_threshold_rad
        .unwrap_or_else(|| motion_threshold(steps()));
    let tolerance = opts
        .posture_tolerance_rad
        .unwrap_or_else(|| posture_tolerance(largest_deflection_rad()));
    (threshold, tolerance)
}

/// A wrench sample below this share of the largest force so far, or below half of [`LOADED_MIN_N`],
/// is at rest force (the first share of force windows' hysteresis).
const REST_SHARE: f64 = 0.05;
/// A wrench sample above this share of the largest force so far, and above [`LOADED_MIN_N`], is loaded
/// (where force windows start a load).
const LOADED_SHARE: f64 = 0.15;
/// The smallest force that loads (N): below it, F/T bias and noise.
const LOADED_MIN_N: f64 = 1.0;

/// The largest joint deflection under load: how far a joint sample taken at load has moved from the
/// last one taken at rest force (rad, max over joints). Link-side encoders move by the deflection as
/// the force changes, while moves between postures happen at rest force, where the reference follows
/// them. Fed the wrench and joint samples in stamp order ([`DeflectionScan`]); the largest force so far
/// tells rest from load, so the estimate needs no second pass. Motor-side encoders show none.
#[derive(Debug, Clone, Default)]
pub struct Deflections {
    /// The largest force magnitude so far (N).
    peak_n: f64,
    /// The force magnitude of the latest wrench sample (N).
    force_n: f64,
    /// The latest joint sample at rest force.
    rest_rad: Vec<f64>,
    largest_rad: f64,
}

impl Deflections {
    /// The next wrench sample's force magnitude (N).
    pub fn wrench(&mut self, force_n: f64) {
        self.force_n = force_n;
        self.peak_n = self.peak_n.max(force_n);
    }

    /// The next joint sample (rad).
    pub fn joints(&mut self, q_rad: &[f64]) {
        if self.force_n < (REST_SHARE * self.peak_n).max(0.5 * LOADED_MIN_N) {
            self.rest_rad.clear();
            self.rest_rad.extend_from_slice(q_rad);
        } else if self.force_n >= LOADED_SHARE * self.peak_n
            && self.force_n > LOADED_MIN_N
            && self.rest_rad.len() == q_rad.len()
        {
            self.largest_rad = self.largest_rad.max(joint_step(&self.rest_rad, q_rad));
        }
    }

    /// The largest deflection so far (rad).
    pub fn largest_rad(&self) -> f64 {
        self.largest_rad
    }
}

/// The largest deflection ([`Deflections`]) of whole streams: wrench stamps (ns) and force x, y, z (N,
/// any frame), joint stamps and one column per joint (rad), each sorted; a joint sample is taken after
/// the wrench samples stamped at or before it, as [`DeflectionScan`] takes them.
pub fn largest_deflection(
    wrench_t_ns: &[i64],
    force_n: [&[f64]; 3],
    joints_t_ns: &[i64],
    q_rad: &[&[f64]],
) -> f64 {
    let mut deflections = Deflections::default();
    let mut sample = Vec::with_capacity(q_rad.len());
    let mut w = 0;
    for (k, &t) in joints_t_ns.iter().enumerate() {
        while w < wrench_t_ns.len() && wrench_t_ns[w] <= t {
            deflections.wrench(magnitude(force_n, w));
            w += 1;
        }
        sample.clear();
        sample.extend(q_rad.iter().map(|c| c[k]));
        deflections.joints(&sample);
    }
    deflections.largest_rad()
}

fn magnitude([x, y, z]: [&[f64]; 3], k: usize) -> f64 {
    (x[k] * x[k] + y[k] * y[k] + z[k] * z[k]).sqrt()
}

/// [`Deflections`] fed in stamp order from wrench and joint samples that arrive in parts, each stream
/// sorted: a sample is taken once the other stream has reached its stamp (a joint sample after the
/// wrench samples stamped at or before it), so the parts give what one merge of the whole streams
/// gives.
#[derive(Debug, Clone, Default)]
pub struct DeflectionScan {
    deflections: Deflections,
    wrench: std::collections::VecDeque<(i64, f64)>,
    /// Joint samples waiting, their values one after another.
    joints: std::collections::VecDeque<(i64, usize)>,
    values: std::collections::VecDeque<f64>,
    sample: Vec<f64>,
}

impl DeflectionScan {
    /// Wrench samples: stamps (ns) and force x, y, z (N, any frame).
    pub fn wrench(&mut self, t_ns: &[i64], force_n: [&[f64]; 3]) {
        for (k, &t) in t_ns.iter().enumerate() {
            self.wrench.push_back((t, magnitude(force_n, k)));
        }
        self.merge(false);
    }

    /// Joint samples: stamps (ns) and one column per joint (rad).
    pub fn joints(&mut self, t_ns: &[i64], q_rad: &[&[f64]]) {
        for (k, &t) in t_ns.iter().enumerate() {
            self.joints.push_back((t, q_rad.len()));
            self.values.extend(q_rad.iter().map(|c| c[k]));
        }
        self.merge(false);
    }

    /// The largest deflection of all the samples given.
    pub fn finish(mut self) -> f64 {
        self.merge(true);
        self.deflections.largest_rad()
    }

    fn merge(&mut self, at_end: bool) {
        loop {
            let joints_first = match (self.wrench.front(), self.joints.front()) {
                (Some(&(w, _)), Some(&(j, _))) => j < w,
                (None, Some(_)) if at_end => true,
                (Some(_), None) if at_end => false,
                _ => return,
            };
            if joints_first {
                let Some((_, n)) = self.joints.pop_front() else {
                    return;
                };
                self.sample.clear();
                self.sample.extend(self.values.drain(..n.min(self.values.len())));
                self.deflections.joints(&self.sample);
            } else if let Some((_, force_n)) = self.wrench.pop_front() {
                self.deflections.wrench(force_n);
            }
        }
    }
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
