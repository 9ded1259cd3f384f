//! iceoryx2 publish-subscribe services of a rig, with settings under which no sample is lost silently.
//!
//! # The settings and why
//!
//! * **No safe overflow** (`enable_safe_overflow(false)`). With safe overflow a full subscriber buffer
//!   overwrites its oldest sample and nobody is told. Without it the publisher has to decide, and the
//!   decision is visible.
//! * **Subscriber buffer sized for a stall**: `subscriber_max_buffer_size = ceil(rate × stall) + 16`,
//!   with a nominal rate per role ([`nominal_rate_hz`]) and [`DEFAULT_STALL`] = 2 s, the longest the
//!   recorder is expected to stop reading (disk flush, chunk compression, a paused terminal). Within
//!   that budget nothing is ever lost. A rig that runs faster declares its rates
//!   ([`ServiceSettings::for_role_at`], `acquire record --rate`).
//! * **Bounded blocking publishers**: the publisher uses
//!   [`BackpressureStrategy::RetryUntilDelivered`] with a handler that retries for at most
//!   [`ServiceSettings::publisher_max_block`] and then discards the sample *for the full subscriber
//!   only* and makes `send` fail (`SendError::UnableToDeliver`). The rig side sees the error, and the
//!   subscriber sees a gap in the sequence numbers every payload carries, which the recorder counts
//!   into `RecorderStats.sequence_gaps`. Default block 0: a real-time rig driver must not wait for a
//!   recorder. A simulated rig uses [`ServiceSettings::lossless`] (block indefinitely): it has no
//!   deadline, so it slows down instead of losing data.
//! * **No history** (`history_size = 0`): a recording starts when it starts; replaying samples from
//!   before would give them a receive time that is not theirs.
//! * Both sides call `open_or_create` with the same settings, so either may start first. Opening an
//!   existing service with different settings fails (iceoryx2 verifies them), instead of silently
//!   running with a smaller buffer or with overflow. A recorder that declared higher rates than the
//!   publisher that created the service may still open it ([`open_existing_service`]); it then says
//!   how long a stall its smaller buffer absorbs.
//!
//! * A subscriber's side of a connection is set up by its first `receive` (iceoryx2 does it lazily).
//!   Until then samples queue in its buffer, but once the buffer is full they are not delivered and
//!   `send` reports 0 recipients rather than an error. Subscribers therefore poll from the moment they
//!   are created, well within the stall budget.
//!
//! The trade-off: a recorder that stalls for longer than the stall budget causes losses (counted, never
//! hidden), and every publisher preallocates `max_subscribers × buffer` samples of shared memory
//! (joint states at 1 kHz, 2 s, 4 subscribers: about 7.5 MB).

use std::time::Duration;

use iceoryx2::node::Node;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::{BackpressureAction, BackpressureInfo};
use iceoryx2::prelude::{BackpressureStrategy, ServiceName};
use iceoryx2::service::Service;
use iceoryx2::service::port_factory::PortFactory as _;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory;

use crate::live::LivePayload;
use crate::{Result, Role, SchemaError};

/// The longest the recorder may stop reading without any sample being lost.
pub const DEFAULT_STALL: Duration = Duration::from_secs(2);

/// Headroom added to the computed subscriber buffer.
pub const BUFFER_MARGIN: usize = 16;

/// The publishing rate the default buffer of a role is sized for (Hz).
pub const fn nominal_rate_hz(role: Role) -> f64 {
    match role {
        Role::JointState | Role::TcpPose | Role::TcpDisplacement => 1000.0,
        // Force/torque sensors run faster than the robot's state loop: an ATI Net F/T streams RDT at up
        // to 7 kHz.
        Role::Wrench => 7000.0,
        Role::Events | Role::RecorderStats => 10.0,
    }
}

