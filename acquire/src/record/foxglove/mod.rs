//! `acquire record --foxglove ADDR`: the rig live in the Foxglove app, over the Foxglove WebSocket
//! protocol (the `foxglove` SDK's server).
//!
//! Every recorded role's topic is served as `cdr` with its `ros2msg` schema, as the file has it, with
//! `/recorder/stats` and, with a robot, `/robot_description`, `/tf_static` and `/tf`: the same bytes
//! the write thread writes, `/tf` drawn once for both.
//!
//! It never costs the recorder a sample: the write thread hands copies to [`LiveTap::offer`], which
//! never waits (a bounded queue to the viewer thread; a full one drops and counts), and only while a
//! client is subscribed. The viewer thread logs them into the SDK's channels. A slow client loses
//! only its own messages, counted per client by the [`relay`] in front of the SDK.

use std::net::SocketAddr;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError};
use std::sync::{Arc, Mutex};

use foxglove::websocket::{ChannelView, Client, ServerListener};
use foxglove::{Context, PartialMetadata, RawChannel, Schema, WebSocketServer, WebSocketServerHandle};
use nullstiff_schemas::Role;
use nullstiff_schemas::ros::{TfMessage, encode};
use nullstiff_schemas::schema::{
    MESSAGE_ENCODING, SCHEMA_ENCODING, STRING_FULL, TF_MESSAGE_FULL, schema_text,
};
use nullstiff_schemas::viewer::{
    Frames, ROBOT_DESCRIPTION_TOPIC, RosString, STRING_TYPE, TF_STATIC_TOPIC, TF_TOPIC,
};
use serde::Serialize;

use crate::error::{AcquireError, Result};

mod relay;

pub use relay::{ClientSnapshot, frame_at};

/// Messages the write thread may have handed over and the viewer thread not yet logged: about 1 s of
/// a lab rig (F/T 7 kHz, robot and tracker 1 kHz).
const QUEUE_MESSAGES: usize = 10_000;
/// The SDK's backlog per connection; its one reader is the relay, which never waits on the client.
const SDK_BACKLOG: usize = 1 << 16;

/// Where a message goes.
#[derive(Debug, Clone, Copy)]
pub(crate) enum LiveTopic {
    /// A recorded role, by its index in the recorder's roles.
    Role(usize),
    /// `/tf`.
    Tf,
    /// `/recorder/stats`.
    Stats,
}

struct Live {
    topic: LiveTopic,
    log_ns: u64,
    cdr: Vec<u8>,
}

/// The write thread's end: a non-blocking hand-over to the viewer thread.
#[derive(Debug)]
pub(crate) struct LiveTap {
    tx: SyncSender<Live>,
    /// Subscriptions of all clients: nothing is copied while there is none.
    subscriptions: Arc<AtomicUsize>,
    dropped: Arc<AtomicU64>,
}

impl std::fmt::Debug for Live {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Live")
            .field("topic", &self.topic)
            .finish_non_exhaustive()
    }
}

impl LiveTap {
    /// Hands a copy of a message over if a client is subscribed; never waits: with the viewer thread
    /// behind, the message is dropped for the viewer (and counted), never for the file.
    pub(crate) fn offer(&self, topic: LiveTopic, log_ns: u64, cdr: &[u8]) {
        if self.subscriptions.load(Ordering::Relaxed) == 0 {
            return;
        }
        let live = Live {
            topic,
            log_ns,
            cdr: cdr.to_vec(),
        };
        if let Err(TrySendError::Full(_)) = self.tx.try_send(live) {
            self.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }
}

/// The viewer's counts at one moment: what the status line and the summary show of it.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct FoxgloveSnapshot {
    /// `ws://` address clients connect to.
    pub url: String,
    /// Messages logged into the server.
    pub served: u64,
    /// Messages the write thread could not hand over (the viewer thread behind), for all clients.
    pub queue_dropped: u64,
    /// Each client so far.
    pub clients: Vec<ClientSnapshot>,
}

impl FoxgloveSnapshot {
    /// Messages lost to clients: per client, and before any client.
    pub fn dropped(&self) -> u64 {
        self.queue_dropped + self.clients.iter().map(|c| c.dropped).sum::<u64>()
    }
}

/// Latched topics: re-sent to each new subscriber, as a latched ROS 2 topic delivers them.
struct Latched {
    channels: Vec<(Arc<RawChannel>, Vec<u8>)>,
    subscriptions: Arc<AtomicUsize>,
}

impl ServerListener for Latched {
    fn on_subscribe(&self, client: Client, channel: ChannelView) {
        self.subscriptions.fetch_add(1, Ordering::Relaxed);
        // The SDK has subscribed the client before it calls this, so it gets the message.
        if let Some((raw, cdr)) = self.channels.iter().find(|(c, _)| c.id() == channel.id()) {
            raw.log_to_sink(cdr, client.sink_id());
        }
    }

    fn on_unsubscribe(&self, _client: Client, _channel: ChannelView) {
        let _ = self
            .subscriptions
            .fetch_update(Ordering::Relaxed, Ordering::Relaxed, |n| n.checked_sub(1));
    }
}

/// The running server: the SDK's, the relay in front of it, and the viewer thread.
pub(crate) struct Foxglove {
    /// The server and the channels hold it weakly only: dropped, it would close the channels.
    _context: Arc<Context>,
    handle: Option<WebSocketServerHandle>,
    relay: relay::Relay,
    viewer: Option<std::thread::JoinHandle<()>>,
    served: Arc<AtomicU64>,
    dropped: Arc<AtomicU64>,
    tap: Mutex<Option<LiveTap>>,
}

