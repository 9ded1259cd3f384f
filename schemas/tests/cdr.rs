//! CDR: live → ROS → CDR → ROS → live round trips, golden bytes of the standard types, and bad input.

mod common;

use nullstiff_schemas::live::{LivePayload, PositionSide};
use nullstiff_schemas::ros::{
    self, AnyMessage, Header, JointState, Pose, PoseStamped, Quaternion, RecorderStats, RosMessage, ToRos,
    TopicStats, Vector3Stamped, Wrench, WrenchStamped, decode, decode_any, encode,
};
use nullstiff_schemas::{Role, SchemaError};

fn hex(s: &str) -> Vec<u8> {
    let s: String = s
        .lines()
        .flat_map(|line| line.split("//").next().unwrap_or("").split_whitespace())
        .collect();
    (0..s.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap())
        .collect()
}

fn round_trip<T: LivePayload + ToRos + PartialEq>(sample: T, back: impl Fn(&T::Msg) -> T)
where
    T::Msg: PartialEq + std::fmt::Debug,
{
    let msg = sample.to_ros().unwrap();
    let bytes = encode(&msg).unwrap();
    assert_eq!(bytes[..4], [0, 1, 0, 0], "CDR little-endian encapsulation");
    let decoded: T::Msg = decode(&bytes).unwrap();
    assert_eq!(decoded, msg);
    assert_eq!(back(&decoded), sample);
    let any = decode_any(<T::Msg as RosMessage>::SCHEMA_NAME, &bytes).unwrap();
    assert_eq!(any.role(), T::ROLE);
}

#[test]
fn every_live_payload_round_trips_through_cdr() {
    let (js, w, pose, disp, event) = common::samples();
    round_trip(js, |m| m.to_live(js.sequence).unwrap());
    round_trip(w, |m| m.to_live(w.sequence).unwrap());
    round_trip(pose, |m| m.to_live(pose.sequence).unwrap());
    round_trip(disp, |m| m.to_live(disp.sequence).unwrap());
    round_trip(event, |m| m.to_live(event.sequence).unwrap());
    assert_eq!(
        js.to_ros().unwrap().header.frame_id,
        PositionSide::Motor.frame_id()
    );

    let stats = RecorderStats::from_topics(
        1_700_000_000_000_000_000,
        &[TopicStats {
            topic: "/wrench".into(),
            received: 1000,
            sequence_gaps: 2,
            dropped: 1,
            flagged: 3,
            out_of_order: 4,
        }],
    )
    .unwrap();
    let back: RecorderStats = decode(&encode(&stats).unwrap()).unwrap();
    assert_eq!(back, stats);
    assert_eq!(back.to_topics().unwrap()[0].sequence_gaps, 2);
    assert_eq!(back.to_topics().unwrap()[0].out_of_order, 4);
}

