//! `mate render <episode.mcap> --cameras <file> [--appearance <file>]`: re-render a recorded
//! episode's world states through new cameras and colours into a new MCAP file.
//!
//! The camera ticks are those where a frame of `fps` (of sim time) falls due: tick t is one if
//! `floor(t · period · fps)` grows from t − 1 to t, plus the first tick. Every (camera tick,
//! camera, robot) is one frame; frames are cut into chunks of `chunk_frames` and handed out to
//! the workers as leases. A worker that dies (or holds a lease past `lease_secs`) has its
//! lease re-issued to another; a chunk completed twice is kept once. Each worker has its own
//! renderer, and the output is assembled in (tick, camera, robot) order, so the file is the same
//! byte for byte whatever the number of workers and however the leases fell.
//!
//! The workers are either threads of this process ([`rerender`], `--workers N`), each with its
//! own wgpu device, or the renderer pool's processes over Zenoh ([`rerender_pool`], `--pool`,
//! see [`pool`]): a lease is then a query on the worker's `render/lease/{id}` whose
//! `RenderLease` payload carries the scene's name and hash, the cameras, the colours and the
//! chunk's world states, answered by a `RenderedChunk` with the encoded frames. Both modes
//! render through the same [`ChunkRenderer`] and write the same [`v1::CameraFrame`]s, so their
//! outputs are equal byte for byte too.
//!
//! The cameras file:
//! ```toml
//! fps = 30.0                       # frames per second of sim time
//! [[camera]]
//! name = "head_wide"               # the channel `/robot/{r}/camera/{name}`
//! mount = "head_camera"            # a frame or link of the robot file
//! xyz_m = [0.0, 0.0, 0.0]          # the camera in that frame
//! rpy_rad = [0.0, 0.0, 0.0]
//! robots = [0, 1]                  # default: every robot
//! stereo = { width_px = 640, height_px = 480, horizontal_fov_rad = 1.6, baseline_m = 0.06 }
//! ```

pub mod pool;

pub use mate_renderer::offline::FrameJob;
pub use pool::{PoolOptions, rerender_pool};

use anyhow::{Context, bail};
use mate_proto::v1;
use mate_render::{Appearance, StereoConfig};
use mate_renderer::offline::{ChunkRenderer, OfflineCamera, OfflineSetup, RenderedFrame};
use serde::Deserialize;
use std::collections::{BTreeMap, BTreeSet, VecDeque};
use std::path::Path;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// The cameras of a re-render.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CamerasFile {
    /// Frames per second of sim time.
    #[serde(default = "default_fps")]
    pub fps: f64,
    /// The cameras.
    #[serde(rename = "camera")]
    pub cameras: Vec<CameraSpec>,
}

fn default_fps() -> f64 {
    30.0
}

fn default_mount() -> String {
    "head_camera".into()
}

/// One camera of a re-render.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraSpec {
    /// Channel name.
    pub name: String,
    /// Robot frame or link it is fixed to.
    #[serde(default = "default_mount")]
    pub mount: String,
    /// Position in that frame (m).
    #[serde(default)]
    pub xyz_m: [f64; 3],
    /// Roll, pitch, yaw in that frame (rad).
    #[serde(default)]
    pub rpy_rad: [f64; 3],
    /// Robots to render it for (default every robot of the episode).
    pub robots: Option<Vec<u32>>,
    /// Image size, field of view and baseline.
    #[serde(default)]
    pub stereo: StereoConfig,
}

impl CamerasFile {
    /// Parses and checks a cameras file's text.
    pub fn from_toml_str(text: &str) -> anyhow::Result<Self> {
        let file: CamerasFile = toml::from_str(text).context("not a cameras file")?;
        if !(file.fps.is_finite() && file.fps > 0.0 && file.fps <= 1000.0) {
            bail!("fps {} must be in (0, 1000]", file.fps);
        }
        if file.cameras.is_empty() {
            bail!("a cameras file needs at least one [[camera]]");
        }
        let mut names = BTreeSet::new();
        for c in &file.cameras {
            mate_keyspace::check_id("camera name", &c.name)?;
            if !names.insert(c.name.as_str()) {
                bail!("duplicate camera `{}`", c.name);
            }
            if let Some(problem) = c.stereo.problem() {
                bail!("camera `{}`: {problem}", c.name);
            }
            if c.xyz_m.iter().chain(&c.rpy_rad).any(|v| !v.is_finite()) {
                bail!("camera `{}`: xyz_m and rpy_rad must be finite", c.name);
            }
        }
        Ok(file)
    }
}

