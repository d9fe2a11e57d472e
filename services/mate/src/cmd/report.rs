//! `mate report`: recorded episodes drawn as self-contained HTML pages (`mate-report`).

use clap::Args;
use std::path::PathBuf;

/// `mate report`.
#[derive(Args)]
pub struct Report {
    /// An episode file (with any `.rN.mcap` a restarted recorder wrote for it), or one folder of
    /// episode files for an index page and a page per episode.
    #[arg(required = true)]
    inputs: Vec<PathBuf>,
    /// The page to write: default `report.html` for an episode, `<folder>/index.html` for a
    /// folder (the episodes' pages go beside it).
    #[arg(short, long)]
    output: Option<PathBuf>,
    /// The EAIS manifest to draw the weights from (one episode; default: `manifest.json` beside
    /// the episode file; a folder uses its own `manifest.json`).
    #[arg(long)]
    manifest: Option<PathBuf>,
    /// Print a JSON summary of what was plotted (counts per section) instead of text.
    #[arg(long)]
    json: bool,
}

impl Report {
    pub fn run(self) -> anyhow::Result<()> {
        let folder = match self.inputs.as_slice() {
            [one] if one.is_dir() => Some(one.clone()),
            many => {
                anyhow::ensure!(
                    many.iter().all(|p| !p.is_dir()),
                    "give one folder, or the files of one episode"
                );
                None
            }
        };
        if let Some(dir) = folder {
            anyhow::ensure!(
                self.manifest.is_none(),
                "--manifest is for one episode; a folder uses its own manifest.json"
            );
            let out = self.output.unwrap_or_else(|| dir.join("index.html"));
            let bar = super::progress::bar(0, "episodes", self.json);
            let report = mate_report::folder_report(&dir, &out, |done, total| {
                bar.set_length(total as u64);
                bar.set_position(done as u64);
            });
            bar.finish_and_clear();
            let report = report?;
            if self.json {
                println!("{}", serde_json::to_string_pretty(&report)?);
                return Ok(());
            }
            println!("{}", report.output.display());
            for t in &report.tasks {
                println!(
                    "  {:<24} {}/{} successful, mean {:.0} ticks",
                    t.task, t.successes, t.episodes, t.mean_ticks
                );
            }
            println!(
                "  {} episode pages beside it, {} not read",
                report.episodes.len(),
                report.skipped.len()
            );
            for s in &report.skipped {
                println!("    {}: {}", s.files.join(", "), s.reason);
            }
            return Ok(());
        }
        let out = self.output.unwrap_or_else(|| PathBuf::from("report.html"));
        let report = mate_report::episode_report(&self.inputs, &out, self.manifest.as_deref())?;
        if self.json {
            println!("{}", serde_json::to_string_pretty(&report)?);
        } else {
            println!("{}", report.output.display());
            let p = &report.plotted;
            println!(
                "  {} ({}, {} ticks, {}): {}/{} stages, {} contact and {} grasp spans, {} status bands, eais {}, {} KiB",
                report.episode_id,
                report.task,
                report.ticks,
                report.outcome,
                p.stages_reached,
                p.stages_planned,
                p.contact_spans,
                p.grasp_spans,
                p.status_spans,
                p.eais,
                report.bytes.div_ceil(1024)
            );
        }
        Ok(())
    }
}