// Expected bytes follow the ROS 2 (rmw, XCDR1 plain CDR) layout: encapsulation 00 01 00 00, then
// each primitive aligned to its size from the end of the header, strings as u32 length with NUL,
// sequences as u32 count. The same bytes come out of mcap-ros2-support's encoder
// (`scripts/make_ros2_fixture.py --golden`).
#[test]
fn golden_bytes_of_the_standard_types() {
    let joint_state = JointState {
        header: Header::new(10_000_000_500, "").unwrap(),
        name: vec!["j1".into()],
        position: vec![0.5],
        velocity: vec![],
        effort: vec![1.5],
    };
    let expected = hex("
        00010000
        0a000000 f4010000           // stamp 10 s 500 ns
        01000000 00 000000          // frame_id \"\" (NUL only), pad to 4
        01000000 03000000 6a3100 00 // name: 1 string \"j1\", pad
        01000000 000000000000e03f   // position: 1 x 0.5 (already 8-aligned at body offset 32)
        00000000                    // velocity: empty
        01000000 000000000000f83f   // effort: 1 x 1.5 at offset 48
    ");
    assert_eq!(encode(&joint_state).unwrap(), expected);
    assert_eq!(decode::<JointState>(&expected).unwrap(), joint_state);

    let wrench = WrenchStamped {
        header: Header::new(1_000_000_000, "ft").unwrap(),
        wrench: Wrench {
            force: [1.0, 0.0, -1.0].into(),
            torque: [0.5, 0.0, 0.0].into(),
        },
    };
    let expected = hex("
        00010000
        01000000 00000000
        03000000 667400 00                                   // \"ft\", pad to offset 16
        000000000000f03f 0000000000000000 000000000000f0bf   // force
        000000000000e03f 0000000000000000 0000000000000000   // torque
    ");
    assert_eq!(encode(&wrench).unwrap(), expected);
    assert_eq!(decode::<WrenchStamped>(&expected).unwrap(), wrench);

    let pose = PoseStamped {
        header: Header::new(2_000_000_003, "world").unwrap(),
        pose: Pose {
            position: [1.0, 2.0, 3.0].into(),
            orientation: Quaternion::default(),
        },
    };
    let expected = hex("
        00010000
        02000000 03000000
        06000000 776f726c6400 000000000000                   // \"world\", pad to offset 24
        000000000000f03f 0000000000000040 0000000000000840   // position
        0000000000000000 0000000000000000 0000000000000000 000000000000f03f   // orientation x y z w
    ");
    assert_eq!(encode(&pose).unwrap(), expected);
    assert_eq!(decode::<PoseStamped>(&expected).unwrap(), pose);

    let vector = Vector3Stamped {
        header: Header::new(1_000_000_002, "base").unwrap(),
        vector: [1.0, 2.0, 3.0].into(),
    };
    let expected = hex("
        00010000
        01000000 02000000
        05000000 6261736500 00000000000000                   // \"base\", pad 7 to offset 24
        000000000000f03f 0000000000000040 0000000000000840
    ");
    assert_eq!(encode(&vector).unwrap(), expected);
    assert_eq!(decode::<Vector3Stamped>(&expected).unwrap(), vector);
}

#[test]
fn truncated_corrupt_and_oversized_input_is_an_error_not_a_panic() {
    let (js, w, pose, disp, event) = common::samples();
    let messages = [
        (Role::JointState, encode(&js.to_ros().unwrap()).unwrap()),
        (Role::Wrench, encode(&w.to_ros().unwrap()).unwrap()),
        (Role::TcpPose, encode(&pose.to_ros().unwrap()).unwrap()),
        (Role::TcpDisplacement, encode(&disp.to_ros().unwrap()).unwrap()),
        (Role::Events, encode(&event.to_ros().unwrap()).unwrap()),
    ];
    for (role, bytes) in &messages {
        for len in 0..bytes.len() {
            assert!(
                decode_any(role.ros_type(), &bytes[..len]).is_err(),
                "{role} cut to {len}"
            );
        }
        // A huge sequence or string length must fail on the missing bytes, not allocate.
        let mut huge = bytes.clone();
        huge[12..16].copy_from_slice(&u32::MAX.to_le_bytes());
        assert!(decode_any(role.ros_type(), &huge).is_err(), "{role}");
    }
    assert!(matches!(
        decode_any(Role::Wrench.ros_type(), &vec![0; ros::MAX_MESSAGE_BYTES + 1]),
        Err(SchemaError::Oversized { .. })
    ));

    // Mutations: any outcome but a panic is fine; the fuzz target does the same at scale.
    let mut rng = common::XorShift(0x9e37_79b9_7f4a_7c15);
    for round in 0..20_000 {
        let (role, bytes) = &messages[round % messages.len()];
        let mut input = bytes.clone();
        common::mutate(&mut rng, &mut input);
        if let Ok(AnyMessage::JointState(m)) = decode_any(role.ros_type(), &input) {
            let _ = m.to_live(0);
        }
    }
}
