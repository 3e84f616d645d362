//! Runs over Zenoh, on one host or several: where the world listens, which robots join from
//! other hosts (`corral node`), and the certificates of a fleet that does not trust its network.
//!
//! | module | what |
//! | --- | --- |
//! | [`ids`] | robot id lists (`3,5,7..9`) |
//! | [`manifest`] | what the world tells a joining host, to refuse another scenario or seed |
//! | [`node`] | `corral node`: this host's robots of a run whose world is elsewhere |
//! | [`tls`] | `--tls-config FILE` |

pub mod ids;
pub mod manifest;
pub mod node;
pub mod tls;

use std::collections::BTreeSet;
use std::path::PathBuf;

use anyhow::{Context, bail};
use broker_free_net::zenoh::session::{Endpoint, SessionOptions, TlsFiles};

/// `corral run`'s options for `--transport zenoh`.
#[derive(clap::Args, Clone, Debug, Default)]
pub struct ZenohArgs {
    /// Zenoh: the world listens on ENDPOINT (e.g. tcp/10.0.0.1:7447; default a free loopback
    /// port), and this host's robots on the same address.
    #[arg(long, value_name = "ENDPOINT")]
    pub listen: Option<Endpoint>,
    /// Zenoh: robots IDS (e.g. 3,5,7..9) join from other hosts (`corral node`) instead of
    /// being started here; the run waits for them.
    #[arg(long, value_name = "IDS", value_parser = ids::parse_ids)]
    pub remote: Option<BTreeSet<u32>>,
    /// Zenoh: how long the run waits for its remote robots to join (s).
    #[arg(long, default_value_t = 120.0, value_name = "S", value_parser = positive_seconds)]
    pub join_timeout_s: f64,
    /// Zenoh: mutual TLS inside QUIC (quic/ endpoints) with the certificates FILE names (see
    /// docs/fleet.md); without it the traffic is open to anyone on the network.
    #[arg(long, value_name = "FILE")]
    pub tls_config: Option<PathBuf>,
}

impl ZenohArgs {
    /// Whether any option was given (they need `--transport zenoh`).
    pub fn any(&self) -> bool {
        self.listen.is_some() || self.remote.is_some() || self.tls_config.is_some()
    }

    /// The set-up these options describe.
    pub fn setup(&self) -> anyhow::Result<ZenohSetup> {
        let tls = self.tls_config.as_deref().map(tls::load).transpose()?;
        Ok(ZenohSetup {
            listen: self.listen.clone(),
            remote: self.remote.clone().unwrap_or_default(),
            join_timeout_s: self.join_timeout_s,
            tls,
        })
    }
}

/// Parses a time in seconds that must be positive and finite (a wait that can end).
pub fn positive_seconds(text: &str) -> Result<f64, String> {
    match text.parse::<f64>() {
        Ok(s) if s.is_finite() && s > 0.0 => Ok(s),
        _ => Err(format!("{text:?} is not a positive number of seconds")),
    }
}

/// How a run over Zenoh is laid out.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ZenohSetup {
    /// Where the world listens (default: a free loopback port).
    pub listen: Option<Endpoint>,
    /// Robots that join from other hosts.
    pub remote: BTreeSet<u32>,
    /// How long the world waits for the remote robots (s).
    pub join_timeout_s: f64,
    /// Mutual TLS.
    pub tls: Option<TlsFiles>,
}

/// The protocol of a session's endpoints: `quic` (TLS 1.3 inside QUIC) with certificates, else
/// `tcp`.
fn protocol(tls: &Option<TlsFiles>) -> &'static str {
    if tls.is_some() { "quic" } else { "tcp" }
}

/// `endpoint` with port 0: a listener on the same address, on a free port.
pub fn any_port(endpoint: &str) -> anyhow::Result<Endpoint> {
    let (address, _port) = endpoint
        .rsplit_once(':')
        .with_context(|| format!("{endpoint:?} is not an endpoint such as tcp/10.0.0.1:7447"))?;
    Ok(format!("{address}:0"))
}

