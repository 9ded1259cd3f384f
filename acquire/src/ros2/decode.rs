//! One DDS payload of a bridged topic into the live sample of its role.
//!
//! The bytes come from any process on the network, so everything here is checked: the payload is
//! decoded by [`nullstiff_schemas::ros::decode`] (bounded, never panics), and a message that
//! decodes but does not fit the live layout (too many joints, a frame id over 63 bytes, a stamp
//! before 1970) is an error like a truncated one. The bridge counts such samples and skips them;
//! only a joint list that does not match the robot stops it, because every later message would
//! fail the same way.

use nullstiff_schemas::Role;
use nullstiff_schemas::live::{
    JointStateSample, TcpDisplacementSample, TcpPoseSample, TrialEventSample, WrenchSample,
};
use nullstiff_schemas::ros::{
    self, JointState, PoseStamped, RosMessage, TfMessage, TrialEvent, Vector3Stamped, WrenchStamped,
};

use crate::error::{AcquireError, Result};
use crate::ros2::joints::{JointMapper, JointMapping};

/// A sample for one of the rig's services.
// One sample at a time is on its way to a publisher; boxing the joint state would cost an allocation
// per sample for no memory saved (as `datasets`' `Sample`).
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LiveSample {
    /// For `nullstiff/<rig>/joint_state`.
    JointState(JointStateSample),
    /// For `nullstiff/<rig>/wrench`.
    Wrench(WrenchSample),
    /// For `nullstiff/<rig>/tcp_pose`.
    TcpPose(TcpPoseSample),
    /// For `nullstiff/<rig>/tcp_displacement`.
    TcpDisplacement(TcpDisplacementSample),
    /// For `nullstiff/<rig>/events`.
    Event(TrialEventSample),
}

impl LiveSample {
    /// The source stamp (ns since the epoch).
    pub fn stamp_ns(&self) -> u64 {
        match self {
            LiveSample::JointState(s) => s.stamp_ns,
            LiveSample::Wrench(s) => s.stamp_ns,
            LiveSample::TcpPose(s) => s.stamp_ns,
            LiveSample::TcpDisplacement(s) => s.stamp_ns,
            LiveSample::Event(s) => s.stamp_ns,
        }
    }
}

/// What a payload turned out to be.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq)]
pub enum Decoded {
    /// A sample to publish.
    Sample(LiveSample),
    /// A valid message without data for this role: a `/tf` message without the transform asked for.
    NotForUs,
}

/// Where a role's messages come from.
#[derive(Debug, Clone)]
enum Source {
    JointState(JointMapper),
    Wrench,
    Pose,
    Tf { parent: String, child: String },
    Displacement,
    Event,
}

/// The decoder of one bridged topic.
#[derive(Debug, Clone)]
pub struct Decoder {
    source: Source,
}

impl Decoder {
    /// The decoder of `role`; `tf` (parent, child) makes the TCP pose a transform from `/tf`, and
    /// `joints` maps joint names onto the robot.
    pub fn new(role: Role, tf: Option<(String, String)>, joints: JointMapping) -> Result<Self> {
        let source = match (role, tf) {
            (Role::TcpPose, Some((parent, child))) => Source::Tf { parent, child },
            (_, Some(_)) => {
                return Err(AcquireError::Config(format!(
                    "--tf applies to tcp_pose, not to {role}"
                )));
            }
            (Role::JointState, None) => Source::JointState(JointMapper::new(joints)?),
            (Role::Wrench, None) => Source::Wrench,
            (Role::TcpPose, None) => Source::Pose,
            (Role::TcpDisplacement, None) => Source::Displacement,
            (Role::Events, None) => Source::Event,
            (Role::RecorderStats, None) => {
                return Err(AcquireError::Config(
                    "recorder_stats is written by the recorder, not bridged".into(),
                ));
            }
        };
        Ok(Self { source })
    }

