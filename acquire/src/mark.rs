//! `acquire mark`: one trial event into a running recording, from a second terminal.

use std::io::Write;
use std::time::{Duration, Instant};

use iceoryx2::prelude::{NodeBuilder, ipc};
use iceoryx2::service::port_factory::PortFactory as _;
use nullstiff_schemas::Role;
use nullstiff_schemas::live::{FixedString, TrialEventSample};
use nullstiff_schemas::service::{ServiceSettings, create_publisher, open_service};

use crate::error::{AcquireError, Result, ipc_error};
use crate::now_ns;

/// The event and where to send it.
#[derive(Debug, Clone)]
pub struct MarkOptions {
    /// Rig namespace.
    pub rig: String,
    /// Null-space posture index; -1 for none.
    pub posture_index: i32,
    /// Load-step label (cut to 31 bytes).
    pub load_step: String,
    /// Commanded TCP force (N).
    pub commanded_force_n: [f64; 3],
    /// Frame of the force.
    pub frame_id: String,
    /// Free text (cut to 127 bytes).
    pub note: String,
    /// How long to wait for a recorder on the events service.
    pub wait: Duration,
}

/// What was sent.
#[derive(Debug, Clone, PartialEq)]
pub struct MarkReport {
    /// The events service.
    pub service: String,
    /// Subscribers that got the event.
    pub recipients: usize,
    /// Its stamp (ns).
    pub stamp_ns: u64,
}

impl MarkReport {
    /// The line `acquire mark` prints.
    pub fn print(&self, out: &mut dyn Write) -> std::io::Result<()> {
        writeln!(
            out,
            "marked on {} at {} ns ({} recorder{})",
            self.service,
            self.stamp_ns,
            self.recipients,
            if self.recipients == 1 { "" } else { "s" }
        )
    }
}

/// Connections are set up lazily by the subscriber's next receive (it polls every millisecond); give
/// it this long to see a new publisher before sending, and to take the sample before the publisher
/// goes away with its memory.
const SETTLE: Duration = Duration::from_millis(200);

/// Publishes one event. Fails with [`AcquireError::NoRecorder`] if nothing subscribes within `wait`.
pub fn mark(opts: &MarkOptions) -> Result<MarkReport> {
    let service_name = Role::Events.service_name(&opts.rig)?;
    let node = NodeBuilder::new()
        .create::<ipc::Service>()
        .map_err(|e| ipc_error("create node", e))?;
    let mut settings = ServiceSettings::for_role(Role::Events);
    // A marker may wait briefly for a busy recorder, never indefinitely.
    settings.publisher_max_block = Some(Duration::from_secs(1));
    let service = open_service::<_, TrialEventSample>(&node, &opts.rig, &settings)?;
    let publisher = create_publisher(&service, &settings)?;
    let started = Instant::now();
    while service.dynamic_config().number_of_subscribers() == 0 {
        if started.elapsed() >= opts.wait {
            return Err(AcquireError::NoRecorder {
                service: service_name,
                waited_s: opts.wait.as_secs_f64(),
            });
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    std::thread::sleep(SETTLE);
    let stamp_ns = now_ns();
    let mut event = TrialEventSample {
        stamp_ns,
        sequence: 0,
        posture_index: opts.posture_index,
        commanded_force_n: opts.commanded_force_n,
        frame_id: FixedString::new(&opts.frame_id)?,
        ..TrialEventSample::default()
    };
    event.load_step = FixedString::truncated(&opts.load_step);
    event.note = FixedString::truncated(&opts.note);
    let recipients = publisher
        .send_copy(event)
        .map_err(|e| ipc_error(format!("send on {service_name}"), e))?;
    if recipients == 0 {
        return Err(AcquireError::NoRecorder {
            service: service_name,
            waited_s: started.elapsed().as_secs_f64(),
        });
    }
    std::thread::sleep(SETTLE);
    Ok(MarkReport {
        service: service_name,
        recipients,
        stamp_ns,
    })
}
