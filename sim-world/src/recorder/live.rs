//! The live view: the recording's channels served over the Foxglove WebSocket protocol while the
//! run goes on, through the Foxglove SDK's server.
//!
//! Every message the recorder writes to `run.mcap` is also logged, as the same JSON bytes with
//! the same log time, on an SDK channel of the same topic and JSON Schema. The SDK hands a message
//! to each subscribed client's outbox and returns: a slow client's outbox drops its oldest
//! messages when full, and never holds up the world. With no client subscribed a channel has no
//! sink, and logging is one atomic load.

use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use foxglove::websocket::{Capability, ChannelView, Client, ServerListener};
use foxglove::{
    ChannelBuilder, Context, PartialMetadata, RawChannel, Schema, WebSocketServer,
    WebSocketServerHandle,
};
use serde::{Deserialize, Serialize};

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
    /// Messages the world logged while at least one client was subscribed to their channel.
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
    /// The server could not bind its address.
    #[error("serving the live view on {addr}: {source}")]
    Bind {
        /// The address asked for.
        addr: SocketAddr,
        /// What the SDK reported.
        source: foxglove::FoxgloveError,
    },
}

/// Counts what clients do, from the server's own threads.
#[derive(Default)]
struct ClientCounts {
    connections: AtomicU64,
    subscriptions: AtomicU64,
}

impl ServerListener for ClientCounts {
    fn on_subscribe(&self, _client: Client, _channel: ChannelView) {
        self.subscriptions.fetch_add(1, Ordering::Relaxed);
    }

    fn on_client_connect(&self) {
        self.connections.fetch_add(1, Ordering::Relaxed);
    }
}

/// How long the end of a run waits for the clients' last messages to go out. A client that
/// never reads would hold a graceful shutdown forever; after this its connection is dropped.
const LINGER: Duration = Duration::from_secs(1);

/// The Foxglove WebSocket server of one run and its channels, one per recorder [`Topic`].
pub struct LiveView {
    /// The server's tasks; `None` once shut down.
    runtime: Option<tokio::runtime::Runtime>,
    server: Option<WebSocketServerHandle>,
    /// The context the channels and the server share: channels are advertised while it lives.
    _context: Arc<Context>,
    channels: Vec<Arc<RawChannel>>,
    counts: Arc<ClientCounts>,
    url: String,
    served: u64,
    unwatched: u64,
}

impl LiveView {
    /// Serves the recording's channels on `addr` (port 0: any free port, see [`LiveView::url`]).
    /// The server's tasks run on one thread of their own, so the robots keep the cores.
    pub fn start(addr: SocketAddr) -> Result<LiveView, LiveError> {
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
        let counts = Arc::new(ClientCounts::default());
        let server = WebSocketServer::new()
            .name("corral")
            .context(&context)
            .bind(addr.ip().to_string(), addr.port())
            .capabilities([Capability::Time])
            .message_backlog_size(OUTBOX_MESSAGES)
            .listener(counts.clone())
            .tokio_runtime(runtime.handle())
            .start_blocking()
            .map_err(|source| LiveError::Bind { addr, source })?;
        let url = format!("ws://{}", SocketAddr::new(addr.ip(), server.port()));
        Ok(LiveView {
            runtime: Some(runtime),
            server: Some(server),
            _context: context,
            channels,
            counts,
            url,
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
        if channel.has_sinks() {
            channel.log_with_meta(payload, PartialMetadata::with_log_time(log_time));
            self.served += 1;
        } else {
            self.unwatched += 1;
        }
    }

    /// Tells clients the simulated time (ns), so Foxglove's clock follows the run.
    pub(super) fn broadcast_time(&self, log_time: u64) {
        if let Some(server) = &self.server {
            server.broadcast_time(log_time);
        }
    }

    /// What was served so far.
    pub fn report(&self) -> LiveReport {
        LiveReport {
            url: self.url.clone(),
            connections: self.counts.connections.load(Ordering::Relaxed),
            messages_served: self.served,
            messages_unwatched: self.unwatched,
            subscriptions: self.counts.subscriptions.load(Ordering::Relaxed),
        }
    }
}

impl Drop for LiveView {
    /// Stops the server, gives the clients [`LINGER`] to take what is queued for them, then
    /// drops every connection left.
    fn drop(&mut self) {
        let (Some(server), Some(runtime)) = (self.server.take(), self.runtime.take()) else {
            return;
        };
        let shutdown = server.stop();
        let _ = runtime.block_on(async { tokio::time::timeout(LINGER, shutdown.wait()).await });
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
