//! The counting relay in front of the Foxglove SDK's server: each client's bytes pass through here,
//! so that what a slow client loses is counted, per client, exactly.
//!
//! The SDK drops the oldest messages of a client whose backlog is full, but counts nothing it could
//! tell us (`send_lossy`'s result is discarded). So the SDK listens on an ephemeral loopback port,
//! and for every client this relay connects to it and copies the bytes both ways. Towards the
//! client it reads the SDK's WebSocket frames as they come (never waiting on the client, so the
//! SDK's own backlog stays drained) into a bounded queue of its own, and a writer thread sends them
//! on at the client's pace. When the queue holds [`MAX_QUEUED_MESSAGES`] message frames, the oldest
//! message frame is dropped and counted; control frames (serverInfo, advertise, status) are never
//! dropped.

use std::collections::VecDeque;
use std::io::{Read, Write};
use std::net::{Shutdown, SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::Duration;

use serde::Serialize;

use crate::error::{AcquireError, Result, io_error};

/// Message frames one client's queue holds before its oldest is dropped: the SDK's own default
/// backlog, about 0.1 s of a lab rig's streams.
pub(crate) const MAX_QUEUED_MESSAGES: usize = 1024;

/// The kernel's send buffer of a client's connection (bytes; Linux doubles it): about 0.3 s of a
/// lab rig's streams. Left to autotuning it grows to megabytes, which a stalled client would only
/// get as seconds-old messages; bounded, the relay's queue is where its losses happen and are
/// counted.
const CLIENT_SEND_BUFFER_BYTES: libc::c_int = 256 * 1024;

/// How long a stop waits for the clients to take what is queued for them, before their connections
/// are cut and the rest counted as dropped.
const STOP_GRACE: Duration = Duration::from_secs(2);

/// The binary opcode of the protocol's `messageData` (a subscribed channel's message).
const MESSAGE_DATA_OP: u8 = 0x01;

/// One client's counts at one moment.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct ClientSnapshot {
    /// 1 for the first client of this recording, in the order they connected.
    pub client: u64,
    /// Its address.
    pub peer: String,
    /// Still connected.
    pub connected: bool,
    /// Messages (of subscribed channels) written to its connection.
    pub sent: u64,
    /// Messages dropped because it did not read them fast enough.
    pub dropped: u64,
}

#[derive(Debug)]
struct ClientCounts {
    client: u64,
    peer: SocketAddr,
    connected: AtomicBool,
    sent: AtomicU64,
    dropped: AtomicU64,
}

impl ClientCounts {
    fn snapshot(&self) -> ClientSnapshot {
        ClientSnapshot {
            client: self.client,
            peer: self.peer.to_string(),
            connected: self.connected.load(Ordering::Relaxed),
            sent: self.sent.load(Ordering::Relaxed),
            dropped: self.dropped.load(Ordering::Relaxed),
        }
    }
}

/// What the accept loop and the connections share.
#[derive(Debug, Default)]
struct Shared {
    stop: AtomicBool,
    clients: Mutex<Vec<Arc<ClientCounts>>>,
    /// Both sockets of every connection, to be shut down on stop.
    sockets: Mutex<Vec<TcpStream>>,
    /// Every connection's writer, which ends once the SDK has closed it and all is written.
    writers: Mutex<Vec<std::thread::JoinHandle<()>>>,
}

/// The relay: its address, and the thread that accepts clients.
#[derive(Debug)]
pub(crate) struct Relay {
    local: SocketAddr,
    shared: Arc<Shared>,
    accept: Option<std::thread::JoinHandle<()>>,
}

impl Relay {
    /// Listens on `listen` (an error if it cannot: in use, not this host's) and relays every client to
    /// the SDK's server on `upstream`.
    pub(crate) fn start(listen: SocketAddr, upstream: SocketAddr) -> Result<Self> {
        let listener = TcpListener::bind(listen).map_err(|e| AcquireError::Foxglove {
            addr: listen,
            message: format!("cannot listen there: {e}"),
        })?;
        let local = listener
            .local_addr()
            .map_err(io_error("query", "the Foxglove listener"))?;
        // Polled, so that a stop is seen without a connection to wake it.
        listener
            .set_nonblocking(true)
            .map_err(io_error("configure", "the Foxglove listener"))?;
        let shared = Arc::new(Shared::default());
        let accept = {
            let shared = shared.clone();
            std::thread::Builder::new()
                .name("acquire-foxglove".into())
                .spawn(move || accept_loop(&listener, upstream, &shared))
                .map_err(io_error("spawn", "Foxglove relay thread"))?
        };
        Ok(Self {
            local,
            shared,
            accept: Some(accept),
        })
    }

