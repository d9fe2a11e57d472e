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
mod control;
mod episode;
pub mod inbox;

use mate_mesh::{MeshConfig, MeshError, Shutdown};
use mate_proto::v1;
use serde::Deserialize;
use std::time::Duration;

/// Authority settings (`mate authority --config authority.toml`).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AuthorityConfig {
    /// Session id.
    pub session: String,
    /// Instance id (liveliness token).
    pub id: String,
    /// Scene loaded at start-up (a file stem under `sim-scenes/` or a path).
    pub task: String,
    /// Control period (s): 0.02 is 50 Hz.
    pub period_secs: f64,
    /// Longest a lockstep tick waits for the commands aimed at it (s).
    pub lockstep_timeout_secs: f64,
    /// A robot without a fresh command for longer than this goes into safe hold (s).
    pub stale_limit_secs: f64,
    /// How much of what it published the authority keeps for gap repair (s).
    pub history_secs: f64,
    /// How to join the mesh.
    pub mesh: MeshConfig,
}

impl Default for AuthorityConfig {
    fn default() -> Self {
        Self {
            session: "default".into(),
            id: "authority".into(),
            task: "open-floor".into(),
            period_secs: 0.02,
            lockstep_timeout_secs: 1.0,
            stale_limit_secs: 0.25,
            history_secs: 30.0,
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
/// and its end event published before returning.
pub async fn run(
    config: AuthorityConfig,
    session: mate_mesh::Session,
    shutdown: Shutdown,
) -> Result<(), AuthorityError> {
    config.validate()?;
    let keys = mate_keyspace::Keys::new(&config.session)?;
    let world = mate_world::open_world(&config.task, 0)?;
    let (control_tx, control_rx) = tokio::sync::mpsc::channel(16);
    let shared = control::Shared::new(&config, world.as_ref());
    let control = control::Control::declare(&session, &keys, shared.clone(), control_tx).await?;
    let mut ticker =
        episode::Ticker::declare(&session, &keys, &config, world, shared, control_rx).await?;
    let _alive =
        mate_mesh::declare_alive(&session, &keys, mate_keyspace::Role::Authority, &config.id)
            .await?;
    tracing::info!(session = %config.session, task = %config.task, "authority ready");
    let control_task = tokio::spawn(control.serve(shutdown.clone()));
    let result = ticker.run(shutdown.clone()).await;
    shutdown.trigger();
    let _ = control_task.await;
    result
}

/// Maps the wire mode to the tick loop's pacing (unspecified = lockstep, the reproducible one).
pub fn mode_of(mode: i32) -> v1::TickMode {
    match v1::TickMode::try_from(mode) {
        Ok(v1::TickMode::Realtime) => v1::TickMode::Realtime,
        Ok(v1::TickMode::Batch) => v1::TickMode::Batch,
        _ => v1::TickMode::Lockstep,
    }
}
