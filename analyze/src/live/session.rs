//! The live analysis of one rig, without I/O: samples go in, posture fits and warnings come out.
//!
//! Online, the session only decides *when* a posture is over and which samples are its own. The fit
//! itself is the file's: the posture's samples become a [`crate::read::Recording`] through the same decoding a
//! file's messages go through ([`LiveColumns`]), and [`align`], [`segment`] and [`fit_posture`] run
//! on it unchanged. So the live numbers are the numbers `analyze fit` gives on the recording.
//!
//! * **With trial events**, a posture is over when an event of another posture (a `move`, the next
//!   posture's first step, or an event without a posture) arrives: that event ends its last zero
//!   plateau, as it ends the window in the file's segmentation.
//! * **Without events**, a posture is a run of joint samples at rest (the file's motion threshold,
//!   estimated from the joint steps so far), and it is over once the joints have left it by more than
//!   the posture tolerance (the file's rule, on the deflections under load so far).
//! * **At the end of the data** (the rig's publishers are gone, or the view stops), the open posture
//!   is fitted with what arrived.

use std::collections::{BTreeSet, VecDeque};
use std::time::{Duration, Instant};

use nalgebra::{DMatrix, DVector, Vector3};
use nullstiff_model::{Robot, SelfMotionOptions, continue_self_motion, self_motion_coordinate};
use nullstiff_schemas::Role;
use nullstiff_schemas::file::FileExtras;
use nullstiff_schemas::results::{Comparison, FileFit};
pub use nullstiff_schemas::results::{LiveEvent, LiveIdentification, LivePosture, UpcomingPrediction};
use nullstiff_schemas::ros::AnyMessage;

use crate::analysis::{StiffnessSource, compare_fits, posture_warnings, verify_fit};
use crate::compare::predict_series;
use crate::fit::noise::variance_factor;
use crate::fit::{PostureFit, fit_posture, task_components};
use crate::read::{LiveColumns, align, segment};
use crate::segment::{Deflections, SegmentOptions, motion_threshold, posture_tolerance};

/// Samples kept before a posture's first sample, so that its first samples find their nearest
/// tracker and joint samples as they do in the file.
const MARGIN_NS: i64 = 200_000_000;
/// Samples kept for the margin of the next posture: more than the margin, since a posture found by
/// its joints at rest starts some samples before it is found.
const RECENT_NS: i64 = 2 * MARGIN_NS;
/// A posture is fitted once every stream has passed the end of its last zero plateau by this much ...
const SETTLE_NS: i64 = 5_000_000;
/// ... or this long after that end arrived, whichever is first (a stream may have stopped).
const SETTLE_WAIT: Duration = Duration::from_millis(50);
/// The file's rules: stationary runs shorter than this many joint samples are motion.
const MIN_RUN: usize = 10;
/// Joint steps kept for the motion threshold's median; beyond, every other one is dropped.
const MAX_STEPS: usize = 1 << 20;
/// Joint steps between re-estimates of the motion threshold, at least.
const THRESHOLD_EVERY: usize = 256;
/// Seconds of the current load shown as traces.
pub const TRACE_SECONDS: f64 = 20.0;
/// Points of the prediction along the self-motion.
const UPCOMING_POINTS: usize = 9;

/// What the session needs besides the samples.
#[derive(Debug, Clone)]
pub struct SessionOptions {
    /// The robot model.
    pub robot: Robot,
    /// Segmentation thresholds, as for a file.
    pub segment: SegmentOptions,
    /// Desired TCP stiffness for the null-space optimum.
    pub kxd: Option<DMatrix<f64>>,
    /// Warn when a hold cannot reach a 95 % interval this narrow, relative (0.01 = ±1 %).
    pub target_rel_ci: Option<f64>,
    /// The name of the live source in results (`live:<rig>`).
    pub name: String,
    /// Postures from this index on measure the optimum: they are verified against the identification
    /// from the postures before them, and not identified from.
    pub verify_from: Option<usize>,
}

/// How long the force must stay off after a load before the load counts as done (its zero plateau).
const ZERO_AFTER_NS: i64 = 500_000_000;

/// The load an event asked for, watched until its hold and the zero plateau after it are seen.
#[derive(Debug, Clone)]
struct LoadWatch {
    posture: usize,
    label: String,
    /// The event's commanded force (N); 0 when it gave none.
    commanded_n: f64,
    peak_n: f64,
    /// The level of the hold so far (N), and the time the force has spent within 3 % of it (ns).
    hold_level_n: f64,
    held_ns: i64,
    last_ns: Option<i64>,
    loaded: bool,
    /// Since when the force has been off again, after the load.
    off_since_ns: Option<i64>,
}

