//! ROS 2 over DDS, without a ROS installation: the names ROS 2 gives topics and types on the wire,
//! the QoS of its sensor and default profiles, a participant that honours ROS 2's discovery
//! environment, and CDR payloads carried as bytes (feature `dds`).
//!
//! # Names
//!
//! Every `rmw` implementation (Fast DDS, Cyclone DDS, Connext) maps a ROS 2 topic `/a/b` to the
//! DDS topic `rt/a/b` and a type `pkg/msg/Name` to `pkg::msg::dds_::Name_` ([`topic_name`],
//! [`type_name`]); a reader with other names never matches a ROS 2 writer.
//!
//! # Payloads
//!
//! Samples travel as [`CdrBytes`]: the serialized payload with its 4-byte encapsulation header, as
//! [`crate::ros::decode`] reads it. Decoding is therefore ours, not the DDS library's, so a payload that
//! does not decode is an error value to count and skip, never a failure inside the DDS stack.
//!
//! # Actions and services
//!
//! [`RosNode`] is a ros2-client node on a participant of the same [`Discovery`], for the
//! `FollowJointTrajectory` action and MotoROS2's services. Requests and replies are mapped as the
//! other side's DDS does it ([`RequestReply`]): Fast DDS (the default `rmw` of Humble and Jazzy) and
//! Cyclone DDS differ on the wire.
//!
//! # Discovery
//!
//! [`Discovery::from_env`] reads `ROS_DOMAIN_ID`, `ROS_LOCALHOST_ONLY` (Humble) and
//! `ROS_AUTOMATIC_DISCOVERY_RANGE` (Jazzy and later: `LOCALHOST`, `SUBNET`, `OFF`). RustDDS always
//! also announces itself by unicast to the well-known discovery ports on 127.0.0.1, so two
//! participants on one host find each other without multicast: that is what a static peer
//! `127.0.0.1` ([`Discovery::peers`]) means. RustDDS has no list of static peers on other hosts, so
//! such a peer is refused with a message, rather than accepted and ignored.

use std::net::{IpAddr, Ipv4Addr};

use rustdds::no_key::{Decode, DefaultDecoder, DeserializerAdapter, SerializerAdapter};
use rustdds::policy::{Durability, History, Reliability as DdsReliability};
use rustdds::{
    DomainParticipant, DomainParticipantBuilder, QosPolicies, QosPolicyBuilder, RepresentationIdentifier,
};

use crate::{Result, SchemaError};

/// The DDS topic of a ROS 2 topic: `/joint_states` → `rt/joint_states`.
///
/// The ROS 2 name must be absolute or relative to the root (a leading `/` is optional), made of
/// `[A-Za-z0-9_/~{}]`-free of empty segments, as `rcl` would accept it after expansion.
pub fn topic_name(ros_topic: &str) -> Result<String> {
    let bad = |why: &str| SchemaError::BadRosName {
        name: ros_topic.to_owned(),
        why: why.to_owned(),
    };
    let relative = ros_topic.strip_prefix('/').unwrap_or(ros_topic);
    if relative.is_empty() {
        return Err(bad("empty"));
    }
    for segment in relative.split('/') {
        if segment.is_empty() {
            return Err(bad("empty segment (`//` or a trailing `/`)"));
        }
        if segment.starts_with(|c: char| c.is_ascii_digit()) {
            return Err(bad("a segment starts with a digit"));
        }
        if !segment.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
            return Err(bad("only letters, digits, `_` and `/` are allowed"));
        }
    }
    Ok(format!("rt/{relative}"))
}

/// The DDS type of a ROS 2 type: `sensor_msgs/msg/JointState` → `sensor_msgs::msg::dds_::JointState_`.
pub fn type_name(ros_type: &str) -> Result<String> {
    match ros_type.split('/').collect::<Vec<_>>()[..] {
        [package, "msg", name] if !package.is_empty() && !name.is_empty() => {
            Ok(format!("{package}::msg::dds_::{name}_"))
        }
        _ => Err(SchemaError::BadRosName {
            name: ros_type.to_owned(),
            why: "not a message type `package/msg/Name`".to_owned(),
        }),
    }
}

