//! A renderer worker of the pool: live head-camera stereo streams for every robot.
//!
//! Workers announce themselves with liveliness tokens (`alive/renderer/{id}`) and share the live
//! streams out without a coordinator by rendezvous hashing: robot r's stream belongs to the live
//! worker with the highest `hash(worker id, r)`. Every worker re-reads the membership every
//! `membership_poll_secs` (0.25 s), so when a worker dies (its token goes with its session) or
//! joins, only that worker's streams move, within one poll; two workers can both render a
//! stream only until the slower of them polls.
//!
//! Each worker keeps the newest world state (a ring of one: it never works through a backlog)
//! and renders its robots from it at `fps` frames per second of wall time: a frame is due when
//! a new world state arrives and `1/fps` has passed since the previous one was due, so the
//! frame shows the tick that just arrived. Rendering and JPEG encoding run on a named thread
//! (wgpu blocks), handed one job at a time through a bounded channel; a job that finds the
//! thread busy is dropped and counted. Frames go out as `CameraFrame`s on
//! `robot/{r}/camera/{camera}` (side-by-side stereo JPEG, stamped with the tick they show), and
//! the calibration beside them on `robot/{r}/calibration/{camera}` once a second.
//!
//! Each worker also takes offline re-render leases ([`offline`]) on its queryable
//! `render/lease/{id}`: `mate render --pool` sends a chunk of frames with everything needed to
//! render them (scene name and hash, cameras, colours, the world states), the worker answers
//! with the encoded frames. The queryable's callback only `try_send`s into a bounded queue (a
//! full queue is answered "busy" at once); the lease is validated in the service's task (a bad
//! one gets an error reply and is counted) and handed to the render thread through a second
//! bounded channel. The render thread serves the live streams first: it takes a lease only when
//! no live job waits, and looks at the live channel again every few frames of the lease.
//!
//! The other side of those leases lives here too: [`rerender`] is the offline re-render
//! (`mate render`), with the lease book, the thread mode and the pool's coordinator; [`bench`]
//! measures it (`mate bench --render-pool`); [`synthetic`] writes the episodes its tests and
//! benchmarks render.

pub mod bench;
pub mod offline;
pub mod rerender;
pub mod synthetic;

use mate_keyspace::{Keys, Role};
use mate_kinematics::RobotModel;
use mate_mesh::{
    MeshConfig, MeshError, Publisher, Shutdown, alive_ids, query, query_payload, reply,
    reply_error, serve, subscribe_latest,
};
use mate_proto::v1;
use mate_render::{JpegEncoder, StereoConfig, StereoRenderer};
use mate_scene::Scene;
use offline::{ChunkRenderer, Lease};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::sync::Arc;
use std::sync::mpsc::{Receiver, SyncSender, TryRecvError, TrySendError};
use std::time::{Duration, Instant};

/// Lease queries the queryable's callback may queue before it answers "busy".
const LEASE_QUERY_QUEUE: usize = 4;
/// Validated leases waiting for the render thread; a coordinator keeps at most two in flight
/// per worker, so two wait while one renders.
const LEASE_QUEUE: usize = 2;

/// Renderer settings.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RendererConfig {
    /// Session id.
    pub session: String,
    /// Worker id (unique in the pool).
    pub id: String,
    /// Camera name of the live stream (the key's last chunk).
    pub camera: String,
    /// Frames per second of wall time, per robot.
    pub fps: f64,
    /// Each eye's image and the stereo rig.
    pub stereo: StereoConfig,
    /// JPEG quality (1–100).
    pub jpeg_quality: i32,
    /// How often the pool membership is re-read (s).
    pub membership_poll_secs: f64,
    /// How often the calibration is re-published and the scene re-checked (s).
    pub calibration_every_secs: f64,
    /// Serve `/livez` and `/readyz` here (e.g. `0.0.0.0:8081`; [`mate_mesh::health`]); `None`
    /// (the default): no health endpoint.
    pub health_listen: Option<String>,
    /// How to join the mesh.
    pub mesh: MeshConfig,
}

impl Default for RendererConfig {
    fn default() -> Self {
        Self {
            session: "default".into(),
            id: "renderer-0".into(),
            camera: "head_stereo".into(),
            fps: 30.0,
            stereo: StereoConfig::default(),
            jpeg_quality: 80,
            membership_poll_secs: 0.25,
            calibration_every_secs: 1.0,
            health_listen: None,
            mesh: MeshConfig::default(),
        }
    }
}

