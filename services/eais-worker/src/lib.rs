//! The EAIS worker: sampling manifests from recorded episodes.
//!
//! [`run`] listens for `EpisodeClosed` notices, reads each closed episode file
//! ([`signals::read_episodes`]: the files of one episode, an original and those a restarted
//! recorder resumed, are one episode), recomputes the dataset's manifest over every episode closed so far
//! with [`mate_eais::compute_manifest`] (the dataset-level scales of spec §2 change with every
//! episode, so the whole plan is recomputed), writes `manifest.json` and the uniform ablation
//! `manifest-uniform.json` next to the episodes, and publishes the manifest on `eais/manifest`.
//! [`manifest_for_files`] is the same computation for offline datasets (`mate eais`).
//!
//! The worker keeps a [`signals::SignalCache`]: a file is read once per version, and a file it
//! cannot read is skipped (logged with its reason and counted in each manifest's log line)
//! instead of failing every later manifest. A panic in the manifest computation ends [`run`]
//! with [`EaisWorkerError::Panicked`], so the process exits and its supervisor restarts it.

pub mod signals;

use mate_eais::{EpisodeSignals, Manifest, Params};
use mate_keyspace::{Keys, Role};
use mate_mesh::{MeshConfig, MeshError, Publisher, Shutdown, subscribe};
use mate_proto::v1;
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// EAIS worker settings: what `mate eais-worker --config FILE` parses ([`mate_mesh::load_toml`]);
/// unknown keys are refused, missing ones keep their default.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EaisWorkerConfig {
    /// Session id.
    pub session: String,
    /// Instance id.
    pub id: String,
    /// Dataset name in published manifests.
    pub dataset: String,
    /// Where manifests are written (default: the folder of the episodes).
    pub out_dir: Option<PathBuf>,
    /// Serve `/livez` and `/readyz` here (e.g. `0.0.0.0:8082`; [`mate_mesh::health`]); `None`
    /// (the default): no health endpoint.
    pub health_listen: Option<String>,
    /// How to join the mesh (`[mesh]`): the caller opens the session `run` takes from it.
    pub mesh: MeshConfig,
}

impl Default for EaisWorkerConfig {
    fn default() -> Self {
        Self {
            session: "default".into(),
            id: "eais-0".into(),
            dataset: "default".into(),
            out_dir: None,
            health_listen: None,
            mesh: MeshConfig::default(),
        }
    }
}

