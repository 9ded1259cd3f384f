//! MCAP files: ours read back through the generic `mcap` reader, and a foreign ROS 2 file through ours.

mod common;

use std::collections::BTreeMap;
use std::io::Cursor;

use mcap::records::Record;
use nullstiff_schemas::file::{self, TrialWriterOptions};
use nullstiff_schemas::live::PositionSide;
use nullstiff_schemas::metadata::{
    self, GROUND_TRUTH_RECORD, GroundTruth, PostureTruth, RecorderSummary, TRIAL_RECORD, TrialMetadata,
};
use nullstiff_schemas::ros::{AnyMessage, RecorderStats, ToRos, TopicStats};
use nullstiff_schemas::{Role, SchemaError, schema_text};

fn trial_metadata() -> TrialMetadata {
    TrialMetadata {
        rig: "lab1".into(),
        operator: "ada".into(),
        robot_preset: "sia10f-planar".into(),
        date: "2025-03-01T10:00:00Z".into(),
        notes: "interop test".into(),
        extra: BTreeMap::new(),
    }
}

#[test]
fn a_written_trial_reads_back_through_the_generic_reader_and_our_decoders() {
    let (js, w, pose, disp, event) = common::samples();
    let mut writer = TrialWriterOptions::new()
        .topic(Role::Wrench, "/ft/wrench")
        .create(Cursor::new(Vec::new()))
        .unwrap();
    writer.write_metadata(&trial_metadata()).unwrap();
    let truth = GroundTruth {
        joint_stiffness_nm_per_rad: vec![2000.0, 1500.0, 800.0],
        postures: vec![PostureTruth {
            index: 2,
            q_rad: vec![0.1, -0.2, 1.5],
            kx_n_per_m: vec![vec![5000.0, 120.0], vec![120.0, 3000.0]],
            task: "xy".into(),
            ..PostureTruth::default()
        }],
        protocol: Some(metadata::ProtocolTruth {
            preset: "paper".into(),
            hold_s: 2.0,
            ..metadata::ProtocolTruth::default()
        }),
        noise: Some(metadata::NoiseTruth {
            seed: 7,
            ..metadata::NoiseTruth::default()
        }),
        joints: None,
        dynamics: None,
    };
    writer.write_ground_truth(&truth).unwrap();
    writer
        .attach_robot_description("robot.toml", metadata::MEDIA_TYPE_TOML, b"[chain]\n")
        .unwrap();
    let log = |stamp: u64| stamp + 150_000;
    writer.write_sample(&js, log(js.stamp_ns)).unwrap();
    writer.write_sample(&w, log(w.stamp_ns)).unwrap();
    writer.write_sample(&pose, log(pose.stamp_ns)).unwrap();
    writer.flush().unwrap();
    writer.write_sample(&disp, log(disp.stamp_ns)).unwrap();
    writer.write_sample(&event, log(event.stamp_ns)).unwrap();
    let stats = RecorderStats::from_topics(event.stamp_ns, &[TopicStats::default()]).unwrap();
    writer
        .write_message(event.stamp_ns, event.stamp_ns, 0, &stats)
        .unwrap();
    let summary_record = RecorderSummary {
        topics: vec![],
        stop_reason: "duration".into(),
    };
    writer.write_recorder_summary(&summary_record).unwrap();
    let summary = writer.finish().unwrap();
    assert!(matches!(writer.flush(), Err(SchemaError::WriterFinished)));
    assert_eq!(summary.channels.len(), Role::ALL.len());
    let bytes = writer.into_inner().unwrap().into_inner();
    // Left for `scripts/check_with_python.py`, which decodes it with mcap-ros2-support.
    std::fs::write(
        concat!(env!("CARGO_TARGET_TMPDIR"), "/nullstiff-schemas-trial.mcap"),
        &bytes,
    )
    .unwrap();

    // Header: profile and library.
    let header = mcap::read::LinearReader::new(&bytes)
        .unwrap()
        .next()
        .unwrap()
        .unwrap();
    let Record::Header(header) = header else {
        panic!("first record is {header:?}")
    };
    assert_eq!(header.profile, "ros2");
    assert_eq!(header.library, file::LIBRARY);

    // Messages: the generic reader finds channels and schemas; our decoders pick by schema name.
    let mut seen = Vec::new();
    for message in mcap::MessageStream::new(&bytes).unwrap() {
        let message = message.unwrap();
        let role = file::channel_role(&message.channel).unwrap();
        let schema = message.channel.schema.as_ref().unwrap();
        assert_eq!(schema.encoding, "ros2msg");
        assert_eq!(&*schema.data, schema_text(role).as_bytes());
        assert_eq!(message.channel.message_encoding, "cdr");
        assert_eq!(message.channel.metadata[file::ROLE_CHANNEL_KEY], role.name());
        let expected_topic = if role == Role::Wrench {
            "/ft/wrench"
        } else {
            role.default_topic()
        };
        assert_eq!(message.channel.topic, expected_topic);
        let decoded = file::decode_message(&message).unwrap();
        match &decoded {
            AnyMessage::JointState(m) => {
                assert_eq!(m, &js.to_ros().unwrap());
                assert_eq!(m.to_live(41).unwrap(), js);
                assert_eq!(
                    PositionSide::from_frame_id(&m.header.frame_id),
                    PositionSide::Motor
                );
                assert_eq!(message.publish_time, js.stamp_ns);
                assert_eq!(message.log_time, log(js.stamp_ns));
                assert_eq!(message.sequence, 41);
            }
            AnyMessage::Wrench(m) => assert_eq!(m.to_live(w.sequence).unwrap(), w),
            AnyMessage::TcpPose(m) => assert_eq!(m.to_live(pose.sequence).unwrap(), pose),
            AnyMessage::TcpDisplacement(m) => assert_eq!(m.to_live(disp.sequence).unwrap(), disp),
            AnyMessage::Event(m) => assert_eq!(m.to_live(event.sequence).unwrap(), event),
            AnyMessage::RecorderStats(m) => assert_eq!(m, &stats),
            other => panic!("unexpected {other:?}"),
        }
        seen.push(decoded.role());
    }
    seen.sort();
    assert_eq!(seen, Role::ALL);

    // Metadata and attachment, through the summary's indexes.
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let records: BTreeMap<String, BTreeMap<String, String>> = summary
        .metadata_indexes
        .iter()
        .map(|index| {
            let m = mcap::read::metadata(&bytes, index).unwrap();
            (m.name, m.metadata)
        })
        .collect();
    assert_eq!(TrialMetadata::from_map(&records[TRIAL_RECORD]), trial_metadata());
    assert_eq!(
        GroundTruth::from_map(&records[GROUND_TRUTH_RECORD]).unwrap(),
        truth
    );
    assert_eq!(
        RecorderSummary::from_map(&records[metadata::RECORDER_SUMMARY_RECORD]).unwrap(),
        summary_record
    );
    let [attachment_index] = &summary.attachment_indexes[..] else {
        panic!("one attachment")
    };
    let attachment = mcap::read::attachment(&bytes, attachment_index).unwrap();
    assert_eq!(attachment.name, "robot_description/robot.toml");
    assert_eq!(attachment.media_type, "application/toml");
    assert_eq!(&*attachment.data, b"[chain]\n");

    // The same through our scan, which does not need the summary.
    let extras = file::read_extras(&bytes).unwrap();
    assert_eq!(extras.trial(), Some(trial_metadata()));
    assert_eq!(extras.ground_truth().unwrap(), Some(truth));
    assert_eq!(extras.recorder_summary().unwrap(), Some(summary_record));
    assert_eq!(extras.robot_description().unwrap().data, b"[chain]\n");
    let [described] = &extras.robot_description_files()[..] else {
        panic!("one description file")
    };
    assert_eq!(
        (
            described.name.as_str(),
            described.media_type.as_str(),
            &described.bytes[..]
        ),
        ("robot.toml", metadata::MEDIA_TYPE_TOML, &b"[chain]\n"[..])
    );
}

