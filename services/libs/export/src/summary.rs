//! What an export reports: progress while it runs, and the [`ExportSummary`] at the end
//! (`mate export --json` prints it as JSON, its [`Display`](std::fmt::Display) as text).

use crate::Format;
use std::collections::BTreeMap;
use std::path::PathBuf;

/// How far an export is: `stage` is `read`, `render`, `write`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Progress<'a> {
    /// The stage.
    pub stage: &'a str,
    /// Units done.
    pub done: usize,
    /// Units in all.
    pub total: usize,
}

/// An episode that was not exported.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Skipped {
    /// The episode id, when known.
    pub episode: String,
    /// Its files.
    pub files: Vec<PathBuf>,
    /// Why, as an error chain.
    pub reason: String,
}

/// One exported trajectory.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ExportedEpisode {
    /// Its `episode_index`.
    pub episode_index: usize,
    /// The recorded episode id.
    pub episode_id: String,
    /// The robot.
    pub robot: u32,
    /// The robot's role.
    pub role: String,
    /// Its split.
    pub split: &'static str,
    /// Frames.
    pub frames: usize,
    /// The instruction it was given.
    pub task: String,
}

/// What an export did (`--json`).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ExportSummary {
    /// The dataset folder.
    pub out_dir: PathBuf,
    /// Layout written.
    pub format: Format,
    /// Dataset frames per second.
    pub fps: u32,
    /// Episodes the dataset held before (`--append`; 0 for a new dataset).
    pub appended_to: usize,
    /// Exported trajectories (this run's).
    pub episodes: Vec<ExportedEpisode>,
    /// Episodes skipped, with their reasons.
    pub skipped: Vec<Skipped>,
    /// Frames written by this run.
    pub frames: usize,
    /// Distinct instructions.
    pub tasks: usize,
    /// Video keys.
    pub video_keys: Vec<String>,
    /// LeRobot `splits` (`name → "from:to"` episode ranges, comma-separated when an append
    /// made a split several ranges).
    pub splits: BTreeMap<String, String>,
    /// (task, role) pairs without an instruction: their task string is `"{task}: {role}"`.
    pub missing_instructions: Vec<(String, String)>,
    /// Seconds spent re-rendering.
    pub render_secs: f64,
    /// Seconds of the whole export.
    pub wall_secs: f64,
    /// Frames per second of wall time.
    pub frames_per_sec: f64,
    /// Recorded seconds exported per second of wall time.
    pub realtime_factor: f64,
}

impl std::fmt::Display for ExportSummary {
    /// One line of totals, then one line per skipped episode.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "{}: {} trajectories{}, {} frames at {} fps in {:.2} s ({:.0} frames/s, {:.1}x real time; render {:.2} s), {} skipped",
            self.out_dir.display(),
            self.episodes.len(),
            if self.appended_to > 0 {
                format!(" appended to {}", self.appended_to)
            } else {
                String::new()
            },
            self.frames,
            self.fps,
            self.wall_secs,
            self.frames_per_sec,
            self.realtime_factor,
            self.render_secs,
            self.skipped.len()
        )?;
        for s in &self.skipped {
            writeln!(f, "skipped {}: {}", s.episode, s.reason)?;
        }
        Ok(())
    }
}
