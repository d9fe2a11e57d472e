//! Episodes on a mesh: `mate demo` (the whole mesh in this process, one scripted episode
//! recorded), `mate up` (the whole mesh until Ctrl-C) and `mate episode` (one episode on a mesh
//! that is already up).

use super::args::{self, MeshArgs};
use clap::Args;
use mate::inproc::{InProcessMesh, MeshPlan};
use mate::orchestrate::{EpisodeRequest, run_episode};
use mate_keyspace::Keys;
use mate_mesh::MeshConfig;
use mate_proto::domain::Pacing;
use std::path::PathBuf;

/// `mate demo`.
#[derive(Args)]
pub struct Demo {
    /// Folder for the episode file (and the EAIS manifest).
    #[arg(long, default_value = "episodes")]
    out: PathBuf,
    /// Seed of the scene randomization and the scripted operators.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Task (a scene under sim-scenes/).
    #[arg(long, default_value = "bottle-handoff")]
    task: String,
    /// Ticks to run (50 per second of sim time); default: the scene's duration (a task ends
    /// earlier on success or failure).
    #[arg(long)]
    ticks: Option<u64>,
    /// Pacing.
    #[arg(long, value_parser = args::pacing(), default_value = "lockstep")]
    pace: Pacing,
}

impl Demo {
    pub async fn run(self) -> anyhow::Result<()> {
        args::init_tracing("warn");
        let ticks = match self.ticks {
            Some(ticks) => ticks,
            None => args::scene_ticks(&self.task)?,
        };
        let session = MeshConfig::embedded().open().await?;
        let plan = MeshPlan {
            session: "demo".into(),
            task: self.task.clone(),
            out_dir: Some(self.out),
            gateways: vec![0, 1],
            seed: self.seed,
            renderers: 1,
            eais: true,
        };
        let mesh = InProcessMesh::start(&session, &plan);
        args::drain_on_signals(mesh.shutdown_signal());
        let request = EpisodeRequest {
            task: self.task,
            seed: self.seed,
            ticks,
            mode: self.pace.to_wire(),
            gateways: 2,
            wait_manifest: true,
        };
        let result = run_episode(&session, &Keys::new("demo")?, &request).await;
        let stopped = mesh.stop().await;
        let result = result?;
        stopped?;
        println!("{result}");
        anyhow::ensure!(result.closed.complete, "the recording is incomplete");
        Ok(())
    }
}

/// `mate up`.
#[derive(Args)]
pub struct Up {
    #[command(flatten)]
    mesh: MeshArgs,
    /// Recording folder.
    #[arg(long, default_value = "episodes")]
    out: PathBuf,
    /// Task the authority starts with.
    #[arg(long, default_value = "open-floor")]
    task: String,
    /// Scripted gateways for these robot indices (e.g. --gateway 0 --gateway 1).
    #[arg(long)]
    gateway: Vec<u32>,
    /// Renderer workers.
    #[arg(long, default_value_t = 1)]
    renderers: usize,
}

impl Up {
    pub async fn run(self) -> anyhow::Result<()> {
        args::init_tracing("info");
        let session = self.mesh.open().await?;
        let plan = MeshPlan {
            session: self.mesh.session(),
            task: self.task,
            out_dir: Some(self.out),
            gateways: self.gateway,
            seed: 0,
            renderers: self.renderers,
            eais: true,
        };
        let running = InProcessMesh::start(&session, &plan);
        let shutdown = running.shutdown_signal();
        args::drain_on_signals(shutdown.clone());
        shutdown.wait().await;
        running.stop().await?;
        Ok(())
    }
}

/// `mate episode`.
#[derive(Args)]
pub struct Episode {
    #[command(flatten)]
    mesh: MeshArgs,
    /// Seed of the scene randomization.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Task; empty = the authority's.
    #[arg(long, default_value = "")]
    task: String,
    /// Ticks to run.
    #[arg(long, default_value_t = 500)]
    ticks: u64,
    /// Pacing.
    #[arg(long, value_parser = args::pacing(), default_value = "lockstep")]
    pace: Pacing,
    /// Gateways that must be connected first.
    #[arg(long, default_value_t = 2)]
    gateways: usize,
}

impl Episode {
    pub async fn run(self) -> anyhow::Result<()> {
        args::init_tracing("warn");
        let session = self.mesh.open().await?;
        let request = EpisodeRequest {
            task: self.task,
            seed: self.seed,
            ticks: self.ticks,
            mode: self.pace.to_wire(),
            gateways: self.gateways,
            wait_manifest: false,
        };
        let result = run_episode(&session, &Keys::new(&self.mesh.session())?, &request).await?;
        println!("{result}");
        anyhow::ensure!(result.closed.complete, "the recording is incomplete");
        Ok(())
    }
}
