//! The live view: the recording's channels served over the Foxglove WebSocket protocol while the
//! run goes on, through the Foxglove SDK's server.
//!
//! Every message the recorder writes to `run.mcap` is also logged, as the same JSON bytes with
//! the same log time, on an SDK channel of the same topic and JSON Schema. The SDK hands a message
//! to each subscribed client's outbox and returns: a slow client's outbox drops its oldest
//! messages when full, and never holds up the world. With no client subscribed a channel has no
//! sink, and logging is one atomic load.
//!
//! Clients connect to the world's own listener, which relays them to the SDK's server on a
//! loopback port and lets clients that offer the protocol's first name in (see [`bridge`]).
//!
//! A client that subscribes to `/events` is first sent, alone, every event so far: the world
//! keeps the events' JSON, and sends each new one to the clients subscribed to `/events` one by
//! one, so that every client gets every event once whenever it subscribed.
//!
//! [`bridge`]: super::bridge

use std::net::{Ipv4Addr, SocketAddr};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};
use std::time::Duration;

use foxglove::websocket::{Capability, ChannelView, Client, ServerListener};
use foxglove::{
    ChannelBuilder, Context, PartialMetadata, RawChannel, Schema, SinkId, WebSocketServer,
    WebSocketServerHandle,
};
use serde::{Deserialize, Serialize};

use super::bridge::Bridge;
use super::sink::Topic;

/// Messages a client's outbox holds before the oldest are dropped: 10 s of every channel at
/// 10 Hz (6 topics, plus the events of a busy second).
const OUTBOX_MESSAGES: usize = 1024;

/// What the live view served (`live` in `summary.json`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct LiveReport {
    /// The address the server listened on, as `ws://HOST:PORT`.
    pub url: String,
    /// Client connections over the run.
    pub connections: u64,
    /// Messages the world logged while at least one client was subscribed to their channel,
    /// and the earlier events sent to each client that subscribed to `/events`.
    pub messages_served: u64,
    /// Messages the world logged with no client subscribed to their channel (never sent).
    pub messages_unwatched: u64,
    /// Subscriptions clients made to channels.
    pub subscriptions: u64,
}

