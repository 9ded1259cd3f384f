//! A recording's frames handed to segmentation as the columns it works on: [`Streams::of`] for the
//! alignment, [`trial_events`] for the events, and [`align`] and [`segment`] on a whole recording.

use nullstiff_model::Robot;
use polars::prelude::DataFrame;

use super::Recording;
use crate::columns::{
    DISPLACEMENT_M, FORCE_N, LOAD_STEP, POSITION_M, POSTURE, f64_column, joint_rad, time_column,
};
use crate::error::{AnalyzeError, Result};
use crate::segment::{Aligned, PostureSegment, SegmentOptions, Streams, TrialEvents, align_streams};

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

/// The trial events of a recording, if it has some.
pub fn trial_events(rec: &Recording) -> Result<Option<TrialEvents>> {
    let Some(events) = &rec.events else {
        return Ok(None);
    };
    let label_column = events.column(LOAD_STEP)?.str()?;
    Ok(Some(TrialEvents {
        t_ns: time_column(events)?.to_vec(),
        postures: events.column(POSTURE)?.i32()?.into_no_null_iter().collect(),
        labels: (0..label_column.len())
            .map(|i| label_column.get(i).unwrap_or("").to_string())
            .collect(),
    }))
}

/// Aligns a recording's tracker and joints onto its wrench timeline ([`align_streams`]).
pub fn align(rec: &Recording, robot: &Robot) -> Result<(Aligned, Vec<String>)> {
    align_streams(&Streams::of(rec)?, robot)
}

/// A recording's postures and plateaus ([`crate::segment::segment`]), `a` aligned from it.
pub fn segment(
    rec: &Recording,
    a: &Aligned,
    opts: &SegmentOptions,
) -> Result<(Vec<PostureSegment>, &'static str)> {
    crate::segment::segment(&Streams::of(rec)?, trial_events(rec)?.as_ref(), a, opts)
}

#[cfg(test)]
mod tests {
    use nalgebra::Vector3;
    use nullstiff_schemas::file::FileExtras;
    use polars::prelude::{Column, DataFrame, NamedFrom, Series};

    use super::*;
    use crate::columns::{ORIENTATION_XYZW, T_NS, TORQUE_NM};
    use crate::segment::Span;
    use crate::segment::testing::{HOLD, RAMP, ZERO, aligned, posture_forces, zero_span};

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
