//! One process's Zenoh session: a peer (no router), multicast scouting off, explicit endpoints,
//! gossip on so that peers that connect to one endpoint find each other and mesh, and timeouts
//! set for a fast start and a clean end.
//!
//! Why these settings (Zenoh 1.10's behaviour): since 1.9 peers do not relay for each other, so
//! every pair of processes needs its own link, which gossip makes; `scouting/delay` (500 ms by
//! default) is how long an open waits for scouted peers; `open_timeout` (10 s by default) is
//! how long a close can wait on a dial in progress.

use std::path::PathBuf;

pub use zenoh::Session;
use zenoh::{Config, Wait};

use super::ZenohError;

/// A Zenoh endpoint such as `tcp/127.0.0.1:7447` or `tls/10.0.0.1:7447`.
pub type Endpoint = String;

/// How long an open waits for the peers that gossip announced (ms).
const SCOUTING_DELAY_MS: u64 = 100;
/// How long opening or accepting one link may take (ms).
const LINK_TIMEOUT_MS: u64 = 3_000;
/// How long a session keeps trying its connect endpoints before the open fails (ms).
const CONNECT_TIMEOUT_MS: u64 = 10_000;

/// The certificates of a fleet that does not trust its network: every peer presents its own
/// certificate and checks the other's against the fleet's CA (mutual TLS), so a process without a
/// certificate the CA signed can neither join nor inject.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TlsFiles {
    /// The fleet's CA certificate (PEM).
    pub ca: PathBuf,
    /// This host's certificate (PEM), signed by the CA.
    pub certificate: PathBuf,
    /// This host's private key (PEM).
    pub private_key: PathBuf,
}

/// Where a session listens and whom it connects to.
#[derive(Clone, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct SessionOptions {
    /// Endpoints to listen on (a robot's peers connect there). `tcp/ADDR:0` takes a free port.
    pub listen: Vec<Endpoint>,
    /// Endpoints to connect to (the world's).
    pub connect: Vec<Endpoint>,
    /// Mutual TLS; endpoints must then be `tls/…`.
    pub tls: Option<TlsFiles>,
}

/// Opens a peer session with `options`.
pub fn open(options: &SessionOptions) -> Result<Session, ZenohError> {
    let config = config(options)?;
    zenoh::open(config)
        .wait()
        .map_err(|e| ZenohError::Open(e.to_string()))
}

/// Lets Zenoh log to stderr as `RUST_LOG` says (e.g. `RUST_LOG=zenoh=debug`), and not at all
/// without it. Never to stdout: a robot's and the world's stdout carry what they tell the
/// launcher.
pub fn logs_from_env() {
    let Ok(filter) = tracing_subscriber::EnvFilter::try_from_default_env() else {
        return;
    };
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(false)
        .try_init();
}

/// Closes `session`, flushing what it still has to send; a failure to close leaves nothing to
/// do but exit.
pub fn close(session: &Session) {
    let _ = session.close().wait();
}

/// The session's configuration.
fn config(options: &SessionOptions) -> Result<Config, ZenohError> {
    let mut config = Config::default();
    let mut set = |key: &str, value: String| {
        config
            .insert_json5(key, &value)
            .map_err(|e| ZenohError::Config {
                key: key.to_string(),
                reason: e.to_string(),
            })
    };
    let list = |endpoints: &[Endpoint]| {
        serde_json::to_string(endpoints).expect("a list of strings serializes")
    };
    set("mode", "\"peer\"".into())?;
    set("listen/endpoints", list(&options.listen))?;
    set("connect/endpoints", list(&options.connect))?;
    set("connect/timeout_ms", CONNECT_TIMEOUT_MS.to_string())?;
    set("connect/exit_on_failure", "true".into())?;
    set("scouting/multicast/enabled", "false".into())?;
    set("scouting/gossip/enabled", "true".into())?;
    // One side of each pair dials, not both: two links opened at once between two peers make
    // one of them be closed, and under TLS that cost packets.
    set(
        "scouting/gossip/autoconnect_strategy",
        "{ peer: { to_router: \"always\", to_peer: \"greater-zid\" } }".into(),
    )?;
    set("scouting/delay", SCOUTING_DELAY_MS.to_string())?;
    set(
        "transport/unicast/open_timeout",
        LINK_TIMEOUT_MS.to_string(),
    )?;
    set(
        "transport/unicast/accept_timeout",
        LINK_TIMEOUT_MS.to_string(),
    )?;
    if let Some(tls) = &options.tls {
        let path = |p: &PathBuf| serde_json::to_string(&p.to_string_lossy()).expect("a string");
        set("transport/link/tls/root_ca_certificate", path(&tls.ca))?;
        set(
            "transport/link/tls/listen_certificate",
            path(&tls.certificate),
        )?;
        set(
            "transport/link/tls/listen_private_key",
            path(&tls.private_key),
        )?;
        set(
            "transport/link/tls/connect_certificate",
            path(&tls.certificate),
        )?;
        set(
            "transport/link/tls/connect_private_key",
            path(&tls.private_key),
        )?;
        set("transport/link/tls/enable_mtls", "true".into())?;
        // Robots are named by their certificates, not by the addresses they have on a network.
        set("transport/link/tls/verify_name_on_connect", "false".into())?;
        set("transport/link/protocols", "[\"quic\"]".into())?;
    } else {
        set("transport/link/protocols", "[\"tcp\"]".into())?;
    }
    Ok(config)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_session_is_configured_as_a_peer_with_only_the_given_endpoints() {
        let options = SessionOptions {
            listen: vec!["tcp/127.0.0.1:0".into()],
            connect: vec!["tcp/127.0.0.1:7447".into()],
            tls: None,
        };
        let config = config(&options).unwrap();
        assert_eq!(config.get_json("mode").unwrap(), "\"peer\"");
        assert_eq!(
            config.get_json("scouting/multicast/enabled").unwrap(),
            "false"
        );
        assert_eq!(
            config.get_json("connect/endpoints").unwrap(),
            "[\"tcp/127.0.0.1:7447\"]"
        );
        let bad = SessionOptions {
            connect: vec!["nonsense".into()],
            ..options
        };
        assert!(matches!(
            config_error(&bad),
            Some(ZenohError::Config { .. })
        ));
    }

    fn config_error(options: &SessionOptions) -> Option<ZenohError> {
        config(options).err()
    }
}
