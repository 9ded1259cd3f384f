//! What viewers draw a recording with, as a ROS 2 rig has it: `/robot_description` (the URDF, a
//! `std_msgs/msg/String`), and `/tf_static` and `/tf` (`tf2_msgs/msg/TFMessage`) as
//! robot_state_publisher publishes them, from the joint states through the model's forward
//! kinematics ([`Drawing`]). The model's TCP is a frame of its own (`tcp`), and so is the TCP the
//! tracker measured (`tcp_measured`): their distance is the deflection.
//!
//! Readers of the trial ignore these topics: no role has their types.

use std::io::{Seek, Write};

use nalgebra::Isometry3;
pub use nullstiff_model::{Drawing, TCP_FRAME, TCP_MEASURED_FRAME};
use serde::{Deserialize, Serialize};

use crate::Result;
use crate::file::TrialWriter;
use crate::ros::{
    Header, JointState, PoseStamped, Quaternion, TfMessage, Transform, TransformStamped, Vector3,
};

/// The URDF's topic.
pub const ROBOT_DESCRIPTION_TOPIC: &str = "/robot_description";
/// The moving frames' topic.
pub const TF_TOPIC: &str = "/tf";
/// The fixed frames' topic.
pub const TF_STATIC_TOPIC: &str = "/tf_static";
/// The type of [`ROBOT_DESCRIPTION_TOPIC`].
pub const STRING_TYPE: &str = "std_msgs/msg/String";
/// Rate of `/tf` from the joint states, and of `tcp_measured` from the tracker, unless asked
/// otherwise (Hz): smooth to the eye, and a small share of a trial's messages.
pub const DEFAULT_TF_RATE_HZ: f64 = 100.0;

/// `std_msgs/msg/String`.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct RosString {
    /// The text.
    pub data: String,
}

/// The channel ids of the viewer topics in one file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ViewerChannels {
    /// `/robot_description`.
    pub robot_description: u16,
    /// `/tf_static`.
    pub tf_static: u16,
    /// `/tf`.
    pub tf: u16,
}

/// A stream's next due stamp: the first sample in each period of a grid of its stamps, so that a
/// stream faster than the rate gives the rate (a 250 Hz tracker 100 Hz, not every third sample).
#[derive(Debug, Clone, Copy, Default)]
struct Due(Option<u64>);

impl Due {
    /// Whether [`Due::take`] would take `stamp_ns`, without taking it.
    fn is_due(&self, stamp_ns: u64, period_ns: u64) -> bool {
        match self.0 {
            Some(next) => stamp_ns >= next || stamp_ns.saturating_add(2 * period_ns) < next,
            None => true,
        }
    }

    /// Whether `stamp_ns` is due. After a gap the grid starts again from the stamp, and so it does
    /// for a stamp far behind the last (a clock set back).
    fn take(&mut self, stamp_ns: u64, period_ns: u64) -> bool {
        if !self.is_due(stamp_ns, period_ns) {
            return false;
        }
        let next = match self.0 {
            Some(next) if stamp_ns >= next => next.saturating_add(period_ns),
            _ => stamp_ns.saturating_add(period_ns),
        };
        self.0 = Some(if next <= stamp_ns {
            stamp_ns.saturating_add(period_ns)
        } else {
            next
        });
        true
    }
}

/// The viewer topics of a recording of one robot: its drawing, and the rate limit of `/tf`.
#[derive(Debug, Clone)]
pub struct Frames {
    drawing: Drawing,
    period_ns: u64,
    joints: Due,
    tcp: Due,
    sequence: u32,
}

impl Frames {
    /// Frames of `drawing` at `rate_hz` (non-finite or ≤ 0: every sample).
    pub fn new(drawing: Drawing, rate_hz: f64) -> Self {
        let period_ns = match rate_hz {
            r if r.is_finite() && r > 0.0 => (1e9 / r) as u64,
            _ => 0,
        };
        Self {
            drawing,
            period_ns,
            joints: Due::default(),
            tcp: Due::default(),
            sequence: 0,
        }
    }

