//! `mate bench --render-pool`: offline re-render frames/s through 1 and through 2 `mate
//! renderer` processes of one pool, in the same run, beside the thread mode (1 and 2 worker
//! threads of one process) as the baseline without Zenoh.
//!
//! One synthetic episode (`mate::synthetic`) of `task`; the head camera of every robot at
//! 30 fps of sim time, `width_px`×`height_px` per eye. The two renderer processes are started
//! once, joined to this process's session over loopback TCP; a warm-up render lets each build
//! its renderers for the job's setup (a worker keeps them for the next lease of the same setup).
//! Then every repeat runs the four modes in turn (interleaved, so drift hits them alike); the
//! figures are medians. Every output is compared with the first: the bench fails if any differs.
//! Renderers inherit this process's environment, so `LP_NUM_THREADS=1 mate bench
//! --render-pool` gives each lavapipe one rendering thread.

use crate::rerender::{CamerasFile, PoolOptions, RenderOptions, rerender, rerender_pool};
use anyhow::{Context, bail};
use mate_keyspace::{Keys, Role};
use mate_mesh::MeshConfig;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::process::{Child, Command, Stdio};
use std::time::Duration;

/// Bench settings.
#[derive(Debug, Clone)]
pub struct RenderPoolBench {
    /// Ticks of the synthetic episode (50 Hz; 3 of 5 are camera ticks).
    pub ticks: u64,
    /// Runs per mode (median reported).
    pub repeats: usize,
    /// The scene.
    pub task: String,
    /// Each eye's image size (pixels).
    pub width_px: u32,
    /// Height (pixels).
    pub height_px: u32,
    /// Frames per lease.
    pub chunk_frames: usize,
}

impl Default for RenderPoolBench {
    fn default() -> Self {
        Self {
            ticks: 150,
            repeats: 3,
            task: "bottle-handoff".into(),
            width_px: 640,
            height_px: 480,
            chunk_frames: 30,
        }
    }
}

/// Child processes killed when dropped.
struct Children(Vec<Child>);

impl Drop for Children {
    fn drop(&mut self) {
        for child in &mut self.0 {
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}

fn median(values: &mut [f64]) -> f64 {
    values.sort_by(f64::total_cmp);
    values.get(values.len() / 2).copied().unwrap_or(f64::NAN)
}

/// Runs the bench and returns its report.
pub async fn run(bench: &RenderPoolBench) -> anyhow::Result<String> {
    let dir = std::env::temp_dir().join(format!(
        "mate-render-pool-bench-{}-{}",
        std::process::id(),
        mate_mesh::wall_nanos()
    ));
    std::fs::create_dir_all(&dir)?;
    let result = run_in(bench, &dir).await;
    let _ = std::fs::remove_dir_all(&dir);
    result
}

async fn run_in(bench: &RenderPoolBench, dir: &std::path::Path) -> anyhow::Result<String> {
    let input = dir.join("episode.mcap");
    crate::synthetic::write_episode(&input, "bench-render", &bench.task, 1, bench.ticks)?;
    let cameras = CamerasFile::from_toml_str(&format!(
        "[[camera]]\nname = \"head_bench\"\nmount = \"head_camera\"\nstereo = {{ width_px = {}, height_px = {} }}\n",
        bench.width_px, bench.height_px
    ))?;
    let appearance = mate_render::Appearance::default();
    let options = RenderOptions {
        chunk_frames: bench.chunk_frames,
        ..Default::default()
    };
    let port = std::net::TcpListener::bind("127.0.0.1:0")?
        .local_addr()?
        .port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let session = MeshConfig::loopback(&[&endpoint], &[]).open().await?;
    let session_id = format!("rbench{}", std::process::id());
    let keys = Keys::new(&session_id)?;
    let exe = std::env::current_exe().context("where is the mate binary")?;
    let ids = ["bench-a", "bench-b"];
    let mut children = Children(Vec::new());
    for id in ids {
        children.0.push(
            Command::new(&exe)
                .args([
                    "renderer",
                    "--session",
                    &session_id,
                    "--connect",
                    &endpoint,
                    "--id",
                    id,
                ])
                .env(
                    "MATE_LOG",
                    std::env::var("MATE_LOG").unwrap_or("warn".into()),
                )
                .stdout(Stdio::null())
                .spawn()
                .context("cannot start a renderer")?,
        );
    }
    mate_mesh::wait_for_alive(&session, &keys, Role::Renderer, 2, Duration::from_secs(20))
        .await
        .context("the renderers did not come up")?;
    let pool = |only: &[&str]| PoolOptions {
        min_workers: only.len(),
        only_workers: only.iter().map(|s| (*s).to_owned()).collect(),
        ..Default::default()
    };
    // Warm-up: both workers build their renderers for this setup.
    let warm = dir.join("warm.mcap");
    let report = rerender_pool(
        &session,
        &keys,
        &input,
        &cameras,
        &appearance,
        &warm,
        &options,
        &pool(&ids),
    )
    .await?;
    let reference = std::fs::read(&warm)?;
    let frames = report.frames;
    let modes = [
        "pool, 1 process",
        "pool, 2 processes",
        "threads, 1",
        "threads, 2",
    ];
    let mut fps: BTreeMap<usize, Vec<f64>> = BTreeMap::new();
    for r in 0..bench.repeats.max(1) {
        for (m, _) in modes.iter().enumerate() {
            let out = dir.join(format!("run-{r}-{m}.mcap"));
            let report = match m {
                0 | 1 => {
                    rerender_pool(
                        &session,
                        &keys,
                        &input,
                        &cameras,
                        &appearance,
                        &out,
                        &options,
                        &pool(&ids[..m + 1]),
                    )
                    .await?
                }
                _ => {
                    let options = RenderOptions {
                        workers: m - 1,
                        ..options.clone()
                    };
                    tokio::task::block_in_place(|| {
                        rerender(&input, &cameras, &appearance, &out, &options)
                    })?
                }
            };
            if std::fs::read(&out)? != reference {
                bail!("{}: the output differs from the warm-up run's", modes[m]);
            }
            let _ = std::fs::remove_file(&out);
            fps.entry(m)
                .or_default()
                .push(report.frames as f64 / report.wall_secs);
        }
    }
    drop(children);
    let _ = session.close().await;
    let medians: Vec<f64> = (0..modes.len())
        .map(|m| median(fps.get_mut(&m).map(Vec::as_mut_slice).unwrap_or(&mut [])))
        .collect();
    let mut out = String::new();
    let _ = writeln!(
        out,
        "offline re-render: {} ({} ticks), head camera {}x{} stereo at 30 fps, {frames} frames, {} frames per lease; medians of {} runs; LP_NUM_THREADS={}",
        bench.task,
        bench.ticks,
        bench.width_px,
        bench.height_px,
        bench.chunk_frames,
        bench.repeats.max(1),
        std::env::var("LP_NUM_THREADS").unwrap_or_else(|_| "unset".into())
    );
    for (m, name) in modes.iter().enumerate() {
        let _ = writeln!(out, "  {name:<18} {:>7.1} frames/s", medians[m]);
    }
    let _ = writeln!(
        out,
        "  ratio 2 / 1 processes {:.2}; 2 / 1 threads {:.2}; pool / threads, 1 worker {:.2}; every output identical",
        medians[1] / medians[0],
        medians[3] / medians[2],
        medians[0] / medians[2]
    );
    Ok(out)
}
