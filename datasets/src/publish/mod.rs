//! Publishing a planned trial live: a simulated rig, on iceoryx2 (here) or as ROS 2 topics
//! ([`ros2`]). Both go through one pacing loop ([`publish_through`]): speed, the wait for
//! subscribers and a simulated driver restart behave the same on either.

pub mod controller;
pub mod ros2;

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
    /// Simulate a rig driver that dies and comes back: after this much trial time, close every
    /// publisher (and the node), skip `restart_pause` of trial time (those samples are lost, as on a
    /// real rig whose driver was down), then publish the rest from new publishers that keep the
    /// sequence numbering, so a recorder sees the outage as a sequence gap.
    pub restart_after: Option<Duration>,
    /// Trial time skipped by a restart.
    pub restart_pause: Duration,
}

/// Where a simulated rig's samples go: the rig's iceoryx2 services, or ROS 2 topics.
pub(crate) trait Outlet {
    /// Whether every topic has a subscriber.
    fn all_subscribed(&self) -> bool;
    /// Sends one sample; returns whether any subscriber got it.
    fn send(&mut self, sample: Sample) -> Result<bool>;
    /// Flushes what is still in flight before the outlet is dropped (a restart or the end).
    fn finish(&mut self) {}
}

struct Ports {
    // Field order: the ports must go before the node that owns them.
    joints: Port<nullstiff_schemas::live::JointStateSample>,
    wrench: Port<nullstiff_schemas::live::WrenchSample>,
    pose: Port<nullstiff_schemas::live::TcpPoseSample>,
    events: Port<nullstiff_schemas::live::TrialEventSample>,
    _node: iceoryx2::node::Node<ipc::Service>,
}

impl Ports {
    fn open(rig: &str) -> Result<Self> {
        let node = NodeBuilder::new()
            .create::<ipc::Service>()
            .map_err(|e| DatasetsError::Ipc(format!("create node: {e:?}")))?;
        Ok(Self {
            joints: Port::open(&node, rig)?,
            wrench: Port::open(&node, rig)?,
            pose: Port::open(&node, rig)?,
            events: Port::open(&node, rig)?,
            _node: node,
        })
    }
}

impl Outlet for Ports {
    fn all_subscribed(&self) -> bool {
        [
            self.joints.subscribers(),
            self.wrench.subscribers(),
            self.pose.subscribers(),
            self.events.subscribers(),
        ]
        .iter()
        .all(|&n| n > 0)
    }

    fn send(&mut self, sample: Sample) -> Result<bool> {
        match sample {
            Sample::JointState(s) => self.joints.send(s),
            Sample::Wrench(s) => self.wrench.send(s),
            Sample::TcpPose(s) => self.pose.send(s),
            Sample::Event(s) => self.events.send(s),
        }
    }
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

    /// Sends one sample; returns whether any subscriber got it.
    fn send(&self, sample: T) -> Result<bool> {
        self.publisher
            .send_copy(sample)
            .map(|recipients| recipients > 0)
            .map_err(|e| DatasetsError::Ipc(format!("send on {}: {e:?}", T::ROLE)))
    }

    fn subscribers(&self) -> usize {
        self.service.dynamic_config().number_of_subscribers()
    }
}

/// Seconds of wall time as a `Duration`, saturating where a foreign value would not fit.
fn wall_time(seconds: f64) -> Duration {
    Duration::try_from_secs_f64(seconds.max(0.0)).unwrap_or(Duration::MAX)
}

/// Sleeps for `duration`, or until `stop` is set (checked every 50 ms).
fn sleep_unless_stopped(duration: Duration, stop: &AtomicBool) {
    let until = Instant::now().checked_add(duration);
    while !stop.load(Ordering::Relaxed) {
        let left = until.map_or(Duration::MAX, |u| u.saturating_duration_since(Instant::now()));
        if left.is_zero() {
            break;
        }
        std::thread::sleep(left.min(Duration::from_millis(50)));
    }
}

