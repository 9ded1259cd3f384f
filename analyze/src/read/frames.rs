//! Column building: each role's decoded values into one polars frame, named as [`crate::columns`] says.

use nullstiff_schemas::Role;
use polars::prelude::{Column, DataFrame, NamedFrom, Series};

use super::Recording;
use super::walk::{Decoded, Walked};
use crate::columns::{
    DISPLACEMENT_M, FORCE_N, LOAD_STEP, ORIENTATION_XYZW, POSITION_M, POSTURE, T_NS, TORQUE_NM, joint_rad,
};
use crate::error::{AnalyzeError, Result};

/// The growing columns of one role: stamps, log times and one vector per value.
#[derive(Default)]
pub(super) struct Columns {
    t: Vec<i64>,
    v: Vec<Vec<f64>>,
    /// The first message's `header.frame_id`.
    pub(super) frame: Option<String>,
    stamps_missing: usize,
    log_t: Vec<i64>,
    non_finite: usize,
    first_non_finite_ns: Option<u64>,
    /// Log times are not kept: the stream takes only streams stamped throughout, and their stamps.
    stamps_only: bool,
    /// Values kept of each row, the first ones; all of them when `None`. Every value is still
    /// checked to be finite.
    kept: Option<usize>,
}

impl Columns {
    #[inline]
    pub(super) fn push(&mut self, stamp_ns: u64, log_ns: u64, values: &[f64]) {
        self.push_values(stamp_ns, log_ns, values.iter().copied());
    }

    /// [`Columns::push`] from values read in place.
    #[inline]
    pub(super) fn push_values(
        &mut self,
        stamp_ns: u64,
        log_ns: u64,
        mut values: impl ExactSizeIterator<Item = f64>,
    ) {
        if self.v.is_empty() {
            self.v = vec![Vec::new(); self.kept.map_or(values.len(), |k| k.min(values.len()))];
        }
        if stamp_ns == 0 {
            self.stamps_missing += 1;
        }
        let mut finite = true;
        for (col, x) in self.v.iter_mut().zip(&mut values) {
            finite &= x.is_finite();
            col.push(x);
        }
        if self.kept.is_some() {
            finite &= values.all(f64::is_finite);
        }
        if !finite {
            self.non_finite += 1;
            self.first_non_finite_ns.get_or_insert(stamp_ns);
        }
        // Stamps past 2262 (i64 ns) saturate instead of wrapping to times before 1970.
        self.t.push(i64::try_from(stamp_ns).unwrap_or(i64::MAX));
        if !self.stamps_only {
            self.log_t.push(i64::try_from(log_ns).unwrap_or(i64::MAX));
        }
    }

    pub(super) fn append(&mut self, other: Columns) {
        if self.v.is_empty() {
            self.v = vec![Vec::new(); other.v.len()];
        }
        self.t.extend(other.t);
        self.log_t.extend(other.log_t);
        for (mine, theirs) in self.v.iter_mut().zip(other.v) {
            mine.extend(theirs);
        }
        self.frame = self.frame.take().or(other.frame);
        self.stamps_missing += other.stamps_missing;
        self.non_finite += other.non_finite;
        self.first_non_finite_ns = self.first_non_finite_ns.or(other.first_non_finite_ns);
    }

    fn is_empty(&self) -> bool {
        self.t.is_empty()
    }

    /// The header stamps (ns).
    pub(super) fn stamps(&self) -> &[i64] {
        &self.t
    }

    /// The value columns.
    pub(super) fn values(&self) -> &[Vec<f64>] {
        &self.v
    }

    /// Whether every message so far had a stamp and finite values: the rows are the frame's as
    /// they are.
    pub(super) fn is_clean(&self) -> bool {
        self.stamps_missing == 0 && self.non_finite == 0
    }

    /// Empty columns that keep what these keep.
    pub(super) fn empty_like(&self) -> Columns {
        Columns {
            stamps_only: self.stamps_only,
            kept: self.kept,
            ..Columns::default()
        }
    }

    /// Empty columns that keep what these keep, with room for as many rows as these hold.
    pub(super) fn sized_like(&self) -> Columns {
        let n = self.t.len();
        Columns {
            t: Vec::with_capacity(n),
            log_t: Vec::with_capacity(if self.stamps_only { 0 } else { n }),
            v: self.v.iter().map(|_| Vec::with_capacity(n)).collect(),
            ..self.empty_like()
        }
    }

    /// Empty columns as the stream keeps them: no log times, and of each row the first `kept`
    /// values (all when `None`).
    pub(super) fn streamed(kept: Option<usize>) -> Columns {
        Columns {
            stamps_only: true,
            kept,
            ..Columns::default()
        }
    }

    /// Drops the first `n` rows.
    pub(super) fn drop_front(&mut self, n: usize) {
        let n = n.min(self.t.len());
        self.t.drain(..n);
        // Empty where only stamps are kept.
        self.log_t.drain(..n.min(self.log_t.len()));
        for c in &mut self.v {
            c.drain(..n);
        }
    }

