//! ROS 2 message structs, CDR encoding and decoding, and conversions from and to live samples.
//!
//! The structs mirror the ROS 2 types field for field (same names, same order), so the serde
//! derive plus [`cdr_encoding`] produce exactly the bytes `rmw` does: a 4-byte encapsulation header
//! (`00 01 00 00`, CDR little endian) and then the plain-CDR body, where every primitive is aligned
//! to its size counted from the end of the header, strings are a `u32` length including the NUL,
//! and sequences a `u32` element count.
//!
//! [`decode`] picks the type statically; [`decode_any`] picks it from an MCAP schema name, never from
//! a topic name. Both accept little- and big-endian encapsulation and up to
//! [`MAX_TRAILING_PADDING`] trailing padding bytes (some `rmw` implementations pad to 4 or 8).

use byteorder::{BigEndian, ByteOrder, LittleEndian};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use crate::live::{
    FixedString, JointStateSample, MAX_JOINTS, PositionSide, TcpDisplacementSample, TcpPoseSample,
    TrialEventSample, WrenchSample,
};
use crate::{Result, Role, SchemaError};

/// Largest encoded message [`decode`] accepts (4 MiB); larger input is [`SchemaError::Oversized`].
pub const MAX_MESSAGE_BYTES: usize = 4 << 20;
/// Trailing bytes after a message that [`decode`] treats as padding.
pub const MAX_TRAILING_PADDING: usize = 7;
/// Encapsulation header nullstiff writes: CDR little endian, no options.
pub const CDR_LE_HEADER: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

const NS_PER_S: u64 = 1_000_000_000;

/// `builtin_interfaces/msg/Time`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default, Serialize, Deserialize)]
pub struct Time {
    /// Seconds since the Unix epoch.
    pub sec: i32,
    /// Nanoseconds within the second, 0 to 999 999 999.
    pub nanosec: u32,
}

impl Time {
    /// The latest time `sec` (`int32`) holds: 2038-01-19T03:14:07.999999999Z.
    pub const MAX: Self = Self {
        sec: i32::MAX,
        nanosec: (NS_PER_S - 1) as u32,
    };

    /// The time `stamp_ns` nanoseconds after the epoch; fails after 2038-01-19 (`sec` is `int32`).
    pub fn from_ns(stamp_ns: u64) -> Result<Self> {
        let sec =
            i32::try_from(stamp_ns / NS_PER_S).map_err(|_| SchemaError::StampOutOfRange { stamp_ns })?;
        Ok(Self {
            sec,
            nanosec: (stamp_ns % NS_PER_S) as u32,
        })
    }

    /// The time `stamp_ns` nanoseconds after the epoch, or [`Time::MAX`] for a stamp after 2038-01-19.
    ///
    /// Messages are stamped this way so a clock past 2038 never stops a recording: the ROS stamp then
    /// reads 2038-01-19T03:14:07.999999999Z, while the MCAP log and publish times (`u64` ns) keep the
    /// full value.
    pub fn saturating_from_ns(stamp_ns: u64) -> Self {
        Self::from_ns(stamp_ns).unwrap_or(Self::MAX)
    }

    /// Nanoseconds since the epoch; fails for negative times or `nanosec` >= 1e9.
    pub fn to_ns(self) -> Result<u64> {
        match u64::try_from(self.sec) {
            Ok(sec) if u64::from(self.nanosec) < NS_PER_S => Ok(sec * NS_PER_S + u64::from(self.nanosec)),
            _ => Err(SchemaError::InvalidTime {
                sec: self.sec,
                nanosec: self.nanosec,
            }),
        }
    }
}

/// `std_msgs/msg/Header`.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Header {
    /// Source stamp.
    pub stamp: Time,
    /// Frame the data is expressed in.
    pub frame_id: String,
}

impl Header {
    /// A header from a stamp in ns and a frame. A stamp after 2038 saturates at [`Time::MAX`] (see
    /// [`Time::saturating_from_ns`]); the message's MCAP times carry the full stamp.
    pub fn new(stamp_ns: u64, frame_id: impl Into<String>) -> Result<Self> {
        Ok(Self {
            stamp: Time::saturating_from_ns(stamp_ns),
            frame_id: frame_id.into(),
        })
    }
}

/// `geometry_msgs/msg/Vector3` (and, with the same layout, `geometry_msgs/msg/Point`).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Vector3 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

impl From<[f64; 3]> for Vector3 {
    fn from([x, y, z]: [f64; 3]) -> Self {
        Self { x, y, z }
    }
}