/// The ROS 2 type of a DDS type name, for messages: the inverse of [`type_name`].
pub fn ros_type_of(dds_type: &str) -> Option<String> {
    let (package, rest) = dds_type.split_once("::msg::dds_::")?;
    Some(format!("{package}/msg/{}", rest.strip_suffix('_')?))
}

/// Delivery of a topic's samples.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Reliability {
    /// Sent once; a lost sample stays lost (ROS 2's `SensorDataQoS`). A best-effort reader matches
    /// writers of either kind.
    BestEffort,
    /// Retransmitted until acknowledged (ROS 2's default). A reliable reader never matches a
    /// best-effort writer.
    Reliable,
}

impl Reliability {
    /// `best-effort` or `reliable`.
    pub const fn as_str(self) -> &'static str {
        match self {
            Reliability::BestEffort => "best-effort",
            Reliability::Reliable => "reliable",
        }
    }

    /// What a discovered writer offers; a writer that announces no reliability is best effort (the
    /// DDS default for writers is reliable, but `rmw` always announces it, so absence means a
    /// non-ROS writer whose default this does not guess).
    pub fn of(qos: Option<DdsReliability>) -> Self {
        match qos {
            Some(DdsReliability::Reliable { .. }) => Reliability::Reliable,
            _ => Reliability::BestEffort,
        }
    }
}

impl std::str::FromStr for Reliability {
    type Err = String;

    /// `reliable` or `best-effort` (also `best_effort`), as `--qos` takes it.
    fn from_str(text: &str) -> std::result::Result<Self, String> {
        match text {
            "reliable" => Ok(Reliability::Reliable),
            "best-effort" | "best_effort" => Ok(Reliability::BestEffort),
            other => Err(format!("{other:?}: expected reliable or best-effort")),
        }
    }
}

/// A `--tf PARENT:CHILD` value: the frame a transform is in and the frame it places.
pub fn parse_tf(spec: &str) -> std::result::Result<(String, String), String> {
    match spec.split_once(':') {
        Some((parent, child)) if !parent.trim().is_empty() && !child.trim().is_empty() => {
            Ok((parent.trim().to_owned(), child.trim().to_owned()))
        }
        _ => Err(format!("--tf {spec}: expected PARENT:CHILD, e.g. world:tcp")),
    }
}

impl std::fmt::Display for Reliability {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// The QoS of a ROS 2 endpoint: volatile, keep-last `depth`, with `reliability`.
///
/// Readers use a deep history (they are drained continuously, and a short one would drop samples a
/// reliable writer already counts as delivered); writers the depth of their profile.
pub fn qos(reliability: Reliability, depth: i32) -> QosPolicies {
    let builder = QosPolicyBuilder::new()
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: depth.max(1) });
    match reliability {
        Reliability::BestEffort => builder.best_effort(),
        Reliability::Reliable => builder.reliable(rustdds::Duration::from_millis(100)),
    }
    .build()
}

/// How far discovery reaches (`ROS_AUTOMATIC_DISCOVERY_RANGE`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DiscoveryRange {
    /// Only this host (`LOCALHOST`, or `ROS_LOCALHOST_ONLY=1`).
    Localhost,
    /// Multicast on the local networks (`SUBNET`, the default).
    Subnet,
    /// No automatic discovery (`OFF`): only static peers.
    Off,
}

/// Where a participant looks for others: the ROS 2 domain, the range and static peers.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Discovery {
    /// `ROS_DOMAIN_ID`, 0 to 232.
    pub domain_id: u16,
    /// How far automatic discovery reaches.
    pub range: DiscoveryRange,
    /// Static unicast peers (`--peer`, `ROS_STATIC_PEERS`); only addresses of this host are served.
    pub peers: Vec<IpAddr>,
}

/// Largest ROS 2 domain id whose ports fit the RTPS port mapping.
pub const MAX_DOMAIN_ID: u16 = 232;

