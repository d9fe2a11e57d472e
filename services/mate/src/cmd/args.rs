//! What every subcommand shares: how a process joins the mesh, the pacing flag, config files,
//! logging, signals, and the one start-up sequence of a service.

use anyhow::Context;
use clap::Args;
use clap::builder::{PossibleValuesParser, TypedValueParser};
use mate_mesh::{MeshConfig, MeshOverrides, Mode, Session, Shutdown};
use mate_proto::domain::Pacing;
use serde::de::DeserializeOwned;
use std::future::Future;
use std::path::{Path, PathBuf};

/// How a process joins the mesh. Flags given here override a config file's `[mesh]` table.
#[derive(Args, Clone, Debug)]
pub struct MeshArgs {
    /// Session id [default: the config file's, else `default`].
    #[arg(long, global = true)]
    pub session: Option<String>,
    /// Zenoh mode: peer, client or router [default: the config file's, else peer].
    #[arg(long)]
    pub mode: Option<Mode>,
    /// Endpoint to connect to (repeatable), e.g. tcp/127.0.0.1:7447.
    #[arg(long)]
    pub connect: Vec<String>,
    /// Endpoint to listen on (repeatable), e.g. tcp/127.0.0.1:7447.
    #[arg(long)]
    pub listen: Vec<String>,
    /// Zenoh JSON5 configuration file (TLS, access control).
    #[arg(long)]
    pub zenoh_config: Option<PathBuf>,
    /// Zenoh config override KEY:VALUE (repeatable), VALUE in JSON5; appended to the config
    /// file's.
    #[arg(long)]
    pub cfg: Vec<String>,
}

impl MeshArgs {
    /// The session id: the flag's, else `default`.
    pub fn session(&self) -> String {
        self.session_or("default")
    }

    /// The session id: the flag's, else `configured`.
    pub fn session_or(&self, configured: &str) -> String {
        self.session
            .clone()
            .unwrap_or_else(|| configured.to_owned())
    }

    /// These flags over `base` (a config file's `[mesh]`): [`MeshConfig::overridden`].
    pub fn over(&self, base: MeshConfig) -> MeshConfig {
        base.overridden(MeshOverrides {
            mode: self.mode,
            connect: self.connect.clone(),
            listen: self.listen.clone(),
            zenoh_config: self.zenoh_config.clone(),
            cfg: self.cfg.clone(),
        })
    }

    /// The mesh these flags alone describe.
    pub fn config(&self) -> MeshConfig {
        self.over(MeshConfig::default())
    }

    /// Joins the mesh these flags describe.
    pub async fn open(&self) -> anyhow::Result<Session> {
        open(&self.config()).await
    }
}

/// Joins the mesh `config` describes.
pub async fn open(config: &MeshConfig) -> anyhow::Result<Session> {
    config.open().await.context("cannot join the mesh")
}

/// The `--pace` parser: the names of [`Pacing`], listed in `--help`.
pub fn pacing() -> impl TypedValueParser<Value = Pacing> {
    PossibleValuesParser::new(Pacing::ALL.map(Pacing::name)).try_map(|s| s.parse::<Pacing>())
}

/// A service's config: the TOML file's ([`mate_mesh::load_toml`], unknown keys refused), else
/// the defaults.
pub fn load_config<T: DeserializeOwned + Default>(path: Option<&Path>) -> anyhow::Result<T> {
    Ok(match path {
        Some(path) => mate_mesh::load_toml(path)?,
        None => T::default(),
    })
}

/// Logs to stderr at `default` level unless `MATE_LOG` says otherwise.
pub fn init_tracing(default: &str) {
    let filter = tracing_subscriber::EnvFilter::try_from_env("MATE_LOG")
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .try_init();
}

/// First Ctrl-C or SIGTERM drains; a second Ctrl-C aborts.
pub fn drain_on_signals(shutdown: Shutdown) {
    tokio::spawn(async move {
        #[cfg(unix)]
        let mut term =
            match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
                Ok(s) => s,
                Err(err) => {
                    tracing::warn!(error = %err, "no SIGTERM handler");
                    return;
                }
            };
        #[cfg(unix)]
        tokio::select! {
            _ = tokio::signal::ctrl_c() => {}
            _ = term.recv() => {}
        }
        #[cfg(not(unix))]
        let _ = tokio::signal::ctrl_c().await;
        tracing::info!("draining; press Ctrl-C again to abort");
        shutdown.trigger();
        let _ = tokio::signal::ctrl_c().await;
        std::process::exit(130);
    });
}

/// The one start-up sequence of service `what`: any panic ends the process (exit status 70,
/// [`mate_mesh::panic::exit_on_panic`]: a panicked task would otherwise leave a service that
/// still looks alive, so its supervisor restarts it clean), logs, the mesh, signal handling,
/// then `run` until it returns (on its own or once a signal has triggered the shutdown).
pub async fn serve<Fut, E>(
    what: &'static str,
    mesh: &MeshConfig,
    run: impl FnOnce(Session, Shutdown) -> Fut,
) -> anyhow::Result<()>
where
    Fut: Future<Output = Result<(), E>>,
    E: Into<anyhow::Error>,
{
    mate_mesh::panic::exit_on_panic(what);
    init_tracing("info");
    let session = open(mesh).await?;
    let shutdown = Shutdown::new();
    drain_on_signals(shutdown.clone());
    run(session, shutdown).await.map_err(Into::into)
}

/// Ticks in a scene's planned duration at the default period.
pub fn scene_ticks(task: &str) -> anyhow::Result<u64> {
    let scene = mate_scene::load_scene(task).with_context(|| format!("scene `{task}`"))?;
    Ok(mate_proto::ticks_in(
        scene.scene.duration_secs,
        mate_proto::DEFAULT_PERIOD_SECS,
    ))
}

/// `--task`: a scene name under the scene folder (or a path to a `.toml` scene file); an unknown
/// name is refused with the valid ones listed.
pub fn task(value: &str) -> Result<String, String> {
    if value.ends_with(".toml") {
        return Ok(value.to_owned());
    }
    let names = mate_scene::scene_names();
    if names.iter().any(|n| n == value) {
        return Ok(value.to_owned());
    }
    Err(format!(
        "unknown task `{value}`; the tasks in {} are: {} (`mate tasks` describes them)",
        mate_scene::scene_dir().display(),
        names.join(", ")
    ))
}

/// A duration flag in seconds: finite and not negative.
pub fn secs(value: &str) -> Result<f64, String> {
    match value.parse::<f64>() {
        Ok(secs) if secs.is_finite() && secs >= 0.0 => Ok(secs),
        _ => Err(format!(
            "`{value}` is not a number of seconds (finite, >= 0)"
        )),
    }
}

/// `--task` where empty means "the authority's".
pub fn task_or_empty(value: &str) -> Result<String, String> {
    if value.is_empty() {
        Ok(String::new())
    } else {
        task(value)
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn an_unknown_task_names_the_valid_ones() {
        let err = super::task("bottle-handof").unwrap_err();
        assert!(
            err.contains("bottle-handoff") && err.contains("push-hospital-bed"),
            "{err}"
        );
        assert_eq!(super::task("bottle-handoff").unwrap(), "bottle-handoff");
        assert_eq!(super::task_or_empty("").unwrap(), "");
    }

    #[test]
    fn seconds_are_finite_and_not_negative() {
        assert_eq!(super::secs("2.5").unwrap(), 2.5);
        for bad in ["-1", "inf", "NaN", "soon"] {
            assert!(super::secs(bad).is_err(), "{bad}");
        }
    }
}