/// How the work is shared out.
#[derive(Debug, Clone, PartialEq)]
pub struct RenderOptions {
    /// Worker threads, each with its own renderer.
    pub workers: usize,
    /// Frames per lease.
    pub chunk_frames: usize,
    /// A lease not completed in this time is re-issued.
    pub lease_secs: f64,
    /// JPEG quality.
    pub jpeg_quality: i32,
    /// Fault injection for the lease tests: worker `.0` dies holding its `.1`-th lease
    /// (counting from 1) without completing it.
    pub kill_worker_at_lease: Option<(usize, usize)>,
}

impl Default for RenderOptions {
    fn default() -> Self {
        Self {
            workers: 1,
            chunk_frames: 30,
            lease_secs: 60.0,
            jpeg_quality: 80,
            kill_worker_at_lease: None,
        }
    }
}

/// What a re-render did.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct RenderReport {
    /// Episode re-rendered.
    pub episode_id: String,
    /// Frames written.
    pub frames: u64,
    /// Workers whose chunks were kept.
    pub workers: u64,
    /// Chunks leased out, re-issues included.
    pub leases_issued: u64,
    /// Leases re-issued after their worker died or their time ran out.
    pub leases_reissued: u64,
    /// Seconds of the whole render.
    pub wall_secs: f64,
}

impl std::fmt::Display for RenderReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "re-rendered {}: {} frames in {:.2} s ({:.1} frames/s) by {} workers, {} leases ({} re-issued)",
            self.episode_id,
            self.frames,
            self.wall_secs,
            self.frames as f64 / self.wall_secs.max(1e-9),
            self.workers,
            self.leases_issued,
            self.leases_reissued
        )
    }
}

/// The ticks of `ticks` (sorted) where a frame of `fps` falls due at `period_nanos` per tick.
pub fn camera_ticks(ticks: &[u64], period_nanos: u64, fps: f64) -> Vec<u64> {
    let fps_milli = (fps * 1000.0).round() as u128;
    let frame_of =
        |t: u64| u128::from(t) * u128::from(period_nanos) * fps_milli / 1_000_000_000_000;
    ticks
        .iter()
        .enumerate()
        .filter(|(i, t)| *i == 0 || **t == 0 || frame_of(**t) > frame_of(**t - 1))
        .map(|(_, t)| *t)
        .collect()
}

/// The lease book: chunks pending, leased (to whom, until when) and done.
#[derive(Debug)]
pub struct LeaseBook {
    pending: VecDeque<usize>,
    leased: BTreeMap<usize, (usize, Instant)>,
    done: BTreeSet<usize>,
    chunks: usize,
    lease: Duration,
    /// Leases handed out, re-issues included.
    pub issued: u64,
    /// Leases re-issued.
    pub reissued: u64,
}

impl LeaseBook {
    /// A book of `chunks` chunks, each lease good for `lease`.
    pub fn new(chunks: usize, lease: Duration) -> Self {
        Self {
            pending: (0..chunks).collect(),
            leased: BTreeMap::new(),
            done: BTreeSet::new(),
            chunks,
            lease,
            issued: 0,
            reissued: 0,
        }
    }

    /// The next chunk for `worker`, if any is free; expired leases are free again.
    pub fn lease(&mut self, worker: usize, now: Instant) -> Option<usize> {
        let expired: Vec<usize> = self
            .leased
            .iter()
            .filter(|(_, (_, until))| *until <= now)
            .map(|(c, _)| *c)
            .collect();
        for c in expired {
            self.leased.remove(&c);
            self.pending.push_back(c);
            self.reissued += 1;
        }
        let chunk = self.pending.pop_front()?;
        self.leased.insert(chunk, (worker, now + self.lease));
        self.issued += 1;
        Some(chunk)
    }

    /// Records `chunk` as done; false if it already was (a re-issued lease finished twice).
    pub fn complete(&mut self, chunk: usize) -> bool {
        self.leased.remove(&chunk);
        self.pending.retain(|c| *c != chunk);
        self.done.insert(chunk)
    }

    /// `worker` gave `chunk` back unfinished (an error reply, a query that timed out): it is
    /// pending again, first in line, unless it was already re-issued or done.
    pub fn failed(&mut self, chunk: usize, worker: usize) {
        if self.leased.get(&chunk).is_some_and(|(w, _)| *w == worker) {
            self.leased.remove(&chunk);
            self.pending.push_front(chunk);
            self.reissued += 1;
        }
    }

