//! Alignment onto the wrench timeline: each wrench sample with the nearest tracker and joint sample,
//! matched by row from the sorted streams ([`Streams`]) however they were read.

use nalgebra::{DVector, Vector3};
use nullstiff_model::Robot;

use super::Span;
use crate::columns::joint_rad;
use crate::error::{AnalyzeError, Result};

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
/// match them with, each sorted by stamp. A recording's frames lend them (`Streams::of`, in `read`), and
/// so does a posture of the stream reader, without a frame in between.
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

/// The row of `right` (sorted stamps) nearest to each of `left` (sorted stamps), as an as-of join
/// (strategy nearest) picks it: the last row at or before, or the last row of the first stamp strictly
/// after, whichever is nearer, the later one on a tie; `None` where neither exists.
///
/// A row of the same stamp is the nearest. Sensors stamped on one clock (the simulated ROS 2 rig's,
/// a rig triggered by one sync line) give a tracker sample the stamp of a wrench sample; without the
/// exact match (the default of the polars join this alignment was first written with) that wrench
/// sample took the tracker sample after it, the next wrench samples the one before, and the rows
/// matched went k+1, k, k+1, k+1, k+2, …: not monotone, so that each tracker sample was counted as
/// three (the runs of one stamp are one sample) and the fit's standard errors were √3 too small.
/// With it the rows matched never go back.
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
        while cursor < after && right[cursor] <= v {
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
pub fn align_streams(s: &Streams<'_>, robot: &Robot) -> Result<(Aligned, Vec<String>)> {
    let (mut aligned, joints, warnings) = align_rows(s, robot)?;
    aligned.q_rad = joints.gather(s);
    Ok((aligned, warnings))
}

/// Which joint sample of the streams is matched to each wrench sample, and which of their joint
/// columns is each of the robot's joints: the joints of [`align_streams`] without copying them, for a reader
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

/// The mean joint vector of the aligned samples over `spans`.
pub(super) fn mean_q(a: &Aligned, spans: &[Span]) -> DVector<f64> {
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