/// Why the renderer stopped.
#[derive(Debug, thiserror::Error)]
pub enum RendererError {
    /// A Zenoh operation failed.
    #[error("mesh failure")]
    Mesh(#[from] MeshError),
    /// The render thread failed (no Vulkan adapter, device lost, a scene that does not load).
    #[error("render thread failed: {0}")]
    Render(String),
    /// Settings that cannot work.
    #[error("invalid renderer settings: {0}")]
    Config(String),
    /// The health endpoint could not start.
    #[error("health endpoint")]
    Health(#[from] mate_mesh::health::HealthError),
}

/// FNV-1a of the worker id and the robot index: stable across processes and versions.
fn rendezvous_score(worker: &str, robot: u32) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in worker.bytes().chain(robot.to_le_bytes()) {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01B3);
    }
    h
}

/// The worker that owns robot `robot`'s stream among `workers`.
pub fn owner(workers: &[String], robot: u32) -> Option<&str> {
    workers
        .iter()
        .max_by_key(|w| (rendezvous_score(w, robot), w.as_str()))
        .map(String::as_str)
}

/// The scene a job renders, identified by its file's hash.
struct SceneSpec {
    sha256: String,
    scene: Scene,
    robot: RobotModel,
}

/// One due frame: the robots this worker owns at one world state.
struct Job {
    scene: Arc<SceneSpec>,
    world: v1::WorldState,
    robots: Vec<u32>,
}

/// An encoded stereo frame.
struct Rendered {
    tick: u64,
    robot: u32,
    jpeg: Vec<u8>,
    width_px: u32,
    height_px: u32,
}

/// The calibration of robot `robot`'s stream.
pub fn calibration(config: &RendererConfig, robot: u32, frame: &str) -> v1::CameraCalibration {
    let k = config.stereo.intrinsics();
    v1::CameraCalibration {
        robot_index: robot,
        camera: config.camera.clone(),
        eye_width_px: config.stereo.width_px,
        eye_height_px: config.stereo.height_px,
        fx_px: k.fx_px,
        fy_px: k.fy_px,
        cx_px: k.cx_px,
        cy_px: k.cy_px,
        baseline_m: config.stereo.baseline_m,
        frame: frame.to_owned(),
        near_m: config.stereo.near_m,
        far_m: config.stereo.far_m,
        fps: config.fps,
    }
}

/// What the render thread hands back.
enum Output {
    /// A live frame (or why the live renderer failed, which ends the worker).
    Live(Result<Rendered, String>),
    /// The answer to lease `seq`: its chunk, or why it could not be rendered.
    Lease(u64, Result<v1::RenderedChunk, String>),
}

/// The render thread's inputs: live jobs (a ring of one), leases (a short FIFO), and a doorbell
/// rung after every send so that the thread can sleep on one channel while watching two.
struct Inbox {
    live: Receiver<Job>,
    leases: Receiver<(u64, Lease)>,
    bell: Receiver<()>,
}

/// The live side of the render thread: the current scene's renderer and the encoder.
struct LiveRenderer {
    stereo: StereoConfig,
    current: Option<(String, StereoRenderer)>,
    encoder: JpegEncoder,
}

impl LiveRenderer {
    /// Renders one live job; `Err` when the thread must end (the error went out already).
    fn render(&mut self, job: Job, out: &tokio::sync::mpsc::Sender<Output>) -> Result<(), ()> {
        let fail = |e: &dyn std::error::Error| {
            let _ = out.blocking_send(Output::Live(Err(mate_mesh::error_chain(e))));
        };
        if self
            .current
            .as_ref()
            .is_none_or(|(sha, _)| *sha != job.scene.sha256)
        {
            // Two slots: the second robot renders while the first is encoded.
            match StereoRenderer::new(&job.scene.scene, &job.scene.robot, self.stereo, 2) {
                Ok(r) => {
                    tracing::info!(adapter = r.adapter(), "renderer ready for the scene");
                    self.current = Some((job.scene.sha256.clone(), r));
                }
                Err(e) => {
                    fail(&e);
                    return Err(());
                }
            }
        }
        let Some((_, renderer)) = self.current.as_mut() else {
            return Ok(());
        };
        let views: Vec<_> = job
            .robots
            .iter()
            .filter_map(|r| Some((&job.world, *r, renderer.world_from_camera(&job.world, *r)?)))
            .collect();
        let encoder = &mut self.encoder;
        let result = renderer.render_many(views, |image| {
            let jpeg = encoder.encode(&image.rgba, image.width_px, image.height_px)?;
            let _ = out.blocking_send(Output::Live(Ok(Rendered {
                tick: image.tick,
                robot: image.robot_index,
                jpeg,
                width_px: image.width_px,
                height_px: image.height_px,
            })));
            Ok(())
        });
        result.map_err(|e| fail(&e))
    }
}

