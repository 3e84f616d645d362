//! The live view's public listener, in front of the Foxglove SDK's WebSocket server, so that
//! clients offering either name of the Foxglove WebSocket protocol are served.
//!
//! The protocol was first named `foxglove.websocket.v1`. The SDK (0.30) negotiates only
//! `foxglove.sdk.v1`, the same protocol under its new name, and `foxglove.sdk.v1.1` (channel
//! advertisements that refer to a schema table), and answers a client that offers neither with
//! HTTP 400; its names are fixed in its handshake and cannot be configured. Foxglove's JS client
//! `@foxglove/ws-protocol` 0.8, older Lichtblick releases and the tools built on that client
//! offer only the old name.
//!
//! So the world listens where the run is served and the SDK on a loopback port of its own. For
//! each connection the bridge reads the client's HTTP upgrade request. If it offers
//! `foxglove.websocket.v1` and none of the SDK's names, the request goes on to the SDK with
//! `foxglove.sdk.v1` in place of the old name, and the SDK's answer comes back with the old name
//! in place of the new one (the handshake's key and accept do not involve the subprotocol), so
//! each side sees the name it knows. Any other request goes on unchanged, and the SDK answers it
//! as it would have. After the handshake the bridge copies bytes both ways until the SDK ends
//! the connection.
//!
//! Bad input ends its connection, never the run: a request head larger than [`HEAD_LIMIT`] is
//! answered 431, one not complete within [`HEAD_TIMEOUT`] and a client that goes away are
//! dropped, and what is not a WebSocket upgrade is left to the SDK to refuse. The bridge runs on
//! the live view's runtime; [`Bridge::stop_accepting`] and [`Bridge::closed`] end it with the
//! run.

use std::io;
use std::net::SocketAddr;
use std::time::Duration;

use tokio::io::{AsyncRead, AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};
use tokio::runtime::Runtime;
use tokio::sync::mpsc;
use tokio::task::JoinHandle;

/// The protocol's first name, which the SDK does not negotiate.
pub(super) const OLD_NAME: &str = "foxglove.websocket.v1";
/// What the SDK negotiates: [`OLD_NAME`]'s protocol under its new name, and the schema-table
/// variant.
const SDK_NAMES: [&str; 2] = [SDK_V1, "foxglove.sdk.v1.1"];
/// The SDK's name for [`OLD_NAME`]'s protocol: advertisements carry their schemas inline.
const SDK_V1: &str = "foxglove.sdk.v1";
/// The header the subprotocols are offered and chosen in (HTTP header names ignore case).
const PROTOCOL_HEADER: &[u8] = b"sec-websocket-protocol";
/// The largest HTTP head (request line or status line and headers) the bridge reads.
pub(super) const HEAD_LIMIT: usize = 16 * 1024;
/// How long a client has to send its request head, and the SDK to answer it.
const HEAD_TIMEOUT: Duration = Duration::from_secs(10);
/// The answer to a request head larger than [`HEAD_LIMIT`].
const TOO_LARGE: &[u8] =
    b"HTTP/1.1 431 Request Header Fields Too Large\r\nConnection: close\r\nContent-Length: 0\r\n\r\n";

/// The public listener and its connections, tasks of the live view's runtime.
pub(super) struct Bridge {
    accept: JoinHandle<()>,
    /// Ends (returns `None`) once the accepting task and every connection's task are gone: each
    /// holds a sender.
    ended: mpsc::Receiver<()>,
}

impl Bridge {
    /// Serves `listener`'s connections on `runtime`, each relayed to the SDK's server at `sdk`.
    pub(super) fn start(
        runtime: &Runtime,
        listener: std::net::TcpListener,
        sdk: SocketAddr,
    ) -> io::Result<Bridge> {
        listener.set_nonblocking(true)?;
        let listener = {
            let _in_runtime = runtime.enter();
            TcpListener::from_std(listener)?
        };
        let (alive, ended) = mpsc::channel(1);
        let accept = runtime.spawn(accept(listener, sdk, alive));
        Ok(Bridge { accept, ended })
    }

    /// Closes the public listener: no new connection is taken.
    pub(super) fn stop_accepting(&self) {
        self.accept.abort();
    }

    /// Returns once every connection has ended (after [`Bridge::stop_accepting`]).
    pub(super) async fn closed(&mut self) {
        while self.ended.recv().await.is_some() {}
    }
}

/// Takes connections until aborted, each served by a task of its own that holds a clone of
/// `alive`.
async fn accept(listener: TcpListener, sdk: SocketAddr, alive: mpsc::Sender<()>) {
    loop {
        match listener.accept().await {
            Ok((client, _)) => {
                let alive = alive.clone();
                tokio::spawn(async move {
                    let _alive = alive;
                    // A connection that fails ends alone; there is nobody to tell.
                    let _ = serve(client, sdk).await;
                });
            }
            // Out of descriptors, or a connection reset before it was taken: try again soon.
            Err(_) => tokio::time::sleep(Duration::from_millis(100)).await,
        }
    }
}

