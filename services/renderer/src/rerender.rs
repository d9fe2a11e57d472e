//! The offline re-render (`mate render <episode.mcap> --cameras <file> [--appearance <file>]`):
//! a recorded episode's world states through new cameras and colours into a new MCAP file.
//!
//! The camera ticks are those where a frame of `fps` (of sim time) falls due: tick t is one if
//! `floor(t · period · fps)` grows from t − 1 to t, plus the first tick. Every (camera tick,
//! camera, robot) is one frame; frames are cut into chunks of `chunk_frames` and handed out to
//! the workers as leases ([`LeaseBook`]). A worker that dies (or holds a lease past
//! `lease_secs`) has its lease re-issued to another; a chunk completed twice is kept once. Each
//! worker has its own renderer, and the output is assembled in (tick, camera, robot) order, so
//! the file is the same byte for byte whatever the number of workers and however the leases
//! fell.
//!
//! The workers are either threads of this process ([`rerender`], `--workers N`, see
//! [`threads`]), each with its own wgpu device, or the renderer pool's processes over Zenoh
//! ([`rerender_pool`], `--pool`, see [`pool`]): a lease is then a query on the worker's
//! `render/lease/{id}` whose `RenderLease` payload carries the scene's name and hash, the
//! cameras, the colours and the chunk's world states, answered by a `RenderedChunk` with the
//! encoded frames. Both modes render through the same
//! [`ChunkRenderer`](crate::offline::ChunkRenderer) and write the same `CameraFrame`s, so their
//! outputs are equal byte for byte too.
//!
//! The cameras file:
//! ```toml
//! fps = 30.0                       # frames per second of sim time
//! [[camera]]
//! name = "head_wide"               # the channel `/robot/{r}/camera/{name}`
//! mount = "head_camera"            # a frame or link of the robot file
//! xyz_m = [0.0, 0.0, 0.0]          # the camera in that frame
//! rpy_rad = [0.0, 0.0, 0.0]
//! robots = [0, 1]                  # default: every robot
//! stereo = { width_px = 640, height_px = 480, horizontal_fov_rad = 1.6, baseline_m = 0.06 }
//! ```

mod episode;
mod lease_book;
mod output;
pub mod pool;
pub mod threads;

pub use crate::offline::FrameJob;
pub use lease_book::LeaseBook;
pub use pool::{PoolOptions, rerender_pool};
pub use threads::{WorkerError, rerender, rerender_with_progress};

use mate_render::StereoConfig;
use serde::Deserialize;
use std::collections::BTreeSet;
use std::path::PathBuf;

/// The cameras of a re-render.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CamerasFile {
    /// Frames per second of sim time.
    #[serde(default = "default_fps")]
    pub fps: f64,
    /// The cameras.
    #[serde(rename = "camera")]
    pub cameras: Vec<CameraSpec>,
}

fn default_fps() -> f64 {
    30.0
}

fn default_mount() -> String {
    "head_camera".into()
}

/// One camera of a re-render.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraSpec {
    /// Channel name.
    pub name: String,
    /// Robot frame or link it is fixed to.
    #[serde(default = "default_mount")]
    pub mount: String,
    /// Position in that frame (m).
    #[serde(default)]
    pub xyz_m: [f64; 3],
    /// Roll, pitch, yaw in that frame (rad).
    #[serde(default)]
    pub rpy_rad: [f64; 3],
    /// Robots to render it for (default every robot of the episode).
    pub robots: Option<Vec<u32>>,
    /// Image size, field of view and baseline.
    #[serde(default)]
    pub stereo: StereoConfig,
}