    pub(super) fn len(&self) -> usize {
        self.t.len()
    }

    /// Puts the value columns in the order `order` gives: column `i` becomes the old `order[i]`.
    pub(super) fn reorder(&mut self, order: &[usize]) {
        if self.v.len() == order.len() {
            let mut old: Vec<Option<Vec<f64>>> = std::mem::take(&mut self.v).into_iter().map(Some).collect();
            self.v = order.iter().map(|&i| old[i].take().unwrap_or_default()).collect();
        }
    }

    /// The time column: header stamps are preferred; a stream without them falls back to log time.
    fn into_time(self) -> (Series, Vec<Vec<f64>>) {
        let t = if self.stamps_missing > 0 {
            self.log_t
        } else {
            self.t
        };
        (Series::new(T_NS.into(), t), self.v)
    }

    /// The frame `t_ns, names…`, sorted by time.
    fn frame<'n>(self, names: impl IntoIterator<Item = &'n str>) -> Result<DataFrame> {
        let (t, values) = self.into_time();
        let mut cols: Vec<Column> = vec![t.into()];
        for (name, v) in names.into_iter().zip(values) {
            cols.push(Series::new(name.into(), v).into());
        }
        let sorted = cols[0].i64()?.cont_slice().is_ok_and(|t| t.is_sorted());
        let df = DataFrame::new_infer_height(cols)?;
        // Streams arrive in stamp order almost always; sort only the ones that do not.
        if sorted {
            Ok(df)
        } else {
            Ok(df.sort([T_NS], Default::default())?)
        }
    }

    /// The frame, or `None` for a role without messages.
    fn optional_frame<'n>(self, names: impl IntoIterator<Item = &'n str>) -> Result<Option<DataFrame>> {
        if self.is_empty() {
            Ok(None)
        } else {
            self.frame(names).map(Some)
        }
    }
}

/// What was decoded but not used, as the recording's warnings say it.
pub(super) fn decode_warnings(d: &Decoded, warnings: &mut Vec<String>) {
    if d.decode_errors > 0 {
        warnings.push(format!(
            "{} messages could not be decoded or were malformed and were skipped",
            d.decode_errors
        ));
    }
    if d.joint_mismatches > 0 {
        warnings.push(format!(
            "{} joint states were skipped: their joint names or count differ from the first one's ({})",
            d.joint_mismatches,
            d.joint_names.join(", ")
        ));
    }
}

/// Builds the recording's frames from what the walk decoded; fails if a role the analysis needs is
/// missing or carries non-finite values.
pub(super) fn recording(walked: Walked, path: &str) -> Result<Recording> {
    let Walked {
        decoded: d,
        channels,
        extras,
        mut warnings,
    } = walked;
    decode_warnings(&d, &mut warnings);
    let topics = channels.topics(&d.counts.to_map());
    for (role, cols) in [
        (Role::Wrench, &d.wrench),
        (Role::JointState, &d.joints),
        (Role::TcpPose, &d.pose),
        (Role::TcpDisplacement, &d.disp),
    ] {
        if cols.non_finite > 0 {
            return Err(AnalyzeError::NonFinite {
                role,
                path: path.into(),
                count: cols.non_finite,
                first_stamp_ns: cols.first_non_finite_ns.unwrap_or(0),
            });
        }
    }
    let missing = |role: Role| AnalyzeError::MissingRole {
        role,
        path: path.into(),
        available: topics.clone(),
    };
    if d.wrench.is_empty() {
        return Err(missing(Role::Wrench));
    }
    if d.joints.is_empty() {
        return Err(missing(Role::JointState));
    }
    if d.pose.is_empty() && d.disp.is_empty() {
        return Err(missing(Role::TcpPose));
    }
    let joint_cols: Vec<String> = (0..d.joint_names.len()).map(joint_rad).collect();
    let events = if d.events.is_empty() {
        None
    } else {
        let (t, forces) = d.events.into_time();
        let mut cols: Vec<Column> = vec![
            t.into(),
            Series::new(POSTURE.into(), d.event_postures).into(),
            Series::new(LOAD_STEP.into(), d.event_labels).into(),
        ];
        for (name, v) in FORCE_N.into_iter().zip(forces) {
            cols.push(Series::new(name.into(), v).into());
        }
        Some(DataFrame::new_infer_height(cols)?.sort([T_NS], Default::default())?)
    };
    Ok(Recording {
        path: path.into(),
        wrench_frame: d.wrench.frame.clone().unwrap_or_default(),
        wrench: d.wrench.frame(FORCE_N.into_iter().chain(TORQUE_NM))?,
        joints: d.joints.frame(joint_cols.iter().map(String::as_str))?,
        joint_names: d.joint_names,
        joint_side: d.joint_side.unwrap_or_default(),
        pose: d
            .pose
            .optional_frame(POSITION_M.into_iter().chain(ORIENTATION_XYZW))?,
        displacement: d.disp.optional_frame(DISPLACEMENT_M)?,
        events,
        extras,
        warnings,
        topics,
    })
}
