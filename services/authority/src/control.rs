//! The authority's control plane: claim, leave, scene and clock-sync queryables answered here;
//! episode control forwarded to the tick loop, which owns the world.

use crate::AuthorityConfig;
use crate::claims::{ClaimError, Claims};
use mate_keyspace::Keys;
use mate_mesh::{
    MeshError, Served, Shutdown, query_payload, reply, reply_error, serve, wall_nanos,
};
use mate_proto::v1;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};
use tokio::sync::{mpsc, oneshot};

/// An episode-control request and where to send its answer.
pub(crate) type ControlRequest = (v1::EpisodeControl, oneshot::Sender<v1::EpisodeControlReply>);

/// State the control plane and the tick loop share. Locks are held for a few statements, never
/// across an await.
pub(crate) struct Shared {
    pub session_id: String,
    pub period_nanos: u64,
    claims: Mutex<Claims>,
    scene: Mutex<v1::SceneDescription>,
    /// What the tick loop published recently (`control/history`).
    pub history: Arc<mate_mesh::History>,
    /// Current tick and its wall time, for clock-sync replies.
    pub tick: AtomicU64,
    pub tick_wall_nanos: AtomicU64,
    /// This authority's instance (`ClockSyncReply.authority_instance`).
    pub instance: u64,
}

/// A value that differs between authority processes: the start time and the process id through
/// a splitmix finalizer (never 0, which is what an old authority's replies carry).
fn instance_id() -> u64 {
    let mut z = wall_nanos() ^ (u64::from(std::process::id()) << 32);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    (z ^ (z >> 31)) | 1
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    // A panic while holding one of these locks leaves plain data behind; keep serving.
    m.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
}

impl Shared {
    pub fn new(config: &AuthorityConfig, world: &dyn mate_world::World) -> Arc<Self> {
        Arc::new(Self {
            session_id: config.session.clone(),
            period_nanos: config.period().as_nanos() as u64,
            claims: Mutex::new(Claims::with_lease(Duration::from_secs_f64(
                config.claim_lease_secs,
            ))),
            scene: Mutex::new(scene_description(world.scene())),
            history: Arc::new(mate_mesh::History::with_byte_limit(
                (config.history_secs / config.period_secs).ceil().max(1.0) as usize,
                usize::try_from(config.history_max_bytes).unwrap_or(usize::MAX),
            )),
            tick: AtomicU64::new(0),
            tick_wall_nanos: AtomicU64::new(0),
            instance: instance_id(),
        })
    }

    pub fn claims(&self) -> MutexGuard<'_, Claims> {
        lock(&self.claims)
    }

    pub fn set_scene(&self, scene: &mate_scene::Scene) {
        *lock(&self.scene) = scene_description(scene);
    }

    fn robot_count(&self) -> u32 {
        lock(&self.scene).robot_count
    }

    fn role(&self, robot: u32) -> String {
        lock(&self.scene)
            .roles
            .get(robot as usize)
            .cloned()
            .unwrap_or_default()
    }
}

/// The scene as published on `control/scene`.
pub(crate) fn scene_description(scene: &mate_scene::Scene) -> v1::SceneDescription {
    v1::SceneDescription {
        task: scene.scene.name.clone(),
        scene_toml: scene.source_toml.clone(),
        scene_sha256: mate_scene::scene_sha256(scene),
        robot_count: scene.robots.len() as u32,
        roles: scene.roles(),
        static_boxes: scene
            .statics
            .iter()
            .map(|s| v1::StaticBox {
                name: s.name.clone(),
                center_x_m: s.center_m[0],
                center_y_m: s.center_m[1],
                center_z_m: s.center_m[2],
                half_x_m: s.half_extents_m[0],
                half_y_m: s.half_extents_m[1],
                half_z_m: s.half_extents_m[2],
            })
            .collect(),
        robot_files: robot_files(),
    }
}

/// The robot description files under `sim-scenes/robots/` (or their copies built into the
/// binary), recorded with every episode.
fn robot_files() -> Vec<v1::NamedFile> {
    mate_scene::list_scene_files("robots")
        .into_iter()
        .filter_map(|name| {
            let (_, text) = mate_scene::read_scene_file(&name).ok()?;
            Some(v1::NamedFile { name, text })
        })
        .collect()
}