impl From<Vector3> for [f64; 3] {
    fn from(v: Vector3) -> Self {
        [v.x, v.y, v.z]
    }
}

/// `geometry_msgs/msg/Point` (m).
pub type Point = Vector3;

/// `geometry_msgs/msg/Quaternion`, x y z w.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
    /// w (1 for the identity, the `.msg` default).
    pub w: f64,
}

impl Default for Quaternion {
    fn default() -> Self {
        Self {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        }
    }
}

/// `geometry_msgs/msg/Wrench`: force (N), torque (N·m).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Wrench {
    /// Force (N).
    pub force: Vector3,
    /// Torque (N·m).
    pub torque: Vector3,
}

/// `geometry_msgs/msg/Pose`: position (m), orientation.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Pose {
    /// Position (m).
    pub position: Point,
    /// Orientation, unit quaternion.
    pub orientation: Quaternion,
}

/// `sensor_msgs/msg/JointState`: positions (rad), velocities (rad/s), efforts (N·m).
///
/// nullstiff writes `header.frame_id` = `link_side` or `motor_side` ([`PositionSide::frame_id`]).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct JointState {
    /// Stamp; frame marks the position side.
    pub header: Header,
    /// Joint names.
    pub name: Vec<String>,
    /// Positions (rad).
    pub position: Vec<f64>,
    /// Velocities (rad/s); empty if not measured.
    pub velocity: Vec<f64>,
    /// Efforts (N·m); empty if not measured.
    pub effort: Vec<f64>,
}

/// `geometry_msgs/msg/WrenchStamped`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct WrenchStamped {
    /// Stamp and the frame of the wrench.
    pub header: Header,
    /// Force (N) and torque (N·m).
    pub wrench: Wrench,
}

/// `geometry_msgs/msg/PoseStamped`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct PoseStamped {
    /// Stamp and the parent frame.
    pub header: Header,
    /// TCP pose.
    pub pose: Pose,
}

/// `geometry_msgs/msg/Vector3Stamped`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Vector3Stamped {
    /// Stamp and frame.
    pub header: Header,
    /// The vector (m for a TCP displacement).
    pub vector: Vector3,
}

/// `geometry_msgs/msg/Transform`: translation (m) and rotation of a child frame in its parent.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Transform {
    /// Translation (m).
    pub translation: Vector3,
    /// Rotation, unit quaternion.
    pub rotation: Quaternion,
}

/// `geometry_msgs/msg/TransformStamped`: where `child_frame_id` is in `header.frame_id`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct TransformStamped {
    /// Stamp and the parent frame.
    pub header: Header,
    /// The child frame.
    pub child_frame_id: String,
    /// The child in the parent.
    pub transform: Transform,
}

/// `tf2_msgs/msg/TFMessage`, what `/tf` carries: motion-capture drivers publish the tracked body
/// there. It feeds the `tcp_pose` role through one parent→child transform
/// ([`TfMessage::pose_of`]).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct TfMessage {
    /// The transforms, any number of frames.
    pub transforms: Vec<TransformStamped>,
}

impl TfMessage {
    /// The MCAP schema and ROS 2 type name.
    pub const TYPE_NAME: &'static str = "tf2_msgs/msg/TFMessage";

    /// The transform of `child` in `parent` as a TCP pose, if this message has it. Frame ids are
    /// compared without a leading `/` (tf2 strips it too).
    pub fn pose_of(&self, parent: &str, child: &str) -> Option<PoseStamped> {
        let bare = |f: &str| f.strip_prefix('/').unwrap_or(f).to_owned();
        let (parent, child) = (bare(parent), bare(child));
        self.transforms
            .iter()
            .find(|t| bare(&t.header.frame_id) == parent && bare(&t.child_frame_id) == child)
            .map(|t| PoseStamped {
                header: t.header.clone(),
                pose: Pose {
                    position: t.transform.translation,
                    orientation: t.transform.rotation,
                },
            })
    }
}

/// `nullstiff_msgs/msg/TrialEvent`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct TrialEvent {
    /// Source stamp; frame of `commanded_force`.
    pub header: Header,
    /// Null-space posture index; -1 if none.
    pub posture_index: i32,
    /// Load-step label; empty if none.
    pub load_step: String,
    /// Commanded TCP force (N).
    pub commanded_force: Vector3,
    /// Free text.
    pub note: String,
}