#[test]
fn a_flushed_file_is_readable_after_an_interruption() {
    let (js, w, ..) = common::samples();
    let path = std::env::temp_dir().join(format!("nullstiff-schemas-flush-{}.mcap", std::process::id()));
    let mut writer = TrialWriterOptions::new()
        .roles(&[Role::JointState, Role::Wrench])
        .create(std::io::BufWriter::new(std::fs::File::create(&path).unwrap()))
        .unwrap();
    writer.write_sample(&js, js.stamp_ns).unwrap();
    writer.write_sample(&w, w.stamp_ns).unwrap();
    assert!(matches!(
        writer.write_message(0, 0, 0, &RecorderStats::default()),
        Err(SchemaError::RoleNotRegistered {
            role: Role::RecorderStats
        })
    ));
    writer.flush().unwrap();
    // Read while the writer is still open, as after a crash: no summary, no footer.
    let bytes = std::fs::read(&path).unwrap();
    let options = mcap::read::Options::IgnoreEndMagic.into();
    let roles: Vec<Role> = mcap::MessageStream::new_with_options(&bytes, options)
        .unwrap()
        .map(|m| file::decode_message(&m.unwrap()).unwrap().role())
        .collect();
    assert_eq!(roles, [Role::JointState, Role::Wrench]);
    writer.finish().unwrap();
    drop(writer);
    let _ = std::fs::remove_file(&path);
}