/// Settings of one role's service and of the ports opened on it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ServiceSettings {
    /// Samples a subscriber can hold before the publisher's backpressure handling starts.
    pub subscriber_max_buffer_size: usize,
    /// Samples a subscriber may borrow at once.
    pub subscriber_max_borrowed_samples: usize,
    /// Samples delivered to a late subscriber (0: none).
    pub history_size: usize,
    /// Publishers per service (a rig driver, plus `acquire mark` tools on the events service).
    pub max_publishers: usize,
    /// Subscribers per service (the recorder, live viewers).
    pub max_subscribers: usize,
    /// Nodes per service.
    pub max_nodes: usize,
    /// How long `send` may wait for a full subscriber before discarding for it and failing;
    /// `None` waits until delivered.
    pub publisher_max_block: Option<Duration>,
}

impl ServiceSettings {
    /// Settings for a role at its [`nominal_rate_hz`] and [`DEFAULT_STALL`].
    pub fn for_role(role: Role) -> Self {
        Self::for_role_at(role, nominal_rate_hz(role))
    }

    /// Settings for a role whose publisher runs at `rate_hz`, with [`DEFAULT_STALL`].
    pub fn for_role_at(role: Role, rate_hz: f64) -> Self {
        let mut settings = Self::for_rate(rate_hz, DEFAULT_STALL);
        if role == Role::Events {
            settings.max_publishers = 8;
        }
        settings
    }

    /// Settings whose subscriber buffer absorbs `stall` at `rate_hz`.
    pub fn for_rate(rate_hz: f64, stall: Duration) -> Self {
        let samples = (rate_hz.max(0.0) * stall.as_secs_f64()).ceil();
        // The float-to-int cast saturates; cap at a size iceoryx2 can still allocate.
        let buffer = (samples as usize).min(1 << 20) + BUFFER_MARGIN;
        Self {
            subscriber_max_buffer_size: buffer,
            subscriber_max_borrowed_samples: 4,
            history_size: 0,
            max_publishers: 2,
            max_subscribers: 4,
            max_nodes: 16,
            publisher_max_block: Some(Duration::ZERO),
        }
    }

    /// The same settings with publishers that wait until delivered (for simulated rigs).
    pub fn lossless(mut self) -> Self {
        self.publisher_max_block = None;
        self
    }
}

fn ipc_error(operation: impl Into<String>, error: impl std::fmt::Debug) -> SchemaError {
    SchemaError::Ipc {
        operation: operation.into(),
        message: format!("{error:?}"),
    }
}

/// The service name of payload `T` under `rig`, as text and for iceoryx2.
fn names<T: LivePayload>(rig: &str) -> Result<(String, ServiceName)> {
    let name = T::ROLE.service_name(rig)?;
    let service_name = ServiceName::new(&name).map_err(|e| ipc_error(format!("name service {name}"), e))?;
    Ok((name, service_name))
}

/// Opens (or creates) the service of payload `T` under `rig`: `nullstiff/<rig>/<role>`.
pub fn open_service<S: Service, T: LivePayload>(
    node: &Node<S>,
    rig: &str,
    settings: &ServiceSettings,
) -> Result<PortFactory<S, T, ()>> {
    let (name, service_name) = names::<T>(rig)?;
    node.service_builder(&service_name)
        .publish_subscribe::<T>()
        .enable_safe_overflow(false)
        .subscriber_max_buffer_size(settings.subscriber_max_buffer_size)
        .subscriber_max_borrowed_samples(settings.subscriber_max_borrowed_samples)
        .history_size(settings.history_size)
        .max_publishers(settings.max_publishers)
        .max_subscribers(settings.max_subscribers)
        .max_nodes(settings.max_nodes)
        .open_or_create()
        .map_err(|e| {
            use iceoryx2::service::builder::publish_subscribe::{
                PublishSubscribeOpenError as Open, PublishSubscribeOpenOrCreateError as OpenOrCreate,
            };
            let hint = match e {
                OpenOrCreate::PublishSubscribeOpenError(
                    Open::IncompatibleAttributes
                    | Open::IncompatibleOverflowBehavior
                    | Open::DoesNotSupportRequestedMinBufferSize
                    | Open::DoesNotSupportRequestedMinHistorySize
                    | Open::DoesNotSupportRequestedMinSubscriberBorrowedSamples
                    | Open::DoesNotSupportRequestedAmountOfPublishers
                    | Open::DoesNotSupportRequestedAmountOfSubscribers
                    | Open::DoesNotSupportRequestedAmountOfNodes,
                ) => {
                    " (it exists with smaller limits or other settings than this process needs: \
                     another process on this rig created it, maybe a nullstiff of another version; \
                     stop this rig's processes and start them again)"
                }
                OpenOrCreate::PublishSubscribeOpenError(Open::IncompatibleTypes) => {
                    return SchemaError::Ipc {
                        operation: format!("open service {name}"),
                        message: incompatible_types::<S, T>(node, &service_name),
                    };
                }
                _ => "",
            };
            SchemaError::Ipc {
                operation: format!("open service {name}"),
                message: format!("{e:?}{hint}"),
            }
        })
}