/// `nullstiff_msgs/msg/RecorderStats`: per-topic counters, parallel arrays.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct RecorderStats {
    /// When the counters were taken.
    pub header: Header,
    /// MCAP topic names.
    pub topics: Vec<String>,
    /// Samples received and written.
    pub received: Vec<u64>,
    /// Samples missing according to sequence numbers.
    pub sequence_gaps: Vec<u64>,
    /// Samples received but not written.
    pub dropped: Vec<u64>,
    /// Samples with a non-zero sensor status word.
    pub flagged: Vec<u64>,
    /// Samples whose sequence number went backwards on the same publisher, or jumped implausibly far.
    pub out_of_order: Vec<u64>,
}

/// [`RecorderStats`] as files before `out_of_order` wrote it; read with `out_of_order` all zero.
#[derive(Deserialize)]
struct RecorderStatsWithoutOutOfOrder {
    header: Header,
    topics: Vec<String>,
    received: Vec<u64>,
    sequence_gaps: Vec<u64>,
    dropped: Vec<u64>,
    flagged: Vec<u64>,
}

/// Counters of one topic: one column of [`RecorderStats`].
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct TopicStats {
    /// MCAP topic name.
    pub topic: String,
    /// Samples received and written.
    pub received: u64,
    /// Samples missing according to sequence numbers.
    pub sequence_gaps: u64,
    /// Samples received but not written.
    pub dropped: u64,
    /// Samples with a non-zero sensor status word.
    pub flagged: u64,
    /// Samples whose sequence number went backwards on the same publisher, or jumped implausibly far
    /// (0 in files written before the recorder counted it).
    #[serde(default)]
    pub out_of_order: u64,
}

impl RecorderStats {
    /// Stats from per-topic counters.
    pub fn from_topics(stamp_ns: u64, topics: &[TopicStats]) -> Result<Self> {
        Ok(Self {
            header: Header::new(stamp_ns, "")?,
            topics: topics.iter().map(|t| t.topic.clone()).collect(),
            received: topics.iter().map(|t| t.received).collect(),
            sequence_gaps: topics.iter().map(|t| t.sequence_gaps).collect(),
            dropped: topics.iter().map(|t| t.dropped).collect(),
            flagged: topics.iter().map(|t| t.flagged).collect(),
            out_of_order: topics.iter().map(|t| t.out_of_order).collect(),
        })
    }

    /// Per-topic counters; fails if the arrays differ in length.
    pub fn to_topics(&self) -> Result<Vec<TopicStats>> {
        let n = self.topics.len();
        for (field, len) in [
            ("received", self.received.len()),
            ("sequence_gaps", self.sequence_gaps.len()),
            ("dropped", self.dropped.len()),
            ("flagged", self.flagged.len()),
            ("out_of_order", self.out_of_order.len()),
        ] {
            if len != n {
                return Err(SchemaError::LengthMismatch {
                    field,
                    len,
                    expected: n,
                });
            }
        }
        Ok((0..n)
            .map(|i| TopicStats {
                topic: self.topics[i].clone(),
                received: self.received[i],
                sequence_gaps: self.sequence_gaps[i],
                dropped: self.dropped[i],
                flagged: self.flagged[i],
                out_of_order: self.out_of_order[i],
            })
            .collect())
    }
}

/// A ROS 2 message type this crate encodes and decodes.
pub trait RosMessage: Serialize + DeserializeOwned {
    /// The role whose file channel carries this type.
    const ROLE: Role;
    /// The MCAP schema name, e.g. `sensor_msgs/msg/JointState`.
    const SCHEMA_NAME: &'static str = Self::ROLE.ros_type();

    /// Decodes a CDR body; returns the message and the bytes it used.
    fn from_cdr<BO: ByteOrder>(body: &[u8]) -> Result<(Self, usize)> {
        cdr_body::<Self, BO>(Self::SCHEMA_NAME, body)
    }
}

fn cdr_body<T: DeserializeOwned, BO: ByteOrder>(schema: &'static str, body: &[u8]) -> Result<(T, usize)> {
    cdr_encoding::from_bytes::<T, BO>(body).map_err(|e| match e {
        cdr_encoding::Error::Eof => SchemaError::UnexpectedEnd {
            schema,
            len: body.len(),
        },
        e => SchemaError::Cdr(e),
    })
}

impl RosMessage for JointState {
    const ROLE: Role = Role::JointState;
}
impl RosMessage for WrenchStamped {
    const ROLE: Role = Role::Wrench;
}
impl RosMessage for PoseStamped {
    const ROLE: Role = Role::TcpPose;
}
impl RosMessage for Vector3Stamped {
    const ROLE: Role = Role::TcpDisplacement;
}
impl RosMessage for TrialEvent {
    const ROLE: Role = Role::Events;
}
/// `/tf` carries the TCP pose as one of its transforms (see [`TfMessage::pose_of`]).
impl RosMessage for TfMessage {
    const ROLE: Role = Role::TcpPose;
    const SCHEMA_NAME: &'static str = TfMessage::TYPE_NAME;
}
impl RosMessage for RecorderStats {
    const ROLE: Role = Role::RecorderStats;