    /// Chunks done.
    pub fn done(&self) -> usize {
        self.done.len()
    }

    /// `worker` is gone: its leases go back to the pending queue, first in line.
    pub fn worker_died(&mut self, worker: usize) {
        let held: Vec<usize> = self
            .leased
            .iter()
            .filter(|(_, (w, _))| *w == worker)
            .map(|(c, _)| *c)
            .collect();
        for c in held.into_iter().rev() {
            self.leased.remove(&c);
            self.pending.push_front(c);
            self.reissued += 1;
        }
    }

    /// Every chunk is done.
    pub fn finished(&self) -> bool {
        self.done.len() == self.chunks
    }

    /// No chunk is pending or leased, yet not all are done (cannot happen; a guard).
    pub fn stuck(&self) -> bool {
        self.pending.is_empty() && self.leased.is_empty() && !self.finished()
    }
}

/// A recorded episode's world states and start event.
struct Episode {
    started: v1::EpisodeStarted,
    worlds: BTreeMap<u64, v1::WorldState>,
}

fn read_episode(bytes: &[u8], path: &Path) -> anyhow::Result<Episode> {
    let stream = mcap::MessageStream::new_with_options(
        bytes,
        enumset::enum_set!(mcap::read::Options::IgnoreEndMagic),
    )
    .with_context(|| format!("{} is not an MCAP file", path.display()))?;
    let mut started = None;
    let mut worlds = BTreeMap::new();
    for message in stream {
        let Ok(message) = message else { break };
        match message.channel.schema.as_ref().map(|s| s.name.as_str()) {
            Some("mate.v1.WorldState") => {
                let world: v1::WorldState = mate_codec::decode_untagged(&message.data)?;
                worlds.insert(world.tick, world);
            }
            Some("mate.v1.Event") => {
                if let Ok(v1::Event {
                    kind: Some(v1::event::Kind::EpisodeStarted(s)),
                    ..
                }) = mate_codec::decode_untagged::<v1::Event>(&message.data)
                {
                    started.get_or_insert(s);
                }
            }
            _ => {}
        }
    }
    let started = started.context("no EpisodeStarted event in the file")?;
    if worlds.is_empty() {
        bail!("no world states in {}", path.display());
    }
    Ok(Episode { started, worlds })
}

/// A re-render, prepared: the input, the frames cut into chunks, and what renders them.
struct Prepared {
    bytes: Vec<u8>,
    episode_id: String,
    period_nanos: u64,
    setup: OfflineSetup,
    scene: mate_world::Scene,
    robot: mate_kinematics::RobotModel,
    chunks: Vec<Vec<FrameJob>>,
    worlds: BTreeMap<u64, v1::WorldState>,
}

fn prepare(
    input: &Path,
    cameras: &CamerasFile,
    appearance: &Appearance,
    options: &RenderOptions,
) -> anyhow::Result<Prepared> {
    let bytes = std::fs::read(input).with_context(|| format!("cannot read {}", input.display()))?;
    let episode = read_episode(&bytes, input)?;
    let scene = mate_world::load_scene(&episode.started.task)
        .with_context(|| format!("the episode's scene `{}`", episode.started.task))?;
    let robot = mate_kinematics::RobotModel::builtin_g1()?;
    let ticks: Vec<u64> = episode.worlds.keys().copied().collect();
    let period_nanos = episode.started.period_nanos.max(1);
    let frame_ticks = camera_ticks(&ticks, period_nanos, cameras.fps);
    let mut jobs = Vec::new();
    for &tick in &frame_ticks {
        let present = mate_render::SceneModel::robots_in(&episode.worlds[&tick]);
        for (c, spec) in cameras.cameras.iter().enumerate() {
            for &r in &present {
                if spec.robots.as_ref().is_none_or(|rs| rs.contains(&r)) {
                    jobs.push(FrameJob {
                        tick,
                        camera: c,
                        robot: r,
                    });
                }
            }
        }
    }
    let chunk_frames = options.chunk_frames.max(1);
    let chunks: Vec<Vec<FrameJob>> = jobs
        .chunks(chunk_frames)
        .map(<[FrameJob]>::to_vec)
        .collect();
    let setup = OfflineSetup {
        scene: episode.started.task.clone(),
        scene_sha256: mate_world::scene_sha256(&scene),
        cameras: cameras
            .cameras
            .iter()
            .map(|c| OfflineCamera {
                name: c.name.clone(),
                mount: c.mount.clone(),
                xyz_m: c.xyz_m,
                rpy_rad: c.rpy_rad,
                stereo: c.stereo,
            })
            .collect(),
        appearance: appearance.clone(),
        jpeg_quality: options.jpeg_quality,
    };
    Ok(Prepared {
        bytes,
        episode_id: episode.started.episode_id,
        period_nanos,
        setup,
        scene,
        robot,
        chunks,
        worlds: episode.worlds,
    })
}