/// Checks that `endpoint` is `PROTOCOL/ADDRESS:PORT` with the protocol the TLS choice implies.
pub fn check_endpoint(endpoint: &str, tls: &Option<TlsFiles>) -> anyhow::Result<()> {
    let want = protocol(tls);
    let Some((proto, rest)) = endpoint.split_once('/') else {
        bail!("{endpoint:?} is not an endpoint such as {want}/10.0.0.1:7447");
    };
    if proto == "tls" {
        bail!(
            "{endpoint:?}: Zenoh's tls/ links drop under load (docs/fleet.md, \"Why QUIC\"); \
             use quic/ endpoints, TLS 1.3 inside QUIC, with the same --tls-config"
        );
    }
    if proto != want {
        bail!(
            "{endpoint:?}: expected a {want}/ endpoint ({})",
            if tls.is_some() {
                "--tls-config is given"
            } else {
                "give --tls-config for quic/"
            }
        );
    }
    let port = rest.rsplit_once(':').map(|(_, p)| p.parse::<u16>());
    if !matches!(port, Some(Ok(_))) {
        bail!("{endpoint:?} has no port (e.g. {want}/10.0.0.1:7447)");
    }
    Ok(())
}

/// The sessions of a run laid out by `setup`: the world's (listening) and this host's robots'
/// (connecting to the world, listening on the same address at a free port, which gossip tells
/// the other peers).
pub fn sessions(setup: &ZenohSetup) -> anyhow::Result<(SessionOptions, SessionOptions)> {
    let listen = match &setup.listen {
        Some(endpoint) => endpoint.clone(),
        None => {
            // The port is free now; the world takes it a moment later (another process taking
            // it in between makes the world fail to listen, with that message). QUIC runs over
            // UDP, so its port is looked for among UDP's.
            let free = match setup.tls {
                Some(_) => std::net::UdpSocket::bind("127.0.0.1:0").and_then(|s| s.local_addr()),
                None => std::net::TcpListener::bind("127.0.0.1:0").and_then(|l| l.local_addr()),
            };
            let port = free
                .context("finding a free port for the world's Zenoh session")?
                .port();
            format!("{}/127.0.0.1:{port}", protocol(&setup.tls))
        }
    };
    check_endpoint(&listen, &setup.tls)?;
    let world = SessionOptions {
        listen: vec![listen.clone()],
        connect: Vec::new(),
        tls: setup.tls.clone(),
    };
    let robots = SessionOptions {
        listen: vec![any_port(&listen)?],
        connect: vec![listen],
        tls: setup.tls.clone(),
    };
    Ok((world, robots))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_robots_connect_to_the_world_and_listen_beside_it() {
        let setup = ZenohSetup {
            listen: Some("tcp/10.0.0.1:7447".into()),
            ..ZenohSetup::default()
        };
        let (world, robots) = sessions(&setup).unwrap();
        assert_eq!(world.listen, ["tcp/10.0.0.1:7447"]);
        assert_eq!(robots.connect, ["tcp/10.0.0.1:7447"]);
        assert_eq!(robots.listen, ["tcp/10.0.0.1:0"]);
        let (local, _) = sessions(&ZenohSetup::default()).unwrap();
        assert!(local.listen[0].starts_with("tcp/127.0.0.1:"));
        for bad in [
            "10.0.0.1:7447",
            "udp/10.0.0.1:7447",
            "tcp/10.0.0.1",
            "tls/10.0.0.1:1",
            "quic/10.0.0.1:1",
        ] {
            assert!(check_endpoint(bad, &None).is_err(), "{bad}");
        }
        let tls = Some(TlsFiles {
            ca: "ca.pem".into(),
            certificate: "host.pem".into(),
            private_key: "host.key".into(),
        });
        assert!(check_endpoint("quic/10.0.0.1:7447", &tls).is_ok());
        let refused = check_endpoint("tls/10.0.0.1:7447", &tls).unwrap_err();
        assert!(refused.to_string().contains("use quic/"), "{refused}");
        let (secure, robots) = sessions(&ZenohSetup {
            tls: tls.clone(),
            ..ZenohSetup::default()
        })
        .unwrap();
        assert!(secure.listen[0].starts_with("quic/127.0.0.1:"));
        assert_eq!(robots.connect, secure.listen);
    }

    #[test]
    fn a_wait_is_a_positive_finite_number_of_seconds() {
        assert_eq!(positive_seconds("2.5"), Ok(2.5));
        for bad in ["0", "-1", "inf", "NaN", "soon"] {
            assert!(positive_seconds(bad).is_err(), "{bad}");
        }
    }
}