/// Renders one lease with the cached renderers of its setup (built anew when the setup
/// changes), serving live jobs between batches of its frames.
fn render_lease(
    id: &str,
    cache: &mut Option<ChunkRenderer>,
    lease: &Lease,
    mut between: impl FnMut(),
) -> Result<v1::RenderedChunk, String> {
    let began = Instant::now();
    if cache.as_ref().is_none_or(|c| *c.setup() != lease.setup) {
        // Drop the old devices before making new ones.
        *cache = None;
        *cache = Some(ChunkRenderer::load(&lease.setup).map_err(|e| mate_mesh::error_chain(&e))?);
    }
    let Some(renderer) = cache.as_mut() else {
        return Err("no renderer".into());
    };
    let frames = renderer
        .render(&lease.frames, &lease.worlds, &mut between)
        .map_err(|e| mate_mesh::error_chain(&e))?;
    Ok(v1::RenderedChunk {
        job_id: lease.job_id.clone(),
        chunk: lease.chunk,
        renderer_id: id.to_owned(),
        frames: frames.iter().map(v1::RenderedFrame::from).collect(),
        render_secs: began.elapsed().as_secs_f64(),
    })
}

/// The render thread: live jobs first, then leases; a live renderer that fails ends it.
fn render_thread(
    id: String,
    stereo: StereoConfig,
    quality: i32,
    inbox: Inbox,
    out: tokio::sync::mpsc::Sender<Output>,
    health: mate_mesh::health::Health,
) {
    // Ready once a Vulkan device opens (a GPU, else lavapipe): a pod without one says so in its
    // readiness rather than at its first frame. Scenes get devices of their own as they come.
    match mate_render::Gpu::new(16, 16, 1) {
        Ok(gpu) => {
            tracing::info!(adapter = gpu.adapter(), "render device up");
            health.set_ready();
        }
        Err(e) => health.set_not_ready(format!("no render device: {}", mate_mesh::error_chain(&e))),
    }
    let mut live = match JpegEncoder::new(quality) {
        Ok(encoder) => LiveRenderer {
            stereo,
            current: None,
            encoder,
        },
        Err(e) => {
            let _ = out.blocking_send(Output::Live(Err(mate_mesh::error_chain(&e))));
            return;
        }
    };
    let mut offline: Option<ChunkRenderer> = None;
    loop {
        match inbox.live.try_recv() {
            Ok(job) => {
                if live.render(job, &out).is_err() {
                    return;
                }
                continue;
            }
            Err(TryRecvError::Disconnected) => return,
            Err(TryRecvError::Empty) => {}
        }
        match inbox.leases.try_recv() {
            Ok((seq, lease)) => {
                let mut live_failed = false;
                let result = render_lease(&id, &mut offline, &lease, || {
                    // Live streams keep their rate while the lease renders.
                    while !live_failed && let Ok(job) = inbox.live.try_recv() {
                        live_failed = live.render(job, &out).is_err();
                    }
                });
                let _ = out.blocking_send(Output::Lease(seq, result));
                if live_failed {
                    return;
                }
                continue;
            }
            Err(TryRecvError::Disconnected) => return,
            Err(TryRecvError::Empty) => {}
        }
        if inbox.bell.recv().is_err() {
            return;
        }
    }
}

/// Sends `item` without blocking and rings the render thread's doorbell.
fn hand_over<T>(tx: &SyncSender<T>, bell: &SyncSender<()>, item: T) -> Result<(), TrySendError<T>> {
    tx.try_send(item)?;
    // A full doorbell already holds a ring the thread has not seen.
    let _ = bell.try_send(());
    Ok(())
}

/// What became of the lease queries a worker received.
#[derive(Debug, Default, Clone, Copy)]
struct LeaseStats {
    /// Rendered and answered.
    rendered: u64,
    /// Refused by validation (error reply).
    invalid: u64,
    /// Refused because the render thread's queue was full ("busy" reply).
    busy: u64,
    /// Valid but failed to render (error reply).
    failed: u64,
}

