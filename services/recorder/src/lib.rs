//! The recorder: every message of a session's episode into one MCAP file, with nothing lost.
//!
//! [`run`] subscribes to the whole session (`mate/v1/{s}/**`) and hands every sample to one named
//! writer thread ([`writer`]). An episode's file `{out}/{episode}.mcap` opens on its start event
//! (or on its first tick if the start was lost); every sample is written on the channel of its
//! key with log time = sim time. Gaps are found from the tick numbers (a tick is complete when its
//! tick, world state and every robot state are in) and repaired from the authority's history
//! (`control/history`): periodically, and in full at close. A recorder started while an episode
//! runs (a restart after a crash) opens `{episode}.r{n}.mcap` and backfills what the history still
//! holds; ticks the history had already dropped are looked up in the episode's earlier files
//! ([`verify::complete_ticks`]), and the recording is complete when every tick is in one of the
//! files. At close the manifest (metadata `mate.episode`, `mate.scene`) and the scene file are
//! written and `EpisodeClosed` is published. Back-pressure is published every second on
//! `recording/status`. SIGTERM (the service's shutdown) finalizes an open file as incomplete.

pub mod bench;
mod file;
mod foxglove_view;
pub mod inspect;
mod manifest;
pub mod mcap_guard;
pub mod sample;
pub mod verify;
mod writer;

pub use file::{CHUNK_SIZE_BYTES, EpisodeFile, FileError};

use mate_keyspace::{Keys, Role};
use mate_mesh::{MeshConfig, MeshError, Shutdown, subscribe};
use serde::Deserialize;
use std::path::PathBuf;

/// Recorder settings: what `mate recorder --config FILE` parses ([`mate_mesh::load_toml`]);
/// unknown keys are refused, missing ones keep their default.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RecorderConfig {
    /// Session id.
    pub session: String,
    /// Instance id (liveliness token).
    pub id: String,
    /// Folder for episode files.
    pub out_dir: PathBuf,
    /// MCAP chunk size (bytes): the most a crash can lose.
    pub chunk_size_bytes: u64,
    /// Check for and repair incomplete ticks every this many ticks.
    pub repair_every_ticks: u64,
    /// Fault injection for tests: drop this fraction of incoming samples (0 in production).
    pub inject_loss_fraction: f64,
    /// Serve `/livez` and `/readyz` here (e.g. `0.0.0.0:8081`; [`mate_mesh::health`]); `None`
    /// (the default): no health endpoint.
    pub health_listen: Option<String>,
    /// How to join the mesh (`[mesh]`): the caller opens the session `run` takes from it.
    pub mesh: MeshConfig,
}

impl Default for RecorderConfig {
    fn default() -> Self {
        Self {
            session: "default".into(),
            id: "recorder".into(),
            out_dir: PathBuf::from("episodes"),
            chunk_size_bytes: CHUNK_SIZE_BYTES,
            repair_every_ticks: 50,
            inject_loss_fraction: 0.0,
            health_listen: None,
            mesh: MeshConfig::default(),
        }
    }
}