impl Discovery {
    /// The settings ROS 2's environment gives, with `peers` added and `domain_id` overriding
    /// `ROS_DOMAIN_ID` when set. `env` looks a variable up (`std::env::var` in a program).
    pub fn from_env(
        env: impl Fn(&str) -> Option<String>,
        domain_id: Option<u16>,
        mut peers: Vec<IpAddr>,
    ) -> Result<Self> {
        let bad = |variable: &str, value: &str, expected: &str| SchemaError::BadRosEnvironment {
            variable: variable.to_owned(),
            value: value.to_owned(),
            expected: expected.to_owned(),
        };
        let domain_id = match (domain_id, env("ROS_DOMAIN_ID").filter(|v| !v.trim().is_empty())) {
            (Some(id), _) => id,
            (None, Some(v)) => v
                .trim()
                .parse::<u16>()
                .map_err(|_| bad("ROS_DOMAIN_ID", &v, "an integer from 0 to 232"))?,
            (None, None) => 0,
        };
        if domain_id > MAX_DOMAIN_ID {
            return Err(bad(
                "ROS_DOMAIN_ID",
                &domain_id.to_string(),
                "an integer from 0 to 232",
            ));
        }
        let localhost_only = match env("ROS_LOCALHOST_ONLY").as_deref().map(str::trim) {
            None | Some("" | "0") => false,
            Some("1") => true,
            Some(v) => return Err(bad("ROS_LOCALHOST_ONLY", v, "0 or 1")),
        };
        let range = match env("ROS_AUTOMATIC_DISCOVERY_RANGE").as_deref().map(str::trim) {
            _ if localhost_only => DiscoveryRange::Localhost,
            None | Some("" | "SUBNET" | "SYSTEM_DEFAULT") => DiscoveryRange::Subnet,
            Some("LOCALHOST") => DiscoveryRange::Localhost,
            Some("OFF") => DiscoveryRange::Off,
            Some(v) => {
                return Err(bad(
                    "ROS_AUTOMATIC_DISCOVERY_RANGE",
                    v,
                    "LOCALHOST, SUBNET, OFF or SYSTEM_DEFAULT",
                ));
            }
        };
        if let Some(list) = env("ROS_STATIC_PEERS") {
            for peer in list.split(';').map(str::trim).filter(|p| !p.is_empty()) {
                peers.push(
                    parse_peer(peer)
                        .map_err(|_| bad("ROS_STATIC_PEERS", &list, "IP addresses separated by `;`"))?,
                );
            }
        }
        let discovery = Self {
            domain_id,
            range,
            peers,
        };
        discovery.check()?;
        Ok(discovery)
    }

    /// Fails for a peer on another host (see the module docs) and for discovery that is off with no
    /// peer to find.
    fn check(&self) -> Result<()> {
        if let Some(peer) = self.peers.iter().find(|p| !is_this_host(p)) {
            return Err(SchemaError::UnsupportedPeer { peer: *peer });
        }
        if self.range == DiscoveryRange::Off && self.peers.is_empty() {
            return Err(SchemaError::BadRosEnvironment {
                variable: "ROS_AUTOMATIC_DISCOVERY_RANGE".into(),
                value: "OFF".into(),
                expected: "a static peer (--peer 127.0.0.1) when automatic discovery is off".into(),
            });
        }
        Ok(())
    }

    /// One line for a start-up message.
    pub fn describe(&self) -> String {
        let range = match self.range {
            DiscoveryRange::Localhost => "this host only",
            DiscoveryRange::Subnet => "multicast on the local networks and this host",
            DiscoveryRange::Off => "static peers only",
        };
        let mut line = format!("ROS 2 domain {}, discovery: {range}", self.domain_id);
        if !self.peers.is_empty() {
            let peers: Vec<String> = self.peers.iter().map(IpAddr::to_string).collect();
            line.push_str(&format!(", peers {}", peers.join(", ")));
        }
        line
    }

    /// A participant with these settings, handling each datagram as it arrives.
    pub fn participant(&self) -> Result<DomainParticipant> {
        self.participant_coalescing(std::time::Duration::ZERO)
    }

