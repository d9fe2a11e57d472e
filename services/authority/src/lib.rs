//! The physics authority: the clock of the mesh and the only writer of world state.
//!
//! [`run`] owns the [`mate_world::World`] of the session. Between episodes it answers the control
//! plane (claims, leave, scene, clock sync, episode control). During an episode it ticks: for each
//! tick it gathers every active robot's command aimed at that tick ([`inbox`]), applies them, steps
//! the physics, and publishes robot states, world state, events and finally the tick itself. Three
//! pacing modes: `realtime` (wall clock, late commands held), `lockstep` (each tick waits, bounded,
//! for every active robot's command: the same inputs give bit-identical episodes) and `batch` (as
//! fast as possible).

pub mod claims;
pub mod collection;
mod control;
mod episode;
pub mod inbox;
pub mod names;
pub mod replay;

use mate_mesh::{MeshConfig, MeshError, Shutdown};
use mate_proto::v1;
use serde::Deserialize;
use std::time::Duration;

/// Authority settings: what `mate authority --config FILE` parses ([`mate_mesh::load_toml`],
/// `deploy/config/authority.toml`); unknown keys are refused, missing ones keep their default.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AuthorityConfig {
    /// Session id.
    pub session: String,
    /// Instance id (liveliness token).
    pub id: String,
    /// Scene loaded at start-up (a file stem under `sim-scenes/` or a path).
    pub task: String,
    /// Control period (s); default [`mate_proto::DEFAULT_PERIOD_SECS`] (50 Hz).
    pub period_secs: f64,
    /// Longest a lockstep tick waits for the commands aimed at it (s).
    pub lockstep_timeout_secs: f64,
    /// A robot without a fresh command for longer than this goes into safe hold (s).
    pub stale_limit_secs: f64,
    /// How much of what it published the authority keeps for gap repair (s).
    pub history_secs: f64,
    /// At most this many bytes of it ([`mate_mesh::History::DEFAULT_MAX_BYTES`] by default):
    /// the oldest ticks go first.
    pub history_max_bytes: u64,
    /// A claim whose gateway shows no sign (command, liveliness token, rejoin) for this long is
    /// dropped and its robot freed (s).
    pub claim_lease_secs: f64,
    /// Serve `/livez` and `/readyz` here (e.g. `0.0.0.0:8081`; [`mate_mesh::health`]); `None`
    /// (the default): no health endpoint.
    pub health_listen: Option<String>,
    /// How to join the mesh (`[mesh]`): the caller opens the session `run` takes from it.
    pub mesh: MeshConfig,
}

impl Default for AuthorityConfig {
    fn default() -> Self {
        Self {
            session: "default".into(),
            id: "authority".into(),
            task: "open-floor".into(),
            period_secs: mate_proto::DEFAULT_PERIOD_SECS,
            lockstep_timeout_secs: 1.0,
            stale_limit_secs: 0.25,
            history_secs: 30.0,
            history_max_bytes: mate_mesh::History::DEFAULT_MAX_BYTES as u64,
            claim_lease_secs: claims::DEFAULT_LEASE.as_secs_f64(),
            health_listen: None,
            mesh: MeshConfig::default(),
        }
    }
}