/// Answers `query` with an error from a task (the reply may wait on the network).
fn spawn_reply_error(query: zenoh::query::Query, message: String) {
    tokio::spawn(async move {
        let _ = reply_error(&query, &message).await;
    });
}

/// Asks the authority for its scene.
async fn fetch_scene(session: &mate_mesh::Session, keys: &Keys) -> Option<SceneSpec> {
    let description = query::<_, v1::SceneDescription>(
        session,
        &keys.control_scene(),
        &v1::SceneDescription::default(),
        Duration::from_millis(500),
    )
    .await
    .ok()?;
    let path = std::path::PathBuf::from(format!("{}.toml", description.task));
    let scene = match Scene::from_toml_str(&description.scene_toml, &path) {
        Ok(s) => s,
        Err(e) => {
            tracing::warn!(error = %mate_mesh::error_chain(&e), "the authority's scene does not load");
            return None;
        }
    };
    let robot = match description.robot_files.first() {
        Some(file) => RobotModel::from_toml_str(&file.text),
        None => RobotModel::builtin_g1(),
    };
    let robot = match robot {
        Ok(r) => r,
        Err(e) => {
            tracing::warn!(error = %mate_mesh::error_chain(&e), "the authority's robot file does not load");
            return None;
        }
    };
    Some(SceneSpec {
        sha256: description.scene_sha256,
        scene,
        robot,
    })
}