/// Why the live view could not start.
#[derive(Debug, thiserror::Error)]
pub enum LiveError {
    /// The runtime for the server's tasks could not be made.
    #[error("starting the live view's runtime: {0}")]
    Runtime(#[source] std::io::Error),
    /// A channel could not be made (two of one topic).
    #[error("adding live channel {topic}: {source}")]
    Channel {
        /// The channel's topic.
        topic: &'static str,
        /// What the SDK reported.
        source: foxglove::FoxgloveError,
    },
    /// The address to serve on could not be bound.
    #[error("serving the live view on {addr}: {source}")]
    Bind {
        /// The address asked for.
        addr: SocketAddr,
        /// What the system reported.
        source: std::io::Error,
    },
    /// The SDK's server could not start on its loopback port.
    #[error("starting the live view's server on loopback: {0}")]
    Server(#[source] foxglove::FoxgloveError),
}

/// What the server's threads share with the world's: what clients did, and the events so far
/// with the clients they have been sent to.
struct Clients {
    connections: AtomicU64,
    subscriptions: AtomicU64,
    /// Earlier events sent to clients as they subscribed to `/events`.
    replayed: AtomicU64,
    /// The `/events` channel.
    events: Arc<RawChannel>,
    log: Mutex<EventLog>,
}

/// The events so far and who has them. Whoever holds the lock either sends a new event to every
/// watcher, or sends a new watcher every event so far: each client gets each event once.
#[derive(Default)]
struct EventLog {
    /// Every event so far: its JSON and its log time.
    past: Vec<(Vec<u8>, u64)>,
    /// The clients subscribed to `/events`, by sink.
    watchers: Vec<SinkId>,
}

impl Clients {
    fn new(events: Arc<RawChannel>) -> Clients {
        Clients {
            connections: AtomicU64::new(0),
            subscriptions: AtomicU64::new(0),
            replayed: AtomicU64::new(0),
            events,
            log: Mutex::new(EventLog::default()),
        }
    }

    /// The event log; a thread that panicked holding it left it whole (each change to it is one
    /// push or one retain).
    fn log(&self) -> MutexGuard<'_, EventLog> {
        self.log.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// Keeps an event and sends it to every client subscribed to `/events`; whether there was
    /// one.
    fn log_event(&self, payload: &[u8], log_time: u64) -> bool {
        let mut log = self.log();
        log.past.push((payload.to_vec(), log_time));
        for &sink in &log.watchers {
            self.send_event(payload, log_time, sink);
        }
        !log.watchers.is_empty()
    }

    fn send_event(&self, payload: &[u8], log_time: u64, sink: SinkId) {
        let meta = PartialMetadata::with_log_time(log_time);
        self.events.log_with_meta_to_sink(payload, meta, Some(sink));
    }
}

impl ServerListener for Clients {
    /// Counts the subscription; a client new on `/events` is sent every event so far, alone.
    /// The SDK has subscribed it before it calls this.
    fn on_subscribe(&self, client: Client, channel: ChannelView) {
        self.subscriptions.fetch_add(1, Ordering::Relaxed);
        let Some(sink) = client.sink_id() else {
            return;
        };
        if channel.id() != self.events.id() {
            return;
        }
        let mut log = self.log();
        for (payload, log_time) in &log.past {
            self.send_event(payload, *log_time, sink);
        }
        self.replayed
            .fetch_add(log.past.len() as u64, Ordering::Relaxed);
        log.watchers.push(sink);
    }

    /// A client that leaves `/events` (or the server) is sent no more events.
    fn on_unsubscribe(&self, client: Client, channel: ChannelView) {
        if channel.id() == self.events.id()
            && let Some(sink) = client.sink_id()
        {
            self.log().watchers.retain(|&w| w != sink);
        }
    }

    fn on_client_connect(&self) {
        self.connections.fetch_add(1, Ordering::Relaxed);
    }
}

/// How long the end of a run waits for the clients' last messages to go out. A client that
/// never reads would hold a graceful shutdown forever; after this its connection is dropped.
const LINGER: Duration = Duration::from_secs(1);

/// The server's tasks, until the run ends.
struct Serving {
    runtime: tokio::runtime::Runtime,
    server: WebSocketServerHandle,
    bridge: Bridge,
}

/// The Foxglove WebSocket server of one run and its channels, one per recorder [`Topic`].
pub struct LiveView {
    /// `None` once shut down.
    serving: Option<Serving>,
    /// The context the channels and the server share: channels are advertised while it lives.
    _context: Arc<Context>,
    channels: Vec<Arc<RawChannel>>,
    clients: Arc<Clients>,
    url: String,
    served: u64,
    unwatched: u64,
}

impl LiveView {
    /// Serves the recording's channels on `addr` (port 0: any free port, see [`LiveView::url`]).
    /// The server's tasks run on one thread of their own, so the robots keep the cores.
    pub fn start(addr: SocketAddr) -> Result<LiveView, LiveError> {
        let listener = std::net::TcpListener::bind(addr)
            .and_then(|l| Ok((l.local_addr()?, l)))
            .map_err(|source| LiveError::Bind { addr, source });
        let (bound, listener) = listener?;
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .thread_name("corral-live")
            .enable_all()
            .build()
            .map_err(LiveError::Runtime)?;
        let context = Context::new();
        let channels = Topic::ALL
            .iter()
            .map(|&topic| channel(&context, topic))
            .collect::<Result<Vec<_>, _>>()?;
        let clients = Arc::new(Clients::new(channels[Topic::Events as usize].clone()));
        let server = WebSocketServer::new()
            .name("corral")
            .context(&context)
            .bind(Ipv4Addr::LOCALHOST.to_string(), 0)
            .capabilities([Capability::Time])
            .message_backlog_size(OUTBOX_MESSAGES)
            .listener(clients.clone())
            .tokio_runtime(runtime.handle())
            .start_blocking()
            .map_err(LiveError::Server)?;
        let sdk = SocketAddr::from((Ipv4Addr::LOCALHOST, server.port()));
        let bridge = Bridge::start(&runtime, listener, sdk)
            .map_err(|source| LiveError::Bind { addr, source })?;
        Ok(LiveView {
            serving: Some(Serving {
                runtime,
                server,
                bridge,
            }),
            _context: context,
            channels,
            clients,
            url: format!("ws://{bound}"),
            served: 0,
            unwatched: 0,
        })
    }

    /// Where clients connect: `ws://HOST:PORT`, with the port actually bound.
    pub fn url(&self) -> &str {
        &self.url
    }

    /// Logs `payload` (a JSON message of `topic`) at `log_time` (ns of simulated time).
    pub(super) fn log(&mut self, topic: Topic, payload: &[u8], log_time: u64) {
        let channel = &self.channels[topic as usize];
        let watched = if matches!(topic, Topic::Events) {
            self.clients.log_event(payload, log_time)
        } else if channel.has_sinks() {
            channel.log_with_meta(payload, PartialMetadata::with_log_time(log_time));
            true
        } else {
            false
        };
        if watched {
            self.served += 1;
        } else {
            self.unwatched += 1;
        }
    }

    /// Tells clients the simulated time (ns), so Foxglove's clock follows the run.
    pub(super) fn broadcast_time(&self, log_time: u64) {
        if let Some(serving) = &self.serving {
            serving.server.broadcast_time(log_time);
        }
    }

    /// What was served so far.
    pub fn report(&self) -> LiveReport {
        LiveReport {
            url: self.url.clone(),
            connections: self.clients.connections.load(Ordering::Relaxed),
            messages_served: self.served + self.clients.replayed.load(Ordering::Relaxed),
            messages_unwatched: self.unwatched,
            subscriptions: self.clients.subscriptions.load(Ordering::Relaxed),
        }
    }
}

impl Drop for LiveView {
    /// Stops taking connections and stops the server, gives the clients [`LINGER`] to take what
    /// is queued for them, then drops every connection left.
    fn drop(&mut self) {
        let Some(Serving {
            runtime,
            server,
            mut bridge,
        }) = self.serving.take()
        else {
            return;
        };
        bridge.stop_accepting();
        let shutdown = server.stop();
        let _ = runtime.block_on(async {
            let closed = async {
                shutdown.wait().await;
                bridge.closed().await;
            };
            tokio::time::timeout(LINGER, closed).await
        });
        runtime.shutdown_background();
    }
}

fn channel(context: &Arc<Context>, topic: Topic) -> Result<Arc<RawChannel>, LiveError> {
    let failed = |source| LiveError::Channel {
        topic: topic.name(),
        source,
    };
    let schema = topic.schema().to_string().into_bytes();
    ChannelBuilder::new(topic.name())
        .context(context)
        .message_encoding("json")
        .schema(Schema::new(topic.schema_name(), "jsonschema", schema))
        .build_raw()
        .map_err(failed)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn port_zero_serves_on_a_port_of_its_own_and_counts_what_nobody_watched() {
        let mut live = LiveView::start("127.0.0.1:0".parse().unwrap()).unwrap();
        let port: u16 = live.url().rsplit(':').next().unwrap().parse().unwrap();
        assert!(
            live.url().starts_with("ws://127.0.0.1:") && port != 0,
            "{}",
            live.url()
        );
        live.log(Topic::Scene, b"{}", 0);
        live.log(Topic::Events, b"{}", 1);
        let report = live.report();
        assert_eq!((report.messages_served, report.messages_unwatched), (0, 2));
        assert_eq!(report.connections, 0);
    }

    /// The HTTP head a server answers `request` with on a new connection to `view`, or what
    /// it sent before closing; `None` if it sent nothing.
    fn answer(view: &LiveView, request: &[u8]) -> Option<String> {
        answer_on(view, request).0
    }

    /// [`answer`], and the connection.
    fn answer_on(view: &LiveView, request: &[u8]) -> (Option<String>, std::net::TcpStream) {
        use std::io::{Read, Write};
        let addr = view.url().trim_start_matches("ws://");
        let mut stream = std::net::TcpStream::connect(addr).unwrap();
        stream
            .set_read_timeout(Some(Duration::from_secs(20)))
            .unwrap();
        // The server may close before it read everything (a head too large): a failed write is
        // not the test's business, what came back is.
        let _ = stream.write_all(request);
        let mut got = Vec::new();
        let mut chunk = [0; 1024];
        while !got.windows(4).any(|w| w == b"\r\n\r\n") {
            match stream.read(&mut chunk) {
                Ok(0) | Err(_) => break,
                Ok(n) => got.extend_from_slice(&chunk[..n]),
            }
        }
        let head = (!got.is_empty()).then(|| String::from_utf8_lossy(&got).into_owned());
        (head, stream)
    }

    fn upgrade(protocols: &str) -> Vec<u8> {
        format!(
            "GET / HTTP/1.1\r\nHost: localhost\r\nConnection: Upgrade\r\nUpgrade: websocket\r\n\
             Sec-WebSocket-Version: 13\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n\
             Sec-WebSocket-Protocol: {protocols}\r\n\r\n"
        )
        .into_bytes()
    }

    /// Returns once the server counted a connection (after it sent `serverInfo`).
    fn wait_for_a_connection(view: &LiveView) {
        let waiting = std::time::Instant::now();
        while view.report().connections == 0 {
            assert!(
                waiting.elapsed() < Duration::from_secs(20),
                "never connected"
            );
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    /// The subprotocol a `101` answer chose.
    fn chosen(answer: &str) -> Option<&str> {
        assert!(answer.starts_with("HTTP/1.1 101"), "{answer}");
        answer.lines().find_map(|l| {
            let (name, value) = l.split_once(':')?;
            name.eq_ignore_ascii_case("sec-websocket-protocol")
                .then(|| value.trim())
        })
    }

    #[test]
    fn either_name_of_the_protocol_is_answered_in_the_name_offered() {
        let view = LiveView::start("127.0.0.1:0".parse().unwrap()).unwrap();
        let ask = |protocols| answer(&view, &upgrade(protocols)).expect("an answer");
        let old = ask("foxglove.websocket.v1");
        assert_eq!(chosen(&old), Some("foxglove.websocket.v1"));
        assert!(
            old.contains("s3pPLMBiTxaQ9kYGzzhZRbK+xOo="),
            "the key's accept: {old}"
        );
        assert_eq!(chosen(&ask("foxglove.sdk.v1")), Some("foxglove.sdk.v1"));
        assert_eq!(
            chosen(&ask("foxglove.websocket.v1, foxglove.sdk.v1.1")),
            Some("foxglove.sdk.v1.1")
        );
        assert!(ask("something.else").starts_with("HTTP/1.1 400"));
    }

    #[test]
    fn bad_requests_end_their_connection_and_the_view_goes_on() {
        let view = LiveView::start("127.0.0.1:0".parse().unwrap()).unwrap();
        let garbage = answer(&view, b"\x00\xff\xfe garbage \r\n\r\n").unwrap_or_default();
        assert!(!garbage.starts_with("HTTP/1.1 101"), "{garbage}");
        let mut huge = b"GET / HTTP/1.1\r\nX-Filler: ".to_vec();
        huge.resize(2 * super::super::bridge::HEAD_LIMIT, b'a');
        let refused = answer(&view, &huge).expect("an answer");
        assert!(refused.starts_with("HTTP/1.1 431"), "{refused}");
        // Clients that go away before their head is whole, at once or half-way.
        let addr = view.url().trim_start_matches("ws://");
        drop(std::net::TcpStream::connect(addr).unwrap());
        let mut cut = std::net::TcpStream::connect(addr).unwrap();
        std::io::Write::write_all(&mut cut, b"GET / HTTP/1.1\r\nSec-WebSocket-Pro").unwrap();
        drop(cut);
        let (old, _open) = answer_on(&view, &upgrade("foxglove.websocket.v1"));
        assert_eq!(
            chosen(&old.expect("an answer")),
            Some("foxglove.websocket.v1")
        );
        wait_for_a_connection(&view);
        assert_eq!(
            view.report().connections,
            1,
            "only the upgrade reached the server"
        );
    }

    #[test]
    fn the_end_of_the_view_does_not_wait_for_a_client_stuck_in_its_request() {
        use std::io::Write;
        let view = LiveView::start("127.0.0.1:0".parse().unwrap()).unwrap();
        let addr = view.url().trim_start_matches("ws://").to_string();
        let mut stuck = std::net::TcpStream::connect(&addr).unwrap();
        stuck.write_all(b"GET / HTTP/1.1\r\n").unwrap();
        let mut served = std::net::TcpStream::connect(&addr).unwrap();
        served.write_all(&upgrade("foxglove.sdk.v1")).unwrap();
        wait_for_a_connection(&view);
        let started = std::time::Instant::now();
        drop(view);
        let took = started.elapsed();
        assert!(took < LINGER + Duration::from_secs(1), "{took:?}");
        assert!(
            std::net::TcpStream::connect(&addr).is_err(),
            "still listening"
        );
    }

    #[test]
    fn a_taken_address_is_an_error_naming_it() {
        let first = LiveView::start("127.0.0.1:0".parse().unwrap()).unwrap();
        let addr: SocketAddr = first.url().trim_start_matches("ws://").parse().unwrap();
        let Err(e) = LiveView::start(addr) else {
            panic!("two servers on {addr}");
        };
        assert!(e.to_string().contains(&addr.to_string()), "{e}");
    }
}
