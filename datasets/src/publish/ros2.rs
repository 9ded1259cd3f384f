//! The simulated rig as a ROS 2 rig: the trial's samples as ROS 2 topics over DDS, with ROS 2 names
//! and types, so that `acquire ros2` and every ROS 2 tool can be run against it without hardware.
//!
//! It can behave like the drivers a lab has: joint names as MotoROS2 gives them (`group_1/joint_1`,
//! `--joint-prefix`) and in another order (`--reverse-joints`), the TCP pose as a transform on `/tf`
//! (`--tf`), best-effort sensor QoS. For tests it can also lose samples on purpose: every N-th
//! sample of a topic is addressed to no reader (`--drop-every`, best effort only), so its DDS
//! sequence number is used and never arrives, as a sample lost on the network; and every N-th
//! wrench is truncated (`--corrupt-every`), as a payload of another layout would be.

use std::cell::Cell;
use std::collections::BTreeMap;
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

use nullstiff_schemas::Role;
use nullstiff_schemas::dds::{self, CdrBytes, CdrBytesAdapter, Discovery, Reliability};
use nullstiff_schemas::ros::{
    self, JointState, Pose, RosMessage, TfMessage, ToRos, Transform, TransformStamped,
};
use rustdds::no_key::DataWriter;
use rustdds::{DataWriterStatus, DomainParticipant, GUID, StatusEvented, TopicKind, WriteOptionsBuilder};

use super::{Outlet, PublishOptions, publish_through};
use crate::error::{DatasetsError, Result};
use crate::trial::{Sample, Trial};
use crate::write::Written;

/// How the simulated ROS 2 rig publishes.
#[derive(Debug, Clone)]
pub struct Ros2PublishOptions {
    /// Domain, discovery range and peers.
    pub discovery: Discovery,
    /// Reliability of every writer.
    pub reliability: Reliability,
    /// The ROS 2 topic of each role (the role's nullstiff topic where not given; `/tf` for the
    /// pose with `tf`).
    pub topics: BTreeMap<Role, String>,
    /// Publish the TCP pose as the transform of child in parent in a `tf2_msgs/TFMessage`.
    pub tf: Option<(String, String)>,
    /// Put this in front of every joint name (`group_1/` as MotoROS2 does).
    pub joint_prefix: String,
    /// Send the joints in reverse order.
    pub reverse_joints: bool,
    /// Lose every N-th sample of each topic on purpose (best effort only).
    pub drop_every: Option<u64>,
    /// Truncate every N-th wrench payload.
    pub corrupt_every: Option<u64>,
}

impl Ros2PublishOptions {
    /// Options on the given discovery with everything else as a plain ROS 2 rig: reliable, the
    /// nullstiff topics, names as the robot has them.
    pub fn new(discovery: Discovery) -> Self {
        Self {
            discovery,
            reliability: Reliability::Reliable,
            topics: BTreeMap::new(),
            tf: None,
            joint_prefix: String::new(),
            reverse_joints: false,
            drop_every: None,
            corrupt_every: None,
        }
    }

    /// The ROS 2 topic of a role.
    pub fn topic(&self, role: Role) -> String {
        match (self.topics.get(&role), role, &self.tf) {
            (Some(topic), _, _) => topic.clone(),
            (None, Role::TcpPose, Some(_)) => "/tf".to_owned(),
            (None, role, _) => role.default_topic().to_owned(),
        }
    }

    fn check(&self) -> Result<()> {
        if self.drop_every.is_some() && self.reliability == Reliability::Reliable {
            return Err(DatasetsError::Config(
                "--drop-every needs --qos best-effort: a reliable writer resends what is lost".into(),
            ));
        }
        if self.drop_every == Some(0) || self.corrupt_every == Some(0) {
            return Err(DatasetsError::Config(
                "--drop-every and --corrupt-every must be at least 1".into(),
            ));
        }
        Ok(())
    }
}

/// A reader GUID no participant has: a sample addressed to it reaches nobody.
const NOBODY: [u8; 16] = [0xee; 16];
/// Writer history: deep enough that a reliable writer never drops what a reader has not acknowledged
/// at the rates of a trial.
const WRITER_DEPTH: i32 = 100_000;
/// How long a new match settles before samples are sent (a best-effort reader that has not yet
/// matched the writer back would miss the first ones).
const SETTLE: Duration = Duration::from_millis(1000);

struct Writer {
    writer: DataWriter<CdrBytes, CdrBytesAdapter>,
    topic: String,
    sent: u64,
    /// Readers matched now, as the writer's last publication-matched status said.
    matched: Cell<i32>,
}

impl Writer {
    /// Whether a reader is matched, after the status changes that arrived since the last look.
    fn is_matched(&self) -> bool {
        while let Some(status) = self.writer.try_recv_status() {
            if let DataWriterStatus::PublicationMatched { current, .. } = status {
                self.matched.set(current.count());
            }
        }
        self.matched.get() > 0
    }
}

pub(super) struct RosPorts<'a> {
    // Field order: the writers before the participant that owns them.
    writers: BTreeMap<Role, Writer>,
    options: &'a Ros2PublishOptions,
    matched_since: Cell<Option<Instant>>,
    withheld: BTreeMap<String, u64>,
    corrupted: u64,
    _participant: DomainParticipant,
}

fn dds_error(operation: impl Into<String>, e: impl std::fmt::Display) -> DatasetsError {
    DatasetsError::Dds(format!("{}: {e}", operation.into()))
}