/// Runs a renderer worker until `shutdown`.
pub async fn run(
    config: RendererConfig,
    session: mate_mesh::Session,
    shutdown: Shutdown,
) -> Result<(), RendererError> {
    if let Some(problem) = config.stereo.problem() {
        return Err(RendererError::Config(problem));
    }
    if !(config.fps.is_finite() && config.fps > 0.0 && config.fps <= 240.0) {
        return Err(RendererError::Config(format!(
            "fps {} must be in (0, 240]",
            config.fps
        )));
    }
    let (health, health_server) =
        mate_mesh::health::start("renderer", config.health_listen.as_deref(), &shutdown).await?;
    if let Some(server) = &health_server {
        tracing::info!("health endpoint on {}", server.url());
    }
    let keys = Keys::new(&config.session).map_err(MeshError::from)?;
    mate_keyspace::check_id("camera name", &config.camera).map_err(MeshError::from)?;
    let mut latest = subscribe_latest(&session, keys.world_state()).await?;
    // The lease queryable is declared before the liveliness token, so a coordinator that sees
    // the token can lease at once.
    let mut leases = serve(
        &session,
        keys.render_lease(&config.id).map_err(MeshError::from)?,
        LEASE_QUERY_QUEUE,
    )
    .await?;
    let _alive = mate_mesh::declare_alive(&session, &keys, Role::Renderer, &config.id).await?;
    let (job_tx, job_rx) = std::sync::mpsc::sync_channel::<Job>(1);
    let (lease_tx, lease_rx) = std::sync::mpsc::sync_channel::<(u64, Lease)>(LEASE_QUEUE);
    let (bell_tx, bell_rx) = std::sync::mpsc::sync_channel::<()>(1);
    let (out_tx, mut out_rx) = tokio::sync::mpsc::channel(8);
    let (stereo, quality, id) = (config.stereo, config.jpeg_quality, config.id.clone());
    let inbox = Inbox {
        live: job_rx,
        leases: lease_rx,
        bell: bell_rx,
    };
    let thread_health = health.clone();
    let thread = std::thread::Builder::new()
        .name(format!("render-{}", config.id))
        .spawn(move || render_thread(id, stereo, quality, inbox, out_tx, thread_health))
        .map_err(|e| RendererError::Render(e.to_string()))?;
    // Lease queries waiting for their chunk, by sequence number.
    let mut pending: BTreeMap<u64, zenoh::query::Query> = BTreeMap::new();
    let mut lease_seq = 0u64;
    let mut lease_stats = LeaseStats::default();
    let mut frames: BTreeMap<u32, Publisher<v1::CameraFrame>> = BTreeMap::new();
    let mut calibrations: BTreeMap<u32, Publisher<v1::CameraCalibration>> = BTreeMap::new();
    let mut scene: Option<Arc<SceneSpec>> = None;
    let mut workers = vec![config.id.clone()];
    // The membership is read by a task of its own, so a slow liveliness query never holds up
    // a frame.
    let (members_tx, mut members) = tokio::sync::watch::channel(workers.clone());
    let membership = tokio::spawn({
        let (session, keys) = (session.clone(), keys.clone());
        let poll_every = Duration::from_secs_f64(config.membership_poll_secs);
        async move {
            let mut poll = tokio::time::interval(poll_every);
            poll.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
            loop {
                poll.tick().await;
                if let Ok(ids) = alive_ids(&session, &keys, Role::Renderer).await
                    && !ids.is_empty()
                    && members_tx.send(ids).is_err()
                {
                    return;
                }
            }
        }
    });
    let mut recheck = tokio::time::interval(Duration::from_secs_f64(config.calibration_every_secs));
    let period = Duration::from_secs_f64(1.0 / config.fps);
    let mut next_due = Instant::now();
    let mut last_tick = None;
    let (mut dropped_jobs, mut published) = (0u64, 0u64);
    let camera_frame = "head_camera";
    tracing::info!(id = %config.id, camera = %config.camera, fps = config.fps, "renderer ready");
    let result = loop {
        health.beat();
        tokio::select! {
            _ = shutdown.wait() => break Ok(()),
            _ = tokio::time::sleep(mate_mesh::health::BEAT_EVERY) => {}
            changed = members.changed() => {
                if changed.is_ok() {
                    workers = members.borrow_and_update().clone();
                }
            }
            _ = recheck.tick() => {
                if let Some(fresh) = fetch_scene(&session, &keys).await
                    && scene.as_ref().is_none_or(|s| s.sha256 != fresh.sha256) {
                        scene = Some(Arc::new(fresh));
                    }
                for (robot, publisher) in &calibrations {
                    if owner(&workers, *robot) == Some(config.id.as_str()) {
                        publisher.put(&calibration(&config, *robot, camera_frame)).await?;
                    }
                }
                if dropped_jobs > 0 {
                    tracing::debug!(dropped_jobs, published, "render thread fell behind");
                }
            }
            query = leases.rx.recv() => {
                let Some(query) = query else { break Ok(()) };
                let lease = query_payload::<v1::RenderLease>(&query)
                    .map_err(|e| mate_mesh::error_chain(&e))
                    .and_then(|wire| Lease::try_from(wire).map_err(|e| mate_mesh::error_chain(&e)));
                let lease = match lease {
                    Ok(lease) => lease,
                    Err(e) => {
                        lease_stats.invalid += 1;
                        tracing::warn!(error = %e, "refused a lease");
                        spawn_reply_error(query, e);
                        continue;
                    }
                };
                lease_seq += 1;
                match hand_over(&lease_tx, &bell_tx, (lease_seq, lease)) {
                    Ok(()) => {
                        pending.insert(lease_seq, query);
                    }
                    Err(TrySendError::Full(_)) => {
                        lease_stats.busy += 1;
                        spawn_reply_error(query, "busy: lease queue full".into());
                    }
                    Err(TrySendError::Disconnected(_)) => {
                        break Err(RendererError::Render("render thread ended".into()));
                    }
                }
            }
            rendered = out_rx.recv() => {
                let rendered = match rendered {
                    None => break Err(RendererError::Render("render thread ended".into())),
                    Some(Output::Live(Ok(r))) => r,
                    Some(Output::Live(Err(e))) => break Err(RendererError::Render(e)),
                    Some(Output::Lease(seq, result)) => {
                        let Some(query) = pending.remove(&seq) else { continue };
                        match result {
                            Ok(chunk) => {
                                lease_stats.rendered += 1;
                                // Replies of a megabyte or more: sent from a task of their own so
                                // the live streams never wait on them.
                                tokio::spawn(async move {
                                    if let Err(e) = reply(&query, &chunk).await {
                                        tracing::warn!(error = %mate_mesh::error_chain(&e), "lease reply failed");
                                    }
                                });
                            }
                            Err(e) => {
                                lease_stats.failed += 1;
                                tracing::warn!(error = %e, "lease failed");
                                spawn_reply_error(query, e);
                            }
                        }
                        continue;
                    }
                };
                let robot = rendered.robot;
                if let std::collections::btree_map::Entry::Vacant(slot) = frames.entry(robot) {
                    slot.insert(Publisher::declare(&session, keys.camera(robot, &config.camera).map_err(MeshError::from)?).await?);
                }
                if let std::collections::btree_map::Entry::Vacant(slot) = calibrations.entry(robot) {
                    let publisher = Publisher::declare(&session, keys.camera_calibration(robot, &config.camera).map_err(MeshError::from)?).await?;
                    publisher.put(&calibration(&config, robot, camera_frame)).await?;
                    slot.insert(publisher);
                }
                let frame = v1::CameraFrame {
                    tick: rendered.tick,
                    robot_index: robot,
                    camera: config.camera.clone(),
                    format: "jpeg".into(),
                    width: rendered.width_px,
                    height: rendered.height_px,
                    data: rendered.jpeg,
                    renderer_id: config.id.clone(),
                };
                if let Some(publisher) = frames.get(&robot) {
                    publisher.put(&frame).await?;
                    published += 1;
                }
            }
            changed = latest.rx.changed() => {
                if changed.is_err() {
                    break Ok(());
                }
                let now = Instant::now();
                if now < next_due {
                    // Seen: the frame waits for the next world state after it falls due.
                    latest.rx.mark_unchanged();
                    continue;
                }
                let Some(sample) = latest.rx.borrow_and_update().clone() else { continue };
                let Ok(world) = sample.decode::<v1::WorldState>() else { continue };
                if last_tick == Some(world.tick) {
                    continue;
                }
                if scene.is_none() {
                    scene = fetch_scene(&session, &keys).await.map(Arc::new);
                }
                let Some(spec) = scene.clone() else { continue };
                // Keep the frame clock on its grid, but never more than a period behind.
                next_due = (next_due + period).max(now.checked_sub(period).unwrap_or(now));
                last_tick = Some(world.tick);
                let robots: Vec<u32> = mate_render::SceneModel::robots_in(&world)
                    .into_iter()
                    .filter(|r| owner(&workers, *r) == Some(config.id.as_str()))
                    .collect();
                if robots.is_empty() {
                    continue;
                }
                match hand_over(&job_tx, &bell_tx, Job { scene: spec, world, robots }) {
                    Ok(()) => {}
                    Err(std::sync::mpsc::TrySendError::Full(_)) => dropped_jobs += 1,
                    Err(std::sync::mpsc::TrySendError::Disconnected(_)) => {
                        break Err(RendererError::Render("render thread ended".into()));
                    }
                }
            }
        }
    };
    membership.abort();
    drop(job_tx);
    drop(lease_tx);
    drop(bell_tx);
    // Leases still queued get no reply: dropping their queries ends them, and the coordinator
    // re-issues them once this worker's liveliness token is gone.
    drop(pending);
    // The thread ends once its current job is done and it sees the closed channel; drain its
    // output so a blocked send cannot keep it alive.
    out_rx.close();
    let _ = tokio::task::spawn_blocking(move || thread.join()).await;
    tracing::info!(
        id = %config.id,
        published,
        dropped_jobs,
        leases_rendered = lease_stats.rendered,
        leases_invalid = lease_stats.invalid,
        leases_busy = lease_stats.busy + leases.stats.dropped(),
        leases_failed = lease_stats.failed,
        "renderer stopped"
    );
    result
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rendezvous_moves_only_the_dead_workers_streams() {
        let three: Vec<String> = ["a", "b", "c"].map(String::from).to_vec();
        let before: Vec<_> = (0..64)
            .map(|r| owner(&three, r).map(str::to_owned))
            .collect();
        let two: Vec<String> = ["a", "c"].map(String::from).to_vec();
        for r in 0..64u32 {
            let now = owner(&two, r).map(str::to_owned);
            if before[r as usize].as_deref() != Some("b") {
                assert_eq!(
                    now, before[r as usize],
                    "robot {r} moved though its worker lived"
                );
            }
        }
        // Every worker gets some of 64 streams.
        for w in &three {
            assert!(before.iter().any(|o| o.as_deref() == Some(w.as_str())));
        }
        assert!(owner(&[], 0).is_none());
    }

    #[test]
    fn calibration_describes_the_stereo_rig() {
        let config = RendererConfig::default();
        let c = calibration(&config, 1, "head_camera");
        assert_eq!((c.eye_width_px, c.eye_height_px), (640, 480));
        assert!((c.cx_px - 319.5).abs() < 1e-12 && (c.cy_px - 239.5).abs() < 1e-12);
        // 1.2 rad across 640 px: fx = 320 / tan(0.6).
        assert!((c.fx_px - 320.0 / 0.6_f64.tan()).abs() < 1e-9);
        assert_eq!(c.baseline_m, 0.06);
    }
}