    /// Files written before `out_of_order` end the message after `flagged`: read those with
    /// `out_of_order` zero rather than refuse them.
    fn from_cdr<BO: ByteOrder>(body: &[u8]) -> Result<(Self, usize)> {
        match cdr_body::<Self, BO>(Self::SCHEMA_NAME, body) {
            Err(SchemaError::UnexpectedEnd { .. }) => {
                let (old, used) = cdr_body::<RecorderStatsWithoutOutOfOrder, BO>(Self::SCHEMA_NAME, body)?;
                let out_of_order = vec![0; old.topics.len()];
                let stats = Self {
                    header: old.header,
                    topics: old.topics,
                    received: old.received,
                    sequence_gaps: old.sequence_gaps,
                    dropped: old.dropped,
                    flagged: old.flagged,
                    out_of_order,
                };
                Ok((stats, used))
            }
            other => other,
        }
    }
}

/// Encodes a message as CDR little endian with the encapsulation header `00 01 00 00`.
pub fn encode<T: Serialize>(msg: &T) -> Result<Vec<u8>> {
    let mut out = Vec::with_capacity(128);
    encode_into(msg, &mut out)?;
    Ok(out)
}

/// [`encode`], appended to `out` (CDR alignment counts from the message's own start, so whatever
/// `out` holds already does not matter). On an error `out` is left as it was.
pub fn encode_into<T: Serialize>(msg: &T, out: &mut Vec<u8>) -> Result<()> {
    let start = out.len();
    out.extend_from_slice(&CDR_LE_HEADER);
    cdr_encoding::to_writer::<T, LittleEndian, _>(&mut *out, msg).inspect_err(|_| out.truncate(start))?;
    Ok(())
}

/// Decodes a CDR message (with encapsulation header) of a statically known type.
pub fn decode<T: RosMessage>(data: &[u8]) -> Result<T> {
    if data.len() > MAX_MESSAGE_BYTES {
        return Err(SchemaError::Oversized {
            len: data.len(),
            max: MAX_MESSAGE_BYTES,
        });
    }
    let Some((header, body)) = data.split_first_chunk::<4>() else {
        return Err(SchemaError::Truncated {
            needed: 4,
            available: data.len(),
        });
    };
    let kind = u16::from_be_bytes([header[0], header[1]]);
    let (msg, consumed) = match kind {
        0x0000 => from_body::<T, BigEndian>(body)?,
        0x0001 => from_body::<T, LittleEndian>(body)?,
        kind => return Err(SchemaError::UnsupportedEncapsulation { kind }),
    };
    let trailing = body.len().saturating_sub(consumed);
    if trailing > MAX_TRAILING_PADDING {
        return Err(SchemaError::TrailingBytes {
            schema: T::SCHEMA_NAME,
            count: trailing,
            max: MAX_TRAILING_PADDING,
        });
    }
    Ok(msg)
}

fn from_body<T: RosMessage, BO: ByteOrder>(body: &[u8]) -> Result<(T, usize)> {
    T::from_cdr::<BO>(body)
}

/// Any message this crate decodes, tagged by type.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum AnyMessage {
    /// `sensor_msgs/msg/JointState`.
    JointState(JointState),
    /// `geometry_msgs/msg/WrenchStamped`.
    Wrench(WrenchStamped),
    /// `geometry_msgs/msg/PoseStamped`.
    TcpPose(PoseStamped),
    /// `geometry_msgs/msg/Vector3Stamped`.
    TcpDisplacement(Vector3Stamped),
    /// `nullstiff_msgs/msg/TrialEvent`.
    Event(TrialEvent),
    /// `nullstiff_msgs/msg/RecorderStats`.
    RecorderStats(RecorderStats),
}

impl AnyMessage {
    /// Its header.
    pub fn header(&self) -> &Header {
        match self {
            AnyMessage::JointState(m) => &m.header,
            AnyMessage::Wrench(m) => &m.header,
            AnyMessage::TcpPose(m) => &m.header,
            AnyMessage::TcpDisplacement(m) => &m.header,
            AnyMessage::Event(m) => &m.header,
            AnyMessage::RecorderStats(m) => &m.header,
        }
    }

