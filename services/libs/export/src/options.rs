//! What an export is asked for ([`ExportOptions`]: layout, robots, split, cameras, codec,
//! instructions) and why it can fail ([`ExportError`]).

use crate::{Codec, Eyes, Split};
use mate_renderer::rerender::CamerasFile;
use std::collections::BTreeMap;
use std::path::PathBuf;

/// The dataset layout to write.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub enum Format {
    /// LeRobot v2.1: one parquet and one MP4 per episode, JSON-lines metadata.
    #[serde(rename = "lerobot-v2.1")]
    LeRobotV21,
    /// LeRobot v3.0: episodes packed into size-bounded files, parquet metadata.
    #[default]
    #[serde(rename = "lerobot-v3")]
    LeRobotV3,
}

impl std::str::FromStr for Format {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "lerobot-v2.1" | "v2.1" => Ok(Format::LeRobotV21),
            "lerobot-v3" | "lerobot-v3.0" | "v3" | "v3.0" => Ok(Format::LeRobotV3),
            _ => Err(format!("unknown format `{s}`: lerobot-v2.1 or lerobot-v3")),
        }
    }
}

/// Which robots of a joint episode become trajectories.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Robots {
    /// The robot whose role is `focal` (the lowest-indexed robot when none is).
    #[default]
    Focal,
    /// Every robot: one trajectory each.
    All,
}

/// What to export and how.
#[derive(Debug, Clone)]
pub struct ExportOptions {
    /// Layout.
    pub format: Format,
    /// Robots per joint episode.
    pub robots: Robots,
    /// Split shares.
    pub split: Split,
    /// Dataset frame rate; `None` is the tick rate (with `append`: the dataset's). It must
    /// divide the tick rate (50 Hz: 50, 25, 10, 5, 2, 1): frame `j` is tick `j·k`, `k` the
    /// ratio ([`crate::trajectory::frame_stride`]); an episode whose tick rate it does not
    /// divide is skipped with the valid choices, and the export fails when none is left.
    pub fps: Option<u32>,
    /// Video codec.
    pub codec: Codec,
    /// Cameras to render (`None`: the built-in `ego` head camera, 640×480 per eye); its `fps`
    /// is replaced by the dataset's.
    pub cameras: Option<CamerasFile>,
    /// Which eyes become video features ([`Eyes::None`]: no images, no rendering).
    pub eyes: Eyes,
    /// Natural-language instruction per (task, role), from the scene files.
    pub instructions: BTreeMap<(String, String), String>,
    /// Replace an existing dataset.
    pub overwrite: bool,
    /// Add the episodes to an existing dataset of the same format, fps and features (an
    /// episode already in it is skipped and listed); see [`crate::append`]. With no dataset
    /// there yet, a new one is written.
    pub append: bool,
    /// Compute the EAIS manifest and its columns.
    pub eais: bool,
    /// Re-render worker threads.
    pub render_workers: usize,
}

impl Default for ExportOptions {
    fn default() -> Self {
        ExportOptions {
            format: Format::default(),
            robots: Robots::default(),
            split: Split::default(),
            fps: None,
            codec: Codec::default(),
            cameras: None,
            eyes: Eyes::default(),
            instructions: BTreeMap::new(),
            overwrite: false,
            append: false,
            eais: true,
            render_workers: 1,
        }
    }
}

/// Why an export failed as a whole (an episode's own failure only skips it).
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    /// The output exists and neither overwrite nor append was asked.
    #[error("{path} exists: ask for --overwrite (or --append)")]
    Exists {
        /// The dataset folder.
        path: PathBuf,
    },
    /// The dataset to append to cannot take these episodes, or cannot be read back.
    #[error("cannot append to {path}: {reason}")]
    Append {
        /// The dataset folder (or the file of it that is wrong).
        path: PathBuf,
        /// What differs or cannot be read.
        reason: String,
    },
    /// The dataset fps does not divide the tick rate of any episode.
    #[error("no episode can be exported at the asked fps")]
    Fps(#[source] crate::trajectory::FpsError),
    /// The inputs cannot be listed.
    #[error("cannot list the inputs")]
    Inputs(#[source] mate_eais_worker::EaisWorkerError),
    /// No episode could be exported.
    #[error("no episode to export ({skipped} skipped)")]
    NoEpisodes {
        /// Episodes skipped.
        skipped: usize,
    },
    /// A file cannot be read.
    #[error("cannot read {path}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// A file or folder of the dataset cannot be written.
    #[error("cannot write {path}")]
    Write {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// A parquet file cannot be written.
    #[error("cannot write parquet {path}")]
    Parquet {
        /// The file.
        path: PathBuf,
        /// The writer's error.
        #[source]
        source: parquet::errors::ParquetError,
    },
    /// A record batch cannot be built (a column of the wrong length: a bug).
    #[error("cannot build a record batch")]
    Arrow {
        /// Arrow's error.
        #[source]
        source: arrow_schema::ArrowError,
    },
    /// The video encoder failed.
    #[error("ffmpeg cannot write {path}: {reason}")]
    Ffmpeg {
        /// The video file.
        path: PathBuf,
        /// What went wrong.
        reason: String,
    },
    /// An episode cannot be rendered (the episode is skipped with this reason).
    #[error("episode {episode} cannot be rendered: {reason}")]
    Render {
        /// The episode.
        episode: String,
        /// The renderer's error chain.
        reason: String,
    },
    /// The EAIS manifest cannot be computed.
    #[error("cannot compute the EAIS manifest")]
    Eais(#[source] mate_eais_worker::EaisWorkerError),
}