/// Slowest and fastest pacing accepted: a day of trial takes at most a millennium and at least a
/// tenth of a second; beyond, a wait would not fit a `Duration` or pacing would mean nothing.
pub const SPEED_RANGE: std::ops::RangeInclusive<f64> = 1e-3..=1e6;

/// Whether `speed` is 0 (as fast as subscribers take it) or a finite factor in [`SPEED_RANGE`].
pub fn check_speed(speed: f64) -> Result<()> {
    if speed == 0.0 || SPEED_RANGE.contains(&speed) {
        Ok(())
    } else {
        Err(DatasetsError::Config(format!(
            "speed {speed} is neither 0 nor within {} to {}",
            SPEED_RANGE.start(),
            SPEED_RANGE.end()
        )))
    }
}

/// Publishes the trial's samples on the rig's iceoryx2 services, paced by their receive times;
/// stops early when `stop` is set.
pub fn publish(trial: &Trial, opts: &PublishOptions, stop: &AtomicBool) -> Result<Written> {
    // iceoryx2 warns about its missing optional config file on every start; errors still show.
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
    publish_through(trial, opts, stop, || Ports::open(&opts.rig))
}

/// The pacing loop of every outlet: `open` makes the outlet, at the start and after a restart.
pub(crate) fn publish_through<O: Outlet>(
    trial: &Trial,
    opts: &PublishOptions,
    stop: &AtomicBool,
    open: impl Fn() -> Result<O>,
) -> Result<Written> {
    check_speed(opts.speed)?;
    let wait_for_subscribers = |ports: &O| {
        let deadline = Instant::now() + opts.wait_for_subscribers;
        while !ports.all_subscribed() && Instant::now() < deadline && !stop.load(Ordering::Relaxed) {
            std::thread::sleep(Duration::from_millis(20));
        }
    };
    let mut ports = open()?;
    wait_for_subscribers(&ports);
    let mut written = Written {
        duration_s: trial.duration_ns() as f64 * 1e-9,
        ..Written::default()
    };
    let t0 = Instant::now();
    let mut first_log = None;
    let mut restart = opts.restart_after.map(|after| {
        (
            u64::try_from(after.as_nanos()).unwrap_or(u64::MAX),
            u64::try_from(after.saturating_add(opts.restart_pause).as_nanos()).unwrap_or(u64::MAX),
        )
    });
    let mut skipped = std::collections::BTreeMap::<&str, u64>::new();
    for item in trial.samples() {
        if stop.load(Ordering::Relaxed) {
            break;
        }
        let (log_ns, sample) = item?;
        if let Some((down_ns, up_ns)) = restart {
            let trial_ns = log_ns.saturating_sub(*first_log.get_or_insert(log_ns));
            if trial_ns >= down_ns {
                if trial_ns < up_ns {
                    *skipped.entry(sample.role().default_topic()).or_default() += 1;
                    continue;
                }
                // Down for the pause (in wall time at this speed), then back with new publishers.
                ports.finish();
                drop(ports);
                let pause_s = opts.restart_pause.as_secs_f64();
                sleep_unless_stopped(
                    if opts.speed > 0.0 {
                        wall_time(pause_s / opts.speed)
                    } else {
                        Duration::from_millis(100)
                    },
                    stop,
                );
                ports = open()?;
                // New publishers (a new DDS participant above all) are found by discovery anew.
                wait_for_subscribers(&ports);
                eprintln!("restarted the publishers; skipped while down: {skipped:?}");
                restart = None;
            }
        }
        if opts.speed > 0.0 {
            let first = *first_log.get_or_insert(log_ns);
            let due = wall_time(log_ns.saturating_sub(first) as f64 * 1e-9 / opts.speed);
            if let Some(wait) = due.checked_sub(t0.elapsed()) {
                sleep_unless_stopped(wait, stop);
            }
        }
        let topic = sample.role().default_topic().to_string();
        let delivered = ports.send(sample)?;
        if !delivered {
            *written.undelivered.entry(topic.clone()).or_default() += 1;
        }
        *written.messages.entry(topic).or_default() += 1;
    }
    ports.finish();
    Ok(written)
}
