//! Episodes on a mesh: `mate demo` (the whole mesh in this process, one scripted episode
//! recorded), `mate up` (the whole mesh until Ctrl-C) and `mate episode` (one episode on a mesh
//! that is already up).

use super::args::{self, MeshArgs};
use clap::Args;
use mate::inproc::{InProcessMesh, MeshPlan};
use mate::orchestrate::{EpisodeRequest, EpisodeResult, run_episode, run_episode_within};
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
    /// Task (a scene under sim-scenes/; `mate tasks` lists them).
    #[arg(long, default_value = "bottle-handoff", value_parser = args::task)]
    task: String,
    /// Ticks to run (50 per second of sim time); default: the scene's duration (a task ends
    /// earlier on success or failure).
    #[arg(long)]
    ticks: Option<u64>,
    /// Pacing.
    #[arg(long, value_parser = args::pacing(), default_value = "lockstep")]
    pace: Pacing,
    /// Episodes to run, seeds `--seed` .. `--seed + N - 1`, on the one mesh; a summary table
    /// follows when N > 1.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u64).range(1..=10_000))]
    episodes: u64,
    /// Print one JSON object per episode (a JSON array) instead of text.
    #[arg(long)]
    json: bool,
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
        let keys = Keys::new("demo")?;
        let mut results = Vec::new();
        let mut failure = None;
        // One episode needs no bar: its own line follows in seconds.
        let bar = if self.episodes > 1 {
            super::progress::bar(self.episodes, "episodes", self.json)
        } else {
            indicatif::ProgressBar::hidden()
        };
        for seed in self.seed..self.seed.saturating_add(self.episodes) {
            let request = EpisodeRequest {
                task: self.task.clone(),
                seed,
                ticks,
                mode: self.pace.to_wire(),
                gateways: 2,
                wait_manifest: true,
                tags: Vec::new(),
            };
            match run_episode(&session, &keys, &request).await {
                Ok(result) => {
                    if !self.json {
                        bar.suspend(|| println!("{result}"));
                    }
                    bar.inc(1);
                    results.push(result);
                }
                Err(e) => {
                    failure = Some(e.context(format!("episode with seed {seed}")));
                    break;
                }
            }
        }
        bar.finish_and_clear();
        let stopped = mesh.stop().await;
        if self.json {
            let rows: Vec<_> = results.iter().map(EpisodeResult::to_json).collect();
            println!("{}", serde_json::to_string_pretty(&rows)?);
        } else if results.len() > 1 {
            println!("\n{}", EpisodeResult::table(&results));
        }
        if let Some(e) = failure {
            return Err(e);
        }
        stopped?;
        let incomplete: Vec<&str> = results
            .iter()
            .filter(|r| !r.closed.complete)
            .map(|r| r.closed.episode_id.as_str())
            .collect();
        anyhow::ensure!(
            incomplete.is_empty(),
            "incomplete recordings: {}",
            incomplete.join(", ")
        );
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
    #[arg(long, default_value = "open-floor", value_parser = args::task)]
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
    #[arg(long, default_value = "", value_parser = args::task_or_empty)]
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
    /// How long to wait for the authority, the recorder and the gateways to be in the session
    /// before giving up (s).
    #[arg(long, default_value_t = mate::orchestrate::PARTS_WAIT_SECS, value_parser = args::secs)]
    wait_secs: f64,
    /// Print JSON instead of text.
    #[arg(long)]
    json: bool,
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
            tags: Vec::new(),
        };
        let keys = Keys::new(&self.mesh.session())?;
        let wait = std::time::Duration::from_secs_f64(self.wait_secs);
        let result = run_episode_within(&session, &keys, &request, wait).await;
        let _ = session.close().await;
        let result = result?;
        if self.json {
            println!("{}", serde_json::to_string_pretty(&result.to_json())?);
        } else {
            println!("{result}");
        }
        anyhow::ensure!(result.closed.complete, "the recording is incomplete");
        Ok(())
    }
}