/// Why a cameras file is refused.
#[derive(Debug, thiserror::Error)]
pub enum CamerasError {
    /// Not TOML, or not the cameras file's fields.
    #[error("not a cameras file")]
    Toml(#[from] toml::de::Error),
    /// A frame rate out of range.
    #[error("fps {0} must be in (0, 1000]")]
    Fps(f64),
    /// No `[[camera]]` at all.
    #[error("a cameras file needs at least one [[camera]]")]
    NoCamera,
    /// A camera name that cannot be a key chunk.
    #[error(transparent)]
    Name(#[from] mate_keyspace::KeyError),
    /// Two cameras of one name.
    #[error("duplicate camera `{0}`")]
    Duplicate(String),
    /// Stereo settings the renderer refuses.
    #[error("camera `{camera}`: {problem}")]
    Stereo {
        /// The camera.
        camera: String,
        /// What is wrong with its settings.
        problem: String,
    },
    /// A pose with a non-finite number.
    #[error("camera `{0}`: xyz_m and rpy_rad must be finite")]
    NotFinite(String),
}

impl CamerasFile {
    /// Parses and checks a cameras file's text.
    pub fn from_toml_str(text: &str) -> Result<Self, CamerasError> {
        let file: CamerasFile = toml::from_str(text)?;
        if !(file.fps.is_finite() && file.fps > 0.0 && file.fps <= 1000.0) {
            return Err(CamerasError::Fps(file.fps));
        }
        if file.cameras.is_empty() {
            return Err(CamerasError::NoCamera);
        }
        let mut names = BTreeSet::new();
        for c in &file.cameras {
            mate_keyspace::check_id("camera name", &c.name)?;
            if !names.insert(c.name.as_str()) {
                return Err(CamerasError::Duplicate(c.name.clone()));
            }
            if let Some(problem) = c.stereo.problem() {
                return Err(CamerasError::Stereo {
                    camera: c.name.clone(),
                    problem,
                });
            }
            if c.xyz_m.iter().chain(&c.rpy_rad).any(|v| !v.is_finite()) {
                return Err(CamerasError::NotFinite(c.name.clone()));
            }
        }
        Ok(file)
    }
}

/// How the work is shared out.
#[derive(Debug, Clone, PartialEq)]
pub struct RenderOptions {
    /// Worker threads, each with its own renderer.
    pub workers: usize,
    /// Frames per lease.
    pub chunk_frames: usize,
    /// A lease not completed in this time is re-issued.
    pub lease_secs: f64,
    /// JPEG quality.
    pub jpeg_quality: i32,
    /// Fault injection for the lease tests: worker `.0` dies holding its `.1`-th lease
    /// (counting from 1) without completing it.
    pub kill_worker_at_lease: Option<(usize, usize)>,
}

impl Default for RenderOptions {
    fn default() -> Self {
        Self {
            workers: 1,
            chunk_frames: 30,
            lease_secs: 60.0,
            jpeg_quality: 80,
            kill_worker_at_lease: None,
        }
    }
}

/// What a re-render did.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct RenderReport {
    /// Episode re-rendered.
    pub episode_id: String,
    /// Frames written.
    pub frames: u64,
    /// Workers whose chunks were kept.
    pub workers: u64,
    /// Chunks leased out, re-issues included.
    pub leases_issued: u64,
    /// Leases re-issued after their worker died or their time ran out.
    pub leases_reissued: u64,
    /// Seconds of the whole render.
    pub wall_secs: f64,
}

impl std::fmt::Display for RenderReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "re-rendered {}: {} frames in {:.2} s ({:.1} frames/s) by {} workers, {} leases ({} re-issued)",
            self.episode_id,
            self.frames,
            self.wall_secs,
            self.frames as f64 / self.wall_secs.max(1e-9),
            self.workers,
            self.leases_issued,
            self.leases_reissued
        )
    }
}