/// Why a service's payload type does not match `T`: both sides' type name, size and alignment.
///
/// iceoryx2 says only `IncompatibleTypes`; the service's own static config says what it carries.
fn incompatible_types<S: Service, T: LivePayload>(node: &Node<S>, service_name: &ServiceName) -> String {
    use iceoryx2::service::messaging_pattern::MessagingPattern;
    use iceoryx2::service::static_config::messaging_pattern::MessagingPattern as Static;
    let expected = crate::layout::describe::<T>();
    let found = match S::details(service_name, node.config(), MessagingPattern::PublishSubscribe) {
        Ok(Some(details)) => match details.static_details.messaging_pattern() {
            Static::PublishSubscribe(config) => {
                let types = config.message_type_details();
                let (payload, header) = (&types.payload, &types.user_header);
                format!(
                    "{} ({} bytes, alignment {}; user header {} of {} bytes)",
                    payload.type_name(),
                    payload.size(),
                    payload.alignment(),
                    header.type_name(),
                    header.size()
                )
            }
            other => format!("a service of another pattern ({other:?})"),
        },
        Ok(None) => "nothing readable (the service vanished)".to_owned(),
        Err(e) => format!("a service whose details cannot be read ({e:?})"),
    };
    format!(
        "IncompatibleTypes: this process expects payload {expected} with no user header, the \
         service carries {found}; the publisher and the subscriber disagree on the payload \
         layout (compare both with include/nullstiff/layout.json)"
    )
}

/// Opens the existing service of payload `T` under `rig` whatever its buffer and port limits (the
/// payload type must match, and overflow must be off): for a subscriber that would rather record with
/// the buffer a publisher created than not at all. Compare its `static_config()` with what was wanted.
pub fn open_existing_service<S: Service, T: LivePayload>(
    node: &Node<S>,
    rig: &str,
) -> Result<PortFactory<S, T, ()>> {
    let (name, service_name) = names::<T>(rig)?;
    node.service_builder(&service_name)
        .publish_subscribe::<T>()
        // The one setting it still insists on: a full buffer never overwrites unseen samples.
        .enable_safe_overflow(false)
        .open()
        .map_err(|e| ipc_error(format!("open service {name}"), e))
}

/// A publisher whose `send` waits at most `settings.publisher_max_block` for a full subscriber, then
/// discards for that subscriber and fails.
pub fn create_publisher<S: Service, T: LivePayload>(
    service: &PortFactory<S, T, ()>,
    settings: &ServiceSettings,
) -> Result<Publisher<S, T, ()>> {
    let max_block = settings.publisher_max_block;
    service
        .publisher_builder()
        .backpressure_strategy(BackpressureStrategy::RetryUntilDelivered)
        .set_backpressure_handler(move |info: &BackpressureInfo| match max_block {
            Some(limit) if info.elapsed_time >= limit => BackpressureAction::DiscardDataAndFail,
            _ => BackpressureAction::Retry,
        })
        .create()
        .map_err(|e| ipc_error(format!("create publisher for {}", T::ROLE), e))
}

