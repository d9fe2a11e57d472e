//! Running one episode on a mesh that is up: wait for its parts, start, wait for the recording.

use anyhow::{Context, bail};
use mate_keyspace::{Keys, Role};
use mate_mesh::{alive_ids, query, subscribe, wait_for_alive};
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
    /// Labels the recording's manifest keeps (`EpisodeStart.tags`).
    pub tags: Vec<String>,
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

impl EpisodeResult {
    /// Totals over robots: (applied, late, rejected, held ticks).
    fn command_totals(&self) -> (u64, u64, u64, u64) {
        self.ended.command_stats.iter().fold((0, 0, 0, 0), |a, s| {
            (
                a.0 + s.applied,
                a.1 + s.late,
                a.2 + s.rejected,
                a.3 + s.held_ticks,
            )
        })
    }

    fn outcome(&self) -> &'static str {
        v1::EpisodeOutcome::try_from(self.ended.outcome).map_or("unknown", |o| o.as_str_name())
    }

    /// The summary as JSON (what `--json` prints).
    pub fn to_json(&self) -> serde_json::Value {
        let c = &self.closed;
        let (applied, late, rejected, held) = self.command_totals();
        let robots: Vec<_> = self
            .ended
            .command_stats
            .iter()
            .enumerate()
            .map(|(i, s)| {
                serde_json::json!({
                    "robot": i,
                    "applied": s.applied,
                    "late": s.late,
                    "rejected": s.rejected,
                    "held_ticks": s.held_ticks,
                    "age_p50_ms": ms(s.age_p50_nanos),
                    "age_p99_ms": ms(s.age_p99_nanos),
                })
            })
            .collect();
        serde_json::json!({
            "path": c.path,
            "earlier_paths": self.earlier.iter().map(|e| e.path.clone()).collect::<Vec<_>>(),
            "episode_id": c.episode_id,
            "task": self.started.task,
            "seed": self.started.seed,
            "mode": mode_name(self.started.mode),
            "ticks_recorded": c.ticks_recorded,
            "ticks_expected": c.ticks_expected,
            "missing_ticks": c.missing_ticks.len(),
            "last_tick": self.ended.last_tick,
            "outcome": self.outcome(),
            "reason": self.ended.reason,
            "robots": robots,
            "commands": {"applied": applied, "late": late, "rejected": rejected, "held_ticks": held},
            "messages": c.messages,
            "complete": c.complete,
            "manifest_episodes": self.manifest_episodes,
            "wall_secs": self.wall.as_secs_f64(),
        })
    }

    /// One line per episode (seed, outcome, ticks, commands, wall) and a success count.
    pub fn table(results: &[EpisodeResult]) -> String {
        let mut out = format!(
            "{:>6}  {:<28} {:>7}  {:>8} {:>5} {:>8}  {:>7}  {}\n",
            "seed", "outcome", "ticks", "applied", "late", "rejected", "wall s", "episode"
        );
        for r in results {
            let (applied, late, rejected, _) = r.command_totals();
            out.push_str(&format!(
                "{:>6}  {:<28} {:>7}  {:>8} {:>5} {:>8}  {:>7.2}  {}\n",
                r.started.seed,
                r.outcome(),
                r.closed.ticks_recorded,
                applied,
                late,
                rejected,
                r.wall.as_secs_f64(),
                r.closed.episode_id
            ));
        }
        let succeeded = results
            .iter()
            .filter(|r| r.ended.outcome == v1::EpisodeOutcome::Success as i32)
            .count();
        out.push_str(&format!(
            "{succeeded}/{} succeeded, {} complete recordings",
            results.len(),
            results.iter().filter(|r| r.closed.complete).count()
        ));
        out
    }
}