    /// A participant with these settings whose event loop, after a wake that received datagrams,
    /// lets the next ones gather for up to `receive_coalescing` (see RustDDS's
    /// `DomainParticipantBuilder::receive_coalescing`, `vendor/rustdds/PATCH.md`).
    pub fn participant_coalescing(
        &self,
        receive_coalescing: std::time::Duration,
    ) -> Result<DomainParticipant> {
        let mut builder = DomainParticipantBuilder::new(self.domain_id)
            .same_host_loopback(true)
            .receive_coalescing(receive_coalescing);
        if self.range != DiscoveryRange::Subnet {
            // Multicast and advertised locators stay on loopback; the unicast announcements to this
            // host's discovery ports (RustDDS's same-host loopback) do the finding.
            builder = builder.with_only_networks([IpAddr::V4(Ipv4Addr::LOCALHOST)]);
        }
        builder.build().map_err(|e| SchemaError::Dds {
            operation: format!("create a participant in domain {}", self.domain_id),
            message: e.to_string(),
        })
    }
}

/// A `--peer` value: an IP address, or `localhost`.
pub fn parse_peer(text: &str) -> std::result::Result<IpAddr, String> {
    let text = text.trim();
    if text.eq_ignore_ascii_case("localhost") {
        return Ok(IpAddr::V4(Ipv4Addr::LOCALHOST));
    }
    text.parse::<IpAddr>()
        .map_err(|_| format!("{text:?} is not an IP address"))
}

/// Whether `ip` is this host: loopback, or an address of one of its interfaces.
fn is_this_host(ip: &IpAddr) -> bool {
    ip.is_loopback() || std::net::UdpSocket::bind((*ip, 0)).is_ok()
}

/// A CDR payload with its encapsulation header, as [`crate::ros::decode`] reads and
/// [`crate::ros::encode`] writes it.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct CdrBytes(pub Vec<u8>);

/// The adapter that hands [`CdrBytes`] to and from RustDDS without interpreting them.
#[derive(Debug, Clone, Copy)]
pub struct CdrBytesAdapter;

/// The adapter's error; taking bytes as they are cannot fail.
#[derive(Debug, thiserror::Error)]
#[error("unreachable")]
pub enum NoError {}

impl DeserializerAdapter<CdrBytes> for CdrBytesAdapter {
    type Error = NoError;
    type Decoded = CdrBytes;

    fn supported_encodings() -> &'static [RepresentationIdentifier] {
        &[RepresentationIdentifier::CDR_LE, RepresentationIdentifier::CDR_BE]
    }

    fn transform_decoded(decoded: CdrBytes) -> CdrBytes {
        decoded
    }
}

impl DefaultDecoder<CdrBytes> for CdrBytesAdapter {
    type Decoder = CdrBytesDecoder;
    const DECODER: CdrBytesDecoder = CdrBytesDecoder;
}

/// The decoder of [`CdrBytesAdapter`]: puts the encapsulation header back in front of the body.
#[derive(Debug, Clone, Copy)]
pub struct CdrBytesDecoder;

impl<'de> Decode<'de, CdrBytes> for CdrBytesDecoder {
    type Error = NoError;

    fn decode_bytes(
        self,
        input_bytes: &'de [u8],
        encoding: RepresentationIdentifier,
    ) -> std::result::Result<CdrBytes, NoError> {
        let mut bytes = Vec::with_capacity(4 + input_bytes.len());
        bytes.extend_from_slice(&encoding.to_bytes());
        bytes.extend_from_slice(&[0, 0]);
        bytes.extend_from_slice(input_bytes);
        Ok(CdrBytes(bytes))
    }
}

impl SerializerAdapter<CdrBytes> for CdrBytesAdapter {
    type Error = NoError;

    fn output_encoding() -> RepresentationIdentifier {
        RepresentationIdentifier::CDR_LE
    }