impl LoadWatch {
    /// A load of `commanded_n` (0 or not finite: none given) asked for at `posture`.
    fn new(posture: usize, label: &str, commanded_n: f64) -> Self {
        Self {
            posture,
            label: label.to_owned(),
            commanded_n: if commanded_n.is_finite() { commanded_n } else { 0.0 },
            peak_n: 0.0,
            hold_level_n: 0.0,
            held_ns: 0,
            last_ns: None,
            loaded: false,
            off_since_ns: None,
        }
    }

    /// One force sample; whether the load is done.
    fn force(&mut self, magnitude_n: f64, t_ns: i64) -> bool {
        self.peak_n = self.peak_n.max(magnitude_n);
        let dt = self.last_ns.map_or(0, |last| t_ns.saturating_sub(last).max(0));
        self.last_ns = Some(t_ns);
        let reference = if self.commanded_n > 0.0 {
            self.commanded_n
        } else {
            self.peak_n
        };
        // The hysteresis of the automatic segmentation: on above 15 %, off below 5 % of the peak.
        if !self.loaded {
            self.loaded = magnitude_n > 0.15 * reference && magnitude_n > 1.0;
            return false;
        }
        // The hold is the time within 3 % of a level the force then stays under: a force still
        // rising (the ramp) raises the level and starts the count again.
        if magnitude_n * 0.97 > self.hold_level_n {
            self.hold_level_n = magnitude_n;
            self.held_ns = 0;
        } else if magnitude_n >= 0.97 * self.hold_level_n {
            self.held_ns += dt;
        }
        if magnitude_n < 0.05 * self.peak_n {
            let since = *self.off_since_ns.get_or_insert(t_ns);
            t_ns.saturating_sub(since) >= ZERO_AFTER_NS
        } else {
            self.off_since_ns = None;
            false
        }
    }
}

/// One received message, with the time the analysis orders it by.
#[derive(Debug, Clone)]
struct Entry {
    t_ns: i64,
    log_ns: u64,
    message: AnyMessage,
}

/// A posture being measured.
struct Open {
    index: usize,
    /// Its samples as they arrive, from [`MARGIN_NS`] before its start, in the file's columns: the
    /// fit then only has to build the frames.
    columns: LiveColumns,
    /// Its trial events (event segmentation).
    events: Vec<Entry>,
    /// Mean of its joint samples at rest (automatic segmentation).
    q_sum: DVector<f64>,
    q_count: usize,
    /// Load labels met so far.
    loads_seen: Vec<String>,
}

impl Open {
    /// A posture starting at `start_ns`, with the samples of `recent` from its margin on.
    fn new(index: usize, start_ns: i64, dof: usize, recent: &VecDeque<Entry>) -> Self {
        let mut columns = LiveColumns::default();
        for e in recent
            .iter()
            .filter(|e| e.t_ns >= start_ns.saturating_sub(MARGIN_NS))
        {
            columns.push(e.message.role(), e.message.clone(), e.log_ns);
        }
        Self {
            index,
            columns,
            events: Vec::new(),
            q_sum: DVector::zeros(dof),
            q_count: 0,
            loads_seen: Vec::new(),
        }
    }

    fn q_mean(&self) -> Option<DVector<f64>> {
        (self.q_count > 0).then(|| &self.q_sum / self.q_count as f64)
    }
}

/// A posture whose end has arrived, waiting for the streams to pass it.
struct Closing {
    open: Open,
    /// End of its last zero plateau (ns); `None`: the end of the data.
    end_ns: Option<i64>,
    /// The event that ended it (event segmentation).
    closing_event: Option<Entry>,
    arrived: Instant,
}

/// The load step running now.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Step {
    /// Posture index.
    pub posture: Option<usize>,
    /// `zero`, a load label (`x+`), `move`, or empty before the first sample.
    pub label: String,
}

/// The joint motion seen so far, for automatic segmentation.
#[derive(Debug, Clone, Default)]
struct Motion {
    last_q: Option<DVector<f64>>,
    steps: Vec<f64>,
    threshold: f64,
    next_estimate: usize,
    at_rest: usize,
    /// Stamp of the first joint sample of the current run at rest.
    rest_since_ns: i64,
}

impl Motion {
    /// Takes a joint sample; returns whether the robot is at rest (and for how many samples).
    fn push(&mut self, q: &DVector<f64>, t_ns: i64, fixed: Option<f64>) -> usize {
        let Some(last) = self.last_q.replace(q.clone()) else {
            self.rest_since_ns = t_ns;
            return 0;
        };
        if last.len() != q.len() {
            self.at_rest = 0;
            return 0;
        }
        let step = (q - last).amax();
        if self.steps.len() >= MAX_STEPS {
            // A day at 1 kHz would hold 10⁸ steps: every other one still gives the median.
            let mut k = 0;
            self.steps.retain(|_| {
                k += 1;
                k % 2 == 0
            });
            self.next_estimate = self.steps.len();
        }
        self.steps.push(step);
        if self.steps.len() >= self.next_estimate {
            // Ever rarer as the trial goes on, so that the median costs O(1) per sample.
            self.next_estimate = self.steps.len() + (self.steps.len() / 16).max(THRESHOLD_EVERY);
            // The file's rule, on the steps so far.
            self.threshold = motion_threshold(self.steps.clone());
        }
        let threshold = fixed.unwrap_or(self.threshold);
        if step > threshold {
            self.at_rest = 0;
        } else {
            if self.at_rest == 0 {
                self.rest_since_ns = t_ns;
            }
            self.at_rest += 1;
        }
        self.at_rest
    }
}