/// A subscriber with the buffer of `settings`, or the service's largest if that is smaller.
pub fn create_subscriber<S: Service, T: LivePayload>(
    service: &PortFactory<S, T, ()>,
    settings: &ServiceSettings,
) -> Result<Subscriber<S, T, ()>> {
    let largest = service.static_config().subscriber_max_buffer_size();
    service
        .subscriber_builder()
        .buffer_size(settings.subscriber_max_buffer_size.min(largest))
        .create()
        .map_err(|e| ipc_error(format!("create subscriber for {}", T::ROLE), e))
}

#[cfg(test)]
mod tests {
    use iceoryx2::prelude::{NodeBuilder, local};

    use super::*;
    use crate::live::TcpDisplacementSample;

    #[test]
    fn buffers_are_sized_for_rate_and_stall() {
        let s = ServiceSettings::for_rate(1000.0, Duration::from_millis(1500));
        assert_eq!(s.subscriber_max_buffer_size, 1500 + BUFFER_MARGIN);
        assert_eq!(
            ServiceSettings::for_role(Role::Wrench).subscriber_max_buffer_size,
            14016
        );
        assert_eq!(
            ServiceSettings::for_role(Role::Events)
                .lossless()
                .publisher_max_block,
            None
        );
    }

    #[test]
    fn a_full_subscriber_makes_send_fail_and_leaves_a_sequence_gap() {
        let node = NodeBuilder::new().create::<local::Service>().unwrap();
        let mut settings = ServiceSettings::for_rate(0.0, Duration::ZERO);
        settings.subscriber_max_buffer_size = 2;
        let service = open_service::<_, TcpDisplacementSample>(&node, "schemas-test", &settings).unwrap();
        // The other side opens the same service with the same settings.
        let again = open_service::<_, TcpDisplacementSample>(&node, "schemas-test", &settings).unwrap();
        let subscriber = create_subscriber(&again, &settings).unwrap();
        let publisher = create_publisher(&service, &settings).unwrap();

        let sample = |seq| TcpDisplacementSample::new(seq * 1000, seq, "tool0", [0.0; 3]).unwrap();
        // The subscriber's side of the connection is established by its first receive.
        assert!(subscriber.receive().unwrap().is_none());
        assert_eq!(publisher.send_copy(sample(0)).unwrap(), 1);
        assert_eq!(publisher.send_copy(sample(1)).unwrap(), 1);
        assert!(
            publisher.send_copy(sample(2)).is_err(),
            "a full buffer must be reported"
        );
        let first = subscriber.receive().unwrap().unwrap();
        assert_eq!(first.payload().sequence, 0);
        drop(first);
        assert_eq!(publisher.send_copy(sample(3)).unwrap(), 1);
        let seqs: Vec<u64> =
            std::iter::from_fn(|| subscriber.receive().unwrap().map(|s| s.payload().sequence)).collect();
        assert_eq!(seqs, [1, 3], "sample 2 is missing, visibly");

        let wrong = ServiceSettings {
            subscriber_max_buffer_size: 64,
            ..settings
        };
        assert!(open_service::<_, TcpDisplacementSample>(&node, "schemas-test", &wrong).is_err());
    }

    #[test]
    fn a_service_of_another_payload_type_is_an_error_naming_both_sides() {
        let node = NodeBuilder::new().create::<local::Service>().unwrap();
        let settings = ServiceSettings::for_rate(0.0, Duration::ZERO);
        let name = Role::Wrench.service_name("schemas-types").unwrap();
        // A foreign program created the wrench service with a payload of another layout.
        let _foreign = node
            .service_builder(&ServiceName::new(&name).unwrap())
            .publish_subscribe::<[u64; 3]>()
            .create()
            .unwrap();
        let error = open_service::<_, crate::live::WrenchSample>(&node, "schemas-types", &settings)
            .unwrap_err()
            .to_string();
        assert!(
            error.contains("expects payload nullstiff::WrenchSample/1 (136 bytes, alignment 8)"),
            "{error}"
        );
        assert!(
            error.contains("the service carries [u64; 3] (24 bytes, alignment 8"),
            "{error}"
        );
    }
}