/// Why a manifest could not be made.
#[derive(Debug, thiserror::Error)]
pub enum EaisWorkerError {
    /// A Zenoh operation failed.
    #[error("mesh failure")]
    Mesh(#[from] MeshError),
    /// An episode file could not be read.
    #[error("cannot read an episode")]
    Signals(#[from] signals::SignalsError),
    /// The EAIS computation refused the data.
    #[error("EAIS failed")]
    Eais(#[from] mate_eais::EaisError),
    /// A manifest could not be written.
    #[error("cannot write {path}")]
    Write {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The manifest computation panicked.
    #[error("the manifest computation panicked")]
    Panicked(#[from] mate_mesh::panic::Panicked),
    /// A folder could not be listed.
    #[error("cannot list {path}")]
    List {
        /// The folder.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The health endpoint could not start.
    #[error("health endpoint")]
    Health(#[from] mate_mesh::health::HealthError),
}

/// Episode files named by `inputs`: files as given, folders expanded to their `*.mcap` files,
/// sorted by name so that a dataset's manifest does not depend on listing order.
pub fn episode_files(inputs: &[PathBuf]) -> Result<Vec<PathBuf>, EaisWorkerError> {
    let mut files = Vec::new();
    for input in inputs {
        if input.is_dir() {
            let entries = std::fs::read_dir(input).map_err(|source| EaisWorkerError::List {
                path: input.clone(),
                source,
            })?;
            let mut found: Vec<PathBuf> = entries
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.extension().is_some_and(|e| e == "mcap"))
                .collect();
            found.sort();
            files.extend(found);
        } else {
            files.push(input.clone());
        }
    }
    Ok(files)
}

/// The EAIS and uniform manifests of the episodes in `files` (files of one episode id are merged
/// into one episode).
pub fn manifest_for_files(
    files: &[PathBuf],
    params: &Params,
) -> Result<(Manifest, Manifest), EaisWorkerError> {
    manifest_for_files_with_progress(files, params, |_, _| {})
}

/// [`manifest_for_files`], calling `progress(files read, files)` after each file.
pub fn manifest_for_files_with_progress(
    files: &[PathBuf],
    params: &Params,
    mut progress: impl FnMut(usize, usize),
) -> Result<(Manifest, Manifest), EaisWorkerError> {
    let episodes: Vec<EpisodeSignals> = signals::read_episodes(files, &mut progress)?
        .into_iter()
        .map(|e| e.signals)
        .collect();
    Ok((
        mate_eais::compute_manifest(&episodes, params)?,
        mate_eais::uniform_manifest(&episodes, params)?,
    ))
}

/// Writes `manifest` as pretty JSON.
pub fn write_manifest(path: &Path, manifest: &Manifest) -> Result<(), EaisWorkerError> {
    let json = serde_json::to_string_pretty(manifest).map_err(|e| EaisWorkerError::Write {
        path: path.to_owned(),
        source: std::io::Error::other(e),
    })?;
    std::fs::write(path, json).map_err(|source| EaisWorkerError::Write {
        path: path.to_owned(),
        source,
    })
}

/// Runs the worker until `shutdown`. A manifest that fails is logged; the worker goes on.
pub async fn run(
    config: EaisWorkerConfig,
    session: mate_mesh::Session,
    shutdown: Shutdown,
) -> Result<(), EaisWorkerError> {
    let (health, health_server) =
        mate_mesh::health::start("eais-worker", config.health_listen.as_deref(), &shutdown).await?;
    if let Some(server) = &health_server {
        tracing::info!("health endpoint on {}", server.url());
    }
    let keys = Keys::new(&config.session).map_err(MeshError::from)?;
    let mut closed = subscribe(&session, keys.recording_closed_all(), 1024).await?;
    let publisher: Publisher<v1::SamplingManifest> =
        Publisher::declare(&session, keys.eais_manifest()).await?;
    let _alive = mate_mesh::declare_alive(&session, &keys, Role::Eais, &config.id).await?;
    let mut files: Vec<PathBuf> = Vec::new();
    let mut cache = Some(signals::SignalCache::default());
    // Subscribed to the closing episodes and declared: nothing else to wait for (the worker
    // knows the files from their `EpisodeClosed` notices; it scans no folder).
    health.set_ready();
    tracing::info!(dataset = %config.dataset, "EAIS worker ready");
    loop {
        health.beat();
        let sample = tokio::select! {
            _ = shutdown.wait() => return Ok(()),
            _ = tokio::time::sleep(mate_mesh::health::BEAT_EVERY) => continue,
            Some(sample) = closed.rx.recv() => sample,
        };
        let Ok(notice) = sample.decode::<v1::EpisodeClosed>() else {
            continue;
        };
        let path = PathBuf::from(&notice.path);
        if !path.is_file() {
            tracing::warn!(path = %notice.path, "closed episode is not readable from this host; skipped");
            continue;
        }
        if !files.contains(&path) {
            files.push(path.clone());
            files.sort();
        }
        let out_dir = config
            .out_dir
            .clone()
            .unwrap_or_else(|| path.parent().map(Path::to_owned).unwrap_or_default());
        let batch = files.clone();
        let mut signal_cache = cache.take().unwrap_or_default();
        // The computation is CPU work: keep it off the runtime's reactor threads. A dataset
        // can take longer than the stale bound: the loop beats while it waits.
        let joined = health
            .beat_while(tokio::task::spawn_blocking(move || {
                let result = manifests_of(&mut signal_cache, &batch, &out_dir);
                (signal_cache, result)
            }))
            .await;
        let result = match joined {
            Ok((signal_cache, result)) => {
                cache = Some(signal_cache);
                result
            }
            Err(err) => return Err(panicked("manifest computation", err).into()),
        };
        match result {
            Ok(manifest) => {
                let message = v1::SamplingManifest {
                    dataset: config.dataset.clone(),
                    episodes: manifest
                        .episodes
                        .iter()
                        .map(|e| e.episode.clone())
                        .collect::<std::collections::BTreeSet<_>>()
                        .into_iter()
                        .collect(),
                    manifest_json: serde_json::to_string(&manifest).unwrap_or_default(),
                    kind: "eais".into(),
                };
                tracing::info!(episodes = files.len(), "manifest updated");
                publisher.put(&message).await?;
            }
            Err(err) => {
                tracing::error!(error = %err, cause = ?std::error::Error::source(&err).map(ToString::to_string), "manifest failed")
            }
        }
    }
}

/// The manifests of the episodes in `files`, read through `cache`, written into `out_dir`.
/// Files that cannot be read are skipped and logged.
fn manifests_of(
    cache: &mut signals::SignalCache,
    files: &[PathBuf],
    out_dir: &Path,
) -> Result<Manifest, EaisWorkerError> {
    let read = cache.read(files);
    for (path, why) in &read.skipped {
        tracing::warn!(path = %path.display(), reason = %why, "episode file skipped");
    }
    let episodes: Vec<EpisodeSignals> = read.episodes.into_iter().map(|e| e.signals).collect();
    let params = Params::default();
    let eais = mate_eais::compute_manifest(&episodes, &params)?;
    let uniform = mate_eais::uniform_manifest(&episodes, &params)?;
    write_manifest(&out_dir.join("manifest.json"), &eais)?;
    write_manifest(&out_dir.join("manifest-uniform.json"), &uniform)?;
    tracing::info!(
        episodes = episodes.len(),
        skipped = read.skipped.len(),
        files_read = cache.files_read(),
        "manifests written"
    );
    Ok(eais)
}

/// What a panicked blocking task left: its panic, as the worker's error.
fn panicked(task: &str, err: tokio::task::JoinError) -> mate_mesh::panic::Panicked {
    let message = match err.try_into_panic() {
        Ok(payload) => mate_mesh::panic::panic_message(payload.as_ref()),
        Err(err) => err.to_string(),
    };
    tracing::error!(task, %message, "EAIS worker task panicked");
    mate_mesh::panic::Panicked {
        thread: task.to_owned(),
        message,
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn a_panicked_blocking_task_is_the_workers_error() {
        let joined = tokio::task::spawn_blocking(|| -> u32 { panic!("scale of 0") }).await;
        let err = panicked("manifest computation", joined.expect_err("it panicked"));
        assert_eq!(err.thread, "manifest computation");
        assert_eq!(err.message, "scale of 0");
        let worker: EaisWorkerError = err.into();
        assert!(matches!(worker, EaisWorkerError::Panicked(_)));
    }

    /// One file that could not be read once failed every later manifest of the worker.
    #[test]
    fn a_dataset_with_an_unreadable_file_still_gets_its_manifests() {
        let dir = std::env::temp_dir().join(format!("mate-eais-worker-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let (bad, good) = (dir.join("bad.mcap"), dir.join("good.mcap"));
        std::fs::write(&bad, b"garbage").unwrap();
        signals::tests::write_file(&good, 0..50, false);
        let files = [bad.clone(), good.clone()];
        assert!(
            manifest_for_files(&files, &Params::default()).is_err(),
            "offline: all or nothing"
        );
        let mut cache = signals::SignalCache::default();
        let manifest = manifests_of(&mut cache, &files, &dir).expect("manifest");
        assert!(manifest.episodes.iter().all(|e| e.episode == "good"));
        assert!(!manifest.episodes.is_empty());
        assert!(dir.join("manifest.json").is_file());
        let _ = std::fs::remove_dir_all(dir);
    }
}
