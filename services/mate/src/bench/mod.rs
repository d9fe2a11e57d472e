//! `mate bench`: the mesh's own overhead, each figure beside a baseline measured in the same run.
//!
//! - raw Zenoh: one-way put → subscriber callback latency of a 512 B payload between two
//!   sessions over loopback TCP (the transport floor);
//! - command → applied: the age the authority records for each command in a lockstep episode whose
//!   two gateways are on another session over loopback TCP (transport + tick alignment);
//! - batch ticks/s for 2 and 8 robots: the authority stepping, publishing and the recorder
//!   writing, against the same world stepped and encoded with no mesh at all.
//!
//! Every figure is the median of `repeats` runs, interleaved. The training export has its own
//! bench ([`export`], `mate bench --export`), and so has the policy protocol ([`eval`],
//! `mate bench --eval`).

pub mod eval;
pub mod export;
mod latency;

use crate::inproc::{InProcessMesh, MeshPlan};
use crate::orchestrate::{EpisodeRequest, run_episode};
use latency::{command_latency, raw_latency};
use mate_keyspace::Keys;
use mate_mesh::{MeshConfig, wall_nanos};
use mate_proto::DEFAULT_PERIOD_SECS;
use mate_proto::v1;
use serde::Serialize;
use std::fmt;
use std::time::Instant;

/// Bench settings.
#[derive(Debug, Clone)]
pub struct BenchOptions {
    /// Ticks per episode run.
    pub ticks: u64,
    /// Runs per figure (median reported).
    pub repeats: usize,
    /// Samples of the raw latency run.
    pub latency_samples: usize,
}

pub(super) fn median(values: &mut [f64]) -> f64 {
    values.sort_by(f64::total_cmp);
    if values.is_empty() {
        f64::NAN
    } else {
        values[values.len() / 2]
    }
}

pub(super) fn percentile(values: &mut [f64], p: f64) -> f64 {
    values.sort_by(f64::total_cmp);
    if values.is_empty() {
        f64::NAN
    } else {
        values[((values.len() - 1) as f64 * p).round() as usize]
    }
}

pub(super) fn tempdir() -> anyhow::Result<std::path::PathBuf> {
    let dir = std::env::temp_dir().join(format!(
        "mate-bench-{}-{}",
        std::process::id(),
        wall_nanos()
    ));
    std::fs::create_dir_all(&dir)?;
    Ok(dir)
}

/// Ticks/s of a batch episode on the embedded mesh (authority + recorder), no gateways.
async fn batch_ticks_per_sec(task: &str, ticks: u64) -> anyhow::Result<f64> {
    let session_cfg = MeshConfig::embedded();
    let session = session_cfg.open().await?;
    let out = tempdir()?;
    let plan = MeshPlan {
        session: "bench".into(),
        task: task.into(),
        out_dir: Some(out.clone()),
        gateways: vec![],
        seed: 1,
        renderers: 0,
        eais: false,
    };
    let mesh = InProcessMesh::start(&session, &plan);
    let keys = Keys::new("bench")?;
    let request = EpisodeRequest {
        task: String::new(),
        seed: 1,
        ticks,
        mode: v1::TickMode::Batch,
        gateways: 0,
        wait_manifest: false,
        tags: Vec::new(),
    };
    let began = Instant::now();
    let result = run_episode(&session, &keys, &request).await?;
    let wall = began.elapsed().as_secs_f64();
    mesh.stop().await?;
    let _ = std::fs::remove_dir_all(&out);
    let _ = session.close().await;
    Ok(result.ended.last_tick as f64 / wall)
}

/// Ticks/s of the same world stepped and its states encoded with no mesh.
fn physics_ticks_per_sec(task: &str, ticks: u64) -> anyhow::Result<f64> {
    let mut world = mate_world::open_world(task, 1)?;
    let began = Instant::now();
    let mut bytes = 0usize;
    for _ in 0..ticks {
        for r in 0..world.robot_count() {
            world.hold(r)?;
        }
        world.step(DEFAULT_PERIOD_SECS);
        for r in 0..world.robot_count() {
            bytes += mate_codec::encode(&world.robot_state(r)?).len();
        }
        bytes += mate_codec::encode(&world.world_state()).len();
        let _ = world.take_events();
    }
    std::hint::black_box(bytes);
    Ok(ticks as f64 / began.elapsed().as_secs_f64())
}

/// One batch figure: the mesh against the world alone for one task.
#[derive(Debug, Clone, Serialize)]
pub struct BatchFigure {
    /// The task (scene).
    pub task: String,
    /// Its robots.
    pub robots: usize,
    /// Ticks/s of the batch episode on the embedded mesh (authority + recorder), median.
    pub mesh_ticks_per_sec: f64,
    /// Ticks/s of the same world stepped and encoded with no mesh, median.
    pub world_ticks_per_sec: f64,
    /// What the mesh adds per tick (µs).
    pub overhead_us_per_tick: f64,
    /// The mesh's rate over real time at the default period.
    pub x_real_time: f64,
}

