//! Running one episode on a mesh that is up: wait for its parts, start, wait for the recording.

use anyhow::{Context, bail};
use mate_keyspace::{Keys, Role};
use mate_mesh::{query, subscribe, wait_for_alive};
use mate_proto::v1;
use std::fmt;
use std::time::Duration;

/// What to run.
#[derive(Debug, Clone)]
pub struct EpisodeRequest {
    /// Task (scene) name; empty = the authority's.
    pub task: String,
    /// Seed of the scene's randomization.
    pub seed: u64,
    /// Ticks to run.
    pub ticks: u64,
    /// Pacing.
    pub mode: v1::TickMode,
    /// Scripted gateways that must be connected before the start.
    pub gateways: usize,
    /// Wait for the EAIS worker's manifest after the recording closed.
    pub wait_manifest: bool,
}

/// What came out of an episode.
#[derive(Debug, Clone)]
pub struct EpisodeResult {
    /// The start event.
    pub started: v1::EpisodeStarted,
    /// The end event (command statistics per robot).
    pub ended: v1::EpisodeEnded,
    /// The recorder's closing notice of the file that runs to the episode's end.
    pub closed: v1::EpisodeClosed,
    /// Files of the episode closed before its end: a recorder that stopped mid-episode closes
    /// what it has, and its successor resumes in `{episode}.rN.mcap`.
    pub earlier: Vec<v1::EpisodeClosed>,
    /// Episodes in the EAIS manifest published after it, if waited for.
    pub manifest_episodes: Option<usize>,
    /// Wall time from start to closed file.
    pub wall: Duration,
}

fn mode_name(mode: i32) -> &'static str {
    mate_proto::domain::Pacing::from_wire(mode).name()
}

fn ms(nanos: i64) -> f64 {
    nanos as f64 / 1e6
}

impl fmt::Display for EpisodeResult {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let c = &self.closed;
        let totals = self.ended.command_stats.iter().fold((0, 0, 0, 0), |a, s| {
            (
                a.0 + s.applied,
                a.1 + s.late,
                a.2 + s.rejected,
                a.3 + s.held_ticks,
            )
        });
        writeln!(f, "{}", c.path)?;
        for e in &self.earlier {
            writeln!(
                f,
                "  earlier   {} ({} ticks to tick {}, complete: {})",
                e.path,
                e.ticks_recorded,
                e.ticks_expected.saturating_sub(1),
                e.complete
            )?;
        }
        writeln!(
            f,
            "  episode   {} (task {}, seed {}, {})",
            c.episode_id,
            self.started.task,
            self.started.seed,
            mode_name(self.started.mode)
        )?;
        writeln!(
            f,
            "  ticks     {}/{} recorded, {} missing, last tick {}",
            c.ticks_recorded,
            c.ticks_expected,
            c.missing_ticks.len(),
            self.ended.last_tick
        )?;
        if !c.earlier_paths.is_empty() {
            writeln!(
                f,
                "  resumed   {} ticks in this file, the others in {}",
                c.ticks_in_file,
                c.earlier_paths.join(", ")
            )?;
        }
        let outcome =
            v1::EpisodeOutcome::try_from(self.ended.outcome).map_or("unknown", |o| o.as_str_name());
        writeln!(f, "  outcome   {outcome} ({})", self.ended.reason)?;
        writeln!(f, "  robots    {}", self.started.robots.len())?;
        writeln!(
            f,
            "  commands  {} applied, {} late, {} rejected, {} held ticks",
            totals.0, totals.1, totals.2, totals.3
        )?;
        for (i, s) in self.ended.command_stats.iter().enumerate() {
            writeln!(
                f,
                "    robot {i}: {} applied, {} late, age p50 {:.3} ms, p99 {:.3} ms",
                s.applied,
                s.late,
                ms(s.age_p50_nanos),
                ms(s.age_p99_nanos)
            )?;
        }
        writeln!(
            f,
            "  messages  {} in the file, complete: {}",
            c.messages, c.complete
        )?;
        if let Some(n) = self.manifest_episodes {
            writeln!(f, "  eais      manifest.json updated ({n} episode entries)")?;
        }
        write!(f, "  wall      {:.2} s", self.wall.as_secs_f64())
    }
}