/// The current load's traces and its hold, for the view and the interval check.
#[derive(Debug, Clone, Default)]
pub struct Traces {
    /// `(t_s, |F| N)` since the current load began (or the posture's last zero).
    pub force: VecDeque<(f64, f64)>,
    /// `(t_s, displacement along the load from the zero level, µm)`.
    pub displacement: VecDeque<(f64, f64)>,
    origin_ns: i64,
    last_position_m: Option<Vector3<f64>>,
    zero_position_m: Option<(Vector3<f64>, usize)>,
}

/// The trial's state as the view shows it.
#[derive(Debug, Clone, Default)]
pub struct Progress {
    /// The load step running now.
    pub step: Step,
    /// What the open posture still lacks (`posture 2: no y− load yet`).
    pub missing: Vec<String>,
}

/// The live analysis of one rig.
pub struct Session {
    opts: SessionOptions,
    components: Vec<usize>,
    /// The data samples of the last [`RECENT_NS`], for the margin of the next posture.
    recent: VecDeque<Entry>,
    /// Events seen: segmentation by events from then on.
    with_events: bool,
    open: Option<Open>,
    closing: Option<Closing>,
    motion: Motion,
    /// The joints' deflections under load so far, for the posture tolerance.
    deflections: Deflections,
    /// Joint vector of the last posture closed in automatic segmentation.
    last_closed_q: Option<DVector<f64>>,
    next_index: usize,
    fitted: Vec<LivePosture>,
    identification: Option<LiveIdentification>,
    /// Load labels of the protocol, as the postures so far used them.
    protocol: BTreeSet<String>,
    events: Vec<LiveEvent>,
    warned_once: BTreeSet<String>,
    latest_ns: [i64; 3],
    force_peak_n: f64,
    loaded: bool,
    /// Current load's hold samples of the displacement along the load, for the interval check.
    hold: Vec<f64>,
    zero: Vec<Vector3<f64>>,
    load_label: String,
    /// The load the last event asked for (event segmentation).
    watch: Option<LoadWatch>,
    step: Step,
    traces: Traces,
}

/// Index of a stream in `latest_ns`: the streams a fit waits for.
fn stream(role: Role) -> Option<usize> {
    match role {
        Role::Wrench => Some(0),
        Role::JointState => Some(1),
        Role::TcpPose | Role::TcpDisplacement => Some(2),
        _ => None,
    }
}

fn header_ns(message: &AnyMessage) -> u64 {
    message.header().stamp.to_ns().unwrap_or(0)
}

impl Session {
    /// A session for `opts.robot`; fails if the robot's task cannot be fitted.
    pub fn new(opts: SessionOptions) -> crate::Result<Self> {
        let components = task_components(&opts.robot)?;
        Ok(Self {
            components,
            recent: VecDeque::new(),
            with_events: false,
            open: None,
            closing: None,
            motion: Motion::default(),
            deflections: Deflections::default(),
            last_closed_q: None,
            next_index: 0,
            fitted: Vec::new(),
            identification: None,
            protocol: BTreeSet::new(),
            events: Vec::new(),
            warned_once: BTreeSet::new(),
            latest_ns: [i64::MIN; 3],
            force_peak_n: 0.0,
            loaded: false,
            hold: Vec::new(),
            zero: Vec::new(),
            load_label: String::new(),
            watch: None,
            step: Step::default(),
            traces: Traces::default(),
            opts,
        })
    }

    /// Postures fitted so far.
    pub fn postures(&self) -> &[LivePosture] {
        &self.fitted
    }

    /// The latest comparison with the model.
    pub fn identification(&self) -> Option<&LiveIdentification> {
        self.identification.as_ref()
    }

    /// The running step and what is missing.
    pub fn progress(&self) -> Progress {
        Progress {
            step: self.step.clone(),
            missing: self.missing(),
        }
    }

    /// The current load's traces.
    pub fn traces(&self) -> &Traces {
        &self.traces
    }

    /// The robot.
    pub fn robot(&self) -> &Robot {
        &self.opts.robot
    }

    /// Takes what happened since the last call.
    pub fn drain_events(&mut self) -> Vec<LiveEvent> {
        std::mem::take(&mut self.events)
    }