    /// The ROS 2 type the topic must carry, e.g. `geometry_msgs/msg/WrenchStamped`.
    pub fn ros_type(&self) -> &'static str {
        match self.source {
            Source::JointState(_) => JointState::SCHEMA_NAME,
            Source::Wrench => WrenchStamped::SCHEMA_NAME,
            Source::Pose => PoseStamped::SCHEMA_NAME,
            Source::Tf { .. } => TfMessage::SCHEMA_NAME,
            Source::Displacement => Vector3Stamped::SCHEMA_NAME,
            Source::Event => TrialEvent::SCHEMA_NAME,
        }
    }

    /// Decodes one payload (CDR with its encapsulation header) as sample `sequence`.
    pub fn decode(&mut self, payload: &[u8], sequence: u64) -> Result<Decoded> {
        let sample = match &mut self.source {
            Source::JointState(mapper) => {
                LiveSample::JointState(mapper.map(&ros::decode(payload)?, sequence)?)
            }
            Source::Wrench => LiveSample::Wrench(ros::decode::<WrenchStamped>(payload)?.to_live(sequence)?),
            Source::Pose => LiveSample::TcpPose(ros::decode::<PoseStamped>(payload)?.to_live(sequence)?),
            Source::Tf { parent, child } => match ros::decode::<TfMessage>(payload)?.pose_of(parent, child) {
                Some(pose) => LiveSample::TcpPose(pose.to_live(sequence)?),
                None => return Ok(Decoded::NotForUs),
            },
            Source::Displacement => {
                LiveSample::TcpDisplacement(ros::decode::<Vector3Stamped>(payload)?.to_live(sequence)?)
            }
            Source::Event => LiveSample::Event(ros::decode::<TrialEvent>(payload)?.to_live(sequence)?),
        };
        Ok(Decoded::Sample(sample))
    }
}