/// The `CameraFrame` of a rendered frame, encoded: the same whoever rendered it.
fn camera_frame_bytes(frame: &RenderedFrame, cameras: &CamerasFile) -> Vec<u8> {
    mate_codec::encode(&v1::CameraFrame {
        tick: frame.job.tick,
        robot_index: frame.job.robot,
        camera: cameras.cameras[frame.job.camera].name.clone(),
        format: "jpeg".into(),
        width: frame.width_px,
        height: frame.height_px,
        data: frame.jpeg.clone(),
        // Not the worker's id: the output must not depend on who rendered.
        renderer_id: "mate-render".into(),
    })
}

/// Re-renders `input` through `cameras` (and `appearance`) into `output` (which must not
/// exist) with `options.workers` threads of this process: every message of the input except
/// channels the new cameras replace, then the new camera frames and their calibrations.
pub fn rerender(
    input: &Path,
    cameras: &CamerasFile,
    appearance: &Appearance,
    output: &Path,
    options: &RenderOptions,
) -> anyhow::Result<RenderReport> {
    let start = Instant::now();
    let job = prepare(input, cameras, appearance, options)?;
    let book = Arc::new(Mutex::new(LeaseBook::new(
        job.chunks.len(),
        Duration::from_secs_f64(options.lease_secs),
    )));
    let chunks = Arc::new(job.chunks);
    let worlds = Arc::new(job.worlds);
    let (tx, rx) = std::sync::mpsc::sync_channel::<WorkerMessage>(options.workers.max(1) * 2);
    let mut handles = Vec::new();
    // Workers start leasing together, once each has its devices (or has failed to get them).
    let ready = Arc::new(std::sync::Barrier::new(options.workers.max(1)));
    for w in 0..options.workers.max(1) {
        let ctx = WorkerContext {
            worker: w,
            book: book.clone(),
            chunks: chunks.clone(),
            worlds: worlds.clone(),
            setup: job.setup.clone(),
            scene: job.scene.clone(),
            robot: job.robot.clone(),
            die_at_lease: options
                .kill_worker_at_lease
                .filter(|(k, _)| *k == w)
                .map(|(_, n)| n),
        };
        let (tx, ready) = (tx.clone(), ready.clone());
        handles.push(
            std::thread::Builder::new()
                .name(format!("rerender-{w}"))
                .spawn(move || {
                    let result = worker(&ctx, &ready, &tx);
                    let _ = tx.send(WorkerMessage::Gone(ctx.worker, result.err()));
                })?,
        );
    }
    drop(tx);
    let mut frames: BTreeMap<FrameJob, Vec<u8>> = BTreeMap::new();
    let mut contributors = BTreeSet::new();
    let mut alive = options.workers.max(1);
    let mut first_error = None;
    while alive > 0 {
        let Ok(message) = rx.recv() else { break };
        match message {
            WorkerMessage::Done(worker, chunk, rendered) => {
                let mut book = book
                    .lock()
                    .map_err(|_| anyhow::anyhow!("lease book poisoned"))?;
                if book.complete(chunk) {
                    contributors.insert(worker);
                    frames.extend(
                        rendered
                            .iter()
                            .map(|f| (f.job, camera_frame_bytes(f, cameras))),
                    );
                }
            }
            WorkerMessage::Gone(worker, error) => {
                alive -= 1;
                book.lock()
                    .map_err(|_| anyhow::anyhow!("lease book poisoned"))?
                    .worker_died(worker);
                if let Some(e) = error {
                    tracing::warn!(worker, error = %e, "re-render worker failed");
                    first_error.get_or_insert(e);
                }
            }
        }
    }
    for h in handles {
        let _ = h.join();
    }
    let (issued, reissued, finished) = {
        let book = book
            .lock()
            .map_err(|_| anyhow::anyhow!("lease book poisoned"))?;
        (book.issued, book.reissued, book.finished())
    };
    if !finished {
        bail!(
            "every worker stopped before the render was done: {}",
            first_error.unwrap_or_else(|| "no error reported".into())
        );
    }
    write_output(&job.bytes, output, cameras, job.period_nanos, &frames)?;
    Ok(RenderReport {
        episode_id: job.episode_id,
        frames: frames.len() as u64,
        workers: contributors.len() as u64,
        leases_issued: issued,
        leases_reissued: reissued,
        wall_secs: start.elapsed().as_secs_f64(),
    })
}