impl<'a> RosPorts<'a> {
    pub(super) fn open(options: &'a Ros2PublishOptions) -> Result<Self> {
        let participant = options.discovery.participant()?;
        let qos = dds::qos(options.reliability, WRITER_DEPTH);
        let publisher = participant
            .create_publisher(&qos)
            .map_err(|e| dds_error("create a publisher", e))?;
        let mut writers = BTreeMap::new();
        for role in [Role::JointState, Role::Wrench, Role::TcpPose, Role::Events] {
            let ros_type = match (role, &options.tf) {
                (Role::TcpPose, Some(_)) => TfMessage::SCHEMA_NAME,
                _ => role.ros_type(),
            };
            let topic = options.topic(role);
            let dds_topic = participant
                .create_topic(
                    dds::topic_name(&topic)?,
                    dds::type_name(ros_type)?,
                    &qos,
                    TopicKind::NoKey,
                )
                .map_err(|e| dds_error(format!("create topic {topic}"), e))?;
            let writer = publisher
                .create_datawriter_no_key::<CdrBytes, CdrBytesAdapter>(&dds_topic, None)
                .map_err(|e| dds_error(format!("create a writer on {topic}"), e))?;
            writers.insert(
                role,
                Writer {
                    writer,
                    topic,
                    sent: 0,
                    matched: Cell::new(0),
                },
            );
        }
        Ok(Self {
            writers,
            options,
            matched_since: Cell::new(None),
            withheld: BTreeMap::new(),
            corrupted: 0,
            _participant: participant,
        })
    }

    /// The ROS 2 message of a sample, encoded.
    fn encode(&self, sample: &Sample) -> Result<Vec<u8>> {
        Ok(match sample {
            Sample::JointState(s) => ros::encode(&self.driver_joints(s.to_ros()?))?,
            Sample::Wrench(s) => ros::encode(&s.to_ros()?)?,
            Sample::TcpPose(s) => match &self.options.tf {
                None => ros::encode(&s.to_ros()?)?,
                Some((parent, child)) => {
                    let pose = s.to_ros()?;
                    let transform = |child: &str, p: Pose| TransformStamped {
                        header: ros::Header {
                            stamp: pose.header.stamp,
                            frame_id: parent.clone(),
                        },
                        child_frame_id: child.to_owned(),
                        transform: Transform {
                            translation: p.position,
                            rotation: p.orientation,
                        },
                    };
                    // A tracker also publishes other bodies: the bridge must pick the TCP's.
                    ros::encode(&TfMessage {
                        transforms: vec![
                            transform("base_marker", Pose::default()),
                            transform(child, pose.pose),
                        ],
                    })?
                }
            },
            Sample::Event(s) => ros::encode(&s.to_ros()?)?,
        })
    }

    /// The joint state as the configured driver names and orders it.
    fn driver_joints(&self, mut msg: JointState) -> JointState {
        for name in &mut msg.name {
            name.insert_str(0, &self.options.joint_prefix);
        }
        if self.options.reverse_joints {
            for v in [&mut msg.position, &mut msg.velocity, &mut msg.effort] {
                v.reverse();
            }
            msg.name.reverse();
        }
        msg
    }
}

impl Outlet for RosPorts<'_> {
    fn all_subscribed(&self) -> bool {
        let matched = self.writers.values().all(Writer::is_matched);
        match (matched, self.matched_since.get()) {
            (false, _) => {
                self.matched_since.set(None);
                false
            }
            (true, None) => {
                self.matched_since.set(Some(Instant::now()));
                false
            }
            (true, Some(since)) => since.elapsed() >= SETTLE,
        }
    }

    fn send(&mut self, sample: Sample) -> Result<bool> {
        let role = sample.role();
        let mut bytes = self.encode(&sample)?;
        let options = self.options;
        let Some(w) = self.writers.get_mut(&role) else {
            return Err(DatasetsError::Dds(format!("no writer for {role}")));
        };
        w.sent += 1;
        let matched = w.is_matched();
        if options.drop_every.is_some_and(|n| w.sent % n == 0) {
            *self.withheld.entry(w.topic.clone()).or_default() += 1;
            let nobody = WriteOptionsBuilder::new()
                .to_single_reader(GUID::from_bytes(NOBODY))
                .build();
            w.writer
                .write_with_options(CdrBytes(bytes), nobody)
                .map_err(|e| dds_error(format!("write on {}", w.topic), e))?;
            return Ok(matched);
        }
        if role == Role::Wrench && options.corrupt_every.is_some_and(|n| w.sent % n == 0) {
            self.corrupted += 1;
            bytes.truncate(bytes.len() / 2);
        }
        w.writer
            .write(CdrBytes(bytes), None)
            .map_err(|e| dds_error(format!("write on {}", w.topic), e))?;
        Ok(matched)
    }

    fn finish(&mut self) {
        if self.options.reliability == Reliability::Reliable {
            for w in self.writers.values() {
                if let Err(e) = w.writer.wait_for_acknowledgments(Duration::from_secs(10)) {
                    eprintln!("{}: not every sample was acknowledged: {e}", w.topic);
                }
            }
        } else {
            // Best effort has no acknowledgements: give the last datagrams time to leave.
            std::thread::sleep(Duration::from_millis(300));
        }
        if !self.withheld.is_empty() || self.corrupted > 0 {
            eprintln!(
                "lost on purpose: {:?}; wrench payloads truncated: {}",
                self.withheld, self.corrupted
            );
        }
    }
}

/// Publishes the trial as ROS 2 topics, paced as [`super::publish`] paces it; a restart makes a new
/// participant with new writers, as a restarted driver has.
pub fn publish_ros2(
    trial: &Trial,
    opts: &PublishOptions,
    ros: &Ros2PublishOptions,
    stop: &AtomicBool,
) -> Result<Written> {
    ros.check()?;
    eprintln!("ROS 2: {}, {} writers", ros.discovery.describe(), ros.reliability);
    publish_through(trial, opts, stop, || RosPorts::open(ros))
}
