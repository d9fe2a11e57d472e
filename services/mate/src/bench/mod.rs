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
//! bench ([`export`], `mate bench --export`).

pub mod export;
mod latency;

use crate::inproc::{InProcessMesh, MeshPlan};
use crate::orchestrate::{EpisodeRequest, run_episode};
use latency::{command_latency, raw_latency};
use mate_keyspace::Keys;
use mate_mesh::{MeshConfig, wall_nanos};
use mate_proto::DEFAULT_PERIOD_SECS;
use mate_proto::v1;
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

/// Runs every measurement and prints the figures.
pub async fn run(options: &BenchOptions) -> anyhow::Result<String> {
    let mut raw50 = Vec::new();
    let mut raw99 = Vec::new();
    let mut cmd50 = Vec::new();
    let mut cmd99 = Vec::new();
    let mut batch = [Vec::new(), Vec::new()];
    let mut physics = [Vec::new(), Vec::new()];
    let tasks = ["open-floor", "bench-8"];
    for _ in 0..options.repeats {
        let (a, b) = raw_latency(options.latency_samples).await?;
        raw50.push(a);
        raw99.push(b);
        let (a, b) = command_latency(options.ticks).await?;
        cmd50.push(a);
        cmd99.push(b);
        for (i, task) in tasks.iter().enumerate() {
            physics[i].push(physics_ticks_per_sec(task, options.ticks)?);
            batch[i].push(batch_ticks_per_sec(task, options.ticks).await?);
        }
    }
    let mut out = String::new();
    use std::fmt::Write as _;
    let _ = writeln!(
        out,
        "mate bench: medians of {} runs, {} ticks per episode, this machine",
        options.repeats, options.ticks
    );
    let _ = writeln!(out, "latency (loopback TCP, two sessions)");
    let _ = writeln!(
        out,
        "  raw zenoh put -> subscriber, 512 B   p50 {:>8.1} us   p99 {:>8.1} us",
        median(&mut raw50),
        median(&mut raw99)
    );
    let (c50, c99, r50) = (median(&mut cmd50), median(&mut cmd99), median(&mut raw50));
    let _ = writeln!(
        out,
        "  command publish -> applied (lockstep) p50 {c50:>8.1} us   p99 {c99:>8.1} us   ({:.1}x raw p50)",
        c50 / r50
    );
    let _ = writeln!(
        out,
        "batch ticks/s (authority + recorder, embedded session) vs world alone"
    );
    for (i, task) in tasks.iter().enumerate() {
        let (m, p) = (median(&mut batch[i]), median(&mut physics[i]));
        let robots = mate_scene::load_scene(task)
            .map(|s| s.robots.len())
            .unwrap_or(0);
        let overhead_us = 1e6 / m - 1e6 / p;
        let _ = writeln!(
            out,
            "  {robots} robots ({task:<10}) mesh {m:>8.0} ticks/s   world alone {p:>8.0} ticks/s   mesh overhead {overhead_us:>7.1} us/tick   ({:.0}x real time)",
            m * DEFAULT_PERIOD_SECS
        );
    }
    let dir = tempdir()?;
    let ingest = mate_recorder::bench::ingest(&dir, 8, 10, options.repeats.max(1))?;
    let _ = std::fs::remove_dir_all(&dir);
    let _ = writeln!(out, "recorder ingest (10 s of session data, medians)");
    let _ = writeln!(out, "{ingest}");
    Ok(out)
}
