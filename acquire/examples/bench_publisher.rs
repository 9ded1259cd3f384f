//! A rig driver for the recorder benchmark (`acquire/benches/record.sh`): publishes joint states
//! (7 joints), wrenches and TCP poses at fixed rates for a while, like a real driver: `send` never
//! waits (publisher block 0), so a recorder that cannot keep up makes sends fail, and they are counted.
//!
//! `bench_publisher RIG WRENCH_HZ JOINT_HZ POSE_HZ SECONDS` prints `sent N failed M` on stdout.

use std::time::{Duration, Instant};

use iceoryx2::prelude::{NodeBuilder, ipc};
use iceoryx2::service::port_factory::PortFactory as _;
use nullstiff_schemas::live::{JointStateSample, LivePayload, PositionSide, TcpPoseSample, WrenchSample};
use nullstiff_schemas::service::{ServiceSettings, create_publisher, open_service};

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    anyhow::ensure!(
        args.len() == 6,
        "usage: bench_publisher RIG WRENCH_HZ JOINT_HZ POSE_HZ SECONDS"
    );
    let rig = &args[1];
    let rates: Vec<f64> = args[2..5].iter().map(|a| a.parse()).collect::<Result<_, _>>()?;
    let seconds: f64 = args[5].parse()?;
    let node = NodeBuilder::new().create::<ipc::Service>()?;

    macro_rules! port {
        ($t:ty) => {{
            let settings = ServiceSettings::for_role(<$t>::ROLE);
            let service = open_service::<_, $t>(&node, rig, &settings)?;
            let publisher = create_publisher(&service, &settings)?;
            (service, publisher)
        }};
    }
    let (wrench_service, wrench) = port!(WrenchSample);
    let (_joint_service, joints) = port!(JointStateSample);
    let (_pose_service, pose) = port!(TcpPoseSample);
    let deadline = Instant::now() + Duration::from_secs(30);
    while wrench_service.dynamic_config().number_of_subscribers() == 0 {
        anyhow::ensure!(Instant::now() < deadline, "no recorder on rig {rig}");
        std::thread::sleep(Duration::from_millis(10));
    }
    std::thread::sleep(Duration::from_millis(300));

    // The iiwa14 preset's joints, so that a recorder given `--robot iiwa14` draws its frames.
    let names = [
        "iiwa_joint_1",
        "iiwa_joint_2",
        "iiwa_joint_3",
        "iiwa_joint_4",
        "iiwa_joint_5",
        "iiwa_joint_6",
        "iiwa_joint_7",
    ];
    let (mut sent, mut failed) = (0u64, 0u64);
    let mut seq = [0u64; 3];
    let t0 = Instant::now();
    let end = Duration::from_secs_f64(seconds);
    loop {
        let t = t0.elapsed();
        if t >= end {
            break;
        }
        let stamp = nullstiff_acquire::now_ns();
        for (i, rate) in rates.iter().enumerate() {
            let due = (t.as_secs_f64() * rate) as u64;
            while seq[i] < due {
                let s = seq[i];
                let x = s as f64 * 1e-3;
                let ok = match i {
                    0 => wrench
                        .send_copy(WrenchSample::new(
                            stamp,
                            s,
                            "ft",
                            [x, 2.0 * x, 40.0],
                            [0.1, 0.2, 0.3],
                        )?)
                        .is_ok_and(|n| n > 0),
                    1 => {
                        let q = [x, -x, 0.5, 1.0, -0.5, 0.2, 0.1];
                        joints
                            .send_copy(JointStateSample::new(
                                stamp,
                                s,
                                PositionSide::Link,
                                &names,
                                &q,
                                Some(&q),
                                None,
                            )?)
                            .is_ok_and(|n| n > 0)
                    }
                    _ => pose
                        .send_copy(TcpPoseSample::new(
                            stamp,
                            s,
                            "base_link",
                            [0.5, x, 0.3],
                            [0.0, 0.0, 0.0, 1.0],
                        )?)
                        .is_ok_and(|n| n > 0),
                };
                if ok {
                    sent += 1;
                } else {
                    failed += 1;
                }
                seq[i] += 1;
            }
        }
        std::thread::sleep(Duration::from_micros(500));
    }
    println!("sent {sent} failed {failed}");
    Ok(())
}