    /// The role of the message's type.
    pub fn role(&self) -> Role {
        match self {
            AnyMessage::JointState(_) => Role::JointState,
            AnyMessage::Wrench(_) => Role::Wrench,
            AnyMessage::TcpPose(_) => Role::TcpPose,
            AnyMessage::TcpDisplacement(_) => Role::TcpDisplacement,
            AnyMessage::Event(_) => Role::Events,
            AnyMessage::RecorderStats(_) => Role::RecorderStats,
        }
    }
}

/// Decodes a message by its MCAP schema name (e.g. `geometry_msgs/msg/WrenchStamped`).
///
/// This is the entry point for foreign rosbag2 files: the schema text is not parsed (comments,
/// default values and constants in it do not matter), only the name selects the decoder.
pub fn decode_any(schema_name: &str, data: &[u8]) -> Result<AnyMessage> {
    let role = Role::from_schema_name(schema_name)
        .ok_or_else(|| SchemaError::UnknownSchema(schema_name.to_owned()))?;
    Ok(match role {
        Role::JointState => AnyMessage::JointState(decode(data)?),
        Role::Wrench => AnyMessage::Wrench(decode(data)?),
        Role::TcpPose => AnyMessage::TcpPose(decode(data)?),
        Role::TcpDisplacement => AnyMessage::TcpDisplacement(decode(data)?),
        Role::Events => AnyMessage::Event(decode(data)?),
        Role::RecorderStats => AnyMessage::RecorderStats(decode(data)?),
    })
}

/// Conversion of a live sample into its file message (stamp ns → `Time`).
pub trait ToRos {
    /// The ROS 2 message type.
    type Msg: RosMessage;
    /// The message; fails on invalid shared-memory contents or stamps past 2038.
    fn to_ros(&self) -> Result<Self::Msg>;

    /// Appends the message's CDR (with its encapsulation header) to `out`, as [`encode_into`] of
    /// [`Self::to_ros`] does, failing where it fails; on failure nothing is appended. The recorder's
    /// hot path: the types of the fast sensors write their bytes directly, with no message built.
    fn encode_ros_into(&self, out: &mut Vec<u8>) -> Result<()> {
        encode_into(&self.to_ros()?, out)
    }
}

/// A stamped message whose body after the header is `values`, all `float64` (`WrenchStamped`,
/// `PoseStamped`), in the bytes `cdr_encoding` writes for it: the 4-byte encapsulation header, then,
/// aligned from the body's start, `int32 sec`, `uint32 nanosec`, the frame as a `uint32` length with
/// its NUL and the bytes, padding to 8, and the values.
fn encode_stamped_f64s(out: &mut Vec<u8>, stamp_ns: u64, frame_id: &str, values: &[f64]) -> Result<()> {
    let frame_len = u32::try_from(frame_id.len() + 1).map_err(|_| SchemaError::Oversized {
        len: frame_id.len(),
        max: u32::MAX as usize,
    })?;
    let time = Time::saturating_from_ns(stamp_ns);
    out.reserve(4 + 12 + frame_id.len() + 8 + 8 * values.len());
    out.extend_from_slice(&CDR_LE_HEADER);
    let body = out.len();
    out.extend_from_slice(&time.sec.to_le_bytes());
    out.extend_from_slice(&time.nanosec.to_le_bytes());
    out.extend_from_slice(&frame_len.to_le_bytes());
    out.extend_from_slice(frame_id.as_bytes());
    out.push(0);
    let padded = (out.len() - body).next_multiple_of(8);
    out.resize(body + padded, 0);
    for v in values {
        out.extend_from_slice(&v.to_le_bytes());
    }
    Ok(())
}

impl ToRos for JointStateSample {
    type Msg = JointState;
    fn to_ros(&self) -> Result<JointState> {
        Ok(JointState {
            header: Header::new(self.stamp_ns, self.side()?.frame_id())?,
            name: self.joint_names()?,
            position: self.positions_rad()?.to_vec(),
            velocity: self
                .velocities_rad_per_s()?
                .map(<[f64]>::to_vec)
                .unwrap_or_default(),
            effort: self.efforts_nm()?.map(<[f64]>::to_vec).unwrap_or_default(),
        })
    }
}

impl ToRos for WrenchSample {
    type Msg = WrenchStamped;
    fn to_ros(&self) -> Result<WrenchStamped> {
        Ok(WrenchStamped {
            header: Header::new(self.stamp_ns, self.frame_id.copy_str()?)?,
            wrench: Wrench {
                force: self.force_n.into(),
                torque: self.torque_nm.into(),
            },
        })
    }