/// Why a re-render failed.
#[derive(Debug, thiserror::Error)]
pub enum RerenderError {
    /// The input cannot be read.
    #[error("cannot read {path}")]
    Read {
        /// The input.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The input is not an MCAP file.
    #[error("{path} is not an MCAP file")]
    NotMcap {
        /// The input.
        path: PathBuf,
        /// The reader's error.
        #[source]
        source: mcap::McapError,
    },
    /// A world state of the input does not decode.
    #[error("a world state of {path} does not decode")]
    Decode {
        /// The input.
        path: PathBuf,
        /// The codec's error.
        #[source]
        source: mate_codec::CodecError,
    },
    /// The input has no start event (so no scene, no period).
    #[error("no EpisodeStarted event in {path}")]
    NoStart {
        /// The input.
        path: PathBuf,
    },
    /// The input has nothing to render.
    #[error("no world states in {path}")]
    NoWorlds {
        /// The input.
        path: PathBuf,
    },
    /// The episode's scene does not load here.
    #[error("cannot load the episode's scene `{task}`")]
    Scene {
        /// The episode's task (its scene).
        task: String,
        /// The loader's error.
        #[source]
        source: mate_scene::SceneError,
    },
    /// The built-in robot description does not load.
    #[error("cannot load the robot model")]
    Robot(#[source] mate_kinematics::ModelError),
    /// A pool re-render of an episode whose task is a path: pool workers load scenes by name.
    #[error(
        "pool workers load scenes by name: the episode's task must be a scene name, not a path"
    )]
    SceneNotAName(#[source] mate_keyspace::KeyError),
    /// A worker thread cannot be started.
    #[error("cannot start a re-render worker thread")]
    Thread(#[source] std::io::Error),
    /// A worker thread panicked holding the lease book.
    #[error("the lease book is poisoned")]
    Poisoned,
    /// Every worker thread stopped before the last chunk was done; the first error one of
    /// them reported.
    #[error("every worker stopped before the render was done")]
    WorkersFailed(#[source] WorkerError),
    /// Every worker stopped before the last chunk was done, none with an error (a guard).
    #[error("every worker stopped before the render was done: no error reported")]
    Stuck,
    /// Too few pool workers came up.
    #[error(
        "{alive} renderer workers alive in session `{session}` after {wait_secs:.1} s; {wanted} wanted"
    )]
    TooFewWorkers {
        /// Workers alive at the deadline.
        alive: usize,
        /// The session.
        session: String,
        /// How long it waited (s).
        wait_secs: f64,
        /// Workers wanted.
        wanted: usize,
    },
    /// No pool worker left to lease to, for as long as the start may wait.
    #[error(
        "no usable renderer worker left for {wait_secs:.1} s{}",
        last_failure.as_deref().map(|e| format!("; last failure: {e}")).unwrap_or_default()
    )]
    NoUsableWorker {
        /// How long it waited (s).
        wait_secs: f64,
        /// The last lease failure, as an error chain.
        last_failure: Option<String>,
    },
    /// The lease tasks' channel closed (cannot happen while the coordinator holds a sender).
    #[error("lease channel closed")]
    LeaseChannelClosed,
    /// The membership task ended (cannot happen while the coordinator holds its receiver).
    #[error("membership task ended")]
    MembershipEnded,
    /// The output cannot be created (it must not exist).
    #[error("cannot create {path}")]
    Create {
        /// The output.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The output cannot be written.
    #[error("cannot write {path}")]
    Write {
        /// The output.
        path: PathBuf,
        /// The writer's (or the input's reader's) error.
        #[source]
        source: mcap::McapError,
    },
}

/// The ticks of `ticks` (sorted) where a frame of `fps` falls due at `period_nanos` per tick.
pub fn camera_ticks(ticks: &[u64], period_nanos: u64, fps: f64) -> Vec<u64> {
    let fps_milli = (fps * 1000.0).round() as u128;
    let frame_of =
        |t: u64| u128::from(t) * u128::from(period_nanos) * fps_milli / 1_000_000_000_000;
    ticks
        .iter()
        .enumerate()
        .filter(|(i, t)| *i == 0 || **t == 0 || frame_of(**t) > frame_of(**t - 1))
        .map(|(_, t)| *t)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thirty_fps_of_fifty_hz_ticks_is_three_in_five() {
        let ticks: Vec<u64> = (0..50).collect();
        let t = camera_ticks(&ticks, mate_proto::DEFAULT_PERIOD_NANOS, 30.0);
        assert_eq!(t.len(), 30);
        assert_eq!(&t[..6], &[0, 2, 4, 5, 7, 9]);
    }

    #[test]
    fn errors_can_cross_threads_into_anyhow() {
        fn send_sync<T: std::error::Error + Send + Sync + 'static>() {}
        send_sync::<CamerasError>();
        send_sync::<RerenderError>();
        send_sync::<crate::bench::BenchError>();
        send_sync::<crate::synthetic::SyntheticError>();
    }

    #[test]
    fn a_cameras_file_is_checked() {
        let ok = "[[camera]]\nname = \"head\"\n";
        assert!(CamerasFile::from_toml_str(ok).is_ok());
        let duplicate = "[[camera]]\nname = \"a\"\n[[camera]]\nname = \"a\"\n";
        assert!(matches!(
            CamerasFile::from_toml_str(duplicate),
            Err(CamerasError::Duplicate(name)) if name == "a"
        ));
        assert!(matches!(
            CamerasFile::from_toml_str("fps = 0.0\n[[camera]]\nname = \"a\"\n"),
            Err(CamerasError::Fps(_))
        ));
        assert!(matches!(
            CamerasFile::from_toml_str("camera = []\n"),
            Err(CamerasError::NoCamera)
        ));
        assert!(matches!(
            CamerasFile::from_toml_str("[[camera]]\nname = \"a/b\"\n"),
            Err(CamerasError::Name(_))
        ));
    }
}
