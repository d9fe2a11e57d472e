//! `mate render`: the offline re-render of a recorded episode through new cameras, by threads
//! of this process or leased to the renderer pool (`mate_renderer::rerender`).

use super::args::{self, MeshArgs};
use anyhow::Context;
use clap::Args;
use mate_keyspace::Keys;
use mate_renderer::rerender::{CamerasFile, PoolOptions, RenderOptions};
use std::path::{Path, PathBuf};

/// `mate render`.
#[derive(Args)]
pub struct Render {
    /// The episode file.
    file: PathBuf,
    /// The cameras (TOML, see `mate_renderer::rerender::CamerasFile`).
    #[arg(long)]
    cameras: PathBuf,
    /// Colours (TOML, see `mate_render::Appearance`).
    #[arg(long)]
    appearance: Option<PathBuf>,
    /// Output file (default: `<file stem>.render.mcap` beside it).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Render workers (threads, each with its own renderer); ignored with --pool.
    #[arg(long, default_value_t = 1)]
    workers: usize,
    /// Frames per lease handed to a worker.
    #[arg(long, default_value_t = 30)]
    chunk_frames: usize,
    /// A lease not completed in this time is re-issued (s).
    #[arg(long, default_value_t = 60.0)]
    lease_secs: f64,
    /// Lease the chunks to the renderer pool's `mate renderer` processes of --session over
    /// Zenoh instead of to threads of this process.
    #[arg(long)]
    pool: bool,
    /// With --pool: live workers to wait for before the first lease.
    #[arg(long, default_value_t = 1)]
    min_workers: usize,
    /// With --pool: how long to wait for them, or for any worker when none is left (s).
    #[arg(long, default_value_t = 10.0)]
    wait_secs: f64,
    /// With --pool: leases in flight per worker.
    #[arg(long, default_value_t = 2)]
    leases_per_worker: usize,
    /// Print JSON (the output file and the render report) instead of text.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    mesh: MeshArgs,
}

/// What `mate render --json` prints.
#[derive(serde::Serialize)]
struct RenderJson<'a> {
    out: &'a Path,
    #[serde(flatten)]
    report: &'a mate_renderer::rerender::RenderReport,
}

fn read(path: &Path) -> anyhow::Result<String> {
    std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))
}

impl Render {
    pub async fn run(self) -> anyhow::Result<()> {
        args::init_tracing("warn");
        anyhow::ensure!(
            self.lease_secs.is_finite()
                && self.lease_secs > 0.0
                && self.wait_secs.is_finite()
                && self.wait_secs >= 0.0,
            "--lease-secs must be > 0 and --wait-secs >= 0"
        );
        let cameras = CamerasFile::from_toml_str(&read(&self.cameras)?)?;
        let appearance: mate_render::Appearance = match &self.appearance {
            Some(p) => toml::from_str(&read(p)?).context("not an appearance file")?,
            None => Default::default(),
        };
        let file = self.file;
        let out = self
            .out
            .unwrap_or_else(|| file.with_extension("render.mcap"));
        let options = RenderOptions {
            workers: self.workers,
            chunk_frames: self.chunk_frames,
            lease_secs: self.lease_secs,
            ..Default::default()
        };
        let report = if self.pool {
            let session = self.mesh.open().await?;
            // The pool reports chunks done (its total is known only once the file is read).
            let bar = super::progress::counter("chunks", self.json);
            let (progress, done) = std::sync::mpsc::sync_channel::<u64>(64);
            let pool = PoolOptions {
                min_workers: self.min_workers,
                wait_secs: self.wait_secs,
                leases_per_worker: self.leases_per_worker,
                only_workers: Vec::new(),
                progress: Some(progress),
            };
            let drawn = bar.clone();
            let drawer = std::thread::Builder::new()
                .name("render-progress".into())
                .spawn(move || {
                    // Ends when the pool drops its sender, with the render.
                    while let Ok(chunks) = done.recv() {
                        drawn.set_position(chunks);
                    }
                })?;
            let keys = Keys::new(&self.mesh.session())?;
            let report = mate_renderer::rerender::rerender_pool(
                &session,
                &keys,
                &file,
                &cameras,
                &appearance,
                &out,
                &options,
                &pool,
            )
            .await;
            drop(pool);
            let _ = drawer.join();
            bar.finish_and_clear();
            let _ = session.close().await;
            report?
        } else {
            let bar = super::progress::bar(0, "frames", self.json);
            // wgpu blocks: the thread mode runs off the async runtime.
            let report = tokio::task::block_in_place(|| {
                mate_renderer::rerender::rerender_with_progress(
                    &file,
                    &cameras,
                    &appearance,
                    &out,
                    &options,
                    &|done, total| {
                        bar.set_length(total);
                        bar.set_position(done);
                    },
                )
            });
            bar.finish_and_clear();
            report?
        };
        if self.json {
            let shown = RenderJson {
                out: &out,
                report: &report,
            };
            println!("{}", serde_json::to_string_pretty(&shown)?);
        } else {
            println!("{}", out.display());
            println!("{report}");
        }
        Ok(())
    }
}