    fn encode_ros_into(&self, out: &mut Vec<u8>) -> Result<()> {
        let ([fx, fy, fz], [tx, ty, tz]) = (self.force_n, self.torque_nm);
        encode_stamped_f64s(
            out,
            self.stamp_ns,
            self.frame_id.as_str()?,
            &[fx, fy, fz, tx, ty, tz],
        )
    }
}

impl ToRos for TcpPoseSample {
    type Msg = PoseStamped;
    fn to_ros(&self) -> Result<PoseStamped> {
        let [x, y, z, w] = self.orientation_xyzw;
        Ok(PoseStamped {
            header: Header::new(self.stamp_ns, self.frame_id.copy_str()?)?,
            pose: Pose {
                position: self.position_m.into(),
                orientation: Quaternion { x, y, z, w },
            },
        })
    }

    fn encode_ros_into(&self, out: &mut Vec<u8>) -> Result<()> {
        let ([px, py, pz], [x, y, z, w]) = (self.position_m, self.orientation_xyzw);
        encode_stamped_f64s(
            out,
            self.stamp_ns,
            self.frame_id.as_str()?,
            &[px, py, pz, x, y, z, w],
        )
    }
}

impl ToRos for TcpDisplacementSample {
    type Msg = Vector3Stamped;
    fn to_ros(&self) -> Result<Vector3Stamped> {
        Ok(Vector3Stamped {
            header: Header::new(self.stamp_ns, self.frame_id.copy_str()?)?,
            vector: self.displacement_m.into(),
        })
    }
}

impl ToRos for TrialEventSample {
    type Msg = TrialEvent;
    fn to_ros(&self) -> Result<TrialEvent> {
        Ok(TrialEvent {
            header: Header::new(self.stamp_ns, self.frame_id.copy_str()?)?,
            posture_index: self.posture_index,
            load_step: self.load_step.copy_str()?,
            commanded_force: self.commanded_force_n.into(),
            note: self.note.copy_str()?,
        })
    }
}

impl JointState {
    /// The live sample of this message, with a sequence number (files keep it in the MCAP record).
    ///
    /// Velocity and effort may be empty; otherwise every array must have one entry per joint, and
    /// there may be at most [`MAX_JOINTS`] joints with names of at most 31 bytes. The position side
    /// comes from `header.frame_id` ([`PositionSide::from_frame_id`]).
    pub fn to_live(&self, sequence: u64) -> Result<JointStateSample> {
        let count = self.name.len().max(self.position.len());
        if count > MAX_JOINTS {
            return Err(SchemaError::TooManyJoints {
                count,
                max: MAX_JOINTS,
            });
        }
        fn optional<'a>(field: &'static str, v: &'a [f64], count: usize) -> Result<Option<&'a [f64]>> {
            match v.len() {
                0 => Ok(None),
                n if n == count => Ok(Some(v)),
                len => Err(SchemaError::LengthMismatch {
                    field,
                    len,
                    expected: count,
                }),
            }
        }
        let names: Vec<&str> = if self.name.is_empty() {
            vec![""; count]
        } else {
            self.name.iter().map(String::as_str).collect()
        };
        JointStateSample::new(
            self.header.stamp.to_ns()?,
            sequence,
            PositionSide::from_frame_id(&self.header.frame_id),
            &names,
            &self.position,
            optional("velocity", &self.velocity, count)?,
            optional("effort", &self.effort, count)?,
        )
    }
}

impl WrenchStamped {
    /// The live sample (status 0: files carry no status word).
    pub fn to_live(&self, sequence: u64) -> Result<WrenchSample> {
        WrenchSample::new(
            self.header.stamp.to_ns()?,
            sequence,
            &self.header.frame_id,
            self.wrench.force.into(),
            self.wrench.torque.into(),
        )
    }
}

impl PoseStamped {
    /// The live sample.
    pub fn to_live(&self, sequence: u64) -> Result<TcpPoseSample> {
        let q = self.pose.orientation;
        TcpPoseSample::new(
            self.header.stamp.to_ns()?,
            sequence,
            &self.header.frame_id,
            self.pose.position.into(),
            [q.x, q.y, q.z, q.w],
        )
    }
}

impl Vector3Stamped {
    /// The live sample.
    pub fn to_live(&self, sequence: u64) -> Result<TcpDisplacementSample> {
        TcpDisplacementSample::new(
            self.header.stamp.to_ns()?,
            sequence,
            &self.header.frame_id,
            self.vector.into(),
        )
    }
}

