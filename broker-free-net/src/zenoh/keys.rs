//! The key expressions of one run, all under `corral/<run>/`, so that two runs on one network
//! never hear each other.
//!
//! | key | what | who puts → who hears |
//! | --- | --- | --- |
//! | `tick` | the tick's localization ([`super::wire::TickMsg`]) | world → every robot |
//! | `control/<id>` | robot id's answer ([`crate::message::ControlMsg`]) | robot → world |
//! | `peer/<id>` | robot id's packet ([`crate::message::Packet`]) | robot → the robots that hear it |
//! | `hello/<id>`, `hello/world` | queryables of the start-up handshake | |
//! | `alive/<id>` | liveliness: robot id's process has a session | |
//! | `ready/<id>` | liveliness: robot id has finished its handshake | |

use super::ZenohError;
use crate::message::RobotId;
use crate::run_name::invalid_run_name;

/// A run's key expressions.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RunKeys {
    prefix: String,
}

impl RunKeys {
    /// The keys of run `run` (a name [`invalid_run_name`] accepts: no key-expression operator
    /// can get in).
    pub fn new(run: &str) -> Result<RunKeys, ZenohError> {
        if let Some(reason) = invalid_run_name(run) {
            return Err(ZenohError::InvalidRunName {
                name: run.to_string(),
                reason,
            });
        }
        Ok(RunKeys {
            prefix: format!("corral/{run}"),
        })
    }

    /// `corral/<run>/<what>`.
    pub fn key(&self, what: &str) -> String {
        format!("{}/{what}", self.prefix)
    }

    /// `corral/<run>/<kind>/<id>`.
    pub fn of(&self, kind: &str, id: RobotId) -> String {
        format!("{}/{kind}/{id}", self.prefix)
    }

    /// `corral/<run>/<kind>/*`: every robot's key of that kind.
    pub fn all(&self, kind: &str) -> String {
        format!("{}/{kind}/*", self.prefix)
    }

    /// The robot id that ends `key` if it is `corral/<run>/<kind>/<id>` with a number in
    /// range of a `robots`-robot run.
    pub fn id_in(&self, kind: &str, key: &str, robots: usize) -> Option<RobotId> {
        let rest = key.strip_prefix(&self.prefix)?.strip_prefix('/')?;
        let id: RobotId = rest.strip_prefix(kind)?.strip_prefix('/')?.parse().ok()?;
        ((id as usize) < robots).then_some(id)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_live_under_the_run_and_name_their_robot() {
        let keys = RunKeys::new("r1f-2a").unwrap();
        assert_eq!(keys.of("peer", 7), "corral/r1f-2a/peer/7");
        assert_eq!(keys.all("peer"), "corral/r1f-2a/peer/*");
        assert_eq!(keys.id_in("peer", "corral/r1f-2a/peer/7", 8), Some(7));
        for stranger in [
            "corral/r1f-2a/peer/8",
            "corral/r1f-2a/peer/-1",
            "corral/r1f-2a/peer/x",
            "corral/other/peer/1",
            "corral/r1f-2a/control/1",
            "corral/r1f-2a/peer/1/2",
        ] {
            assert_eq!(keys.id_in("peer", stranger, 8), None, "{stranger}");
        }
        for bad in ["", "a/b", "a*", "A", "$x", &"x".repeat(25)] {
            assert!(RunKeys::new(bad).is_err(), "{bad:?}");
        }
    }
}
