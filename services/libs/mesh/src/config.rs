//! How a service joins the mesh, and how a service's TOML config file is read.

use crate::{MeshError, zerr};
use serde::Deserialize;
use serde::de::DeserializeOwned;
use std::path::{Path, PathBuf};

/// Why a service's config file cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file cannot be read.
    #[error("cannot read config {path}")]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// The file is not TOML of the service's config type (an unknown key, a wrong type, a bad
    /// value); the source names the key and its line.
    #[error("invalid config {path}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// What serde refused, and where.
        #[source]
        source: toml::de::Error,
    },
}

/// Reads the TOML file at `path` into a service's config type.
///
/// Every service config (`AuthorityConfig`, `GatewayConfig`, `RecorderConfig`,
/// `RendererConfig`, `EaisWorkerConfig`) is `#[serde(deny_unknown_fields, default)]`: a key the
/// service would not read is an error here, a key left out keeps its default. Values are not
/// range-checked here; each service's `run` does that.
pub fn load_toml<T: DeserializeOwned>(path: &Path) -> Result<T, ConfigError> {
    let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
        path: path.to_owned(),
        source,
    })?;
    toml::from_str(&text).map_err(|source| ConfigError::Parse {
        path: path.to_owned(),
        source,
    })
}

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

    /// These settings with command-line `flags` laid over them: each flag given replaces the
    /// file's value (endpoint lists as a whole, so `--connect` never adds to the file's peers),
    /// and `--cfg` entries come after the file's, so they win key by key.
    pub fn overridden(mut self, flags: MeshOverrides) -> Self {
        let MeshOverrides {
            mode,
            connect,
            listen,
            zenoh_config,
            cfg,
        } = flags;
        if let Some(mode) = mode {
            self.mode = mode;
        }
        if !connect.is_empty() {
            self.connect = connect;
        }
        if !listen.is_empty() {
            self.listen = listen;
        }
        if zenoh_config.is_some() {
            self.zenoh_config = zenoh_config;
        }
        self.cfg.extend(cfg);
        self
    }

    /// Opens a Zenoh session with these settings.
    pub async fn open(&self) -> Result<zenoh::Session, MeshError> {
        zenoh::open(self.zenoh_config()?)
            .await
            .map_err(zerr("open session"))
    }
}

/// The mesh flags a command line was given, to lay over a config file's `[mesh]`
/// ([`MeshConfig::overridden`]); `None` and empty lists mean "not given".
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MeshOverrides {
    /// `--mode`.
    pub mode: Option<Mode>,
    /// `--connect` (repeatable).
    pub connect: Vec<String>,
    /// `--listen` (repeatable).
    pub listen: Vec<String>,
    /// `--zenoh-config`.
    pub zenoh_config: Option<PathBuf>,
    /// `--cfg KEY:VALUE` (repeatable).
    pub cfg: Vec<String>,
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

    #[test]
    fn given_flags_replace_the_files_mesh_and_cfg_entries_come_last() {
        let file: MeshConfig = toml::from_str(
            "mode = \"client\"\nconnect = [\"tcp/a:7447\", \"tcp/b:7447\"]\ncfg = [\"k:1\"]",
        )
        .unwrap();
        assert_eq!(file.clone().overridden(MeshOverrides::default()), file);
        let merged = file.overridden(MeshOverrides {
            connect: vec!["tcp/c:7447".into()],
            cfg: vec!["k:2".into()],
            ..MeshOverrides::default()
        });
        assert_eq!(merged.mode, Mode::Client);
        assert_eq!(merged.connect, ["tcp/c:7447"]);
        assert_eq!(merged.cfg, ["k:1", "k:2"]);
    }

    #[test]
    fn an_unknown_key_in_a_config_file_is_refused_with_the_file_and_the_key() {
        let dir = std::env::temp_dir().join(format!("mate-mesh-config-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("mesh.toml");
        std::fs::write(
            &path,
            "mode = \"peer\"\nlisten_on = [\"tcp/127.0.0.1:0\"]\n",
        )
        .unwrap();
        let err = load_toml::<MeshConfig>(&path).unwrap_err();
        assert!(err.to_string().contains("mesh.toml"), "{err}");
        let reason = std::error::Error::source(&err).unwrap().to_string();
        assert!(reason.contains("unknown field `listen_on`"), "{reason}");
        assert!(matches!(
            load_toml::<MeshConfig>(&dir.join("absent.toml")),
            Err(ConfigError::Read { .. })
        ));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