/// Starts one episode on the mesh reachable from `session` and waits until its file is closed.
pub async fn run_episode(
    session: &mate_mesh::Session,
    keys: &Keys,
    request: &EpisodeRequest,
) -> anyhow::Result<EpisodeResult> {
    let wait = Duration::from_secs(15);
    wait_for_alive(session, keys, Role::Authority, 1, wait)
        .await
        .context("no authority in the session")?;
    wait_for_alive(session, keys, Role::Recorder, 1, wait)
        .await
        .context("no recorder in the session")?;
    if request.gateways > 0 {
        wait_for_alive(session, keys, Role::Gateway, request.gateways, wait)
            .await
            .context("gateways did not all connect")?;
    }
    let mut events = subscribe(session, keys.world_events(), 65_536).await?;
    let mut closed = subscribe(session, keys.recording_closed_all(), 64).await?;
    let mut manifests = subscribe(session, keys.eais_manifest(), 16).await?;
    let start = v1::EpisodeControl {
        action: Some(v1::episode_control::Action::Start(v1::EpisodeStart {
            task: request.task.clone(),
            seed: request.seed,
            mode: request.mode as i32,
            ticks: request.ticks,
            episode_id: String::new(),
        })),
    };
    let began = std::time::Instant::now();
    let reply: v1::EpisodeControlReply = query(
        session,
        &keys.control_episode(),
        &start,
        Duration::from_secs(10),
    )
    .await?;
    if !reply.ok {
        bail!("the authority refused to start: {}", reply.reason);
    }
    let id = reply.episode_id;
    // Lockstep and batch run at least as fast as real time here; allow a generous margin.
    let limit = Duration::from_secs_f64(30.0 + request.ticks as f64 * 0.05);
    let deadline = tokio::time::Instant::now() + limit;
    let (mut started, mut ended) = (None, None);
    // Every file the recorders close for this episode; the last one runs to its end.
    let mut notices: Vec<v1::EpisodeClosed> = Vec::new();
    let runs_to_end = |n: &v1::EpisodeClosed, e: &Option<v1::EpisodeEnded>| {
        e.as_ref().is_some_and(|e| n.ticks_expected > e.last_tick)
    };
    while !notices.iter().any(|n| runs_to_end(n, &ended)) {
        tokio::select! {
            _ = tokio::time::sleep_until(deadline) => bail!("episode {id} did not finish within {limit:?}"),
            Some(sample) = events.rx.recv() => {
                if let Ok(event) = sample.decode::<v1::Event>() {
                    match event.kind {
                        Some(v1::event::Kind::EpisodeStarted(s)) if s.episode_id == id => started = Some(s),
                        Some(v1::event::Kind::EpisodeEnded(e)) if e.episode_id == id => ended = Some(e),
                        _ => {}
                    }
                }
            }
            Some(sample) = closed.rx.recv() => {
                if let Ok(notice) = sample.decode::<v1::EpisodeClosed>()
                    && notice.episode_id == id {
                        notices.push(notice);
                    }
            }
        }
    }
    let mut manifest_episodes = None;
    if request.wait_manifest {
        let until = tokio::time::Instant::now() + Duration::from_secs(20);
        loop {
            tokio::select! {
                _ = tokio::time::sleep_until(until) => break,
                Some(sample) = manifests.rx.recv() => {
                    if let Ok(m) = sample.decode::<v1::SamplingManifest>()
                        && m.episodes.contains(&id) {
                            manifest_episodes = serde_json::from_str::<serde_json::Value>(&m.manifest_json).ok().and_then(|v| v["episodes"].as_array().map(Vec::len));
                            break;
                        }
                }
            }
        }
    }
    let started = started.context("the start event was not seen")?;
    let final_at = notices
        .iter()
        .position(|n| runs_to_end(n, &ended))
        .context("the recording was not closed")?;
    let closed = notices.remove(final_at);
    Ok(EpisodeResult {
        started,
        ended: ended.context("the end event was not seen")?,
        closed,
        earlier: notices,
        manifest_episodes,
        wall: began.elapsed(),
    })
}
