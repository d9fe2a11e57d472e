//! The coordinator of a pool re-render (`mate render --pool`): leases go to the renderer
//! pool's processes over Zenoh instead of to threads of this process.
//!
//! The live workers are read from their liveliness tokens (`alive/renderer/{id}`) every
//! 0.25 s. Each gets up to `leases_per_worker` leases in flight, each a query on its
//! `render/lease/{id}` with a `RenderLease` payload and a timeout of `lease_secs`. A reply is
//! checked against its lease before its frames are kept (the first completion of a chunk wins);
//! an error reply or a timeout puts the chunk back first in line and rests the worker for 0.3 s
//! (0.1 s after "busy"); a worker that fails three leases in a row gets no more of the job; a
//! worker whose token goes away has every lease it held re-issued at once.

use super::episode::prepare;
use super::output::{camera_frame_bytes, write_output};
use super::{CamerasFile, LeaseBook, RenderOptions, RenderReport, RerenderError};
use crate::offline::{FrameJob, OfflineSetup, RenderedFrame, frames_from_reply, wire_lease};
use mate_keyspace::{Keys, Role};
use mate_mesh::MeshError;
use mate_proto::v1;
use mate_render::Appearance;
use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// How a pool re-render finds and uses its workers.
#[derive(Debug, Clone)]
pub struct PoolOptions {
    /// Live renderer workers to wait for before the first lease.
    pub min_workers: usize,
    /// How long to wait for them, and for any worker when none is left (s).
    pub wait_secs: f64,
    /// Leases in flight per worker (1–2 keep a worker busy without hoarding chunks).
    pub leases_per_worker: usize,
    /// Lease only to these worker ids (benchmarks, a pool shared out by hand); empty: to every
    /// live worker.
    pub only_workers: Vec<String>,
    /// Where the number of chunks done so far goes after each one (`try_send`, never blocks):
    /// what the fault-injection tests watch.
    pub progress: Option<std::sync::mpsc::SyncSender<u64>>,
}

impl Default for PoolOptions {
    fn default() -> Self {
        Self {
            min_workers: 1,
            wait_secs: 10.0,
            leases_per_worker: 2,
            only_workers: Vec::new(),
            progress: None,
        }
    }
}

/// What a lease query task reports: the worker, the chunk, the reply.
type LeaseResult = (usize, usize, Result<v1::RenderedChunk, MeshError>);

/// Each worker's leases in flight: the chunk and the task querying it.
type Flights = BTreeMap<usize, Vec<(usize, tokio::task::JoinHandle<()>)>>;

/// Consecutive failed leases after which a worker gets no more of this job.
const MAX_WORKER_FAILURES: u32 = 3;
/// How long a worker that answered "busy" is left alone.
const BUSY_BACKOFF: Duration = Duration::from_millis(100);
/// How long a worker whose lease failed is left alone: its three chances are spread over more
/// than a membership poll, so a worker that died is seen gone before it is given up on.
const FAILURE_BACKOFF: Duration = Duration::from_millis(300);
/// How often the pool membership is re-read.
const MEMBERSHIP_POLL: Duration = Duration::from_millis(250);