    /// The drawing.
    pub fn drawing(&self) -> &Drawing {
        &self.drawing
    }

    /// Registers the viewer topics in `writer` and writes the URDF and the fixed frames at
    /// `stamp_ns`: once per file, at its start, as a latched topic would deliver them.
    pub fn start_file<W: Write + Seek>(
        &mut self,
        writer: &mut TrialWriter<W>,
        stamp_ns: u64,
    ) -> Result<ViewerChannels> {
        let channels = writer.add_viewer_channels()?;
        let urdf = RosString {
            data: self.drawing.urdf.clone(),
        };
        writer.write_encoded(channels.robot_description, stamp_ns, stamp_ns, 0, &urdf)?;
        let fixed = self.tf_static(stamp_ns)?;
        writer.write_encoded(channels.tf_static, stamp_ns, stamp_ns, 0, &fixed)?;
        // A new file draws from its first joint state on.
        self.joints = Due::default();
        self.tcp = Due::default();
        Ok(channels)
    }

    /// Each fixed joint's child in its parent, and the TCP in its link.
    pub fn tf_static(&self, stamp_ns: u64) -> Result<TfMessage> {
        message(
            stamp_ns,
            self.drawing
                .fixed_frames()
                .iter()
                .map(|f| (f.parent, f.child, &f.parent_from_child)),
        )
    }

    /// Whether joint states stamped `stamp_ns` would be drawn now: a caller that has them only as
    /// bytes decodes the ones that are.
    pub fn joints_due(&self, stamp_ns: u64) -> bool {
        self.joints.is_due(stamp_ns, self.period_ns)
    }

    /// Whether a tracker pose stamped `stamp_ns` would be drawn now.
    pub fn tcp_due(&self, stamp_ns: u64) -> bool {
        self.tcp.is_due(stamp_ns, self.period_ns)
    }

    /// The moving frames at `joints`, stamped `stamp_ns` (their source stamp), if it is due under the
    /// rate limit.
    pub fn of_joints(&mut self, stamp_ns: u64, joints: &JointState) -> Result<Option<TfMessage>> {
        if !self.joints.take(stamp_ns, self.period_ns) {
            return Ok(None);
        }
        let frames = self.drawing.moving_frames(|name| {
            let i = joints.name.iter().position(|n| n == name)?;
            joints.position.get(i).copied()
        });
        // Joint states of other names (another robot's) draw nothing.
        if frames.is_empty() {
            return Ok(None);
        }
        message(
            stamp_ns,
            frames.iter().map(|f| (f.parent, f.child, &f.parent_from_child)),
        )
        .map(Some)
    }

    /// The tracker's TCP as [`TCP_MEASURED_FRAME`] in the base frame, stamped `stamp_ns` (its
    /// source stamp), if it is due.
    pub fn of_measured_tcp(&mut self, stamp_ns: u64, pose: &PoseStamped) -> Result<Option<TfMessage>> {
        if !self.tcp.take(stamp_ns, self.period_ns) {
            return Ok(None);
        }
        let transform = Transform {
            translation: pose.pose.position,
            rotation: pose.pose.orientation,
        };
        Ok(Some(TfMessage {
            transforms: vec![TransformStamped {
                header: Header::new(stamp_ns, self.drawing.base_frame.clone())?,
                child_frame_id: TCP_MEASURED_FRAME.to_owned(),
                transform,
            }],
        }))
    }

    /// The next sequence number of a `/tf` message.
    pub fn next_sequence(&mut self) -> u32 {
        self.sequence = self.sequence.wrapping_add(1);
        self.sequence
    }
}

