//! `datasets publish` as a separate process, received by a plain iceoryx2 subscriber.

use std::collections::BTreeMap;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use iceoryx2::prelude::{NodeBuilder, ipc};
use nullstiff_datasets::{RobotDescription, Trial, TrialConfig, write::write_trial};
use nullstiff_schemas::live::{JointStateSample, LivePayload, TcpPoseSample, TrialEventSample, WrenchSample};
use nullstiff_schemas::service::{ServiceSettings, create_subscriber, open_service};

/// Sequence numbers seen per role.
type Seen = BTreeMap<&'static str, Vec<u64>>;

#[test]
fn a_fast_publish_is_received_completely() {
    let rig = format!("dstest{}", std::process::id());
    let node = NodeBuilder::new().create::<ipc::Service>().unwrap();
    macro_rules! subscriber {
        ($t:ty) => {{
            let settings = ServiceSettings::for_role(<$t>::ROLE).lossless();
            let service = open_service::<_, $t>(&node, &rig, &settings).unwrap();
            create_subscriber(&service, &settings).unwrap()
        }};
    }
    let joints = subscriber!(JointStateSample);
    let wrench = subscriber!(WrenchSample);
    let pose = subscriber!(TcpPoseSample);
    let events = subscriber!(TrialEventSample);

    let mut child = Command::new(env!("CARGO_BIN_EXE_datasets"))
        .args([
            "publish",
            "--robot",
            "mrr-r1",
            "--postures",
            "2",
            "--speed",
            "0",
            "--wait-for-subscribers",
            "20",
            "--rig",
            &rig,
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut seen = Seen::new();
    let watchdog = Instant::now() + Duration::from_secs(120);
    let drain = |seen: &mut Seen| {
        let mut got = 0;
        macro_rules! take {
            ($sub:expr, $name:expr) => {
                while let Some(s) = $sub.receive().unwrap() {
                    seen.entry($name).or_default().push(s.payload().sequence());
                    got += 1;
                }
            };
        }
        take!(joints, "joint_state");
        take!(wrench, "wrench");
        take!(pose, "tcp_pose");
        take!(events, "events");
        got
    };
    loop {
        let got = drain(&mut seen);
        if let Some(status) = child.try_wait().unwrap() {
            assert!(
                status.success(),
                "publish failed: {}",
                String::from_utf8_lossy(&child.wait_with_output().unwrap().stderr)
            );
            drain(&mut seen);
            break;
        }
        assert!(Instant::now() < watchdog, "watchdog: publish did not finish");
        if got == 0 {
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    // The same trial, generated in-process, says how many samples each stream has.
    let source = RobotDescription::read("mrr-r1").unwrap();
    let trial = Trial::plan(
        source.robot().clone(),
        TrialConfig {
            postures: 2,
            ..TrialConfig::default()
        },
    )
    .unwrap();
    let (written, _) = write_trial(&trial, &source, std::io::Cursor::new(Vec::new()), || {}).unwrap();
    for (name, topic) in [
        ("joint_state", "/joint_states"),
        ("wrench", "/wrench"),
        ("tcp_pose", "/tcp_pose"),
        ("events", "/trial/events"),
    ] {
        let seqs = &seen[name];
        let expected: Vec<u64> = (0..written.messages[topic]).collect();
        assert_eq!(
            seqs, &expected,
            "{name}: every sequence number exactly once, in order"
        );
    }
}
