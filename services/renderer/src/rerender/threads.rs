//! The thread mode of a re-render (`mate render --workers N`): N named threads of this process,
//! each with its own wgpu device and [`ChunkRenderer`], lease chunks from one shared
//! [`LeaseBook`] and send their frames to the caller's thread, which keeps each chunk's first
//! completion and writes the output.

use super::episode::prepare;
use super::output::{camera_frame_bytes, write_output};
use super::{CamerasFile, FrameJob, LeaseBook, RenderOptions, RenderReport, RerenderError};
use crate::offline::{ChunkRenderer, OfflineError, OfflineSetup, RenderedFrame};
use mate_proto::v1;
use mate_render::Appearance;
use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;
use std::sync::mpsc::SyncSender;
use std::sync::{Arc, Barrier, Mutex};
use std::time::{Duration, Instant};

/// Why a worker thread stopped before the render was done.
#[derive(Debug, thiserror::Error)]
pub enum WorkerError {
    /// Fault injection ([`RenderOptions::kill_worker_at_lease`]).
    #[error("worker {worker} killed holding lease {chunk} (fault injection)")]
    Killed {
        /// The worker.
        worker: usize,
        /// The chunk it held.
        chunk: usize,
    },
    /// Its renderer could not be built, or a chunk could not be rendered.
    #[error("worker {worker} cannot render")]
    Render {
        /// The worker.
        worker: usize,
        /// The renderer's error.
        #[source]
        source: OfflineError,
    },
    /// Another worker panicked holding the lease book.
    #[error("the lease book is poisoned")]
    Poisoned,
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
) -> Result<RenderReport, RerenderError> {
    rerender_with_progress(input, cameras, appearance, output, options, &|_, _| {})
}

/// [`rerender`], calling `on_progress(frames_done, frames_total)` on the caller's thread each
/// time a chunk's frames are kept (`mate render`'s progress bar).
pub fn rerender_with_progress(
    input: &Path,
    cameras: &CamerasFile,
    appearance: &Appearance,
    output: &Path,
    options: &RenderOptions,
    on_progress: &dyn Fn(u64, u64),
) -> Result<RenderReport, RerenderError> {
    let start = Instant::now();
    let job = prepare(input, cameras, appearance, options)?;
    let frames_total: u64 = job.chunks.iter().map(|c| c.len() as u64).sum();
    on_progress(0, frames_total);
    let book = Arc::new(Mutex::new(LeaseBook::new(
        job.chunks.len(),
        Duration::from_secs_f64(options.lease_secs),
    )));
    let chunks = Arc::new(job.chunks);
    let worlds = Arc::new(job.worlds);
    let workers = options.workers.max(1);
    let (tx, rx) = std::sync::mpsc::sync_channel::<WorkerMessage>(workers * 2);
    let mut handles = Vec::new();
    // Workers start leasing together, once each has its devices (or has failed to get them).
    let ready = Arc::new(Barrier::new(workers));
    for w in 0..workers {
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
                })
                .map_err(RerenderError::Thread)?,
        );
    }
    drop(tx);
    let mut frames: BTreeMap<FrameJob, Vec<u8>> = BTreeMap::new();
    let mut contributors = BTreeSet::new();
    let mut alive = workers;
    let mut first_error = None;
    while alive > 0 {
        let Ok(message) = rx.recv() else { break };
        match message {
            WorkerMessage::Done(worker, chunk, rendered) => {
                let mut book = book.lock().map_err(|_| RerenderError::Poisoned)?;
                if book.complete(chunk) {
                    contributors.insert(worker);
                    frames.extend(
                        rendered
                            .iter()
                            .map(|f| (f.job, camera_frame_bytes(f, cameras))),
                    );
                    on_progress(frames.len() as u64, frames_total);
                }
            }
            WorkerMessage::Gone(worker, error) => {
                alive -= 1;
                book.lock()
                    .map_err(|_| RerenderError::Poisoned)?
                    .worker_died(worker);
                if let Some(e) = error {
                    let error = mate_mesh::error_chain(&e);
                    tracing::warn!(worker, %error, "re-render worker failed");
                    first_error.get_or_insert(e);
                }
            }
        }
    }
    for h in handles {
        let _ = h.join();
    }
    let (issued, reissued, finished) = {
        let book = book.lock().map_err(|_| RerenderError::Poisoned)?;
        (book.issued, book.reissued, book.finished())
    };
    if !finished {
        return Err(first_error.map_or(RerenderError::Stuck, RerenderError::WorkersFailed));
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
    Gone(usize, Option<WorkerError>),
}

struct WorkerContext {
    worker: usize,
    book: Arc<Mutex<LeaseBook>>,
    chunks: Arc<Vec<Vec<FrameJob>>>,
    worlds: Arc<BTreeMap<u64, v1::WorldState>>,
    setup: OfflineSetup,
    scene: mate_scene::Scene,
    robot: mate_kinematics::RobotModel,
    die_at_lease: Option<usize>,
}

fn worker(
    ctx: &WorkerContext,
    ready: &Barrier,
    tx: &SyncSender<WorkerMessage>,
) -> Result<(), WorkerError> {
    let set_up = ChunkRenderer::new(&ctx.setup, &ctx.scene, &ctx.robot);
    ready.wait();
    let mut renderer = set_up.map_err(|source| WorkerError::Render {
        worker: ctx.worker,
        source,
    })?;
    worker_loop(ctx, tx, &mut renderer)
}

fn worker_loop(
    ctx: &WorkerContext,
    tx: &SyncSender<WorkerMessage>,
    renderer: &mut ChunkRenderer,
) -> Result<(), WorkerError> {
    let mut leases = 0;
    loop {
        let chunk = {
            let mut book = ctx.book.lock().map_err(|_| WorkerError::Poisoned)?;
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
            return Err(WorkerError::Killed {
                worker: ctx.worker,
                chunk,
            });
        }
        let out = renderer
            .render(&ctx.chunks[chunk], &ctx.worlds, || {})
            .map_err(|source| WorkerError::Render {
                worker: ctx.worker,
                source,
            })?;
        if tx
            .send(WorkerMessage::Done(ctx.worker, chunk, out))
            .is_err()
        {
            return Ok(());
        }
    }
}