    /// The address clients connect to.
    pub(crate) fn local_addr(&self) -> SocketAddr {
        self.local
    }

    /// Every client so far, in the order they connected.
    pub(crate) fn clients(&self) -> Vec<ClientSnapshot> {
        lock(&self.shared.clients).iter().map(|c| c.snapshot()).collect()
    }

    /// Stops accepting and, once the SDK has closed its side, gives each client [`STOP_GRACE`] to
    /// take what is queued for it, then cuts every connection; what a client did not take is counted
    /// as dropped, so that each client's messages are sent or dropped.
    pub(crate) fn stop(&mut self) {
        self.shared.stop.store(true, Ordering::Relaxed);
        if let Some(accept) = self.accept.take() {
            let _ = accept.join();
        }
        let deadline = std::time::Instant::now() + STOP_GRACE;
        while std::time::Instant::now() < deadline
            && lock(&self.shared.writers).iter().any(|w| !w.is_finished())
        {
            std::thread::sleep(Duration::from_millis(20));
        }
        for socket in lock(&self.shared.sockets).drain(..) {
            let _ = socket.shutdown(Shutdown::Both);
        }
        for writer in lock(&self.shared.writers).drain(..) {
            let _ = writer.join();
        }
    }
}

impl Drop for Relay {
    fn drop(&mut self) {
        self.stop();
    }
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

fn accept_loop(listener: &TcpListener, upstream: SocketAddr, shared: &Arc<Shared>) {
    while !shared.stop.load(Ordering::Relaxed) {
        match listener.accept() {
            Ok((client, peer)) => {
                if let Err(e) = connect(client, peer, upstream, shared) {
                    eprintln!("foxglove: client {peer} not served: {e}");
                }
            }
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                std::thread::sleep(Duration::from_millis(50));
            }
            Err(_) => std::thread::sleep(Duration::from_millis(50)),
        }
    }
}

/// Starts one client's three threads: client → SDK, SDK → queue, queue → client.
fn connect(
    client: TcpStream,
    peer: SocketAddr,
    upstream: SocketAddr,
    shared: &Arc<Shared>,
) -> std::io::Result<()> {
    client.set_nonblocking(false)?;
    let sdk = TcpStream::connect(upstream)?;
    let _ = client.set_nodelay(true);
    set_send_buffer(&client, CLIENT_SEND_BUFFER_BYTES);
    let _ = sdk.set_nodelay(true);
    let counts = {
        let mut clients = lock(&shared.clients);
        let counts = Arc::new(ClientCounts {
            client: clients.len() as u64 + 1,
            peer,
            connected: AtomicBool::new(true),
            sent: AtomicU64::new(0),
            dropped: AtomicU64::new(0),
        });
        clients.push(counts.clone());
        counts
    };
    {
        let mut sockets = lock(&shared.sockets);
        sockets.push(client.try_clone()?);
        sockets.push(sdk.try_clone()?);
    }
    let queue = Arc::new(Queue::default());
    let (mut client_in, mut sdk_out) = (client.try_clone()?, sdk.try_clone()?);
    let _ = spawn("acquire-fox-up", move || {
        let _ = std::io::copy(&mut client_in, &mut sdk_out);
        let _ = sdk_out.shutdown(Shutdown::Write);
    })?;
    let (reader_queue, reader_counts, mut sdk_in) = (queue.clone(), counts.clone(), sdk);
    let _ = spawn("acquire-fox-down", move || {
        read_frames(&mut sdk_in, &reader_queue, &reader_counts);
        reader_queue.close();
    })?;
    let mut client_out = client;
    let writer = spawn("acquire-fox-out", move || {
        write_frames(&mut client_out, &queue, &counts);
        counts.connected.store(false, Ordering::Relaxed);
        let left = queue.close();
        counts.dropped.fetch_add(left, Ordering::Relaxed);
        let _ = client_out.shutdown(Shutdown::Both);
    })?;
    lock(&shared.writers).push(writer);
    Ok(())
}