/// Every figure of `mate bench` (medians of `repeats` runs).
#[derive(Debug, Clone, Serialize)]
pub struct BenchReport {
    /// Runs of each measurement.
    pub repeats: usize,
    /// Ticks per episode run.
    pub ticks: u64,
    /// Raw Zenoh put → subscriber, 512 B, loopback TCP: p50 (µs).
    pub raw_p50_us: f64,
    /// The same, p99 (µs).
    pub raw_p99_us: f64,
    /// Command publish → applied (lockstep): p50 (µs).
    pub command_p50_us: f64,
    /// The same, p99 (µs).
    pub command_p99_us: f64,
    /// Batch ticks/s per task.
    pub batch: Vec<BatchFigure>,
    /// The recorder's ingest against the `mcap` crate alone.
    pub ingest: mate_recorder::bench::IngestReport,
}

impl fmt::Display for BenchReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "mate bench: medians of {} runs, {} ticks per episode, this machine",
            self.repeats, self.ticks
        )?;
        writeln!(f, "latency (loopback TCP, two sessions)")?;
        writeln!(
            f,
            "  raw zenoh put -> subscriber, 512 B   p50 {:>8.1} us   p99 {:>8.1} us",
            self.raw_p50_us, self.raw_p99_us
        )?;
        writeln!(
            f,
            "  command publish -> applied (lockstep) p50 {:>8.1} us   p99 {:>8.1} us   ({:.1}x raw p50)",
            self.command_p50_us,
            self.command_p99_us,
            self.command_p50_us / self.raw_p50_us
        )?;
        writeln!(
            f,
            "batch ticks/s (authority + recorder, embedded session) vs world alone"
        )?;
        for b in &self.batch {
            writeln!(
                f,
                "  {} robots ({:<10}) mesh {:>8.0} ticks/s   world alone {:>8.0} ticks/s   mesh overhead {:>7.1} us/tick   ({:.0}x real time)",
                b.robots,
                b.task,
                b.mesh_ticks_per_sec,
                b.world_ticks_per_sec,
                b.overhead_us_per_tick,
                b.x_real_time
            )?;
        }
        writeln!(f, "recorder ingest (10 s of session data, medians)")?;
        writeln!(f, "{}", self.ingest)
    }
}

/// The tasks of the batch figures.
const BATCH_TASKS: [&str; 2] = ["open-floor", "bench-8"];

/// Measurements `run` makes for `options` (what `on_step` counts to).
pub fn steps(options: &BenchOptions) -> u64 {
    // Per repeat: raw latency, command latency, and world + mesh per batch task; then ingest.
    options.repeats as u64 * (2 + 2 * BATCH_TASKS.len() as u64) + 1
}

/// Runs every measurement, calling `on_step(done)` after each (of [`steps`]).
pub async fn run(
    options: &BenchOptions,
    on_step: &(dyn Fn(u64) + Sync),
) -> anyhow::Result<BenchReport> {
    let mut raw50 = Vec::new();
    let mut raw99 = Vec::new();
    let mut cmd50 = Vec::new();
    let mut cmd99 = Vec::new();
    let mut batch = [Vec::new(), Vec::new()];
    let mut physics = [Vec::new(), Vec::new()];
    let mut done = 0;
    let mut step = || {
        done += 1;
        on_step(done);
    };
    for _ in 0..options.repeats {
        let (a, b) = raw_latency(options.latency_samples).await?;
        raw50.push(a);
        raw99.push(b);
        step();
        let (a, b) = command_latency(options.ticks).await?;
        cmd50.push(a);
        cmd99.push(b);
        step();
        for (i, task) in BATCH_TASKS.iter().enumerate() {
            physics[i].push(physics_ticks_per_sec(task, options.ticks)?);
            step();
            batch[i].push(batch_ticks_per_sec(task, options.ticks).await?);
            step();
        }
    }
    let batch = BATCH_TASKS
        .iter()
        .enumerate()
        .map(|(i, task)| {
            let (m, p) = (median(&mut batch[i]), median(&mut physics[i]));
            BatchFigure {
                task: (*task).to_owned(),
                robots: mate_scene::load_scene(task).map_or(0, |s| s.robots.len()),
                mesh_ticks_per_sec: m,
                world_ticks_per_sec: p,
                overhead_us_per_tick: 1e6 / m - 1e6 / p,
                x_real_time: m * DEFAULT_PERIOD_SECS,
            }
        })
        .collect();
    let dir = tempdir()?;
    let ingest = mate_recorder::bench::ingest(&dir, 8, 10, options.repeats.max(1))?;
    let _ = std::fs::remove_dir_all(&dir);
    step();
    Ok(BenchReport {
        repeats: options.repeats,
        ticks: options.ticks,
        raw_p50_us: median(&mut raw50),
        raw_p99_us: median(&mut raw99),
        command_p50_us: median(&mut cmd50),
        command_p99_us: median(&mut cmd99),
        batch,
        ingest,
    })
}