/// `fixtures/ros2_foreign.mcap` comes from `scripts/make_ros2_fixture.py` (mcap-ros2-support's writer,
/// the standard .msg texts with comments and defaults, foreign topic names). The values checked here
/// are the ones the script writes.
#[test]
fn a_foreign_ros2_file_decodes_by_schema_name() {
    let bytes = std::fs::read(concat!(env!("CARGO_MANIFEST_DIR"), "/fixtures/ros2_foreign.mcap")).unwrap();
    let mut counts = BTreeMap::<Role, u32>::new();
    for message in mcap::MessageStream::new(&bytes).unwrap() {
        let message = message.unwrap();
        let role = file::channel_role(&message.channel).unwrap();
        assert_ne!(message.channel.topic, role.default_topic());
        let i = *counts.entry(role).and_modify(|n| *n += 1).or_insert(0);
        let t = 1_700_000_000 + i as i32;
        match file::decode_message(&message).unwrap() {
            AnyMessage::JointState(m) => {
                assert_eq!(m.name, ["lbr_A1", "lbr_A2", "lbr_A3"]);
                assert_eq!(m.position, [0.1 * f64::from(i), -0.5, 1.25]);
                assert_eq!(m.effort, [1.5, -2.5, 0.125]);
                assert_eq!((m.header.stamp.sec, m.header.stamp.nanosec), (t, 100 + i));
                let live = m.to_live(u64::from(message.sequence)).unwrap();
                assert_eq!(live.side().unwrap(), PositionSide::Link);
                if i == 0 {
                    assert_eq!(live.velocities_rad_per_s().unwrap(), None);
                } else {
                    assert_eq!(
                        live.velocities_rad_per_s().unwrap(),
                        Some(&[0.01, 0.02, 0.03][..])
                    );
                }
            }
            AnyMessage::Wrench(m) => {
                assert_eq!(m.header.frame_id, "ft_sensor_link");
                assert_eq!(<[f64; 3]>::from(m.wrench.force), [1.0 + f64::from(i), -2.0, 3.5]);
                assert_eq!(<[f64; 3]>::from(m.wrench.torque), [0.25, 0.0, -0.125]);
            }
            AnyMessage::TcpPose(m) => {
                assert_eq!(m.header.frame_id, "lbr_link_0");
                assert_eq!(m.pose.position.z, 0.75 + 0.001 * f64::from(i));
                assert_eq!((m.pose.orientation.y, m.pose.orientation.w), (0.6, 0.8));
            }
            AnyMessage::TcpDisplacement(m) => {
                assert_eq!(<[f64; 3]>::from(m.vector), [0.001 * f64::from(i), -0.002, 0.0]);
                assert_eq!(m.header.stamp.to_ns().unwrap(), message.publish_time);
            }
            other => panic!("unexpected {other:?}"),
        }
    }
    assert_eq!(counts.values().map(|n| n + 1).collect::<Vec<_>>(), [3, 3, 3, 3]);
}