/// Sets `SO_SNDBUF`; where it fails, autotuning stays, and losses are counted all the same.
fn set_send_buffer(socket: &TcpStream, bytes: libc::c_int) {
    use std::os::fd::AsRawFd;
    // SAFETY: a valid socket descriptor, and a pointer to an int of the size passed, as
    // setsockopt(2) asks for SO_SNDBUF.
    unsafe {
        libc::setsockopt(
            socket.as_raw_fd(),
            libc::SOL_SOCKET,
            libc::SO_SNDBUF,
            (&raw const bytes).cast(),
            std::mem::size_of::<libc::c_int>() as libc::socklen_t,
        );
    }
}

fn spawn(name: &str, f: impl FnOnce() + Send + 'static) -> std::io::Result<std::thread::JoinHandle<()>> {
    std::thread::Builder::new().name(name.into()).spawn(f)
}

/// A run of the SDK's bytes to pass on: one whole WebSocket frame, or before the handshake is done
/// (or after one that failed) plain bytes.
struct Chunk {
    bytes: Vec<u8>,
    /// A `messageData` frame, which may be dropped.
    message: bool,
}

#[derive(Default)]
struct QueueState {
    chunks: VecDeque<Chunk>,
    messages: usize,
    closed: bool,
}

/// One client's bounded queue of frames; only its oldest messages are dropped.
#[derive(Default)]
struct Queue {
    state: Mutex<QueueState>,
    ready: Condvar,
}

impl Queue {
    /// Queues a chunk; a message over the bound drops the oldest queued message (counted).
    fn push(&self, chunk: Chunk, counts: &ClientCounts) {
        let mut state = lock(&self.state);
        if state.closed {
            return;
        }
        if chunk.message {
            if state.messages >= MAX_QUEUED_MESSAGES
                && let Some(oldest) = state.chunks.iter().position(|c| c.message)
            {
                state.chunks.remove(oldest);
                state.messages -= 1;
                counts.dropped.fetch_add(1, Ordering::Relaxed);
            }
            state.messages += 1;
        }
        state.chunks.push_back(chunk);
        self.ready.notify_one();
    }

    /// Everything queued, waiting for something; `None` once closed.
    fn take(&self, into: &mut Vec<Chunk>) -> Option<()> {
        let mut state = lock(&self.state);
        while state.chunks.is_empty() && !state.closed {
            state = self
                .ready
                .wait(state)
                .unwrap_or_else(std::sync::PoisonError::into_inner);
        }
        if state.chunks.is_empty() {
            return None;
        }
        state.messages = 0;
        into.extend(state.chunks.drain(..));
        Some(())
    }

    /// Closes the queue: what is still queued stays, and later pushes are ignored. Returns the
    /// messages still queued.
    fn close(&self) -> u64 {
        let mut state = lock(&self.state);
        state.closed = true;
        self.ready.notify_all();
        state.messages as u64
    }
}

/// Reads the SDK's side: the HTTP upgrade response, then WebSocket frames, each queued whole.
fn read_frames(sdk: &mut TcpStream, queue: &Queue, counts: &ClientCounts) {
    let mut buf = Vec::with_capacity(1 << 16);
    let mut scratch = vec![0u8; 1 << 16];
    let mut handshake = true;
    let mut framed = false;
    loop {
        let n = match sdk.read(&mut scratch) {
            Ok(0) | Err(_) => break,
            Ok(n) => n,
        };
        buf.extend_from_slice(scratch.get(..n).unwrap_or_default());
        if handshake {
            let Some(end) = buf.windows(4).position(|w| w == b"\r\n\r\n") else {
                continue;
            };
            let head: Vec<u8> = buf.drain(..end + 4).collect();
            framed = head.starts_with(b"HTTP/1.1 101");
            queue.push(
                Chunk {
                    bytes: head,
                    message: false,
                },
                counts,
            );
            handshake = false;
        }
        if !framed {
            if !buf.is_empty() {
                queue.push(
                    Chunk {
                        bytes: std::mem::take(&mut buf),
                        message: false,
                    },
                    counts,
                );
            }
            continue;
        }
        let mut start = 0;
        while let Some((len, message)) = frame_at(buf.get(start..).unwrap_or_default()) {
            let bytes = buf.get(start..start + len).unwrap_or_default().to_vec();
            queue.push(Chunk { bytes, message }, counts);
            start += len;
        }
        buf.drain(..start);
    }
}