/// Whether an error of [`Decoder::decode`] concerns the configuration rather than one sample.
pub fn is_fatal(error: &AcquireError) -> bool {
    matches!(error, AcquireError::JointNames { .. })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nullstiff_schemas::ros::{Header, Quaternion, Transform, TransformStamped, Vector3};

    /// The decoder the fuzz target (`fuzz/fuzz_targets/ros2_bridge.rs`) picks with its first byte.
    fn decoder(kind: u8) -> Decoder {
        let robot = Some(vec![
            "joint_1".to_owned(),
            "joint_2".to_owned(),
            "joint_3".to_owned(),
        ]);
        let none = JointMapping::default();
        let (role, tf, joints) = match kind % 7 {
            0 => (
                Role::JointState,
                None,
                JointMapping {
                    robot,
                    renames: Default::default(),
                },
            ),
            1 => (Role::JointState, None, none),
            2 => (Role::Wrench, None, none),
            3 => (Role::TcpPose, None, none),
            4 => (Role::TcpPose, Some(("world".to_owned(), "tcp".to_owned())), none),
            5 => (Role::TcpDisplacement, None, none),
            _ => (Role::Events, None, none),
        };
        Decoder::new(role, tf, joints).unwrap()
    }

    #[test]
    fn each_role_decodes_its_type_and_bad_bytes_are_errors() {
        let wrench = WrenchStamped {
            header: Header::new(1_500_000_000, "ft").unwrap(),
            wrench: ros::Wrench {
                force: Vector3 {
                    x: 40.0,
                    y: 0.0,
                    z: 0.0,
                },
                torque: Vector3::default(),
            },
        };
        let bytes = ros::encode(&wrench).unwrap();
        let mut d = Decoder::new(Role::Wrench, None, JointMapping::default()).unwrap();
        assert_eq!(d.ros_type(), "geometry_msgs/msg/WrenchStamped");
        let Decoded::Sample(LiveSample::Wrench(s)) = d.decode(&bytes, 9).unwrap() else {
            panic!("not a wrench")
        };
        assert_eq!((s.force_n[0], s.sequence, s.stamp_ns), (40.0, 9, 1_500_000_000));
        for cut in [0, 3, 4, 10, bytes.len() - 1] {
            let e = d.decode(&bytes[..cut], 0).unwrap_err();
            assert!(!is_fatal(&e), "{e}");
        }
        // A JointState under the wrench's name: the layout differs, so it does not decode.
        let joints = ros::encode(&JointState::default()).unwrap();
        assert!(d.decode(&joints, 0).is_err());
    }

    #[test]
    fn the_tcp_pose_can_come_from_one_transform_of_tf() {
        let mut d = Decoder::new(
            Role::TcpPose,
            Some(("world".into(), "tcp".into())),
            JointMapping::default(),
        )
        .unwrap();
        assert_eq!(d.ros_type(), "tf2_msgs/msg/TFMessage");
        let t = |child: &str| TransformStamped {
            header: Header::new(3, "world").unwrap(),
            child_frame_id: child.into(),
            transform: Transform {
                translation: Vector3 {
                    x: 0.5,
                    y: 0.0,
                    z: 0.0,
                },
                rotation: Quaternion::default(),
            },
        };
        let other = ros::encode(&TfMessage {
            transforms: vec![t("elbow")],
        })
        .unwrap();
        assert_eq!(d.decode(&other, 0).unwrap(), Decoded::NotForUs);
        let ours = ros::encode(&TfMessage {
            transforms: vec![t("elbow"), t("tcp")],
        })
        .unwrap();
        let Decoded::Sample(LiveSample::TcpPose(p)) = d.decode(&ours, 1).unwrap() else {
            panic!("no pose")
        };
        assert_eq!(p.position_m[0], 0.5);
        assert!(
            Decoder::new(
                Role::Wrench,
                Some(("a".into(), "b".into())),
                JointMapping::default()
            )
            .is_err()
        );
    }

    #[test]
    fn no_cut_or_flipped_byte_of_any_message_panics() {
        let joints = JointState {
            header: Header::new(1, "").unwrap(),
            name: vec!["joint_2".into(), "joint_3".into(), "joint_1".into()],
            position: vec![0.2, 0.3, 0.1],
            velocity: vec![],
            effort: vec![1.0, 2.0, 3.0],
        };
        let tf = TfMessage {
            transforms: vec![TransformStamped {
                header: Header::new(2, "world").unwrap(),
                child_frame_id: "tcp".into(),
                transform: Transform::default(),
            }],
        };
        let cases = [
            (0, ros::encode(&joints).unwrap()),
            (2, ros::encode(&WrenchStamped::default()).unwrap()),
            (4, ros::encode(&tf).unwrap()),
            (6, ros::encode(&TrialEvent::default()).unwrap()),
        ];
        for (kind, bytes) in cases {
            let mut d = decoder(kind);
            assert!(matches!(d.decode(&bytes, 0), Ok(Decoded::Sample(_))), "{kind}");
            for cut in 0..bytes.len() {
                let _ = d.decode(&bytes[..cut], 0);
            }
            for i in 0..bytes.len() {
                for flip in [0x01, 0x80, 0xff] {
                    let mut bad = bytes.clone();
                    bad[i] ^= flip;
                    let _ = d.decode(&bad, 0);
                }
            }
        }
    }

    /// The fuzz corpus seeds are written by an independent CDR encoder (`fuzz/small_seeds.py`):
    /// each must decode, with the values it was given.
    #[test]
    fn the_fuzz_seeds_written_in_python_decode() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../fuzz/corpus/ros2_bridge");
        let mut seen = 0;
        for entry in std::fs::read_dir(&dir).unwrap() {
            let bytes = std::fs::read(entry.unwrap().path()).unwrap();
            let (&kind, payload) = bytes.split_first().unwrap();
            let decoded = decoder(kind).decode(payload, 0).unwrap();
            let Decoded::Sample(sample) = decoded else {
                panic!("kind {kind}: nothing decoded")
            };
            assert_eq!(sample.stamp_ns(), 1_700_000_000_000_000_000, "kind {kind}");
            if let (0, LiveSample::JointState(s)) = (kind, sample) {
                assert_eq!(s.positions_rad().unwrap(), [0.1, 0.2, 0.3]);
                assert_eq!(s.efforts_nm().unwrap(), Some(&[1.0, 2.0, 3.0][..]));
            }
            seen += 1;
        }
        assert_eq!(seen, 6);
    }
}