    fn warn(&mut self, posture: Option<usize>, message: String) {
        self.events.push(LiveEvent::Warning { posture, message });
    }

    fn warn_once(&mut self, key: &str, message: String) {
        if self.warned_once.insert(key.to_string()) {
            self.warn(None, message);
        }
    }

    /// One message received at `log_ns` (the host clock) and at `arrived` (the clock the session's
    /// waits and latencies are measured on).
    pub fn push(&mut self, message: AnyMessage, log_ns: u64, arrived: Instant) {
        let stamp = header_ns(&message);
        let t_ns = i64::try_from(if stamp == 0 { log_ns } else { stamp }).unwrap_or(i64::MAX);
        let role = message.role();
        if let Some(k) = stream(role) {
            self.latest_ns[k] = self.latest_ns[k].max(t_ns);
        }
        match &message {
            AnyMessage::Event(e) => {
                let (posture, label) = (e.posture_index, e.load_step.clone());
                let f = &e.commanded_force;
                let commanded_n = Vector3::new(f.x, f.y, f.z).norm();
                self.watch = usize::try_from(posture)
                    .ok()
                    .filter(|_| !matches!(label.as_str(), "" | "zero" | "move" | "stopped" | "end"))
                    .map(|posture| LoadWatch::new(posture, &label, commanded_n));
                let entry = Entry {
                    t_ns,
                    log_ns,
                    message: message.clone(),
                };
                self.on_event(entry, posture, &label, arrived);
            }
            AnyMessage::JointState(j) if !self.with_events => {
                let q = DVector::from_column_slice(&j.position);
                self.on_joints(&q, t_ns, arrived);
            }
            AnyMessage::Wrench(w) => {
                let f = &w.wrench.force;
                self.on_force(Vector3::new(f.x, f.y, f.z), t_ns);
            }
            AnyMessage::TcpPose(p) => {
                let x = &p.pose.position;
                self.on_position(Vector3::new(x.x, x.y, x.z));
            }
            AnyMessage::TcpDisplacement(d) => {
                self.on_position(Vector3::new(d.vector.x, d.vector.y, d.vector.z));
            }
            _ => {}
        }
        if stream(role).is_some() {
            for open in [self.open.as_mut(), self.closing.as_mut().map(|c| &mut c.open)]
                .into_iter()
                .flatten()
            {
                open.columns.push(role, message.clone(), log_ns);
            }
            self.recent.push_back(Entry {
                t_ns,
                log_ns,
                message,
            });
            let newest = self.latest_ns.iter().copied().max().unwrap_or(i64::MIN);
            while self
                .recent
                .front()
                .is_some_and(|e| e.t_ns < newest.saturating_sub(RECENT_NS))
            {
                self.recent.pop_front();
            }
        }
        self.try_fit(arrived);
    }

    /// Fits a posture whose end has passed on every stream, or waited long enough; call it when idle.
    pub fn tick(&mut self, now: Instant) {
        self.try_fit(now);
    }

    /// The end of the data: the open posture is fitted with what arrived.
    pub fn finish(&mut self, now: Instant) {
        if let Some(open) = self.open.take() {
            self.closing = Some(Closing {
                open,
                end_ns: None,
                closing_event: None,
                arrived: now,
            });
        }
        if let Some(closing) = self.closing.take() {
            self.fit_closed(closing);
        }
    }

    fn on_event(&mut self, entry: Entry, posture: i32, label: &str, arrived: Instant) {
        if !self.with_events {
            self.with_events = true;
            // Events decide from now on; a posture opened by the joints alone starts again.
            self.open = None;
        }
        let index = usize::try_from(posture).ok().filter(|_| label != "move");
        if self.open.as_ref().is_some_and(|open| index != Some(open.index))
            && let Some(open) = self.open.take()
        {
            self.begin_closing(open, Some(entry.t_ns), Some(entry.clone()), arrived);
        }
        self.step = Step {
            posture: usize::try_from(posture).ok(),
            label: label.to_string(),
        };
        let Some(index) = index else { return };
        let dof = self.opts.robot.dof();
        let recent = &self.recent;
        let open = self
            .open
            .get_or_insert_with(|| Open::new(index, entry.t_ns, dof, recent));
        if !label.is_empty() && label != "zero" && !open.loads_seen.iter().any(|l| l == label) {
            open.loads_seen.push(label.to_string());
        }
        open.events.push(entry);
        if label == "zero" || label.is_empty() {
            self.end_of_load(index);
        } else {
            self.begin_load(label);
        }
    }