/// Why the authority stopped or refused to start.
#[derive(Debug, thiserror::Error)]
pub enum AuthorityError {
    /// A Zenoh operation failed.
    #[error("mesh failure")]
    Mesh(#[from] MeshError),
    /// The world could not be built.
    #[error("cannot build the world")]
    World(#[from] mate_world::WorldError),
    /// A key could not be built.
    #[error("bad key")]
    Key(#[from] mate_keyspace::KeyError),
    /// A setting is out of range.
    #[error("invalid setting: {0}")]
    Config(String),
    /// A task of the authority panicked: the process should end and be restarted clean.
    #[error("a task of the authority panicked")]
    Panicked(#[from] mate_mesh::panic::Panicked),
    /// The health endpoint could not start.
    #[error("health endpoint")]
    Health(#[from] mate_mesh::health::HealthError),
}

impl AuthorityConfig {
    fn validate(&self) -> Result<(), AuthorityError> {
        let positive = |name: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(AuthorityError::Config(format!("{name} must be positive")))
            }
        };
        positive("period_secs", self.period_secs)?;
        positive("lockstep_timeout_secs", self.lockstep_timeout_secs)?;
        positive("stale_limit_secs", self.stale_limit_secs)?;
        positive("history_secs", self.history_secs)?;
        positive("claim_lease_secs", self.claim_lease_secs)?;
        if self.claim_lease_secs <= self.stale_limit_secs {
            return Err(AuthorityError::Config(
                "claim_lease_secs must be longer than stale_limit_secs".into(),
            ));
        }
        if self.stale_limit_secs > 0.25 {
            return Err(AuthorityError::Config(
                "stale_limit_secs must be at most 0.25 (the safety bound)".into(),
            ));
        }
        Ok(())
    }

    fn period(&self) -> Duration {
        Duration::from_secs_f64(self.period_secs)
    }
}

/// Runs the authority on `session` until `shutdown`. An episode in progress is ended (stopped)
/// and its end event published before returning. A panic in any of its tasks (tick loop,
/// control plane, leases) ends the others and is returned as [`AuthorityError::Panicked`], so
/// that the process exits with a non-zero status instead of living on half dead.
pub async fn run(
    config: AuthorityConfig,
    session: mate_mesh::Session,
    shutdown: Shutdown,
) -> Result<(), AuthorityError> {
    config.validate()?;
    let (health, health_server) =
        mate_mesh::health::start("authority", config.health_listen.as_deref(), &shutdown).await?;
    if let Some(server) = &health_server {
        tracing::info!("health endpoint on {}", server.url());
    }
    let keys = mate_keyspace::Keys::new(&config.session)?;
    let world = mate_world::open_world(&config.task, 0)?;
    let (control_tx, control_rx) = tokio::sync::mpsc::channel(16);
    let shared = control::Shared::new(&config, world.as_ref());
    let control = control::Control::declare(&session, &keys, shared.clone(), control_tx).await?;
    let mut ticker =
        episode::Ticker::declare(&session, &keys, &config, world, shared.clone(), control_rx)
            .await?;
    let _alive =
        mate_mesh::declare_alive(&session, &keys, mate_keyspace::Role::Authority, &config.id)
            .await?;
    // Its queryables and its liveliness token are declared: peers can claim and start.
    health.set_ready();
    tracing::info!(session = %config.session, task = %config.task, "authority ready");
    let tick_shutdown = shutdown.clone();
    let tick_loop = tokio::spawn(async move { ticker.run(tick_shutdown, health).await });
    let others = vec![
        (
            "control plane",
            tokio::spawn(control.serve(shutdown.clone())),
        ),
        (
            "claim leases",
            tokio::spawn(control::keep_leases(
                session.clone(),
                keys.clone(),
                shared.clone(),
                shutdown.clone(),
            )),
        ),
    ];
    supervise(tick_loop, others, shutdown).await
}

/// Waits for the tick loop and the `others` tasks: the first that ends (the tick loop returning,
/// any task panicking) triggers `shutdown` for the rest. Returns the tick loop's result, or the
/// first panic.
async fn supervise(
    mut tick_loop: tokio::task::JoinHandle<Result<(), AuthorityError>>,
    others: Vec<(&'static str, tokio::task::JoinHandle<()>)>,
    shutdown: Shutdown,
) -> Result<(), AuthorityError> {
    let panicked = |task: &str, err: tokio::task::JoinError| {
        let message = match err.try_into_panic() {
            Ok(payload) => mate_mesh::panic::panic_message(payload.as_ref()),
            Err(err) => err.to_string(),
        };
        tracing::error!(task, %message, "an authority task panicked");
        AuthorityError::Panicked(mate_mesh::panic::Panicked {
            thread: task.to_owned(),
            message,
        })
    };
    let (names, mut handles): (Vec<&'static str>, Vec<_>) = others.into_iter().unzip();
    let mut first_panic = None;
    let mut tick_result = None;
    let mut joined_other = None;
    {
        // The first of them to end, with which one it was.
        let any_other = futures_first(&mut handles);
        tokio::select! {
            joined = &mut tick_loop => {
                tick_result = Some(joined.map_err(|e| panicked("tick loop", e)).and_then(|r| r));
            }
            (i, joined) = any_other => {
                joined_other = Some(i);
                if let Err(err) = joined {
                    first_panic = Some(panicked(names[i], err));
                }
            }
        }
    }
    shutdown.trigger();
    let tick_result = match tick_result {
        Some(result) => result,
        None => tick_loop
            .await
            .map_err(|e| panicked("tick loop", e))
            .and_then(|r| r),
    };
    for (i, (name, handle)) in names.into_iter().zip(handles).enumerate() {
        if joined_other == Some(i) {
            // Joined by the select above already.
            continue;
        }
        if let Err(err) = handle.await
            && err.is_panic()
            && first_panic.is_none()
        {
            first_panic = Some(panicked(name, err));
        }
    }
    match first_panic {
        Some(err) => Err(err),
        None => tick_result,
    }
}

/// The first of `handles` to finish: its index and result.
async fn futures_first(
    handles: &mut [tokio::task::JoinHandle<()>],
) -> (usize, Result<(), tokio::task::JoinError>) {
    std::future::poll_fn(|cx| {
        for (i, handle) in handles.iter_mut().enumerate() {
            if let std::task::Poll::Ready(joined) = std::pin::Pin::new(handle).poll(cx) {
                return std::task::Poll::Ready((i, joined));
            }
        }
        std::task::Poll::Pending
    })
    .await
}

/// Maps the wire mode to the tick loop's pacing (unspecified = lockstep, the reproducible one:
/// [`mate_proto::domain::Pacing::from_wire`]).
pub fn mode_of(mode: i32) -> v1::TickMode {
    mate_proto::domain::Pacing::from_wire(mode).to_wire()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A panicked task once left the rest of the authority running, alive to its peers: now
    /// the others are shut down and the panic is the authority's result.
    #[tokio::test]
    async fn a_panicked_task_ends_the_authority_with_an_error() {
        let shutdown = Shutdown::new();
        let waits = shutdown.clone();
        let tick_loop = tokio::spawn(async move {
            waits.wait().await;
            Ok(())
        });
        let quiet = shutdown.clone();
        let others = vec![
            (
                "control plane",
                tokio::spawn(async move { quiet.wait().await }),
            ),
            (
                "claim leases",
                tokio::spawn(async { panic!("lease table corrupt") }),
            ),
        ];
        let result = tokio::time::timeout(
            Duration::from_secs(5),
            supervise(tick_loop, others, shutdown),
        )
        .await
        .expect("the others were shut down");
        match result {
            Err(AuthorityError::Panicked(p)) => {
                assert_eq!(
                    (p.thread.as_str(), p.message.as_str()),
                    ("claim leases", "lease table corrupt")
                );
            }
            other => panic!("expected the panic, got {other:?}"),
        }
        // No panic: the tick loop's own result.
        let shutdown = Shutdown::new();
        let tick_loop = tokio::spawn(async { Err(AuthorityError::Config("x".into())) });
        let waits = shutdown.clone();
        let others = vec![(
            "control plane",
            tokio::spawn(async move { waits.wait().await }),
        )];
        assert!(matches!(
            supervise(tick_loop, others, shutdown).await,
            Err(AuthorityError::Config(_))
        ));
    }
}