impl TrialEvent {
    /// The live sample; strings that do not fit fail with [`SchemaError::StringTooLong`].
    pub fn to_live(&self, sequence: u64) -> Result<TrialEventSample> {
        Ok(TrialEventSample {
            stamp_ns: self.header.stamp.to_ns()?,
            sequence,
            posture_index: self.posture_index,
            reserved: 0,
            commanded_force_n: self.commanded_force.into(),
            frame_id: FixedString::new(&self.header.frame_id)?,
            load_step: FixedString::new(&self.load_step)?,
            note: FixedString::new(&self.note)?,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    proptest::proptest! {
        /// The recorder's direct CDR of the fast sensors' samples is the bytes of their message.
        #[test]
        fn wrench_and_pose_cdr_written_directly_equal_their_message_encoded(
            stamp_ns in proptest::prop_oneof![0..u64::MAX, proptest::strategy::Just(u64::MAX)],
            // Up to 60 bytes (the field holds 63), with 2- and 4-byte characters.
            frame in "[a-z_/0-9\u{e9}\u{1F600}]{0,15}",
            values in proptest::array::uniform7(proptest::num::f64::ANY),
            lead in proptest::collection::vec(proptest::num::u8::ANY, 0..5),
        ) {
            let [a, b, c, d, e, f, g] = values;
            let wrench = crate::live::WrenchSample::new(stamp_ns, 7, &frame, [a, b, c], [d, e, f]).unwrap();
            let pose = crate::live::TcpPoseSample::new(stamp_ns, 7, &frame, [a, b, c], [d, e, f, g]).unwrap();
            // Appended after other bytes, as in the recorder's batch: alignment is the body's own.
            let (mut direct, mut via_message) = (lead.clone(), lead.clone());
            wrench.encode_ros_into(&mut direct).unwrap();
            encode_into(&wrench.to_ros().unwrap(), &mut via_message).unwrap();
            proptest::prop_assert_eq!(&direct, &via_message);
            let (mut direct, mut via_message) = (lead.clone(), lead);
            pose.encode_ros_into(&mut direct).unwrap();
            encode_into(&pose.to_ros().unwrap(), &mut via_message).unwrap();
            proptest::prop_assert_eq!(&direct, &via_message);
        }
    }

    #[test]
    fn stamps_past_2038_saturate_in_headers() {
        let last_ns = i32::MAX as u64 * NS_PER_S + 999_999_999;
        assert_eq!(Time::from_ns(last_ns).unwrap(), Time::MAX);
        assert!(
            Time::from_ns(last_ns + 1).is_err(),
            "the strict conversion still refuses"
        );
        for stamp_ns in [last_ns + 1, 4_102_444_800_000_000_000, u64::MAX] {
            assert_eq!(Time::saturating_from_ns(stamp_ns), Time::MAX, "{stamp_ns}");
            assert_eq!(Header::new(stamp_ns, "ft").unwrap().stamp, Time::MAX);
        }
        assert_eq!(
            Time::saturating_from_ns(5_000_000_007),
            Time { sec: 5, nanosec: 7 }
        );
        // The recorder's stats message of 2100 encodes (it stopped the recording before).
        let stats = RecorderStats::from_topics(4_102_444_800_000_000_000, &[TopicStats::default()]).unwrap();
        let back: RecorderStats = decode(&encode(&stats).unwrap()).unwrap();
        assert_eq!(back.header.stamp, Time::MAX);
        // A data sample of 2100 converts too (the recorder writes it, its MCAP times in full).
        let sample =
            TcpDisplacementSample::new(4_102_444_800_000_000_000, 7, "tcp", [1.0, 2.0, 3.0]).unwrap();
        let msg = sample.to_ros().unwrap();
        assert_eq!(msg.header.stamp, Time::MAX);
        assert_eq!(msg.vector.x, 1.0);
        assert_eq!(
            sample.stamp_ns, 4_102_444_800_000_000_000,
            "the live stamp keeps its value"
        );
    }

    #[test]
    fn recorder_stats_without_out_of_order_still_decode() {
        let stats = RecorderStats::from_topics(
            1_700_000_000_000_000_000,
            &[TopicStats {
                topic: "/wrench".into(),
                received: 10,
                sequence_gaps: 1,
                dropped: 2,
                flagged: 3,
                out_of_order: 4,
            }],
        )
        .unwrap();
        let bytes = encode(&stats).unwrap();
        assert_eq!(decode::<RecorderStats>(&bytes).unwrap(), stats);
        // The old layout is the new one without the last sequence (u32 count 1, 4 bytes of padding, one u64).
        let old = &bytes[..bytes.len() - 16];
        let back: RecorderStats = decode(old).unwrap();
        assert_eq!(back.out_of_order, [0]);
        assert_eq!(back.flagged, [3]);
        assert!(matches!(
            decode::<RecorderStats>(&bytes[..bytes.len() - 30]),
            Err(SchemaError::UnexpectedEnd { .. })
        ));
    }

    #[test]
    fn stamps_convert_both_ways_and_reject_what_does_not_fit() {
        let t = Time::from_ns(1_700_000_000_123_456_789).unwrap();
        assert_eq!(
            t,
            Time {
                sec: 1_700_000_000,
                nanosec: 123_456_789
            }
        );
        assert_eq!(t.to_ns().unwrap(), 1_700_000_000_123_456_789);
        assert!(Time::from_ns(u64::MAX).is_err());
        assert!(Time { sec: -1, nanosec: 0 }.to_ns().is_err());
        assert!(
            Time {
                sec: 0,
                nanosec: 1_000_000_000
            }
            .to_ns()
            .is_err()
        );
    }

    #[test]
    fn encode_into_appends_the_same_bytes_at_any_offset() {
        let msg = Vector3Stamped {
            header: Header::new(5_000_000_007, "base").unwrap(),
            vector: [1.0, -2.0, 0.5].into(),
        };
        let alone = encode(&msg).unwrap();
        // An odd offset: the f64s would be misaligned if alignment counted from the buffer's start.
        let mut out = vec![0xAA; 3];
        encode_into(&msg, &mut out).unwrap();
        assert_eq!(out[..3], [0xAA; 3]);
        assert_eq!(out[3..], alone[..]);
    }

    #[test]
    fn decode_rejects_bad_headers_and_trailing_garbage() {
        let bytes = encode(&Vector3Stamped::default()).unwrap();
        assert!(matches!(
            decode::<Vector3Stamped>(&bytes[..2]),
            Err(SchemaError::Truncated {
                needed: 4,
                available: 2
            })
        ));
        assert!(matches!(
            decode::<Vector3Stamped>(&bytes[..bytes.len() - 1]),
            Err(SchemaError::UnexpectedEnd { .. })
        ));
        let mut xcdr2 = bytes.clone();
        xcdr2[1] = 0x07;
        assert!(matches!(
            decode::<Vector3Stamped>(&xcdr2),
            Err(SchemaError::UnsupportedEncapsulation { kind: 7 })
        ));
        let mut padded = bytes.clone();
        padded.extend_from_slice(&[0; 4]);
        assert!(decode::<Vector3Stamped>(&padded).is_ok());
        padded.extend_from_slice(&[0; 4]);
        assert!(matches!(
            decode::<Vector3Stamped>(&padded),
            Err(SchemaError::TrailingBytes { count: 8, .. })
        ));
        assert!(matches!(
            decode::<Vector3Stamped>(&vec![0; MAX_MESSAGE_BYTES + 1]),
            Err(SchemaError::Oversized { .. })
        ));
        assert!(matches!(
            decode_any("std_msgs/msg/String", &bytes),
            Err(SchemaError::UnknownSchema(_))
        ));
    }

    #[test]
    fn big_endian_input_decodes() {
        let msg = Vector3Stamped {
            header: Header::new(5_000_000_007, "base").unwrap(),
            vector: [1.0, -2.0, 0.5].into(),
        };
        let mut be = vec![0x00, 0x00, 0x00, 0x00];
        be.extend(cdr_encoding::to_vec::<_, BigEndian>(&msg).unwrap());
        assert_eq!(decode::<Vector3Stamped>(&be).unwrap(), msg);
    }

    #[test]
    fn a_tf_message_yields_the_transform_asked_for() {
        let transform = |parent: &str, child: &str, x: f64| TransformStamped {
            header: Header::new(5_000_000_123, parent).unwrap(),
            child_frame_id: child.into(),
            transform: Transform {
                translation: Vector3 { x, y: 0.0, z: 0.0 },
                rotation: Quaternion::default(),
            },
        };
        let tf = TfMessage {
            transforms: vec![transform("world", "elbow", 1.0), transform("/world", "/tcp", 2.0)],
        };
        let back: TfMessage = decode(&encode(&tf).unwrap()).unwrap();
        assert_eq!(back, tf);
        let pose = back.pose_of("world", "tcp").unwrap();
        assert_eq!(pose.pose.position.x, 2.0);
        assert_eq!(pose.to_live(3).unwrap().stamp_ns, 5_000_000_123);
        assert!(back.pose_of("tcp", "world").is_none());
        // A cut message is an error, not a panic.
        let bytes = encode(&tf).unwrap();
        assert!(decode::<TfMessage>(&bytes[..bytes.len() - 9]).is_err());
    }
}