    fn on_joints(&mut self, q: &DVector<f64>, t_ns: i64, arrived: Instant) {
        self.deflections.joints(q.as_slice());
        let tolerance = self.posture_tolerance();
        let at_rest = self.motion.push(q, t_ns, self.opts.segment.motion_threshold_rad);
        if let Some(open) = &mut self.open {
            let left = open.q_mean().is_some_and(|m| (q - m).amax() >= tolerance);
            if left {
                if let Some(open) = self.open.take() {
                    self.last_closed_q = open.q_mean();
                    self.begin_closing(open, Some(t_ns), None, arrived);
                }
                self.step = Step {
                    posture: None,
                    label: "move".into(),
                };
            } else if at_rest > 0 {
                open.q_sum += q;
                open.q_count += 1;
            }
            return;
        }
        let new_place = self
            .last_closed_q
            .as_ref()
            .is_none_or(|last| (q - last).amax() >= tolerance);
        if at_rest >= MIN_RUN && new_place && self.closing.is_none() {
            let mut open = Open::new(self.next_index, self.motion.rest_since_ns, q.len(), &self.recent);
            open.q_sum = q * at_rest as f64;
            open.q_count = at_rest;
            self.next_index += 1;
            self.step = Step {
                posture: Some(open.index),
                label: "zero".into(),
            };
            self.open = Some(open);
        }
    }

    /// The posture tolerance given, or the file's rule on the deflections so far.
    fn posture_tolerance(&self) -> f64 {
        self.opts
            .segment
            .posture_tolerance_rad
            .unwrap_or_else(|| posture_tolerance(self.deflections.largest_rad()))
    }

    fn on_force(&mut self, f: Vector3<f64>, t_ns: i64) {
        let magnitude = f.norm();
        self.force_peak_n = self.force_peak_n.max(magnitude);
        self.deflections.wrench(magnitude);
        let t_s = (t_ns.saturating_sub(self.traces.origin_ns)) as f64 * 1e-9;
        self.traces.force.push_back((t_s, magnitude));
        while self
            .traces
            .force
            .front()
            .is_some_and(|(t, _)| t_s - t > TRACE_SECONDS)
        {
            self.traces.force.pop_front();
        }
        if self.with_events {
            if let Some(watch) = &mut self.watch
                && watch.force(magnitude, t_ns)
            {
                let (posture, label, hold_s) =
                    (watch.posture, watch.label.clone(), watch.held_ns as f64 * 1e-9);
                self.watch = None;
                self.events.push(LiveEvent::LoadDone {
                    posture,
                    label,
                    hold_s,
                });
            }
            return;
        }
        // Without events the step is the force's: the file's hysteresis thresholds on the peak so far.
        let Some(index) = self.open.as_ref().map(|o| o.index) else {
            return;
        };
        let peak = self.force_peak_n.max(1e-9);
        let loaded = if self.loaded {
            magnitude >= 0.05 * peak
        } else {
            magnitude > 0.15 * peak && magnitude > 1.0
        };
        if loaded != self.loaded {
            self.loaded = loaded;
            if loaded {
                let axis = (0..3)
                    .max_by(|&a, &b| f[a].abs().total_cmp(&f[b].abs()))
                    .unwrap_or(0);
                let label = format!(
                    "{}{}",
                    ["x", "y", "z"][axis],
                    if f[axis] >= 0.0 { "+" } else { "-" }
                );
                if let Some(open) = &mut self.open
                    && !open.loads_seen.contains(&label)
                {
                    open.loads_seen.push(label.clone());
                }
                self.step = Step {
                    posture: Some(index),
                    label: label.clone(),
                };
                self.begin_load(&label);
            } else {
                self.step = Step {
                    posture: Some(index),
                    label: "zero".into(),
                };
                self.end_of_load(index);
            }
        }
    }

    fn on_position(&mut self, x: Vector3<f64>) {
        self.traces.last_position_m = Some(x);
        let (zero, n) = self.traces.zero_position_m.get_or_insert((x, 0));
        if self.load_label.is_empty() {
            // At zero load: the running mean is the reference of the next load.
            *zero = (*zero * *n as f64 + x) / (*n as f64 + 1.0);
            *n += 1;
            self.zero.push(x);
            return;
        }
        let d = x - *zero;
        // Along the load's direction, so a push gives a positive trace whichever way it goes.
        let sign = if self.load_label.ends_with('-') { -1.0 } else { 1.0 };
        let along = self.load_axis().map_or(d.norm(), |k| sign * d[k]);
        let t_s = self.traces.force.back().map_or(0.0, |(t, _)| *t);
        self.traces.displacement.push_back((t_s, along * 1e6));
        while self
            .traces
            .displacement
            .front()
            .is_some_and(|(t, _)| t_s - t > TRACE_SECONDS)
        {
            self.traces.displacement.pop_front();
        }
        self.hold.push(along);
    }

    fn load_axis(&self) -> Option<usize> {
        self.load_axis_of(&self.load_label)
    }

    fn load_axis_of(&self, label: &str) -> Option<usize> {
        match label.chars().next() {
            Some('x') => Some(0),
            Some('y') => Some(1),
            Some('z') => Some(2),
            _ => None,
        }
    }

