//! `mate bench`: the mesh's benchmarks (`mate::bench`) and, with `--render-pool`, the offline
//! re-render through the renderer pool (`mate_renderer::bench`).

use super::args;
use anyhow::Context;
use clap::Args;

/// `mate bench`.
#[derive(Args)]
pub struct Bench {
    /// Ticks per episode run (default 500; 150 with --render-pool).
    #[arg(long)]
    ticks: Option<u64>,
    /// Runs of each measurement (figures are medians).
    #[arg(long, default_value_t = 3)]
    repeats: usize,
    /// Only the offline re-render through 1 and 2 renderer processes (and threads), with
    /// episodes of --ticks ticks (150 if not given).
    #[arg(long)]
    render_pool: bool,
    /// With --render-pool: each eye's image size, WxH.
    #[arg(long, default_value = "640x480")]
    image: String,
}

impl Bench {
    pub async fn run(self) -> anyhow::Result<()> {
        args::init_tracing("warn");
        if self.render_pool {
            let (width_px, height_px) = self
                .image
                .split_once('x')
                .and_then(|(w, h)| Some((w.parse().ok()?, h.parse().ok()?)))
                .context("--image must be WxH, e.g. 640x480")?;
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
        let report = mate::bench::run(&mate::bench::BenchOptions {
            ticks: self.ticks.unwrap_or(500),
            repeats: self.repeats,
            latency_samples: 2000,
        })
        .await?;
        print!("{report}");
        Ok(())
    }
}