/// Relays one client's connection to the SDK's server, renaming the subprotocol if needed.
async fn serve(mut client: TcpStream, sdk: SocketAddr) -> io::Result<()> {
    client.set_nodelay(true)?;
    let mut request = Vec::new();
    let head = match read_head_in_time(&mut client, &mut request).await? {
        Head::Complete(end) => end,
        Head::TooLarge => return client.write_all(TOO_LARGE).await,
    };
    let renamed = offers_only_the_old_name(&request[..head])
        .then(|| rename(&request[..head], OLD_NAME, SDK_V1));
    let mut server = TcpStream::connect(sdk).await?;
    server.set_nodelay(true)?;
    server
        .write_all(renamed.as_deref().unwrap_or(&request[..head]))
        .await?;
    server.write_all(&request[head..]).await?;
    if renamed.is_some() {
        let mut answer = Vec::new();
        let Head::Complete(head) = read_head_in_time(&mut server, &mut answer).await? else {
            return Ok(());
        };
        client
            .write_all(&rename(&answer[..head], SDK_V1, OLD_NAME))
            .await?;
        client.write_all(&answer[head..]).await?;
    }
    relay(client, server).await;
    Ok(())
}

/// Copies bytes both ways until the SDK's side ends. A client's end is passed on to the SDK,
/// which then ends its side.
async fn relay(mut client: TcpStream, mut server: TcpStream) {
    let (mut client_read, mut client_write) = client.split();
    let (mut server_read, mut server_write) = server.split();
    let up = async {
        let _ = tokio::io::copy(&mut client_read, &mut server_write).await;
        let _ = server_write.shutdown().await;
        std::future::pending::<()>().await
    };
    let down = async {
        let _ = tokio::io::copy(&mut server_read, &mut client_write).await;
        let _ = client_write.shutdown().await;
    };
    tokio::select! {
        () = down => {}
        () = up => {}
    }
}

/// How reading an HTTP head ended.
#[derive(Debug, PartialEq)]
enum Head {
    /// The head is the buffer's first this many bytes; what follows was sent after it.
    Complete(usize),
    /// No end of head within [`HEAD_LIMIT`] bytes.
    TooLarge,
}

/// [`read_head`] within [`HEAD_TIMEOUT`]; a peer too slow is an error.
async fn read_head_in_time(
    stream: &mut (impl AsyncRead + Unpin),
    buf: &mut Vec<u8>,
) -> io::Result<Head> {
    tokio::time::timeout(HEAD_TIMEOUT, read_head(stream, buf))
        .await
        .unwrap_or_else(|_| Err(io::ErrorKind::TimedOut.into()))
}

/// Reads into `buf` until it holds an HTTP head (up to its blank line) or [`HEAD_LIMIT`] bytes;
/// a stream that ends first is an error.
async fn read_head(stream: &mut (impl AsyncRead + Unpin), buf: &mut Vec<u8>) -> io::Result<Head> {
    let mut chunk = [0; 4096];
    loop {
        if let Some(end) = head_end(buf) {
            return Ok(Head::Complete(end));
        }
        if buf.len() >= HEAD_LIMIT {
            return Ok(Head::TooLarge);
        }
        let room = chunk.len().min(HEAD_LIMIT - buf.len());
        let n = stream.read(&mut chunk[..room]).await?;
        if n == 0 {
            return Err(io::ErrorKind::UnexpectedEof.into());
        }
        buf.extend_from_slice(&chunk[..n]);
    }
}

/// Where the head in `buf` ends: just after its first blank line.
fn head_end(buf: &[u8]) -> Option<usize> {
    buf.windows(4).position(|w| w == b"\r\n\r\n").map(|i| i + 4)
}

/// The value of `line` if it is a `Sec-WebSocket-Protocol` header.
fn protocol_value(line: &[u8]) -> Option<&[u8]> {
    let colon = line.iter().position(|&b| b == b':')?;
    let (name, value) = (&line[..colon], &line[colon + 1..]);
    name.trim_ascii()
        .eq_ignore_ascii_case(PROTOCOL_HEADER)
        .then_some(value)
}

/// The subprotocols a header value lists, comma-separated.
fn tokens(value: &[u8]) -> impl Iterator<Item = &[u8]> {
    value
        .split(|&b| b == b',')
        .map(<[u8]>::trim_ascii)
        .filter(|t| !t.is_empty())
}