    fn begin_load(&mut self, label: &str) {
        self.load_label = label.to_string();
        self.hold.clear();
        self.traces.displacement.clear();
        self.traces.force.clear();
        self.traces.origin_ns = self.latest_ns[0].max(0);
    }

    /// A load is over: can its hold give the interval the operator asked for?
    fn end_of_load(&mut self, posture: usize) {
        let label = std::mem::take(&mut self.load_label);
        let hold = std::mem::take(&mut self.hold);
        let zero = std::mem::take(&mut self.zero);
        self.traces.zero_position_m = self.traces.last_position_m.map(|x| (x, 1));
        let Some(target) = self.opts.target_rel_ci else {
            return;
        };
        if label.is_empty() || hold.len() < 8 {
            return;
        }
        // The hold: samples within 3 % of the largest displacement (the file's 97 % rule, on x).
        let level = hold.iter().map(|v| v.abs()).fold(0.0, f64::max);
        let held: Vec<f64> = hold.into_iter().filter(|v| v.abs() >= 0.97 * level).collect();
        if held.len() < 8 || level <= 0.0 {
            return;
        }
        let half_width = 1.96 * mean_stderr(&held);
        let axis = self.load_axis_of(&label);
        let along: Vec<f64> = zero.iter().map(|x| axis.map_or(x.norm(), |k| x[k])).collect();
        let zero_half = if along.len() >= 8 {
            1.96 * mean_stderr(&along)
        } else {
            0.0
        };
        let rel = (half_width.powi(2) + zero_half.powi(2)).sqrt() / level;
        if rel > target {
            let needed = held.len() as f64 * (rel / target).powi(2);
            self.warn(
                Some(posture),
                format!(
                    "posture {posture} {label}: the hold gives ±{:.2} % on its displacement, wider than \
                     the target ±{:.2} %: hold about {:.1}× longer ({:.0} tracker samples instead of {}) \
                     or reduce the tracker noise",
                    100.0 * rel,
                    100.0 * target,
                    needed / held.len() as f64,
                    needed,
                    held.len()
                ),
            );
        }
    }

    /// What the open posture lacks: the loads the protocol used so far, or one per task direction.
    fn missing(&self) -> Vec<String> {
        let Some(open) = &self.open else {
            return Vec::new();
        };
        let expected: Vec<String> = if self.protocol.is_empty() {
            let task = self.opts.robot.task();
            let axes = ["x", "y", "z"];
            self.components
                .iter()
                .filter(|&&c| c < 3)
                .map(|&c| axes[c].to_string())
                .filter(|axis| !open.loads_seen.iter().any(|l| l.starts_with(axis.as_str())))
                .map(|axis| {
                    format!(
                        "posture {}: no {axis} load yet ({} task)",
                        open.index,
                        task.name()
                    )
                })
                .collect()
        } else {
            self.protocol
                .iter()
                .filter(|l| !open.loads_seen.contains(l))
                .map(|l| format!("posture {}: no {l} load yet", open.index))
                .collect()
        };
        expected
    }

    fn begin_closing(
        &mut self,
        open: Open,
        end_ns: Option<i64>,
        closing_event: Option<Entry>,
        arrived: Instant,
    ) {
        // A posture still waiting is fitted first: its end has long arrived.
        if let Some(previous) = self.closing.take() {
            self.fit_closed(previous);
        }
        self.closing = Some(Closing {
            open,
            end_ns,
            closing_event,
            arrived,
        });
    }

    fn try_fit(&mut self, now: Instant) {
        let Some(closing) = &self.closing else {
            return;
        };
        let passed = closing.end_ns.is_some_and(|end| {
            self.latest_ns
                .iter()
                .all(|&t| t == i64::MIN || t >= end.saturating_add(SETTLE_NS))
        });
        if (passed || now.saturating_duration_since(closing.arrived) >= SETTLE_WAIT)
            && let Some(closing) = self.closing.take()
        {
            self.fit_closed(closing);
        }
    }

    /// The posture's samples as a recording, through the file's decoding.
    fn recording_of(&self, closing: &mut Closing) -> crate::Result<crate::read::Recording> {
        let mut columns = std::mem::take(&mut closing.open.columns);
        if self.with_events {
            for e in closing.open.events.iter().chain(&closing.closing_event) {
                columns.push(Role::Events, e.message.clone(), e.log_ns);
            }
        }
        columns.into_recording(&self.opts.name, FileExtras::default())
    }

