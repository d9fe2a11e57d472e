//! `mate bench --render-pool`: offline re-render frames/s through 1 and through 2 renderer
//! processes of one pool, in the same run, beside the thread mode (1 and 2 worker threads of
//! one process) as the baseline without Zenoh.
//!
//! One synthetic episode ([`crate::synthetic`]) of `task`; the head camera of every robot at
//! 30 fps of sim time, `width_px`×`height_px` per eye. The two renderer processes are started
//! once (`{program} renderer --session … --connect … --id …`, `mate` by default), joined to
//! this process's session over loopback TCP; a warm-up render lets each build its renderers for
//! the job's setup (a worker keeps them for the next lease of the same setup). Then every repeat
//! runs the four modes in turn (interleaved, so drift hits them alike); the figures are medians.
//! Every output is compared with the first: the bench fails if any differs. Renderers inherit
//! this process's environment, so `LP_NUM_THREADS=1 mate bench --render-pool` gives each
//! lavapipe one rendering thread.

use crate::rerender::{
    CamerasError, CamerasFile, PoolOptions, RenderOptions, RerenderError, rerender, rerender_pool,
};
use crate::synthetic::SyntheticError;
use mate_keyspace::{KeyError, Keys, Role};
use mate_mesh::{MeshConfig, MeshError};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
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
    /// The program whose `renderer` subcommand runs a pool member (the `mate` binary); `None`:
    /// this process's own executable.
    pub renderer_program: Option<PathBuf>,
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
            renderer_program: None,
        }
    }
}

/// Why the bench failed.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    /// The bench's folder (or a file in it) cannot be used.
    #[error("cannot use {path}")]
    Io {
        /// The folder or file.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The synthetic episode cannot be written.
    #[error("cannot write the bench's episode")]
    Episode(#[from] SyntheticError),
    /// The bench's own cameras file is refused (image size out of range).
    #[error("the bench's camera")]
    Cameras(#[from] CamerasError),
    /// No loopback port for the session.
    #[error("cannot find a free loopback port")]
    Port(#[source] std::io::Error),
    /// The bench's session cannot be opened.
    #[error("cannot open the bench's session")]
    Session(#[source] MeshError),
    /// The bench's session id is not a key chunk (cannot happen: it is built here).
    #[error("the bench's session id")]
    Keys(#[from] KeyError),
    /// The renderer program cannot be found or started.
    #[error("cannot start a renderer")]
    Spawn(#[source] std::io::Error),
    /// The renderers did not join the session in time.
    #[error("the renderers did not come up")]
    RenderersDown(#[source] MeshError),
    /// A re-render failed.
    #[error("{mode}: the re-render failed")]
    Render {
        /// The mode.
        mode: &'static str,
        /// Its error.
        #[source]
        source: RerenderError,
    },
    /// The determinism check: a mode's output is not the warm-up's.
    #[error("{mode}: the output differs from the warm-up run's")]
    Differs {
        /// The mode.
        mode: &'static str,
    },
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

fn io_error(path: &Path) -> impl Fn(std::io::Error) -> BenchError + '_ {
    move |source| BenchError::Io {
        path: path.to_owned(),
        source,
    }
}

/// Runs the bench and returns its report.
pub async fn run(bench: &RenderPoolBench) -> Result<String, BenchError> {
    let dir = std::env::temp_dir().join(format!(
        "mate-render-pool-bench-{}-{}",
        std::process::id(),
        mate_mesh::wall_nanos()
    ));
    std::fs::create_dir_all(&dir).map_err(io_error(&dir))?;
    let result = run_in(bench, &dir).await;
    let _ = std::fs::remove_dir_all(&dir);
    result
}

const MODES: [&str; 4] = [
    "pool, 1 process",
    "pool, 2 processes",
    "threads, 1",
    "threads, 2",
];

async fn run_in(bench: &RenderPoolBench, dir: &Path) -> Result<String, BenchError> {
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
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map_err(BenchError::Port)?
        .port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let session = MeshConfig::loopback(&[&endpoint], &[])
        .open()
        .await
        .map_err(BenchError::Session)?;
    let session_id = format!("rbench{}", std::process::id());
    let keys = Keys::new(&session_id)?;
    let program = match &bench.renderer_program {
        Some(p) => p.clone(),
        None => std::env::current_exe().map_err(BenchError::Spawn)?,
    };
    let ids = ["bench-a", "bench-b"];
    let mut children = Children(Vec::new());
    for id in ids {
        children.0.push(
            Command::new(&program)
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
                .map_err(BenchError::Spawn)?,
        );
    }
    mate_mesh::wait_for_alive(&session, &keys, Role::Renderer, 2, Duration::from_secs(20))
        .await
        .map_err(BenchError::RenderersDown)?;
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
    .await
    .map_err(|source| BenchError::Render {
        mode: "warm-up",
        source,
    })?;
    let reference = std::fs::read(&warm).map_err(io_error(&warm))?;
    let frames = report.frames;
    let mut fps: BTreeMap<usize, Vec<f64>> = BTreeMap::new();
    for r in 0..bench.repeats.max(1) {
        for (m, mode) in MODES.iter().copied().enumerate() {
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
                    .await
                }
                _ => {
                    let options = RenderOptions {
                        workers: m - 1,
                        ..options.clone()
                    };
                    // wgpu blocks: the thread mode runs off the async runtime's workers.
                    tokio::task::block_in_place(|| {
                        rerender(&input, &cameras, &appearance, &out, &options)
                    })
                }
            }
            .map_err(|source| BenchError::Render { mode, source })?;
            if std::fs::read(&out).map_err(io_error(&out))? != reference {
                return Err(BenchError::Differs { mode });
            }
            let _ = std::fs::remove_file(&out);
            fps.entry(m)
                .or_default()
                .push(report.frames as f64 / report.wall_secs);
        }
    }
    drop(children);
    let _ = session.close().await;
    let medians: Vec<f64> = (0..MODES.len())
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
    for (m, name) in MODES.iter().enumerate() {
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