/// Why the recorder stopped.
#[derive(Debug, thiserror::Error)]
pub enum RecorderError {
    /// A Zenoh operation failed.
    #[error("mesh failure")]
    Mesh(#[from] MeshError),
    /// The output folder cannot be created.
    #[error("cannot create output folder {path}")]
    OutDir {
        /// The folder.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The writer thread could not start.
    #[error("recorder writer thread failed")]
    Thread(#[source] std::io::Error),
    /// The writer thread panicked: `run` ends (and with it the session and the liveliness
    /// token) so that the process exits non-zero and its supervisor starts a clean recorder,
    /// which resumes the episode in a new file.
    #[error("recorder writer stopped")]
    WriterPanicked(#[source] mate_mesh::panic::Panicked),
    /// A setting is out of range.
    #[error("invalid setting: {0}")]
    Config(String),
    /// The health endpoint could not start.
    #[error("health endpoint")]
    Health(#[from] mate_mesh::health::HealthError),
}

/// Runs the recorder until `shutdown`; an episode still open then is finalized as incomplete.
pub async fn run(
    config: RecorderConfig,
    session: mate_mesh::Session,
    shutdown: Shutdown,
) -> Result<(), RecorderError> {
    if !(0.0..1.0).contains(&config.inject_loss_fraction) || config.chunk_size_bytes < 1024 {
        return Err(RecorderError::Config(
            "inject_loss_fraction must be in [0, 1) and chunk_size_bytes >= 1024".into(),
        ));
    }
    let (health, health_server) =
        mate_mesh::health::start("recorder", config.health_listen.as_deref(), &shutdown).await?;
    if let Some(server) = &health_server {
        tracing::info!("health endpoint on {}", server.url());
    }
    let keys = Keys::new(&config.session).map_err(MeshError::from)?;
    std::fs::create_dir_all(&config.out_dir).map_err(|source| RecorderError::OutDir {
        path: config.out_dir.clone(),
        source,
    })?;
    // A deep FIFO: at 8 robots with cameras a session puts ~1,000 messages per second, and the
    // writer may pause for a compressed chunk; a full FIFO drops, counts, and the gap is repaired.
    let subscription = subscribe(&session, keys.everything(), 65_536).await?;
    let (rx, stats, guard) = subscription.into_parts();
    let status = mate_mesh::Publisher::declare(&session, keys.recording_status()).await?;
    let _alive = mate_mesh::declare_alive(&session, &keys, Role::Recorder, &config.id).await?;
    // Subscribed; ready if an episode file could be created now (a read-only or full volume
    // is reported, not found at the next episode).
    match writable(&config.out_dir) {
        Ok(()) => health.set_ready(),
        Err(err) => health.set_not_ready(format!(
            "cannot write in {}: {err}",
            config.out_dir.display()
        )),
    }
    tracing::info!(out = %config.out_dir.display(), "recorder ready");
    let handle = tokio::runtime::Handle::current();
    let writer = writer::Writer::new(config, keys, session.clone(), stats, status, handle);
    let thread_shutdown = shutdown.clone();
    let thread = mate_mesh::panic::spawn_watched("recorder-writer", move || {
        writer.run(rx, thread_shutdown, health)
    })
    .map_err(RecorderError::Thread)?;
    supervise(thread, guard, shutdown).await
}

/// Whether a file can be created in `dir`: one is, with a name no episode file has, and removed.
fn writable(dir: &std::path::Path) -> std::io::Result<()> {
    let probe = dir.join(format!(".mate-recorder-probe-{}", std::process::id()));
    std::fs::write(&probe, b"")?;
    std::fs::remove_file(&probe)
}

/// Waits for `shutdown` or the end of the writer thread, whichever comes first; a panic of the
/// writer is the recorder's error, returned at once rather than left behind a live token.
async fn supervise(
    mut thread: mate_mesh::panic::Watched<()>,
    guard: impl Send + 'static,
    shutdown: Shutdown,
) -> Result<(), RecorderError> {
    let outcome = tokio::select! {
        _ = shutdown.wait() => None,
        outcome = thread.finished() => Some(outcome),
    };
    drop(guard);
    let outcome = match outcome {
        Some(outcome) => outcome,
        None => thread.finished().await,
    };
    let _ = tokio::task::spawn_blocking(move || thread.join_blocking()).await;
    outcome.map_err(|panic| {
        tracing::error!(error = %panic, "recorder writer panicked; stopping the recorder");
        RecorderError::WriterPanicked(panic)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn a_writer_panic_ends_the_recorder_with_an_error() {
        let thread = mate_mesh::panic::spawn_watched("recorder-writer", || {
            panic!("attempt to multiply with overflow")
        })
        .expect("spawn");
        // No shutdown is ever triggered: only the writer's end can return.
        let shutdown = Shutdown::new();
        let result = tokio::time::timeout(
            std::time::Duration::from_secs(10),
            supervise(thread, (), shutdown),
        )
        .await
        .expect("run returns when its writer panics");
        match result {
            Err(RecorderError::WriterPanicked(panic)) => {
                assert_eq!(panic.thread, "recorder-writer");
                assert!(panic.message.contains("overflow"), "{panic}");
            }
            other => panic!("expected WriterPanicked, got {other:?}"),
        }
    }
}
