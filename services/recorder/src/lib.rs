//! The recorder: every message of a session's episode into one MCAP file.
//!
//! [`run`] subscribes to the whole session (`mate/v1/{s}/**`) and hands every sample to one named
//! writer thread. An `EpisodeStarted` event opens `{out}/{episode}.mcap`; every following sample
//! is written on the channel of its key with log time = sim time; `EpisodeEnded` finalizes the
//! file with the episode manifest (metadata `mate.episode`) and the scene file (attachment) and
//! publishes `EpisodeClosed` on `recording/{episode}/closed`. Tick coverage is checked at close
//! from the tick sequence numbers; missing ticks are listed in the manifest and the notice.

mod file;

pub use file::{CHUNK_SIZE_BYTES, EpisodeFile, FileError};

use mate_keyspace::{Key, Keys, Role};
use mate_mesh::{
    MeshConfig, MeshError, Publisher, Received, Shutdown, query, subscribe, wall_nanos,
};
use mate_proto::v1;
use mcap::Attachment;
use mcap::records::Metadata;
use serde::Deserialize;
use std::borrow::Cow;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Duration;

/// Recorder settings (`mate recorder --config recorder.toml`).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RecorderConfig {
    /// Session id.
    pub session: String,
    /// Instance id (liveliness token).
    pub id: String,
    /// Folder for episode files.
    pub out_dir: PathBuf,
    /// How to join the mesh.
    pub mesh: MeshConfig,
}