/// The length of the whole WebSocket frame at the start of `b`, if it is all there, and whether it
/// is a `messageData` message (a final binary frame whose payload starts with its opcode).
pub fn frame_at(b: &[u8]) -> Option<(usize, bool)> {
    let (&b0, &b1) = (b.first()?, b.get(1)?);
    let masked = b1 & 0x80 != 0;
    let (payload_len, mut header) = match b1 & 0x7F {
        126 => (u64::from(u16::from_be_bytes([*b.get(2)?, *b.get(3)?])), 4),
        127 => {
            let bytes: [u8; 8] = b.get(2..10)?.try_into().ok()?;
            (u64::from_be_bytes(bytes), 10)
        }
        n => (u64::from(n), 2),
    };
    if masked {
        header += 4;
    }
    // A length near 2⁶⁴ is no frame that can ever be complete, not an overflow.
    let len = usize::try_from(payload_len).ok()?.checked_add(header)?;
    if b.len() < len {
        return None;
    }
    let (fin, opcode) = (b0 & 0x80 != 0, b0 & 0x0F);
    let message = fin && opcode == 0x2 && !masked && b.get(header) == Some(&MESSAGE_DATA_OP);
    Some((len, message))
}

/// Writes the queue to the client at its pace, counting the messages sent.
fn write_frames(client: &mut TcpStream, queue: &Queue, counts: &ClientCounts) {
    let mut batch = Vec::new();
    let mut out = Vec::with_capacity(1 << 16);
    while queue.take(&mut batch).is_some() {
        let messages = batch.iter().filter(|c| c.message).count() as u64;
        out.clear();
        for chunk in batch.drain(..) {
            out.extend_from_slice(&chunk.bytes);
        }
        if client.write_all(&out).is_err() {
            // Cut off (a stop, or the client gone): what it did not get is dropped.
            counts.dropped.fetch_add(messages, Ordering::Relaxed);
            return;
        }
        counts.sent.fetch_add(messages, Ordering::Relaxed);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_are_cut_whole_and_messages_told_from_control() {
        // A text frame (advertise), a binary messageData of 200 bytes (16-bit length), half a frame.
        let mut bytes = vec![0x81, 3, b'{', b'}', b' '];
        bytes.extend([0x82, 126, 0, 200, MESSAGE_DATA_OP]);
        bytes.extend(std::iter::repeat_n(7u8, 199));
        bytes.extend([0x82, 10, MESSAGE_DATA_OP]);
        assert_eq!(frame_at(&bytes), Some((5, false)));
        assert_eq!(frame_at(&bytes[5..]), Some((204, true)));
        assert_eq!(frame_at(&bytes[209..]), None, "incomplete");
        // A binary frame of another op (a time, a service response) is control.
        assert_eq!(frame_at(&[0x82, 1, 0x02]), Some((3, false)));
        // A 64-bit length that no buffer reaches is never complete.
        assert_eq!(
            frame_at(&[0x82, 127, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF]),
            None
        );
    }

    #[test]
    fn a_full_queue_drops_its_oldest_message_never_control() {
        let (queue, counts) = (
            Queue::default(),
            ClientCounts {
                client: 1,
                peer: "127.0.0.1:1".parse().unwrap(),
                connected: AtomicBool::new(true),
                sent: AtomicU64::new(0),
                dropped: AtomicU64::new(0),
            },
        );
        queue.push(
            Chunk {
                bytes: b"control".to_vec(),
                message: false,
            },
            &counts,
        );
        for i in 0..MAX_QUEUED_MESSAGES + 5 {
            queue.push(
                Chunk {
                    bytes: i.to_le_bytes().to_vec(),
                    message: true,
                },
                &counts,
            );
        }
        assert_eq!(counts.dropped.load(Ordering::Relaxed), 5);
        let mut taken = Vec::new();
        queue.take(&mut taken).unwrap();
        assert_eq!(taken.len(), MAX_QUEUED_MESSAGES + 1);
        assert_eq!(taken[0].bytes, b"control");
        assert_eq!(taken[1].bytes, 5usize.to_le_bytes(), "the oldest went");
    }
}