/// Re-renders `input` as [`rerender`](super::rerender()) does, through the renderer pool of
/// `keys`' session (see the module doc). The output is the same bytes as the thread mode's for
/// the same input, cameras, appearance, quality and chunking.
#[allow(clippy::too_many_arguments)]
pub async fn rerender_pool(
    session: &mate_mesh::Session,
    keys: &Keys,
    input: &Path,
    cameras: &CamerasFile,
    appearance: &Appearance,
    output: &Path,
    options: &RenderOptions,
    pool: &PoolOptions,
) -> Result<RenderReport, RerenderError> {
    let start = Instant::now();
    let job = prepare(input, cameras, appearance, options)?;
    mate_keyspace::check_id("scene name", &job.setup.scene)
        .map_err(RerenderError::SceneNotAName)?;
    let job_id = format!("render-{}-{}", std::process::id(), mate_mesh::wall_nanos());
    let lease_timeout = Duration::from_secs_f64(options.lease_secs);
    let mut book = LeaseBook::new(job.chunks.len(), lease_timeout);
    let (setup, chunks, worlds) = (
        Arc::new(job.setup),
        Arc::new(job.chunks),
        Arc::new(job.worlds),
    );
    // The membership is read by a task of its own, so a slow liveliness query never holds up
    // the replies.
    let (members_tx, mut members) = tokio::sync::watch::channel(Vec::<String>::new());
    let poll = tokio::spawn({
        let (session, keys) = (session.clone(), keys.clone());
        let only = pool.only_workers.clone();
        async move {
            loop {
                if let Ok(mut ids) = mate_mesh::alive_ids(&session, &keys, Role::Renderer).await {
                    ids.retain(|id| only.is_empty() || only.contains(id));
                    // Wake the coordinator only when the membership changes.
                    members_tx.send_if_modified(|current| {
                        let changed = *current != ids;
                        *current = ids;
                        changed
                    });
                }
                if members_tx.is_closed() {
                    return;
                }
                tokio::time::sleep(MEMBERSHIP_POLL).await;
            }
        }
    });
    let wait = Duration::from_secs_f64(pool.wait_secs);
    let min_workers = pool.min_workers.max(1);
    let waited = tokio::time::timeout(wait, async {
        loop {
            if members.borrow_and_update().len() >= min_workers {
                return true;
            }
            if members.changed().await.is_err() {
                return false;
            }
        }
    })
    .await;
    if !matches!(waited, Ok(true)) {
        poll.abort();
        return Err(RerenderError::TooFewWorkers {
            alive: members.borrow().len(),
            session: keys.session().to_owned(),
            wait_secs: pool.wait_secs,
            wanted: min_workers,
        });
    }
    let per_worker = pool.leases_per_worker.max(1);
    let mut workers: Vec<String> = Vec::new();
    let mut live: BTreeSet<usize> = BTreeSet::new();
    let mut excluded: BTreeSet<usize> = BTreeSet::new();
    let mut failures: BTreeMap<usize, u32> = BTreeMap::new();
    let mut backoff: BTreeMap<usize, Instant> = BTreeMap::new();
    let mut flights: Flights = BTreeMap::new();
    let mut frames: BTreeMap<FrameJob, Vec<u8>> = BTreeMap::new();
    let mut contributors: BTreeSet<usize> = BTreeSet::new();
    let mut last_error: Option<String> = None;
    let mut alone_since: Option<Instant> = None;
    // At most `per_worker` queries per worker report here; their tasks wait for room.
    let (done_tx, mut done_rx) = tokio::sync::mpsc::channel::<LeaseResult>(64);
    let mut membership_changed = true;
    let outcome: Result<(), RerenderError> = loop {
        if membership_changed {
            membership_changed = false;
            let ids = members.borrow_and_update().clone();
            for id in &ids {
                let w = match workers.iter().position(|x| x == id) {
                    Some(w) => w,
                    None => {
                        workers.push(id.clone());
                        workers.len() - 1
                    }
                };
                if live.insert(w) {
                    tracing::info!(worker = %id, "renderer worker joined the job");
                }
            }
            for w in live.clone() {
                if !ids.contains(&workers[w]) {
                    live.remove(&w);
                    book.worker_died(w);
                    for (_, task) in flights.remove(&w).unwrap_or_default() {
                        task.abort();
                    }
                    tracing::warn!(worker = %workers[w], "renderer worker gone; its leases are re-issued");
                }
            }
        }
        if book.finished() {
            break Ok(());
        }
        let now = Instant::now();
        for &w in &live {
            if excluded.contains(&w) || backoff.get(&w).is_some_and(|until| *until > now) {
                continue;
            }
            let in_flight = flights.entry(w).or_default();
            while in_flight.len() < per_worker {
                let Some(chunk) = book.lease(w, now) else {
                    break;
                };
                let key = match keys.render_lease(&workers[w]) {
                    Ok(key) => key,
                    Err(e) => {
                        book.failed(chunk, w);
                        excluded.insert(w);
                        last_error = Some(mate_mesh::error_chain(&e));
                        break;
                    }
                };
                let lease = wire_lease(&job_id, chunk as u64, &setup, &chunks[chunk], &worlds);
                let (session, tx) = (session.clone(), done_tx.clone());
                let task = tokio::spawn(async move {
                    let reply = mate_mesh::query::<_, v1::RenderedChunk>(
                        &session,
                        &key,
                        &lease,
                        lease_timeout,
                    )
                    .await;
                    let _ = tx.send((w, chunk, reply)).await;
                });
                in_flight.push((chunk, task));
            }
        }
        let usable = live.iter().any(|w| !excluded.contains(w));
        let flying = flights.values().any(|f| !f.is_empty());
        if !usable && !flying {
            // No worker to lease to: wait for one to (re)join, as long as at the start.
            let since = *alone_since.get_or_insert(now);
            if now.duration_since(since) > wait {
                break Err(RerenderError::NoUsableWorker {
                    wait_secs: pool.wait_secs,
                    last_failure: last_error,
                });
            }
        } else {
            alone_since = None;
        }
        tokio::select! {
            done = done_rx.recv() => {
                let Some((w, chunk, reply)) = done else {
                    break Err(RerenderError::LeaseChannelClosed);
                };
                if let Some(f) = flights.get_mut(&w) {
                    f.retain(|(c, _)| *c != chunk);
                }
                match check_reply(reply, &job_id, chunk, &chunks[chunk], &setup) {
                    Ok(rendered) => {
                        failures.remove(&w);
                        if book.complete(chunk) {
                            contributors.insert(w);
                            frames.extend(
                                rendered.iter().map(|f| (f.job, camera_frame_bytes(f, cameras))),
                            );
                            if let Some(progress) = &pool.progress {
                                let _ = progress.try_send(book.done() as u64);
                            }
                        }
                    }
                    Err(Refused::Busy) => {
                        book.failed(chunk, w);
                        backoff.insert(w, Instant::now() + BUSY_BACKOFF);
                    }
                    Err(Refused::Failed(e)) => {
                        book.failed(chunk, w);
                        backoff.insert(w, Instant::now() + FAILURE_BACKOFF);
                        tracing::warn!(worker = %workers[w], chunk, error = %e, "lease failed; re-issued");
                        let n = failures.entry(w).or_default();
                        *n += 1;
                        if *n >= MAX_WORKER_FAILURES {
                            tracing::warn!(worker = %workers[w], "worker failed {n} leases in a row; no more leases for it");
                            excluded.insert(w);
                            book.worker_died(w);
                        }
                        last_error = Some(e);
                    }
                }
            }
            changed = members.changed() => {
                if changed.is_err() {
                    break Err(RerenderError::MembershipEnded);
                }
                membership_changed = true;
            }
            // Expired leases and rested workers are looked at again.
            _ = tokio::time::sleep(Duration::from_millis(50)) => {}
        }
    };
    poll.abort();
    for (_, task) in flights.into_values().flatten() {
        task.abort();
    }
    outcome?;
    write_output(&job.bytes, output, cameras, job.period_nanos, &frames)?;
    Ok(RenderReport {
        episode_id: job.episode_id,
        frames: frames.len() as u64,
        workers: contributors.len() as u64,
        leases_issued: book.issued,
        leases_reissued: book.reissued,
        wall_secs: start.elapsed().as_secs_f64(),
    })
}

/// Why a lease came back without frames to keep.
enum Refused {
    /// The worker's queue was full: try again later.
    Busy,
    /// An error reply, a timeout, or a reply that does not answer the lease.
    Failed(String),
}

fn check_reply(
    reply: Result<v1::RenderedChunk, MeshError>,
    job_id: &str,
    chunk: usize,
    lease_frames: &[FrameJob],
    setup: &OfflineSetup,
) -> Result<Vec<RenderedFrame>, Refused> {
    let reply = reply.map_err(|e| match &e {
        MeshError::ReplyError { message, .. } if message.starts_with("busy") => Refused::Busy,
        _ => Refused::Failed(mate_mesh::error_chain(&e)),
    })?;
    if reply.job_id != job_id || reply.chunk != chunk as u64 {
        return Err(Refused::Failed(format!(
            "a reply for job {} chunk {} to job {job_id} chunk {chunk}",
            reply.job_id, reply.chunk
        )));
    }
    frames_from_reply(&reply, lease_frames, setup)
        .map_err(|e| Refused::Failed(mate_mesh::error_chain(&e)))
}
