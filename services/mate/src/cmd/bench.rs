//! `mate bench`: the mesh's benchmarks (`mate::bench`); with `--render-pool`, the offline
//! re-render through the renderer pool (`mate_renderer::bench`); with `--export`, the training
//! export against x264 alone and LeRobot's writer (`mate::bench::export`); with `--eval`, the
//! policy protocol's round trip against raw Zenoh and lockstep trials against scripted gateways
//! (`mate::bench::eval`).

use super::args;
use anyhow::Context;
use clap::Args;

/// `mate bench`.
#[derive(Args)]
pub struct Bench {
    /// Ticks per episode run (default 500; 150 with --render-pool; with --eval, of the
    /// round-trip episode and of each trial).
    #[arg(long)]
    ticks: Option<u64>,
    /// Runs of each measurement (figures are medians).
    #[arg(long, default_value_t = 3)]
    repeats: usize,
    /// Only the offline re-render through 1 and 2 renderer processes (and threads), with
    /// episodes of --ticks ticks (150 if not given).
    #[arg(long)]
    render_pool: bool,
    /// With --render-pool or --export: each eye's image size, WxH.
    #[arg(long, default_value = "640x480")]
    image: String,
    /// Only the training export (`mate export`): frames/s and x real time, parquet only and
    /// with stereo video, rendering included and not, beside x264 alone on the same frames
    /// and (with --lerobot-python) LeRobot's own writer; episodes of --ticks ticks (250 if
    /// not given).
    #[arg(long, conflicts_with = "render_pool")]
    export: bool,
    /// With --export: fixture episodes to export.
    #[arg(long, default_value_t = 2)]
    episodes: usize,
    /// With --export: render worker threads.
    #[arg(long, default_value_t = 1)]
    workers: usize,
    /// With --export: a Python with LeRobot installed (e.g. `.venv/bin/python`), to time
    /// LeRobot's writer on the same frames with the same codec in the same run.
    #[arg(long)]
    lerobot_python: Option<std::path::PathBuf>,
    /// Only the policy protocol: the observation -> action -> applied round trip of a lockstep
    /// episode with a trivial policy on a second session, p50/p99, beside raw Zenoh put ->
    /// subscriber and ping-pong on the same sessions; and lockstep `mate eval` trials of
    /// bottle-handoff (scripted pilot as the policy, no images) in x real time beside the same
    /// episodes driven by scripted gateways. --repeats round-trip runs.
    #[arg(long, conflicts_with_all = ["render_pool", "export"])]
    eval: bool,
    /// With --eval: trials of each kind (trial i runs seed 1 + i).
    #[arg(long, default_value_t = 2)]
    trials: usize,
    /// Print the figures as JSON instead of text (the mesh bench and --eval; --export and
    /// --render-pool print text only).
    #[arg(long, conflicts_with_all = ["render_pool", "export"])]
    json: bool,
}

fn image_size(image: &str) -> anyhow::Result<(u32, u32)> {
    image
        .split_once('x')
        .and_then(|(w, h)| Some((w.parse().ok()?, h.parse().ok()?)))
        .context("--image must be WxH, e.g. 640x480")
}

impl Bench {
    pub async fn run(self) -> anyhow::Result<()> {
        args::init_tracing("warn");
        if self.export {
            let (width_px, height_px) = image_size(&self.image)?;
            let bench = mate::bench::export::ExportBench {
                ticks: self.ticks.unwrap_or(250),
                episodes: self.episodes,
                repeats: self.repeats,
                width_px,
                height_px,
                render_workers: self.workers,
                lerobot_python: self.lerobot_python,
            };
            let bar = super::progress::bar(bench.repeats.max(1) as u64, "rounds", false);
            let drawn = bar.clone();
            let report = tokio::task::spawn_blocking(move || {
                mate::bench::export::run(&bench, &|done| drawn.set_position(done))
            })
            .await
            .context("the export bench panicked")??;
            bar.finish_and_clear();
            print!("{report}");
            return Ok(());
        }
        if self.render_pool {
            let (width_px, height_px) = image_size(&self.image)?;
            let report = mate_renderer::bench::run(&mate_renderer::bench::RenderPoolBench {
                ticks: self.ticks.unwrap_or(150),
                repeats: self.repeats,
                width_px,
                height_px,
                ..Default::default()
            })
            .await?;
            print!("{report}");
            return Ok(());
        }
        if self.eval {
            let options = mate::bench::eval::EvalBenchOptions {
                ticks: self.ticks.unwrap_or(500),
                repeats: self.repeats,
                trials: self.trials,
                raw_samples: 2000,
            };
            let bar = super::progress::bar(mate::bench::eval::steps(&options), "steps", self.json);
            let report = mate::bench::eval::run(&options, &|done| bar.set_position(done)).await;
            bar.finish_and_clear();
            let report = report?;
            if self.json {
                println!("{}", serde_json::to_string_pretty(&report)?);
            } else {
                print!("{report}");
            }
            return Ok(());
        }
        let options = mate::bench::BenchOptions {
            ticks: self.ticks.unwrap_or(500),
            repeats: self.repeats,
            latency_samples: 2000,
        };
        let bar = super::progress::bar(mate::bench::steps(&options), "steps", self.json);
        let report = mate::bench::run(&options, &|done| bar.set_position(done)).await;
        bar.finish_and_clear();
        let report = report?;
        if self.json {
            println!("{}", serde_json::to_string_pretty(&report)?);
        } else {
            print!("{report}");
        }
        Ok(())
    }
}