    fn fit_closed(&mut self, mut closing: Closing) {
        let index = closing.open.index;
        match self.fit_one(&mut closing) {
            Ok((fit, warnings)) => {
                for w in warnings {
                    self.warn_once(&w, w.clone());
                }
                let posture_warnings = posture_warnings(&fit);
                for w in &posture_warnings {
                    self.warn(Some(fit.index), w.clone());
                }
                if let Some(target) = self.opts.target_rel_ci {
                    let rel = relative_half_width(&fit);
                    if rel > target {
                        self.warn(
                            Some(fit.index),
                            format!(
                                "posture {}: the widest 95 % interval of Kx's diagonal is ±{:.2} %, \
                                 wider than the target ±{:.2} %",
                                fit.index,
                                100.0 * rel,
                                100.0 * target
                            ),
                        );
                    }
                }
                for l in &fit.loads {
                    self.protocol.insert(l.label.clone());
                }
                let posture = LivePosture {
                    fit,
                    posture_warnings,
                    segmentation: if self.with_events { "events" } else { "automatic" }.into(),
                    closed_at_ns: closing.end_ns.unwrap_or(self.latest_ns[0]),
                    // Wall time, whatever clock the waits run on: the fit's own time counts.
                    latency_ms: Instant::now()
                        .saturating_duration_since(closing.arrived)
                        .as_secs_f64()
                        * 1e3,
                };
                let verifies = self.opts.verify_from.is_some_and(|from| index >= from);
                self.events
                    .push(LiveEvent::PostureFitted(Box::new(posture.clone())));
                if verifies {
                    self.verify(&posture.fit);
                } else {
                    self.fitted.push(posture);
                    self.update_identification();
                }
            }
            Err(e) => self.warn(Some(index), format!("posture {index} could not be fitted: {e}")),
        }
    }

    /// The file's alignment, segmentation and fit, on the posture's samples.
    fn fit_one(&self, closing: &mut Closing) -> crate::Result<(PostureFit, Vec<String>)> {
        let rec = self.recording_of(closing)?;
        let (aligned, warnings) = align(&rec, &self.opts.robot)?;
        let opts = SegmentOptions {
            motion_threshold_rad: self
                .opts
                .segment
                .motion_threshold_rad
                .or((!self.with_events).then_some(self.motion.threshold)),
            ignore_events: !self.with_events,
            ..self.opts.segment
        };
        let (segments, _) = segment(&rec, &aligned, &opts)?;
        let index = closing.open.index;
        let mut chosen = if self.with_events {
            segments.into_iter().find(|s| s.index == index)
        } else {
            // The window may hold the end of the posture before and the start of the next; the
            // posture is the cluster at its joint vector with the most loads.
            let q = closing.open.q_mean();
            let tolerance = self.posture_tolerance();
            segments
                .into_iter()
                .filter(|s| q.as_ref().is_none_or(|q| (&s.q_rad - q).amax() < tolerance))
                .max_by_key(|s| s.plateaus.len())
        }
        .ok_or_else(|| {
            crate::AnalyzeError::Segmentation(format!("no load plateaus were found for posture {index}"))
        })?;
        chosen.index = index;
        let mut warnings = warnings;
        warnings.append(&mut chosen.warnings);
        Ok((fit_posture(&aligned, &chosen, &self.components)?, warnings))
    }

    fn update_identification(&mut self) {
        let fits: Vec<PostureFit> = self.fitted.iter().map(|p| p.fit.clone()).collect();
        let robot = self.opts.robot.clone();
        let file = FileFit {
            file: self.opts.name.clone(),
            robot: robot.name.clone(),
            task: robot.task().name(),
            segmentation: if self.with_events { "events" } else { "automatic" }.into(),
            postures: fits,
            ..FileFit::default()
        };
        let kxd = self.opts.kxd.as_ref();
        let identified = compare_fits(
            vec![file.clone()],
            robot.clone(),
            &StiffnessSource::Identified,
            kxd,
        );
        let comparison = match identified {
            Ok(analysis) => analysis.comparison,
            Err(identify_error) => {
                match compare_fits(vec![file], robot.clone(), &StiffnessSource::Nominal(None), kxd) {
                    Ok(mut analysis) => {
                        analysis.comparison.warnings.push(format!(
                            "the joint stiffness cannot be identified from these postures yet \
                             ({identify_error}): the predictions use the robot's nominal stiffness"
                        ));
                        analysis.comparison
                    }
                    Err(e) => {
                        self.warn_once(
                            "comparison",
                            format!("no comparison with the model yet: {identify_error}; {e}"),
                        );
                        return;
                    }
                }
            }
        };
        let upcoming = self.upcoming(&comparison).unwrap_or_default();
        let identification = LiveIdentification {
            postures: self.fitted.len(),
            comparison,
            upcoming,
        };
        self.events
            .push(LiveEvent::IdentificationUpdated(Box::new(identification.clone())));
        self.identification = Some(identification);
    }