enum WorkerMessage {
    /// A worker's chunk and its encoded frames.
    Done(usize, usize, Vec<RenderedFrame>),
    /// The worker ended (with its error, if it failed).
    Gone(usize, Option<String>),
}

struct WorkerContext {
    worker: usize,
    book: Arc<Mutex<LeaseBook>>,
    chunks: Arc<Vec<Vec<FrameJob>>>,
    worlds: Arc<BTreeMap<u64, v1::WorldState>>,
    setup: OfflineSetup,
    scene: mate_world::Scene,
    robot: mate_kinematics::RobotModel,
    die_at_lease: Option<usize>,
}

fn worker(
    ctx: &WorkerContext,
    ready: &std::sync::Barrier,
    tx: &std::sync::mpsc::SyncSender<WorkerMessage>,
) -> Result<(), String> {
    let set_up = ChunkRenderer::new(&ctx.setup, &ctx.scene, &ctx.robot);
    ready.wait();
    let mut renderer = set_up.map_err(|e| mate_mesh::error_chain(&e))?;
    worker_loop(ctx, tx, &mut renderer)
}

fn worker_loop(
    ctx: &WorkerContext,
    tx: &std::sync::mpsc::SyncSender<WorkerMessage>,
    renderer: &mut ChunkRenderer,
) -> Result<(), String> {
    let mut leases = 0;
    loop {
        let chunk = {
            let mut book = ctx
                .book
                .lock()
                .map_err(|_| "lease book poisoned".to_owned())?;
            if book.finished() || book.stuck() {
                return Ok(());
            }
            book.lease(ctx.worker, Instant::now())
        };
        let Some(chunk) = chunk else {
            // Everything is leased out; a lease may still come back.
            std::thread::sleep(Duration::from_millis(20));
            continue;
        };
        leases += 1;
        if ctx.die_at_lease == Some(leases) {
            return Err(format!(
                "worker {} killed holding lease {chunk} (fault injection)",
                ctx.worker
            ));
        }
        let out = renderer
            .render(&ctx.chunks[chunk], &ctx.worlds, || {})
            .map_err(|e| mate_mesh::error_chain(&e))?;
        if tx
            .send(WorkerMessage::Done(ctx.worker, chunk, out))
            .is_err()
        {
            return Ok(());
        }
    }
}