impl Foxglove {
    /// Serves `roles` (the recorder's, in its order), the stats and, with `frames`, the robot on
    /// `addr`. Fails if `addr` cannot be listened on.
    pub(crate) fn start(addr: SocketAddr, roles: &[Role], frames: Option<&Frames>) -> Result<Self> {
        let failed = |message: String| AcquireError::Foxglove { addr, message };
        let ctx = Context::new();
        let channel = |topic: &str, ty: &str, text: &'static str| {
            ctx.channel_builder(topic)
                .message_encoding(MESSAGE_ENCODING)
                .schema(Schema::new(ty, SCHEMA_ENCODING, text.as_bytes()))
                .build_raw()
                .map_err(|e| failed(format!("channel {topic}: {e}")))
        };
        let mut by_role = Vec::with_capacity(roles.len());
        for role in roles {
            by_role.push(channel(
                role.default_topic(),
                role.ros_type(),
                schema_text(*role),
            )?);
        }
        let stats = channel(
            Role::RecorderStats.default_topic(),
            Role::RecorderStats.ros_type(),
            schema_text(Role::RecorderStats),
        )?;
        let mut latched = Vec::new();
        let mut tf = None;
        if let Some(frames) = frames {
            let stamp_ns = crate::now_ns();
            let urdf = RosString {
                data: frames.drawing().urdf.clone(),
            };
            let fixed: TfMessage = frames.tf_static(stamp_ns)?;
            let description = channel(ROBOT_DESCRIPTION_TOPIC, STRING_TYPE, STRING_FULL)?;
            latched.push((description, encode(&urdf)?));
            let tf_static = channel(TF_STATIC_TOPIC, TfMessage::TYPE_NAME, TF_MESSAGE_FULL)?;
            latched.push((tf_static, encode(&fixed)?));
            tf = Some(channel(TF_TOPIC, TfMessage::TYPE_NAME, TF_MESSAGE_FULL)?);
        }
        let subscriptions = Arc::new(AtomicUsize::new(0));
        let listener = Arc::new(Latched {
            channels: latched,
            subscriptions: subscriptions.clone(),
        });
        let handle = WebSocketServer::new()
            .context(&ctx)
            .name("nullstiff acquire record")
            .bind("127.0.0.1", 0)
            .message_backlog_size(SDK_BACKLOG)
            .listener(listener)
            .start_blocking()
            .map_err(|e| failed(format!("the server did not start: {e}")))?;
        let upstream = SocketAddr::from(([127, 0, 0, 1], handle.port()));
        let relay = relay::Relay::start(addr, upstream)?;

        let (tx, rx) = std::sync::mpsc::sync_channel(QUEUE_MESSAGES);
        let served = Arc::new(AtomicU64::new(0));
        let dropped = Arc::new(AtomicU64::new(0));
        let viewer = {
            let (served, channels) = (served.clone(), Channels { by_role, tf, stats });
            std::thread::Builder::new()
                .name("acquire-viewer".into())
                .spawn(move || log_loop(&rx, &channels, &served))
                .map_err(crate::error::io_error("spawn", "viewer thread"))?
        };
        let tap = LiveTap {
            tx,
            subscriptions,
            dropped: dropped.clone(),
        };
        Ok(Self {
            _context: ctx,
            handle: Some(handle),
            relay,
            viewer: Some(viewer),
            served,
            dropped,
            tap: Mutex::new(Some(tap)),
        })
    }

    /// The write thread's end; once.
    pub(crate) fn take_tap(&self) -> Option<LiveTap> {
        self.tap.lock().ok()?.take()
    }

    /// The address clients connect to.
    pub(crate) fn url(&self) -> String {
        format!("ws://{}", self.relay.local_addr())
    }

    /// The counts now.
    pub(crate) fn snapshot(&self) -> FoxgloveSnapshot {
        FoxgloveSnapshot {
            url: self.url(),
            served: self.served.load(Ordering::Relaxed),
            queue_dropped: self.dropped.load(Ordering::Relaxed),
            clients: self.relay.clients(),
        }
    }

    /// Once the write thread has ended (and dropped its tap): logs what is left, closes the clients.
    pub(crate) fn stop(&mut self) -> FoxgloveSnapshot {
        drop(self.take_tap());
        if let Some(viewer) = self.viewer.take() {
            let _ = viewer.join();
        }
        // The SDK closes its connections to the relay; the relay then lets each client take what
        // is queued for it before it cuts it off, so that the counts are final.
        if let Some(handle) = self.handle.take() {
            handle.stop().detach_all();
        }
        self.relay.stop();
        self.snapshot()
    }
}

impl Drop for Foxglove {
    fn drop(&mut self) {
        self.stop();
    }
}

struct Channels {
    by_role: Vec<Arc<RawChannel>>,
    tf: Option<Arc<RawChannel>>,
    stats: Arc<RawChannel>,
}

fn log_loop(rx: &Receiver<Live>, channels: &Channels, served: &AtomicU64) {
    while let Ok(live) = rx.recv() {
        let channel = match live.topic {
            LiveTopic::Role(i) => channels.by_role.get(i),
            LiveTopic::Tf => channels.tf.as_ref(),
            LiveTopic::Stats => Some(&channels.stats),
        };
        if let Some(channel) = channel {
            channel.log_with_meta(&live.cdr, PartialMetadata::with_log_time(live.log_ns));
            served.fetch_add(1, Ordering::Relaxed);
        }
    }
}