    /// A posture at the optimum against the identification so far.
    fn verify(&mut self, fit: &PostureFit) {
        let Some(identification) = &self.identification else {
            return self.warn(
                Some(fit.index),
                format!(
                    "posture {}: no identification to verify the optimum against",
                    fit.index
                ),
            );
        };
        match verify_fit(&self.opts.robot, &identification.comparison, fit, &self.opts.name) {
            Ok(verified) => self.events.push(LiveEvent::OptimumVerified(Box::new(verified))),
            Err(e) => self.warn(Some(fit.index), format!("posture {}: {e}", fit.index)),
        }
    }

    /// The prediction along the self-motion through the last posture.
    fn upcoming(&self, comparison: &Comparison) -> Option<Vec<UpcomingPrediction>> {
        let robot = &self.opts.robot;
        let last = self.fitted.last()?;
        let curve = continue_self_motion(robot, &last.fit.q, &SelfMotionOptions::default()).ok()?;
        let points = &curve.points;
        if points.is_empty() {
            return None;
        }
        let compliances = comparison.joint_stiffness.compliances();
        let step = (points.len() / UPCOMING_POINTS).max(1);
        points
            .iter()
            .step_by(step)
            .take(UPCOMING_POINTS)
            .map(|p| {
                let q = DVector::from_column_slice(&p.q);
                let kx = predict_series(robot, &q, &compliances).ok()?;
                Some(UpcomingPrediction {
                    self_motion_coordinate: self_motion_coordinate(robot, &q).ok().flatten(),
                    q,
                    kx_predicted: kx,
                })
            })
            .collect()
    }
}

/// Standard error of the mean of a series with AR(1) correlation (lag-one estimate).
fn mean_stderr(x: &[f64]) -> f64 {
    let n = x.len();
    let mean = x.iter().sum::<f64>() / n as f64;
    let var = x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1).max(1) as f64;
    let lag: f64 = x.windows(2).map(|w| (w[0] - mean) * (w[1] - mean)).sum::<f64>();
    let phi = if var > 0.0 {
        (lag / ((n - 1).max(1) as f64 * var)).clamp(-0.99, 0.99)
    } else {
        0.0
    };
    (var / n as f64 * variance_factor(n, phi)).sqrt()
}

/// The widest relative half-width of the 95 % intervals of Kx's diagonal.
pub fn relative_half_width(fit: &PostureFit) -> f64 {
    (0..fit.kx.nrows().min(fit.kx.ncols()))
        .map(|i| {
            let (lo, hi, k) = (fit.kx_ci95_low[(i, i)], fit.kx_ci95_high[(i, i)], fit.kx[(i, i)]);
            0.5 * (hi - lo) / k.abs().max(f64::MIN_POSITIVE)
        })
        .fold(0.0, f64::max)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_load_is_done_once_its_hold_is_over_and_the_force_has_been_off_for_the_zero_plateau() {
        let mut watch = LoadWatch::new(0, "x+", 40.0);
        // 1 kHz: 0.5 s before the push, a 0.3 s ramp up, a 1.2 s hold, 0.3 s down, then zero.
        let force = |t: f64| match t {
            t if t < 0.5 => 0.0,
            t if t < 0.8 => 40.0 * (t - 0.5) / 0.3,
            t if t < 2.0 => 40.0,
            t if t < 2.3 => 40.0 * (2.3 - t) / 0.3,
            _ => 0.0,
        };
        let done_at = (0..5000)
            .map(|i| i as f64 * 1e-3)
            .find(|&t| watch.force(force(t) + 0.05 * (t * 7e3).sin(), (t * 1e9) as i64));
        let done_at = done_at.expect("the load was never done");
        // Off below 5 % of the peak from about 2.285 s, then the 0.5 s zero plateau.
        assert!((2.75..2.85).contains(&done_at), "done at {done_at} s");
        let hold_s = watch.held_ns as f64 * 1e-9;
        assert!((1.2..1.3).contains(&hold_s), "held {hold_s} s");
        // A force that never comes back down is never done.
        let mut stuck = LoadWatch::new(0, "x+", 40.0);
        assert!(!(0..3000).any(|i| stuck.force(40.0, i * 1_000_000)));
    }

    #[test]
    fn the_joint_steps_kept_for_the_motion_threshold_are_bounded_and_keep_its_median() {
        let mut motion = Motion::default();
        let mut q = DVector::from_element(3, 0.1);
        // Encoder noise of 1e-6 rad per step, then a move of 1e-3 rad per step.
        for k in 0..(MAX_STEPS + 1000) {
            q[0] += if k % 2 == 0 { 1e-6 } else { -1e-6 };
            motion.push(&q, k as i64, None);
        }
        assert!(motion.steps.len() <= MAX_STEPS, "{}", motion.steps.len());
        assert!((motion.threshold - 2e-5).abs() < 1e-9, "{}", motion.threshold);
        q[1] += 1e-3;
        assert_eq!(motion.push(&q, 0, None), 0, "a move is not at rest");
    }
}
