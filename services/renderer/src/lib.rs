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

use mate_keyspace::{Keys, Role};
use mate_kinematics::RobotModel;
use mate_mesh::{MeshConfig, MeshError, Publisher, Shutdown, alive_ids, query, subscribe_latest};
use mate_proto::v1;
use mate_render::{JpegEncoder, StereoConfig, StereoRenderer};
use mate_world::Scene;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::sync::Arc;
use std::time::{Duration, Instant};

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

/// The render thread: builds a renderer per scene, renders and encodes each job's views.
fn render_thread(
    stereo: StereoConfig,
    quality: i32,
    jobs: std::sync::mpsc::Receiver<Job>,
    out: tokio::sync::mpsc::Sender<Result<Rendered, String>>,
) {
    let mut current: Option<(String, StereoRenderer)> = None;
    let mut encoder = match JpegEncoder::new(quality) {
        Ok(e) => e,
        Err(e) => {
            let _ = out.blocking_send(Err(mate_mesh::error_chain(&e)));
            return;
        }
    };
    while let Ok(job) = jobs.recv() {
        if current
            .as_ref()
            .is_none_or(|(sha, _)| *sha != job.scene.sha256)
        {
            // Two slots: the second robot renders while the first is encoded.
            match StereoRenderer::new(&job.scene.scene, &job.scene.robot, stereo, 2) {
                Ok(r) => {
                    tracing::info!(adapter = r.adapter(), "renderer ready for the scene");
                    current = Some((job.scene.sha256.clone(), r));
                }
                Err(e) => {
                    let _ = out.blocking_send(Err(mate_mesh::error_chain(&e)));
                    return;
                }
            }
        }
        let Some((_, renderer)) = current.as_mut() else {
            continue;
        };
        let views: Vec<_> = job
            .robots
            .iter()
            .filter_map(|r| Some((&job.world, *r, renderer.world_from_camera(&job.world, *r)?)))
            .collect();
        let result = renderer.render_many(views, |image| {
            let jpeg = encoder.encode(&image.rgba, image.width_px, image.height_px)?;
            let _ = out.blocking_send(Ok(Rendered {
                tick: image.tick,
                robot: image.robot_index,
                jpeg,
                width_px: image.width_px,
                height_px: image.height_px,
            }));
            Ok(())
        });
        if let Err(e) = result {
            let _ = out.blocking_send(Err(mate_mesh::error_chain(&e)));
            return;
        }
    }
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
    let keys = Keys::new(&config.session).map_err(MeshError::from)?;
    mate_keyspace::check_id("camera name", &config.camera).map_err(MeshError::from)?;
    let mut latest = subscribe_latest(&session, keys.world_state()).await?;
    let _alive = mate_mesh::declare_alive(&session, &keys, Role::Renderer, &config.id).await?;
    let (job_tx, job_rx) = std::sync::mpsc::sync_channel::<Job>(1);
    let (out_tx, mut out_rx) = tokio::sync::mpsc::channel(8);
    let (stereo, quality) = (config.stereo, config.jpeg_quality);
    let thread = std::thread::Builder::new()
        .name(format!("render-{}", config.id))
        .spawn(move || render_thread(stereo, quality, job_rx, out_tx))
        .map_err(|e| RendererError::Render(e.to_string()))?;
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
        tokio::select! {
            _ = shutdown.wait() => break Ok(()),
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
            rendered = out_rx.recv() => {
                let Some(rendered) = rendered else {
                    break Err(RendererError::Render("render thread ended".into()));
                };
                let rendered = match rendered {
                    Ok(r) => r,
                    Err(e) => break Err(RendererError::Render(e)),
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
                match job_tx.try_send(Job { scene: spec, world, robots }) {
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
    // The thread ends once its current job is done and it sees the closed channel; drain its
    // output so a blocked send cannot keep it alive.
    out_rx.close();
    let _ = tokio::task::spawn_blocking(move || thread.join()).await;
    tracing::info!(id = %config.id, published, dropped_jobs, "renderer stopped");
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