impl fmt::Display for EpisodeResult {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let c = &self.closed;
        let totals = self.command_totals();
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
        writeln!(f, "  outcome   {} ({})", self.outcome(), self.ended.reason)?;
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

/// Seconds without an authority liveliness token after which a running episode is given up.
pub const AUTHORITY_GONE_SECS: u64 = 3;

/// How long [`run_episode`] waits for the authority, the recorder and the gateways to be in the
/// session (`mate episode --wait-secs`).
pub const PARTS_WAIT_SECS: f64 = 15.0;

/// How long the authority has to answer the start request.
const START_REPLY_SECS: u64 = 10;

/// Starts one episode on the mesh reachable from `session` and waits until its file is closed,
/// giving the parts [`PARTS_WAIT_SECS`] to appear.
pub async fn run_episode(
    session: &mate_mesh::Session,
    keys: &Keys,
    request: &EpisodeRequest,
) -> anyhow::Result<EpisodeResult> {
    run_episode_within(
        session,
        keys,
        request,
        Duration::from_secs_f64(PARTS_WAIT_SECS),
    )
    .await
}

/// What a missing part is called in the error, and what runs it.
fn part(role: Role) -> (&'static str, &'static str) {
    match role {
        Role::Authority => ("physics authority", "mate authority"),
        Role::Recorder => ("recorder", "mate recorder"),
        Role::Gateway => ("gateway", "mate gateway"),
        _ => ("service", "mate up"),
    }
}

/// Waits up to `wait` for `count` live `role`s in the session, or says which is missing, for how
/// long, and what to check.
async fn wait_for_part(
    session: &mate_mesh::Session,
    keys: &Keys,
    role: Role,
    count: usize,
    wait: Duration,
) -> anyhow::Result<()> {
    match wait_for_alive(session, keys, role, count, wait).await {
        Ok(_) => Ok(()),
        Err(mate_mesh::MeshError::NoReply { .. }) => {
            let alive = alive_ids(session, keys, role)
                .await
                .map_or(0, |ids| ids.len());
            let (name, command) = part(role);
            let counted = if count > 1 {
                format!("only {alive} of {count} {name}s")
            } else {
                format!("no {name}")
            };
            bail!(
                "{counted} answered on session '{}' within {:.1} s: is `{command}` running with \
                 the same --session and reachable through --connect?",
                keys.session(),
                wait.as_secs_f64()
            )
        }
        Err(e) => Err(e).context("cannot read the session's liveliness tokens"),
    }
}

/// [`run_episode`] giving the authority, the recorder and the gateways `wait` to appear.
pub async fn run_episode_within(
    session: &mate_mesh::Session,
    keys: &Keys,
    request: &EpisodeRequest,
    wait: Duration,
) -> anyhow::Result<EpisodeResult> {
    wait_for_part(session, keys, Role::Authority, 1, wait).await?;
    wait_for_part(session, keys, Role::Recorder, 1, wait).await?;
    if request.gateways > 0 {
        wait_for_part(session, keys, Role::Gateway, request.gateways, wait).await?;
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
            tags: request.tags.clone(),
        })),
    };
    let began = std::time::Instant::now();
    let reply: v1::EpisodeControlReply = query(
        session,
        &keys.control_episode(),
        &start,
        Duration::from_secs(START_REPLY_SECS),
    )
    .await
    .with_context(|| {
        format!(
            "the physics authority of session '{}' did not answer the start request within \
             {START_REPLY_SECS} s (is it still running?)",
            keys.session()
        )
    })?;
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
    // The authority ends the episode: if it leaves the session (no liveliness token for
    // AUTHORITY_GONE_SECS), nothing will, so say so instead of waiting for the deadline.
    let mut liveness = tokio::time::interval(Duration::from_secs(1));
    let mut authority_seen = tokio::time::Instant::now();
    let mut last_tick = None;
    while !notices.iter().any(|n| runs_to_end(n, &ended)) {
        tokio::select! {
            _ = tokio::time::sleep_until(deadline) => bail!(
                "episode {id} did not finish within {:.0} s (30 s + 50 ms per tick): is the recorder still writing, and are the gateways connected?",
                limit.as_secs_f64()
            ),
            _ = liveness.tick(), if ended.is_none() => {
                if !alive_ids(session, keys, Role::Authority).await?.is_empty() {
                    authority_seen = tokio::time::Instant::now();
                } else if authority_seen.elapsed() >= Duration::from_secs(AUTHORITY_GONE_SECS) {
                    let at = last_tick.map_or("before its first tick".to_string(), |t| format!("after tick {t}"));
                    bail!("the authority left the session during episode {id} ({at}): no authority liveliness token for {AUTHORITY_GONE_SECS} s");
                }
            }
            Some(sample) = events.rx.recv() => {
                if let Ok(event) = sample.decode::<v1::Event>() {
                    last_tick = Some(event.tick);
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
