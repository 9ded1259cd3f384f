//! Publishing a planned trial live on iceoryx2: a simulated rig.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use iceoryx2::port::publisher::Publisher;
use iceoryx2::prelude::{NodeBuilder, ipc};
use iceoryx2::service::port_factory::PortFactory as _;
use nullstiff_schemas::live::LivePayload;
use nullstiff_schemas::service::{ServiceSettings, create_publisher, open_service};

use crate::error::{DatasetsError, Result};
use crate::trial::{Sample, Trial};
use crate::write::Written;

/// How to publish.
#[derive(Debug, Clone)]
pub struct PublishOptions {
    /// Rig namespace of the services (`nullstiff/<rig>/...`).
    pub rig: String,
    /// Time scale: 1 is real time, 10 ten times faster, 0 as fast as the subscribers take it.
    pub speed: f64,
    /// Wait up to this long for at least one subscriber on every service before starting.
    pub wait_for_subscribers: Duration,
}

struct Port<T: LivePayload> {
    service: iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>,
    publisher: Publisher<ipc::Service, T, ()>,
}

impl<T: LivePayload> Port<T> {
    fn open(node: &iceoryx2::node::Node<ipc::Service>, rig: &str) -> Result<Self> {
        // A simulated rig has no deadline: it blocks on a full subscriber rather than lose a sample.
        let settings = ServiceSettings::for_role(T::ROLE).lossless();
        let service = open_service::<_, T>(node, rig, &settings)?;
        let publisher = create_publisher(&service, &settings)?;
        Ok(Self { service, publisher })
    }

    fn send(&self, sample: T) -> Result<()> {
        self.publisher
            .send_copy(sample)
            .map(|_| ())
            .map_err(|e| DatasetsError::Ipc(format!("send on {}: {e:?}", T::ROLE)))
    }

    fn subscribers(&self) -> usize {
        self.service.dynamic_config().number_of_subscribers()
    }
}

/// Publishes the trial's samples, paced by their receive times; stops early when `stop` is set.
pub fn publish(trial: &Trial, opts: &PublishOptions, stop: &AtomicBool) -> Result<Written> {
    let node = NodeBuilder::new()
        .create::<ipc::Service>()
        .map_err(|e| DatasetsError::Ipc(format!("create node: {e:?}")))?;
    let joints = Port::open(&node, &opts.rig)?;
    let wrench = Port::open(&node, &opts.rig)?;
    let pose = Port::open(&node, &opts.rig)?;
    let events = Port::open(&node, &opts.rig)?;
    let deadline = Instant::now() + opts.wait_for_subscribers;
    while [
        joints.subscribers(),
        wrench.subscribers(),
        pose.subscribers(),
        events.subscribers(),
    ]
    .contains(&0)
        && Instant::now() < deadline
        && !stop.load(Ordering::Relaxed)
    {
        std::thread::sleep(Duration::from_millis(20));
    }
    let mut written = Written {
        duration_s: trial.duration_ns() as f64 * 1e-9,
        ..Written::default()
    };
    let t0 = Instant::now();
    let mut first_log = None;
    for item in trial.samples() {
        if stop.load(Ordering::Relaxed) {
            break;
        }
        let (log_ns, sample) = item?;
        if opts.speed > 0.0 {
            let first = *first_log.get_or_insert(log_ns);
            let due = Duration::from_secs_f64((log_ns - first) as f64 * 1e-9 / opts.speed);
            if let Some(wait) = due.checked_sub(t0.elapsed()) {
                std::thread::sleep(wait);
            }
        }
        let topic = match sample {
            Sample::JointState(s) => {
                joints.send(s)?;
                nullstiff_schemas::Role::JointState
            }
            Sample::Wrench(s) => {
                wrench.send(s)?;
                nullstiff_schemas::Role::Wrench
            }
            Sample::TcpPose(s) => {
                pose.send(s)?;
                nullstiff_schemas::Role::TcpPose
            }
            Sample::Event(s) => {
                events.send(s)?;
                nullstiff_schemas::Role::Events
            }
        };
        *written
            .messages
            .entry(topic.default_topic().to_string())
            .or_default() += 1;
    }
    Ok(written)
}