fn message<'a>(
    stamp_ns: u64,
    frames: impl Iterator<Item = (&'a str, &'a str, &'a Isometry3<f64>)>,
) -> Result<TfMessage> {
    let transforms = frames
        .map(|(parent, child, pose)| {
            let (t, r) = (pose.translation.vector, pose.rotation.into_inner().coords);
            Ok(TransformStamped {
                header: Header::new(stamp_ns, parent)?,
                child_frame_id: child.to_owned(),
                transform: Transform {
                    translation: Vector3 {
                        x: t.x,
                        y: t.y,
                        z: t.z,
                    },
                    rotation: Quaternion {
                        x: r.x,
                        y: r.y,
                        z: r.z,
                        w: r.w,
                    },
                },
            })
        })
        .collect::<Result<Vec<_>>>()?;
    Ok(TfMessage { transforms })
}

#[cfg(test)]
mod tests {
    use nullstiff_model::RobotDescription;

    use super::*;
    use crate::ros::{Time, decode, encode};

    fn joints(stamp_ns: u64, q: &[f64]) -> JointState {
        JointState {
            header: Header::new(stamp_ns, "link_side").unwrap(),
            name: (1..=q.len()).map(|i| format!("iiwa_joint_{i}")).collect(),
            position: q.to_vec(),
            ..JointState::default()
        }
    }

    #[test]
    fn tf_is_rate_limited_by_the_stamps_and_starts_over_when_the_clock_goes_back() {
        let drawing = Drawing::of(&RobotDescription::preset("iiwa14").unwrap()).unwrap();
        let mut frames = Frames::new(drawing, 100.0);
        let q = [0.1; 7];
        let t0 = 1_700_000_000_000_000_000u64;
        // 1 kHz joint states for 50 ms: 5 at 100 Hz.
        assert!(frames.joints_due(t0));
        let sent = (0..50)
            .filter(|k| {
                frames
                    .of_joints(t0 + k * 1_000_000, &joints(t0 + k * 1_000_000, &q))
                    .unwrap()
                    .is_some()
            })
            .count();
        assert_eq!(sent, 5);
        // 250 Hz for a second: 100.
        let mut tracker = Frames::new(frames.drawing().clone(), 100.0);
        let pose = PoseStamped::default();
        let sent = (0..250)
            .filter(|k| {
                tracker
                    .of_measured_tcp(t0 + k * 4_000_000, &pose)
                    .unwrap()
                    .is_some()
            })
            .count();
        assert_eq!(sent, 100);
        // Another robot's joints: nothing drawn.
        let mut other = Frames::new(frames.drawing().clone(), 0.0);
        let mut strange = joints(t0, &q);
        strange.name = (1..=7).map(|i| format!("j{i}")).collect();
        assert!(other.of_joints(t0, &strange).unwrap().is_none());
        // Set back by a second: due at once.
        assert!(
            frames
                .of_joints(t0 - 1_000_000_000, &joints(t0 - 1_000_000_000, &q))
                .unwrap()
                .is_some()
        );
        let tf = frames
            .of_joints(t0 + 10_000_000_000, &joints(t0 + 10_000_000_000, &q))
            .unwrap()
            .unwrap();
        assert_eq!(tf.transforms.len(), 7);
        assert_eq!(
            tf.transforms[0].header.stamp,
            Time::saturating_from_ns(t0 + 10_000_000_000)
        );
        let back: TfMessage = decode(&encode(&tf).unwrap()).unwrap();
        assert_eq!(back, tf);
    }

    #[test]
    fn the_measured_tcp_hangs_from_the_base_frame() {
        let description = RobotDescription::preset("sia10f-planar").unwrap();
        let mut frames = Frames::new(Drawing::of(&description).unwrap(), 0.0);
        let pose = PoseStamped {
            header: Header::new(5, "tracker").unwrap(),
            ..PoseStamped::default()
        };
        let tf = frames.of_measured_tcp(5, &pose).unwrap().unwrap();
        assert_eq!(
            tf.pose_of(nullstiff_model::GENERATED_BASE_LINK, TCP_MEASURED_FRAME)
                .unwrap()
                .pose,
            pose.pose
        );
        // Rate 0: every sample.
        assert!(frames.of_measured_tcp(5, &pose).unwrap().is_some());
        let fixed = frames.tf_static(5).unwrap();
        assert_eq!(fixed.transforms.last().unwrap().child_frame_id, TCP_FRAME);
    }
}
