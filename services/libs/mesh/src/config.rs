//! How a service joins the mesh.

use crate::{MeshError, zerr};
use serde::Deserialize;
use std::path::PathBuf;

/// Zenoh role of the session.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// A peer: connects directly to other peers (loopback, one LAN).
    #[default]
    Peer,
    /// A client of one or more routers (remote sites, locked-down deployments).
    Client,
    /// A router (the `mate router` service).
    Router,
}

impl std::str::FromStr for Mode {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "peer" => Ok(Mode::Peer),
            "client" => Ok(Mode::Client),
            "router" => Ok(Mode::Router),
            _ => Err(format!("unknown mode `{s}` (peer, client, router)")),
        }
    }
}

/// Session settings shared by every service (`[mesh]` in a service's TOML config).
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MeshConfig {
    /// Zenoh mode.
    #[serde(default)]
    pub mode: Mode,
    /// Endpoints to connect to, e.g. `tcp/127.0.0.1:7447`.
    #[serde(default)]
    pub connect: Vec<String>,
    /// Endpoints to listen on, e.g. `tcp/127.0.0.1:7447` (`tcp/127.0.0.1:0` picks a port).
    #[serde(default)]
    pub listen: Vec<String>,
    /// Multicast scouting on the LAN (off by default: connect explicitly).
    #[serde(default)]
    pub scouting: bool,
    /// A Zenoh JSON5 config file applied first (TLS, access control, tuning).
    #[serde(default)]
    pub zenoh_config: Option<PathBuf>,
    /// `KEY:VALUE` overrides applied last, VALUE in JSON5 (as `zenohd --cfg`).
    #[serde(default)]
    pub cfg: Vec<String>,
}

impl MeshConfig {
    /// The embedded default: one peer with no network endpoints and no scouting. Every service of
    /// a `mate up` process shares this one session.
    pub fn embedded() -> Self {
        Self::default()
    }

    /// A loopback peer listening on `listen` and connecting to `connect`.
    pub fn loopback(listen: &[&str], connect: &[&str]) -> Self {
        Self {
            listen: listen.iter().map(|s| (*s).to_owned()).collect(),
            connect: connect.iter().map(|s| (*s).to_owned()).collect(),
            ..Self::default()
        }
    }

    /// The Zenoh configuration these settings describe.
    pub fn zenoh_config(&self) -> Result<zenoh::Config, MeshError> {
        let mut config = match &self.zenoh_config {
            Some(path) => zenoh::Config::from_file(path).map_err(zerr("read zenoh config"))?,
            None => zenoh::Config::default(),
        };
        let mode = match self.mode {
            Mode::Peer => "\"peer\"",
            Mode::Client => "\"client\"",
            Mode::Router => "\"router\"",
        };
        let set = |config: &mut zenoh::Config, key: &str, value: String| {
            config
                .insert_json5(key, &value)
                .map_err(|e| MeshError::Zenoh {
                    what: "set zenoh config",
                    message: format!("{key}: {e}"),
                })
        };
        set(&mut config, "mode", mode.to_owned())?;
        set(
            &mut config,
            "scouting/multicast/enabled",
            self.scouting.to_string(),
        )?;
        // Camera frames are ~100 KB: the default TX queue (2 batches per priority) dropped ~1.5 %
        // of them at light load on these machines; 16 gave no loss (shared/facts.md).
        set(
            &mut config,
            "transport/link/tx/queue/size/data",
            "16".to_owned(),
        )?;
        // The embedded session (nothing to connect to, nothing to listen on) opens no socket. A
        // networked peer without explicit endpoints keeps Zenoh's default listener so that gossip
        // can connect the peers of a session to each other (peers do not route for others).
        let embedded = self.listen.is_empty() && self.connect.is_empty() && self.mode == Mode::Peer;
        if !self.listen.is_empty() || embedded {
            set(&mut config, "listen/endpoints", json_list(&self.listen))?;
        }
        if !self.connect.is_empty() {
            set(&mut config, "connect/endpoints", json_list(&self.connect))?;
        }
        for entry in &self.cfg {
            let (key, value) = entry.split_once(':').ok_or_else(|| MeshError::Zenoh {
                what: "parse --cfg",
                message: format!("`{entry}` is not KEY:VALUE"),
            })?;
            set(&mut config, key, value.to_owned())?;
        }
        Ok(config)
    }

    /// Opens a Zenoh session with these settings.
    pub async fn open(&self) -> Result<zenoh::Session, MeshError> {
        zenoh::open(self.zenoh_config()?)
            .await
            .map_err(zerr("open session"))
    }
}

fn json_list(items: &[String]) -> String {
    let quoted: Vec<String> = items.iter().map(|s| format!("{s:?}")).collect();
    format!("[{}]", quoted.join(","))
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn overrides_apply_and_bad_ones_are_named() {
        let mut cfg = MeshConfig::loopback(&["tcp/127.0.0.1:0"], &[]);
        cfg.cfg.push("transport/link/tx/queue/size/data:8".into());
        assert!(cfg.zenoh_config().is_ok());
        cfg.cfg.push("no-colon".into());
        assert!(
            cfg.zenoh_config()
                .unwrap_err()
                .to_string()
                .contains("no-colon")
        );
        assert_eq!("client".parse::<Mode>().unwrap(), Mode::Client);
        assert!("boss".parse::<Mode>().is_err());
    }
}