    /// The body after the header; [`crate::ros::encode`] always writes CDR little endian.
    fn to_bytes(value: &CdrBytes) -> std::result::Result<rustdds::bytes::Bytes, NoError> {
        Ok(rustdds::bytes::Bytes::copy_from_slice(
            value.0.get(4..).unwrap_or_default(),
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ros_names_map_to_the_names_every_rmw_uses() {
        assert_eq!(topic_name("/joint_states").unwrap(), "rt/joint_states");
        assert_eq!(topic_name("ft/wrench").unwrap(), "rt/ft/wrench");
        assert_eq!(
            type_name("sensor_msgs/msg/JointState").unwrap(),
            "sensor_msgs::msg::dds_::JointState_"
        );
        assert_eq!(
            ros_type_of("tf2_msgs::msg::dds_::TFMessage_").as_deref(),
            Some("tf2_msgs/msg/TFMessage")
        );
        for bad in ["", "/", "//a", "a/", "/1a", "/a b", "/a-b"] {
            assert!(topic_name(bad).is_err(), "{bad:?}");
        }
        assert!(type_name("sensor_msgs/JointState").is_err());
    }

    fn env(vars: &'static [(&'static str, &'static str)]) -> impl Fn(&str) -> Option<String> {
        move |name| vars.iter().find(|(k, _)| *k == name).map(|(_, v)| v.to_string())
    }

    /// A reader polled through mio is woken for every sample that arrives after its last drain, so
    /// a consumer that waits on the poll alone, with no timeout to fall back on, takes them all.
    /// Our RustDDS (`vendor/rustdds/PATCH.md`) writes one notification byte per drain rather than one
    /// per sample; a lost wakeup would leave the last samples waiting here until the 5 s timeout.
    #[test]
    fn a_polled_reader_is_woken_for_every_sample_after_its_last_drain() {
        use rustdds::mio1::{Events, Interest, Poll, Token};
        use rustdds::{DataWriterStatus, StatusEvented as _, TopicKind};
        const SAMPLES: u64 = 3000;
        let discovery =
            Discovery::from_env(env(&[]), Some(59), vec![IpAddr::V4(Ipv4Addr::LOCALHOST)]).unwrap();
        let participant = discovery.participant().unwrap();
        let qos = qos(Reliability::Reliable, SAMPLES as i32);
        let topic = participant
            .create_topic(
                "rt/nullstiff_wakeups".into(),
                "std_msgs::msg::dds_::UInt64_".into(),
                &qos,
                TopicKind::NoKey,
            )
            .unwrap();
        let mut reader = participant
            .create_subscriber(&qos)
            .unwrap()
            .create_simple_datareader_no_key::<CdrBytes, CdrBytesAdapter>(&topic, Some(qos.clone()))
            .unwrap();
        let writer = participant
            .create_publisher(&qos)
            .unwrap()
            .create_datawriter_no_key::<CdrBytes, CdrBytesAdapter>(&topic, None)
            .unwrap();
        let mut poll = Poll::new().unwrap();
        poll.registry()
            .register(&mut reader, Token(0), Interest::READABLE)
            .unwrap();
        let began = std::time::Instant::now();
        let mut matched = false;
        while !matched {
            assert!(
                began.elapsed().as_secs() < 10,
                "the writer never matched its reader"
            );
            while let Some(status) = writer.try_recv_status() {
                if let DataWriterStatus::PublicationMatched { current, .. } = status {
                    matched = current.count() > 0;
                }
            }
            std::thread::sleep(std::time::Duration::from_millis(10));
        }
        // The reader matches the writer back a moment later; what is sent before that is missed.
        std::thread::sleep(std::time::Duration::from_millis(500));
        // Bursts of a few samples with pauses between, so that drains and sends interleave.
        let producer = std::thread::spawn(move || {
            for i in 0..SAMPLES {
                let mut bytes = vec![0, 1, 0, 0];
                bytes.extend_from_slice(&i.to_le_bytes());
                writer.write(CdrBytes(bytes), None).unwrap();
                if i % 7 == 0 {
                    std::thread::sleep(std::time::Duration::from_micros(300));
                }
            }
            writer
        });
        let mut events = Events::with_capacity(8);
        let mut taken = 0;
        while taken < SAMPLES {
            poll.poll(&mut events, Some(std::time::Duration::from_secs(5)))
                .unwrap();
            assert!(
                !events.is_empty(),
                "no wakeup in 5 s with {taken} of {SAMPLES} samples taken"
            );
            reader.drain_read_notifications();
            while let Some(change) = reader.try_take_one().unwrap() {
                assert_eq!(change.into_value().0[4..], taken.to_le_bytes());
                taken += 1;
            }
        }
        drop(producer.join().unwrap());
    }

    #[test]
    fn discovery_follows_the_ros_environment() {
        let d = Discovery::from_env(env(&[]), None, vec![]).unwrap();
        assert_eq!((d.domain_id, d.range), (0, DiscoveryRange::Subnet));
        let d = Discovery::from_env(
            env(&[("ROS_DOMAIN_ID", "42"), ("ROS_LOCALHOST_ONLY", "1")]),
            None,
            vec![],
        )
        .unwrap();
        assert_eq!((d.domain_id, d.range), (42, DiscoveryRange::Localhost));
        let d = Discovery::from_env(env(&[("ROS_DOMAIN_ID", "42")]), Some(7), vec![]).unwrap();
        assert_eq!(d.domain_id, 7);
        let d = Discovery::from_env(
            env(&[
                ("ROS_AUTOMATIC_DISCOVERY_RANGE", "OFF"),
                ("ROS_STATIC_PEERS", "127.0.0.1"),
            ]),
            None,
            vec![],
        )
        .unwrap();
        assert_eq!((d.range, d.peers.len()), (DiscoveryRange::Off, 1));

        for vars in [
            &[("ROS_DOMAIN_ID", "233")][..],
            &[("ROS_DOMAIN_ID", "x")],
            &[("ROS_LOCALHOST_ONLY", "yes")],
            &[("ROS_AUTOMATIC_DISCOVERY_RANGE", "LAN")],
            &[("ROS_AUTOMATIC_DISCOVERY_RANGE", "OFF")],
        ] {
            let owned: &'static [(&str, &str)] = Box::leak(vars.to_vec().into_boxed_slice());
            let e = Discovery::from_env(env(owned), None, vec![]).unwrap_err();
            assert!(e.to_string().contains(vars[0].0), "{e}");
        }
        // 198.51.100.0/24 is TEST-NET-2: never an address of this host.
        let e = Discovery::from_env(env(&[]), None, vec!["198.51.100.77".parse().unwrap()]).unwrap_err();
        assert!(e.to_string().contains("198.51.100.77"), "{e}");
        assert_eq!(parse_peer("localhost").unwrap(), IpAddr::V4(Ipv4Addr::LOCALHOST));
        assert!(parse_peer("robot.local").is_err());
    }

    #[test]
    fn payload_bytes_round_trip_through_the_adapter() {
        let message = crate::ros::WrenchStamped::default();
        let bytes = crate::ros::encode(&message).unwrap();
        let body = CdrBytesAdapter::to_bytes(&CdrBytes(bytes.clone())).unwrap();
        let back = CdrBytesDecoder
            .decode_bytes(&body, CdrBytesAdapter::output_encoding())
            .unwrap();
        assert_eq!(back.0, bytes);
        assert_eq!(
            crate::ros::decode::<crate::ros::WrenchStamped>(&back.0).unwrap(),
            message
        );
    }
}

/// How a ROS 2 request and its reply travel: as the other side's `rmw` maps them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum RequestReply {
    /// `rmw_fastrtps`: the request's identity in the sample's related-sample identity.
    #[default]
    FastDds,
    /// `rmw_cyclonedds`: the request's identity as a header in front of the payload.
    CycloneDds,
}

impl RequestReply {
    /// ros2-client's name for the mapping.
    pub fn mapping(self) -> ros2_client::ServiceMapping {
        match self {
            Self::FastDds => ros2_client::ServiceMapping::Enhanced,
            Self::CycloneDds => ros2_client::ServiceMapping::Cyclone,
        }
    }
}

impl std::str::FromStr for RequestReply {
    type Err = String;

    fn from_str(text: &str) -> std::result::Result<Self, String> {
        match text {
            "fastdds" | "fastrtps" | "rmw_fastrtps_cpp" => Ok(Self::FastDds),
            "cyclonedds" | "rmw_cyclonedds_cpp" => Ok(Self::CycloneDds),
            _ => Err(format!("{text}: expected fastdds or cyclonedds")),
        }
    }
}

/// A ROS 2 node whose spinner (the ROS graph, so that a client can wait for its server) runs on a
/// thread of its own until the node is dropped.
pub struct RosNode {
    /// The node.
    pub node: ros2_client::Node,
    context: ros2_client::Context,
}

impl RosNode {
    /// The node's participant, for plain DDS readers and writers beside its actions.
    pub fn participant(&self) -> DomainParticipant {
        self.context.domain_participant()
    }
}

impl std::fmt::Debug for RosNode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RosNode").finish_non_exhaustive()
    }
}

