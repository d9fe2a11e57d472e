//! `mate export`: recorded episodes to a training dataset (`mate-export`: LeRobot v2.1 / v3.0
//! with GR00T's `modality.json` and the EAIS plan), each role's instruction taken from the
//! scene files.

use anyhow::Context;
use clap::Args;
use clap::builder::{PossibleValuesParser, TypedValueParser};
use mate_export::{Codec, ExportOptions, Eyes, Format, Robots, Split};
use std::collections::BTreeMap;
use std::path::PathBuf;

/// `mate export`.
#[derive(Args)]
pub struct Export {
    /// Episode files or folders of them.
    #[arg(required = true)]
    inputs: Vec<PathBuf>,
    /// The dataset folder to write.
    #[arg(short, long)]
    out: PathBuf,
    /// Dataset layout.
    #[arg(long, default_value = "lerobot-v3", value_parser = PossibleValuesParser::new(["lerobot-v2.1", "lerobot-v3"]).try_map(|s| s.parse::<Format>()))]
    format: Format,
    /// Which robots of a joint episode become trajectories: the focal role's, or every robot's.
    #[arg(long, default_value = "focal", value_parser = PossibleValuesParser::new(["focal", "all"]).map(|s| if s == "all" { Robots::All } else { Robots::Focal }))]
    robots: Robots,
    /// Train/val/test percentages, by joint episode (deterministic from the episode ids).
    #[arg(long, default_value = "90/5/5", value_parser = |s: &str| s.parse::<Split>().map_err(|e| e.to_string()))]
    split: Split,
    /// The cameras to render (TOML, see `mate_renderer::rerender::CamerasFile`) [default: the
    /// head stereo camera, `ego`].
    #[arg(long)]
    cameras: Option<PathBuf>,
    /// Which eyes become video features.
    #[arg(long, default_value = "stereo", value_parser = PossibleValuesParser::new(["none", "left", "stereo"]).map(|s| match s.as_str() { "none" => Eyes::None, "left" => Eyes::Left, _ => Eyes::Stereo }))]
    eyes: Eyes,
    /// Dataset frames per second: the tick rate or a rate that divides it (50 Hz ticks: 50, 25,
    /// 10, 5, 2, 1; frame j is tick j·k) [default: the tick rate; with --append the dataset's].
    #[arg(long)]
    fps: Option<u32>,
    /// Video codec of the MP4 files.
    #[arg(long, default_value = "h264", value_parser = PossibleValuesParser::new(["h264", "av1"]).map(|s| if s == "av1" { Codec::Av1 } else { Codec::H264 }))]
    codec: Codec,
    /// Render workers (threads) for the frames.
    #[arg(long, default_value_t = 1)]
    workers: usize,
    /// Leave out the EAIS plan (meta/eais.json and the weight columns).
    #[arg(long)]
    no_eais: bool,
    /// Replace an existing dataset.
    #[arg(long, conflicts_with = "append")]
    overwrite: bool,
    /// Add the episodes to an existing dataset of the same format, fps and features (episodes
    /// already in it are skipped and listed).
    #[arg(long)]
    append: bool,
    /// Print the summary as JSON.
    #[arg(long)]
    json: bool,
}

/// Every scene's (task, role) → instruction.
fn instructions() -> BTreeMap<(String, String), String> {
    let mut map = BTreeMap::new();
    for task in mate_scene::scene_names() {
        let Ok(scene) = mate_scene::load_scene(&task) else {
            continue;
        };
        for robot in scene.robots.iter().filter(|r| !r.instruction.is_empty()) {
            map.insert(
                (task.clone(), robot.role.clone()),
                robot.instruction.clone(),
            );
        }
    }
    map
}

impl Export {
    pub fn run(self) -> anyhow::Result<()> {
        super::args::init_tracing("warn");
        let cameras = match &self.cameras {
            Some(path) => {
                let text = std::fs::read_to_string(path)
                    .with_context(|| format!("cannot read {}", path.display()))?;
                Some(mate_renderer::rerender::CamerasFile::from_toml_str(&text)?)
            }
            None => None,
        };
        let options = ExportOptions {
            format: self.format,
            robots: self.robots,
            split: self.split,
            fps: self.fps,
            codec: self.codec,
            cameras,
            eyes: self.eyes,
            instructions: instructions(),
            overwrite: self.overwrite,
            append: self.append,
            eais: !self.no_eais,
            render_workers: self.workers,
        };
        // One bar, re-labelled per stage (episodes read, frames rendered and written).
        let bar = super::progress::bar(0, "export", self.json);
        let exported = mate_export::export(&self.inputs, &self.out, &options, &mut |p| {
            if bar.message() != p.stage {
                bar.set_message(p.stage.to_owned());
            }
            bar.set_length(p.total as u64);
            bar.set_position(p.done as u64);
        });
        bar.finish_and_clear();
        let summary = exported.map_err(|e| anyhow::anyhow!(mate_export::video_error_chain(&e)))?;
        if self.json {
            println!("{}", serde_json::to_string_pretty(&summary)?);
            return Ok(());
        }
        print!("{summary}");
        Ok(())
    }
}