/// The robot named by a per-robot control key (`control/claim/{r}`, `control/leave/{r}`).
fn key_robot(query: &zenoh::query::Query) -> Option<u32> {
    match mate_keyspace::parse(query.key_expr().as_str()) {
        Ok(mate_keyspace::ParsedKey {
            key: mate_keyspace::Key::ControlRobot(_, robot),
            ..
        }) => Some(robot),
        _ => None,
    }
}

/// How often the claims' leases are looked at.
const LEASE_SWEEP: Duration = Duration::from_secs(1);

/// Keeps the claims' leases until `shutdown`: every [`LEASE_SWEEP`], a claimed robot whose
/// gateway holds its liveliness token (`alive/gateway/robot{r}`, declared while it drives) is
/// renewed, and a claim without any sign of its gateway for a whole lease is dropped, which puts
/// its robot into safe hold and frees it for another device.
pub(crate) async fn keep_leases(
    session: mate_mesh::Session,
    keys: Keys,
    shared: Arc<Shared>,
    shutdown: Shutdown,
) {
    let mut sweep = tokio::time::interval(LEASE_SWEEP);
    sweep.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    loop {
        tokio::select! {
            _ = shutdown.wait() => return,
            _ = sweep.tick() => {}
        }
        let alive = tokio::select! {
            _ = shutdown.wait() => return,
            alive = mate_mesh::alive_ids(&session, &keys, mate_keyspace::Role::Gateway) => alive,
        };
        let now = Instant::now();
        let mut claims = shared.claims();
        match alive {
            Ok(ids) => {
                for robot in ids
                    .iter()
                    .filter_map(|id| id.strip_prefix("robot")?.parse().ok())
                {
                    claims.renew(robot, now);
                }
            }
            Err(err) => tracing::debug!(error = %err, "gateway liveliness unknown this sweep"),
        }
        for (robot, claim) in claims.expire(now) {
            tracing::warn!(robot, device = %claim.device_id, "claim lease ran out: robot freed");
        }
    }
}

pub(crate) struct Control {
    shared: Arc<Shared>,
    claim: Served,
    leave: Served,
    scene: Served,
    clock: Served,
    episode: Served,
    history: Served,
    episode_tx: mpsc::Sender<ControlRequest>,
}

impl Control {
    pub async fn declare(
        session: &mate_mesh::Session,
        keys: &Keys,
        shared: Arc<Shared>,
        episode_tx: mpsc::Sender<ControlRequest>,
    ) -> Result<Self, MeshError> {
        Ok(Self {
            claim: serve(session, keys.control_claim(), 64).await?,
            leave: serve(session, keys.control_leave(), 64).await?,
            scene: serve(session, keys.control_scene(), 64).await?,
            clock: serve(session, keys.control_clock(), 256).await?,
            episode: serve(session, keys.control_episode(), 16).await?,
            history: serve(session, keys.control_history(), 64).await?,
            shared,
            episode_tx,
        })
    }

    /// Answers control queries until shutdown. Failed replies are logged: the asker times out.
    pub async fn serve(mut self, shutdown: Shutdown) {
        loop {
            let result = tokio::select! {
                _ = shutdown.wait() => return,
                Some(q) = self.clock.rx.recv() => self.on_clock(&q).await,
                Some(q) = self.claim.rx.recv() => self.on_claim(&q).await,
                Some(q) = self.leave.rx.recv() => self.on_leave(&q).await,
                Some(q) = self.scene.rx.recv() => self.on_scene(&q).await,
                Some(q) = self.episode.rx.recv() => self.on_episode(q).await,
                Some(q) = self.history.rx.recv() => self.on_history(&q).await,
            };
            if let Err(err) = result {
                tracing::warn!(error = %err, "control reply failed");
            }
        }
    }

