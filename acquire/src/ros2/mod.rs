//! `acquire ros2`: a ROS 2 rig's topics onto the rig's iceoryx2 services, over DDS without a ROS
//! installation.
//!
//! [`options`] says what is bridged (`Ros2Options::from_config`), [`bridge`] runs it, [`decode`]
//! turns one payload into a live sample, [`joints`] maps joint names onto the robot, and
//! [`sequence`] numbers the published samples from the DDS writers' own numbers.

pub mod bridge;
pub mod decode;
pub mod joints;
pub mod options;
pub mod sequence;

pub use bridge::{Ros2Report, Ros2Stats, TopicStats, run_bridge};
pub use options::{Bridged, QosChoice, Ros2Config, Ros2Flags, Ros2Options, parse_qos};
