//! The ROS 2 bridge's decoder on any payload a DDS writer may send: every role, the `/tf` pose, and
//! joint names mapped onto a robot. The first byte picks the decoder, the rest is the payload.
#![no_main]

use libfuzzer_sys::fuzz_target;
use nullstiff_acquire::ros2::decode::Decoder;
use nullstiff_acquire::ros2::joints::JointMapping;
use nullstiff_schemas::Role;

fuzz_target!(|bytes: &[u8]| {
    let Some((&kind, payload)) = bytes.split_first() else {
        return;
    };
    let robot = Some(vec!["joint_1".to_owned(), "joint_2".to_owned(), "joint_3".to_owned()]);
    let (role, tf, joints) = match kind % 7 {
        0 => (Role::JointState, None, JointMapping { robot, renames: Default::default() }),
        1 => (Role::JointState, None, JointMapping::default()),
        2 => (Role::Wrench, None, JointMapping::default()),
        3 => (Role::TcpPose, None, JointMapping::default()),
        4 => (Role::TcpPose, Some(("world".to_owned(), "tcp".to_owned())), JointMapping::default()),
        5 => (Role::TcpDisplacement, None, JointMapping::default()),
        _ => (Role::Events, None, JointMapping::default()),
    };
    let Ok(mut decoder) = Decoder::new(role, tf, joints) else {
        return;
    };
    let _ = decoder.decode(payload, 7);
});