fn ros2_error(operation: impl Into<String>, e: impl std::fmt::Debug) -> SchemaError {
    SchemaError::Dds {
        operation: operation.into(),
        message: format!("{e:?}"),
    }
}

impl Discovery {
    /// A ROS 2 node `/nullstiff/<name>` on a participant of these settings.
    pub fn ros_node(&self, name: &str) -> Result<RosNode> {
        let context = ros2_client::Context::from_domain_participant(self.participant()?)
            .map_err(|e| ros2_error("create a ROS 2 context", e))?;
        let node_name = ros2_client::NodeName::new("/nullstiff", name)
            .map_err(|e| ros2_error(format!("name a node {name}"), e))?;
        let mut node = context
            .new_node(node_name, ros2_client::NodeOptions::new().enable_rosout(false))
            .map_err(|e| ros2_error("create a ROS 2 node", e))?;
        let spinner = node
            .spinner()
            .map_err(|e| ros2_error("start the node's spinner", e))?;
        std::thread::Builder::new()
            .name("ros2-spinner".into())
            .spawn(move || futures::executor::block_on(spinner.spin()))
            .map_err(|e| ros2_error("start the spinner thread", e))?;
        Ok(RosNode { node, context })
    }
}

/// A ROS 2 name (`/joint_trajectory_controller/follow_joint_trajectory`) as ros2-client takes it.
pub fn ros_name(name: &str) -> Result<ros2_client::Name> {
    topic_name(name)?;
    let absolute = format!("/{}", name.trim_start_matches('/'));
    let (namespace, base) = absolute.rsplit_once('/').unwrap_or(("", &absolute));
    let namespace = if namespace.is_empty() { "/" } else { namespace };
    ros2_client::Name::new(namespace, base).map_err(|e| SchemaError::BadRosName {
        name: name.to_owned(),
        why: format!("{e:?}"),
    })
}