    async fn on_clock(&self, query: &zenoh::query::Query) -> Result<(), MeshError> {
        let received = wall_nanos();
        let Ok(req) = query_payload::<v1::ClockSyncRequest>(query) else {
            return reply_error(query, "malformed ClockSyncRequest").await;
        };
        let answer = v1::ClockSyncReply {
            client_send_nanos: req.client_send_nanos,
            server_receive_nanos: received,
            current_tick: self.shared.tick.load(Ordering::Acquire),
            current_tick_wall_nanos: self.shared.tick_wall_nanos.load(Ordering::Acquire),
            period_nanos: self.shared.period_nanos,
            authority_instance: self.shared.instance,
            server_send_nanos: wall_nanos(),
        };
        reply(query, &answer).await
    }

    async fn on_claim(&self, query: &zenoh::query::Query) -> Result<(), MeshError> {
        let Ok(req) = query_payload::<v1::ClaimRequest>(query) else {
            return reply_error(query, "malformed ClaimRequest").await;
        };
        // Routers' access control admits a gateway only on its own robot's claim key, so the
        // key and the request must name the same robot.
        if key_robot(query) != Some(req.robot_index) {
            return reply_error(query, "the claim key names another robot than the request").await;
        }
        let session_ok = if req.session == self.shared.session_id {
            Ok(())
        } else {
            Err(ClaimError::WrongSession {
                got: req.session.clone(),
                ours: self.shared.session_id.clone(),
            })
        };
        let count = self.shared.robot_count();
        let result = self.shared.claims().claim(
            session_ok,
            req.robot_index,
            count,
            &req.device_id,
            &req.operator,
            &req.claim_token_v2,
            Instant::now(),
        );
        let answer = match result {
            Ok(token) => {
                tracing::info!(robot = req.robot_index, device = %req.device_id, "claim accepted");
                v1::ClaimReply {
                    accepted: true,
                    claim_token: token.legacy(),
                    claim_token_v2: token.bytes().to_vec(),
                    robot_index: req.robot_index,
                    robot_count: count,
                    role: self.shared.role(req.robot_index),
                    reason: String::new(),
                }
            }
            Err(err) => {
                tracing::warn!(robot = req.robot_index, device = %req.device_id, reason = %err, "claim refused");
                v1::ClaimReply {
                    accepted: false,
                    reason: err.to_string(),
                    robot_index: req.robot_index,
                    robot_count: count,
                    ..Default::default()
                }
            }
        };
        reply(query, &answer).await
    }

    async fn on_history(&self, query: &zenoh::query::Query) -> Result<(), MeshError> {
        let Ok(req) = query_payload::<v1::HistoryRequest>(query) else {
            return reply_error(query, "malformed HistoryRequest").await;
        };
        let answer = self.shared.history.reply(&req);
        reply(query, &answer).await
    }

    async fn on_leave(&self, query: &zenoh::query::Query) -> Result<(), MeshError> {
        let Ok(req) = query_payload::<v1::LeaveRequest>(query) else {
            return reply_error(query, "malformed LeaveRequest").await;
        };
        if key_robot(query) != Some(req.robot_index) {
            return reply_error(query, "the leave key names another robot than the request").await;
        }
        let ok = self
            .shared
            .claims()
            .leave(req.robot_index, &req.device_id, &req.claim_token_v2);
        let reason = if ok {
            String::new()
        } else {
            "no such claim".to_owned()
        };
        reply(query, &v1::LeaveReply { ok, reason }).await
    }

    async fn on_scene(&self, query: &zenoh::query::Query) -> Result<(), MeshError> {
        let description = lock(&self.shared.scene).clone();
        reply(query, &description).await
    }

    /// Forwards to the tick loop and answers from a task of its own, so that clock-sync replies
    /// are not delayed while the world is rebuilt for a new episode.
    async fn on_episode(&self, query: zenoh::query::Query) -> Result<(), MeshError> {
        let Ok(req) = query_payload::<v1::EpisodeControl>(&query) else {
            return reply_error(&query, "malformed EpisodeControl").await;
        };
        let (tx, rx) = oneshot::channel();
        if self.episode_tx.send((req, tx)).await.is_err() {
            return reply_error(&query, "authority is shutting down").await;
        }
        tokio::spawn(async move {
            let result = match rx.await {
                Ok(answer) => reply(&query, &answer).await,
                Err(_) => reply_error(&query, "authority is shutting down").await,
            };
            if let Err(err) = result {
                tracing::warn!(error = %err, "episode control reply failed");
            }
        });
        Ok(())
    }
}