/// Whether a request head offers [`OLD_NAME`] and none of [`SDK_NAMES`].
fn offers_only_the_old_name(head: &[u8]) -> bool {
    let offered: Vec<&[u8]> = head
        .split(|&b| b == b'\n')
        .filter_map(protocol_value)
        .flat_map(tokens)
        .collect();
    offered.contains(&OLD_NAME.as_bytes())
        && !SDK_NAMES.iter().any(|n| offered.contains(&n.as_bytes()))
}

/// `head` with subprotocol `from` renamed `to` in every `Sec-WebSocket-Protocol` header that
/// lists it; every other line is left as it was.
fn rename(head: &[u8], from: &str, to: &str) -> Vec<u8> {
    let mut out = Vec::with_capacity(head.len() + to.len());
    for line in head.split_inclusive(|&b| b == b'\n') {
        match protocol_value(line) {
            Some(value) if tokens(value).any(|t| t == from.as_bytes()) => {
                let renamed: Vec<&[u8]> = tokens(value)
                    .map(|t| {
                        if t == from.as_bytes() {
                            to.as_bytes()
                        } else {
                            t
                        }
                    })
                    .collect();
                out.extend_from_slice(b"Sec-WebSocket-Protocol: ");
                out.extend_from_slice(&renamed.join(&b", "[..]));
                out.extend_from_slice(b"\r\n");
            }
            _ => out.extend_from_slice(line),
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn request(protocols: &[&str]) -> Vec<u8> {
        let mut head = b"GET / HTTP/1.1\r\nHost: localhost\r\nUpgrade: websocket\r\n".to_vec();
        for p in protocols {
            head.extend_from_slice(format!("sec-websocket-protocol: {p}\r\n").as_bytes());
        }
        head.extend_from_slice(b"Sec-WebSocket-Version: 13\r\n\r\n");
        head
    }

    #[test]
    fn only_a_request_offering_the_old_name_alone_is_renamed() {
        assert!(offers_only_the_old_name(&request(&[OLD_NAME])));
        assert!(offers_only_the_old_name(&request(&["x.y", OLD_NAME])));
        assert!(offers_only_the_old_name(&request(&[
            " x ,foxglove.websocket.v1 "
        ])));
        assert!(!offers_only_the_old_name(&request(&[
            "foxglove.websocket.v1, foxglove.sdk.v1"
        ])));
        assert!(!offers_only_the_old_name(&request(&[
            OLD_NAME,
            "foxglove.sdk.v1.1"
        ])));
        assert!(!offers_only_the_old_name(&request(&["foxglove.sdk.v1"])));
        assert!(!offers_only_the_old_name(&request(&[
            "foxglove.websocket.v10"
        ])));
        assert!(!offers_only_the_old_name(&request(&[])));
        assert!(!offers_only_the_old_name(b"\xff\xfe: \r\n:\r\n\r\n"));
    }

    #[test]
    fn renaming_touches_the_protocol_header_alone() {
        let renamed = rename(&request(&["x.y, foxglove.websocket.v1"]), OLD_NAME, SDK_V1);
        let expected = b"GET / HTTP/1.1\r\nHost: localhost\r\nUpgrade: websocket\r\n\
            Sec-WebSocket-Protocol: x.y, foxglove.sdk.v1\r\nSec-WebSocket-Version: 13\r\n\r\n";
        assert_eq!(
            String::from_utf8_lossy(&renamed),
            String::from_utf8_lossy(expected)
        );
        let answer =
            b"HTTP/1.1 101 Switching Protocols\r\nsec-websocket-protocol: foxglove.sdk.v1\r\n\r\n";
        assert_eq!(
            rename(answer, SDK_V1, OLD_NAME),
            b"HTTP/1.1 101 Switching Protocols\r\nSec-WebSocket-Protocol: foxglove.websocket.v1\r\n\r\n"
        );
        let other = request(&["foxglove.sdk.v1.1"]);
        assert_eq!(rename(&other, SDK_V1, OLD_NAME), other);
    }

    #[test]
    fn a_head_is_read_to_its_blank_line_and_no_further_than_the_limit() {
        let rt = tokio::runtime::Builder::new_current_thread()
            .build()
            .unwrap();
        let read = |bytes: Vec<u8>| {
            let mut buf = Vec::new();
            let head = rt.block_on(read_head(&mut &bytes[..], &mut buf));
            (head.map_err(|e| e.kind()), buf.len())
        };
        let mut pipelined = request(&[OLD_NAME]);
        let len = pipelined.len();
        pipelined.extend_from_slice(b"\x81\x00");
        assert_eq!(read(pipelined), (Ok(Head::Complete(len)), len + 2));
        let endless = vec![b'a'; 3 * HEAD_LIMIT];
        assert_eq!(read(endless), (Ok(Head::TooLarge), HEAD_LIMIT));
        let cut = b"GET / HTTP/1.1\r\nHost".to_vec();
        assert_eq!(read(cut), (Err(io::ErrorKind::UnexpectedEof), 20));
    }
}