fn write_output(
    input: &[u8],
    output: &Path,
    cameras: &CamerasFile,
    period_nanos: u64,
    frames: &BTreeMap<FrameJob, Vec<u8>>,
) -> anyhow::Result<()> {
    let file = std::fs::File::options()
        .write(true)
        .create_new(true)
        .open(output)
        .with_context(|| format!("cannot create {}", output.display()))?;
    let mut writer = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .compression_threads(0)
        .profile("mate")
        .create(std::io::BufWriter::new(file))?;
    let topic = |r: u32, name: &str| format!("/robot/{r}/camera/{name}");
    let calibration_topic = |r: u32, name: &str| format!("/robot/{r}/calibration/{name}");
    let robots: BTreeSet<u32> = frames.keys().map(|j| j.robot).collect();
    let replaced: BTreeSet<String> = cameras
        .cameras
        .iter()
        .flat_map(|c| {
            robots
                .iter()
                .flat_map(|r| [topic(*r, &c.name), calibration_topic(*r, &c.name)])
        })
        .collect();
    let stream = mcap::MessageStream::new_with_options(
        input,
        enumset::enum_set!(mcap::read::Options::IgnoreEndMagic),
    )?;
    for message in stream {
        let Ok(message) = message else { break };
        if !replaced.contains(&message.channel.topic) {
            writer.write(&message)?;
        }
    }
    let frame_schema = writer.add_schema(
        "mate.v1.CameraFrame",
        "protobuf",
        mate_proto::FILE_DESCRIPTOR_SET,
    )?;
    let calibration_schema = writer.add_schema(
        "mate.v1.CameraCalibration",
        "protobuf",
        mate_proto::FILE_DESCRIPTOR_SET,
    )?;
    let mut channels: BTreeMap<(u32, usize), (u16, u32)> = BTreeMap::new();
    for (job, payload) in frames {
        let spec = &cameras.cameras[job.camera];
        let log_time = job.tick * period_nanos;
        let entry = match channels.entry((job.robot, job.camera)) {
            std::collections::btree_map::Entry::Occupied(e) => e.into_mut(),
            std::collections::btree_map::Entry::Vacant(slot) => {
                let id = writer.add_channel(
                    frame_schema,
                    &topic(job.robot, &spec.name),
                    "protobuf",
                    &BTreeMap::new(),
                )?;
                // The calibration, once, at the stream's first frame.
                let cal_id = writer.add_channel(
                    calibration_schema,
                    &calibration_topic(job.robot, &spec.name),
                    "protobuf",
                    &BTreeMap::new(),
                )?;
                let k = spec.stereo.intrinsics();
                let calibration = v1::CameraCalibration {
                    robot_index: job.robot,
                    camera: spec.name.clone(),
                    eye_width_px: spec.stereo.width_px,
                    eye_height_px: spec.stereo.height_px,
                    fx_px: k.fx_px,
                    fy_px: k.fy_px,
                    cx_px: k.cx_px,
                    cy_px: k.cy_px,
                    baseline_m: spec.stereo.baseline_m,
                    frame: spec.mount.clone(),
                    near_m: spec.stereo.near_m,
                    far_m: spec.stereo.far_m,
                    fps: cameras.fps,
                };
                writer.write_to_known_channel(
                    &mcap::records::MessageHeader {
                        channel_id: cal_id,
                        sequence: 1,
                        log_time,
                        publish_time: log_time,
                    },
                    &mate_codec::encode(&calibration),
                )?;
                slot.insert((id, 0))
            }
        };
        entry.1 += 1;
        writer.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: entry.0,
                sequence: entry.1,
                log_time,
                // Sim time, not wall time: the file must not depend on when it was rendered.
                publish_time: log_time,
            },
            payload,
        )?;
    }
    writer.write_metadata(&mcap::records::Metadata {
        name: "mate.rerender".into(),
        metadata: BTreeMap::from([
            ("cameras".to_owned(), format!("{cameras:?}")),
            ("frames".to_owned(), frames.len().to_string()),
        ]),
    })?;
    writer.finish()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thirty_fps_of_fifty_hz_ticks_is_three_in_five() {
        let ticks: Vec<u64> = (0..50).collect();
        let t = camera_ticks(&ticks, 20_000_000, 30.0);
        assert_eq!(t.len(), 30);
        assert_eq!(&t[..6], &[0, 2, 4, 5, 7, 9]);
    }

    #[test]
    fn a_dead_workers_lease_is_reissued_first() {
        let now = Instant::now();
        let mut book = LeaseBook::new(3, Duration::from_secs(10));
        assert_eq!(book.lease(0, now), Some(0));
        assert_eq!(book.lease(1, now), Some(1));
        book.worker_died(0);
        assert_eq!(book.lease(1, now), Some(0));
        assert!(book.complete(1) && book.complete(0));
        assert!(!book.complete(0), "a chunk is done once");
        assert_eq!(book.lease(1, now), Some(2));
        // An expired lease comes back too.
        assert_eq!(book.lease(0, now + Duration::from_secs(11)), Some(2));
        assert!(book.complete(2) && book.finished());
        assert_eq!((book.issued, book.reissued), (5, 2));
    }

    #[test]
    fn a_failed_lease_is_pending_again_unless_it_moved_on() {
        let now = Instant::now();
        let mut book = LeaseBook::new(2, Duration::from_secs(10));
        assert_eq!(book.lease(0, now), Some(0));
        assert_eq!(book.lease(1, now), Some(1));
        // Worker 0's query failed: chunk 0 is first in line again.
        book.failed(0, 0);
        assert_eq!(book.reissued, 1);
        assert_eq!(book.lease(1, now), Some(0));
        // A late failure from the old holder changes nothing: the chunk is worker 1's now.
        book.failed(0, 0);
        assert_eq!(book.reissued, 1);
        assert!(book.complete(0));
        // Nor does a failure after completion.
        book.failed(0, 1);
        assert_eq!((book.reissued, book.done()), (1, 1));
        assert!(book.complete(1) && book.finished());
    }
}