/// The QoS of ROS 2's services (`rmw_qos_profile_services_default`): reliable, volatile, keep last 10.
pub fn service_qos() -> QosPolicies {
    qos(Reliability::Reliable, 10)
}

/// An action's status topic (`rmw_qos_profile_action_status_default`): reliable, transient local,
/// keep last 1.
pub fn action_status_qos() -> QosPolicies {
    QosPolicyBuilder::new()
        .durability(Durability::TransientLocal)
        .history(History::KeepLast { depth: 1 })
        .reliable(rustdds::Duration::from_millis(100))
        .build()
}

/// The QoS of an action client, as rclcpp's defaults.
pub fn action_client_qos() -> ros2_client::action::ActionClientQosPolicies {
    ros2_client::action::ActionClientQosPolicies {
        goal_service: (&service_qos()).into(),
        result_service: (&service_qos()).into(),
        cancel_service: (&service_qos()).into(),
        feedback_subscription: (&service_qos()).into(),
        status_subscription: (&action_status_qos()).into(),
    }
}

/// The QoS of an action server, as rclcpp's defaults.
pub fn action_server_qos() -> ros2_client::action::ActionServerQosPolicies {
    ros2_client::action::ActionServerQosPolicies {
        goal_service: (&service_qos()).into(),
        result_service: (&service_qos()).into(),
        cancel_service: (&service_qos()).into(),
        feedback_publisher: (&service_qos()).into(),
        status_publisher: (&action_status_qos()).into(),
    }
}

/// MotoROS2's `StartTrajMode` service type.
pub fn start_traj_mode_type() -> ros2_client::ServiceTypeName {
    let (package, name) = crate::trajectory::START_TRAJ_MODE;
    ros2_client::ServiceTypeName::new(package, name)
}

/// The `JointTrajectory` message type of a controller's trajectory topic.
pub fn joint_trajectory_type() -> ros2_client::MessageTypeName {
    let (package, name) = crate::trajectory::JOINT_TRAJECTORY;
    ros2_client::MessageTypeName::new(package, name)
}

/// The `FollowJointTrajectory` action type.
pub fn follow_joint_trajectory_type() -> ros2_client::ActionTypeName {
    let (package, name) = crate::trajectory::FOLLOW_JOINT_TRAJECTORY;
    ros2_client::ActionTypeName::new(package, name)
}