impl Default for RecorderConfig {
    fn default() -> Self {
        Self {
            session: "default".into(),
            id: "recorder".into(),
            out_dir: PathBuf::from("episodes"),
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
    /// The writer thread could not start or panicked.
    #[error("recorder writer thread failed")]
    Thread(#[source] std::io::Error),
}

/// Runs the recorder until `shutdown`; an episode still open then is finalized as incomplete.
pub async fn run(
    config: RecorderConfig,
    session: mate_mesh::Session,
    shutdown: Shutdown,
) -> Result<(), RecorderError> {
    let keys = Keys::new(&config.session).map_err(MeshError::from)?;
    std::fs::create_dir_all(&config.out_dir).map_err(|source| RecorderError::OutDir {
        path: config.out_dir.clone(),
        source,
    })?;
    // A deep FIFO: at 8 robots with cameras a session puts ~1,000 messages per second, and the
    // writer may pause for a compressed chunk; a full FIFO drops and counts (reported at close).
    let subscription = subscribe(&session, keys.everything(), 65_536).await?;
    let (rx, stats, guard) = subscription.into_parts();
    let closed_pub: Publisher<v1::EpisodeClosed> =
        Publisher::declare(&session, keys.recording_closed_all().replace('*', "_")).await?;
    drop(closed_pub);
    let _alive = mate_mesh::declare_alive(&session, &keys, Role::Recorder, &config.id).await?;
    tracing::info!(out = %config.out_dir.display(), "recorder ready");
    let handle = tokio::runtime::Handle::current();
    let writer = Writer {
        keys,
        session: session.clone(),
        out_dir: config.out_dir.clone(),
        open: None,
        stats,
        handle: handle.clone(),
    };
    let thread_shutdown = shutdown.clone();
    let thread = std::thread::Builder::new()
        .name("recorder-writer".into())
        .spawn(move || writer.run(rx, thread_shutdown))
        .map_err(RecorderError::Thread)?;
    shutdown.wait().await;
    drop(guard);
    tokio::task::spawn_blocking(move || thread.join())
        .await
        .ok();
    Ok(())
}

struct OpenEpisode {
    file: EpisodeFile,
    started: v1::EpisodeStarted,
    scene: Option<v1::SceneDescription>,
    ticks_seen: Vec<bool>,
    robot_states: u64,
    commands: u64,
    write_error: Option<String>,
}

struct Writer {
    keys: Keys,
    session: mate_mesh::Session,
    out_dir: PathBuf,
    open: Option<OpenEpisode>,
    stats: std::sync::Arc<mate_mesh::ChannelStats>,
    handle: tokio::runtime::Handle,
}

impl Writer {
    fn run(mut self, mut rx: tokio::sync::mpsc::Receiver<Received>, shutdown: Shutdown) {
        loop {
            let next = self.handle.block_on(async {
                tokio::select! {
                    biased;
                    sample = rx.recv() => sample,
                    _ = shutdown.wait() => None,
                }
            });
            let Some(sample) = next else { break };
            self.on_sample(sample);
        }
        // Drain what already arrived, then close what is open.
        while let Ok(sample) = rx.try_recv() {
            self.on_sample(sample);
        }
        if self.open.is_some() {
            self.close(None, "recorder shut down before the episode ended");
        }
    }

    fn on_sample(&mut self, sample: Received) {
        let Ok(parsed) = mate_keyspace::parse(&sample.key) else {
            return;
        };
        let Some(schema) = mate_codec::schema_of(&sample.encoding) else {
            return;
        };
        // Our own notices and manifests are not part of the episode.
        if matches!(parsed.key, Key::RecordingClosed(_) | Key::EaisManifest) {
            return;
        }
        let mut ended = None;
        if parsed.key == Key::WorldEvents
            && let Ok(event) = sample.decode::<v1::Event>()
        {
            match event.kind {
                Some(v1::event::Kind::EpisodeStarted(started)) => self.open_episode(started),
                Some(v1::event::Kind::EpisodeEnded(end)) => ended = Some(end),
                _ => {}
            }
        }
        let Some(open) = self.open.as_mut() else {
            return;
        };
        let tick = mate_codec::tick_of(&schema, &sample.payload).unwrap_or(0);
        let log_time = tick.saturating_mul(open.started.period_nanos);
        match parsed.key {
            Key::Tick => {
                if let Some(slot) = open.ticks_seen.get_mut(tick as usize) {
                    *slot = true;
                } else {
                    open.ticks_seen.resize(tick as usize + 1, false);
                    open.ticks_seen[tick as usize] = true;
                }
            }
            Key::RobotState(_) => open.robot_states += 1,
            Key::RobotCmd(_) => open.commands += 1,
            _ => {}
        }
        let topic = sample
            .key
            .strip_prefix(&format!("mate/v1/{}", self.keys.session()))
            .unwrap_or(&sample.key)
            .to_owned();
        if open.write_error.is_none()
            && let Err(err) = open.file.write(
                &topic,
                &sample.key,
                &schema,
                &sample.payload,
                log_time,
                wall_nanos(),
            )
        {
            tracing::error!(error = %err, cause = %source_text(&err), "episode file write failed; the episode is marked incomplete");
            open.write_error = Some(format!("{err}: {}", source_text(&err)));
        }
        if let Some(end) = ended {
            self.close(Some(end), "");
        }
    }

    fn open_episode(&mut self, started: v1::EpisodeStarted) {
        if self.open.is_some() {
            self.close(None, "a new episode started before this one ended");
        }
        let path = self.out_dir.join(format!("{}.mcap", started.episode_id));
        let scene = self
            .handle
            .block_on(query::<_, v1::SceneDescription>(
                &self.session,
                &self.keys.control_scene(),
                &v1::SceneDescription::default(),
                Duration::from_secs(2),
            ))
            .map_err(
                |err| tracing::warn!(error = %err, "scene not available; recording without it"),
            )
            .ok();
        match EpisodeFile::create(&path) {
            Ok(file) => {
                tracing::info!(episode = %started.episode_id, path = %path.display(), "recording");
                let planned = started.planned_ticks as usize + 1;
                self.open = Some(OpenEpisode {
                    file,
                    started,
                    scene,
                    ticks_seen: vec![false; planned],
                    robot_states: 0,
                    commands: 0,
                    write_error: None,
                });
            }
            Err(err) => {
                tracing::error!(error = %err, cause = %source_text(&err), "cannot record episode")
            }
        }
    }

    fn close(&mut self, ended: Option<v1::EpisodeEnded>, why_incomplete: &str) {
        let Some(open) = self.open.take() else { return };
        let last_tick = ended
            .as_ref()
            .map_or(open.ticks_seen.len().saturating_sub(1) as u64, |e| {
                e.last_tick
            });
        let expected = last_tick + 1;
        let missing: Vec<u64> = (0..expected)
            .filter(|t| !open.ticks_seen.get(*t as usize).copied().unwrap_or(false))
            .collect();
        let recorded = expected - missing.len() as u64;
        let outcome = ended
            .as_ref()
            .map_or(v1::EpisodeOutcome::Unspecified as i32, |e| e.outcome);
        let mut problems = Vec::new();
        if !why_incomplete.is_empty() {
            problems.push(why_incomplete.to_owned());
        }
        if let Some(err) = &open.write_error {
            problems.push(err.clone());
        }
        let complete = problems.is_empty() && missing.is_empty() && ended.is_some();
        let manifest = episode_manifest(
            &open,
            ended.as_ref(),
            recorded,
            &missing,
            self.stats.dropped(),
            &problems,
        );
        let episode_id = open.started.episode_id.clone();
        let messages = open.file.messages;
        let mut attachments = Vec::new();
        if let Some(scene) = &open.scene {
            attachments.push(Attachment {
                log_time: 0,
                create_time: 0,
                name: format!("sim-scenes/{}.toml", scene.task),
                media_type: "application/toml".into(),
                data: Cow::Owned(scene.scene_toml.clone().into_bytes()),
            });
        }
        let path = open.file.path().to_owned();
        let finished = if open.write_error.is_some() {
            Err(format!(
                "not finalized after a write error: {}",
                open.write_error.clone().unwrap_or_default()
            ))
        } else {
            open.file
                .finish(
                    vec![Metadata {
                        name: "mate.episode".into(),
                        metadata: manifest,
                    }],
                    attachments,
                )
                .map_err(|e| format!("{e}: {}", source_text(&e)))
        };
        let complete = complete && finished.is_ok();
        if let Err(err) = &finished {
            tracing::error!(episode = %episode_id, error = %err, "episode file not finalized");
        }
        tracing::info!(episode = %episode_id, recorded, expected, missing = missing.len(), complete, "episode closed");
        let notice = v1::EpisodeClosed {
            episode_id: episode_id.clone(),
            path: path.display().to_string(),
            ticks_recorded: recorded,
            ticks_expected: expected,
            messages,
            missing_ticks: missing,
            outcome,
            complete,
        };
        let result = self.handle.block_on(async {
            let key = self.keys.recording_closed(&episode_id)?;
            let publisher: Publisher<v1::EpisodeClosed> =
                Publisher::declare(&self.session, key).await?;
            publisher.put(&notice).await
        });
        if let Err(err) = result {
            tracing::warn!(error = %err, "cannot publish the episode-closed notice");
        }
    }
}

fn source_text(err: &dyn std::error::Error) -> String {
    let mut out = Vec::new();
    let mut source = err.source();
    while let Some(e) = source {
        out.push(e.to_string());
        source = e.source();
    }
    out.join(": ")
}

fn outcome_name(outcome: i32) -> &'static str {
    match v1::EpisodeOutcome::try_from(outcome) {
        Ok(v1::EpisodeOutcome::Success) => "success",
        Ok(v1::EpisodeOutcome::Completed) => "completed",
        Ok(v1::EpisodeOutcome::Stopped) => "stopped",
        Ok(v1::EpisodeOutcome::Failure) => "failure",
        _ => "unknown",
    }
}

fn mode_name(mode: i32) -> &'static str {
    match v1::TickMode::try_from(mode) {
        Ok(v1::TickMode::Realtime) => "realtime",
        Ok(v1::TickMode::Lockstep) => "lockstep",
        Ok(v1::TickMode::Batch) => "batch",
        _ => "unspecified",
    }
}

/// The episode manifest, as MCAP metadata (string values; lists and tables as JSON).
fn episode_manifest(
    open: &OpenEpisode,
    ended: Option<&v1::EpisodeEnded>,
    recorded: u64,
    missing: &[u64],
    dropped: u64,
    problems: &[String],
) -> BTreeMap<String, String> {
    let s = &open.started;
    let robots: Vec<serde_json::Value> = s
        .robots
        .iter()
        .map(|r| serde_json::json!({"robot": r.robot_index, "device_id": r.device_id, "role": r.role}))
        .collect();
    let stats: Vec<serde_json::Value> = ended
        .map(|e| {
            e.command_stats
                .iter()
                .enumerate()
                .map(|(i, c)| {
                    serde_json::json!({
                        "robot": i, "applied": c.applied, "late": c.late, "stale_dropped": c.stale_dropped,
                        "rejected": c.rejected, "held_ticks": c.held_ticks, "safe_hold_ticks": c.safe_hold_ticks,
                        "age_p50_nanos": c.age_p50_nanos, "age_p99_nanos": c.age_p99_nanos, "age_max_nanos": c.age_max_nanos,
                    })
                })
                .collect()
        })
        .unwrap_or_default();
    let expected = recorded + missing.len() as u64;
    BTreeMap::from([
        ("episode_id".into(), s.episode_id.clone()),
        ("task".into(), s.task.clone()),
        ("seed".into(), s.seed.to_string()),
        ("mode".into(), mode_name(s.mode).into()),
        ("period_nanos".into(), s.period_nanos.to_string()),
        ("planned_ticks".into(), s.planned_ticks.to_string()),
        ("scene_sha256".into(), s.scene_sha256.clone()),
        ("robots".into(), serde_json::Value::from(robots).to_string()),
        ("start_wall_nanos".into(), s.start_wall_nanos.to_string()),
        (
            "end_wall_nanos".into(),
            ended.map_or(0, |e| e.end_wall_nanos).to_string(),
        ),
        (
            "outcome".into(),
            outcome_name(ended.map_or(0, |e| e.outcome)).into(),
        ),
        (
            "outcome_reason".into(),
            ended.map(|e| e.reason.clone()).unwrap_or_default(),
        ),
        (
            "last_tick".into(),
            ended
                .map_or(expected.saturating_sub(1), |e| e.last_tick)
                .to_string(),
        ),
        ("ticks_recorded".into(), recorded.to_string()),
        ("ticks_expected".into(), expected.to_string()),
        (
            "tick_coverage".into(),
            format!(
                "{:.6}",
                if expected == 0 {
                    0.0
                } else {
                    recorded as f64 / expected as f64
                }
            ),
        ),
        (
            "missing_ticks".into(),
            serde_json::Value::from(missing.to_vec()).to_string(),
        ),
        ("robot_states".into(), open.robot_states.to_string()),
        ("commands".into(), open.commands.to_string()),
        (
            "command_stats".into(),
            serde_json::Value::from(stats).to_string(),
        ),
        ("recorder_dropped_samples".into(), dropped.to_string()),
        (
            "problems".into(),
            serde_json::Value::from(problems.to_vec()).to_string(),
        ),
        (
            "complete".into(),
            (problems.is_empty() && missing.is_empty() && ended.is_some()).to_string(),
        ),
    ])
}
