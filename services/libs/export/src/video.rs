//! Images: one frame per exported tick from the offline re-render, encoded to MP4 by Debian's
//! `ffmpeg` fed raw RGB frames on its standard input.
//!
//! **Where frames come from.** A live recording holds a camera frame for only some ticks (the
//! live renderer runs at its own pace), so every image of the dataset is rendered through
//! [`mate_renderer::rerender`] (the same renderer and calibration the live path uses): the
//! episode's world states are written to a temporary episode file with its start event, re-rendered
//! at one frame per tick, and the re-render's JPEG frames decoded. No frame is ever repeated; a
//! tick the re-render did not produce is an error for the episode.
//!
//! **Why ffmpeg as a subprocess.** Debian's `ffmpeg` is maintained with security updates, has
//! libx264 and libsvtav1 (LeRobot's own AV1 encoder), and costs the build nothing; the Rust
//! bindings (`ffmpeg-next`, `rsmpeg`) link the same libraries through bindgen and pin FFmpeg
//! versions, and a pure-Rust H.264 encoder (`openh264` bundles Cisco's C library) would add a C
//! build to a 35-minute cold build. Frames go in as `rgb24` on stdin; the process's exit status
//! and stderr are checked.

use crate::ExportError;
use crate::episode::Episode;
use crate::stats::Stats;
use mate_proto::v1;
use mate_renderer::rerender::{CamerasFile, RenderOptions};
use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, Stdio};

/// Video codec of the MP4 files.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Codec {
    /// H.264 (libx264), yuv420p: decodes everywhere.
    #[default]
    H264,
    /// AV1 (libsvtav1), yuv420p: LeRobot's default codec.
    Av1,
}

impl Codec {
    /// The name LeRobot records in `video.codec` (PyAV's `codec.canonical_name`).
    pub fn name(self) -> &'static str {
        match self {
            Codec::H264 => "h264",
            Codec::Av1 => "av1",
        }
    }
}

/// Which eyes of each camera become video features.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Eyes {
    /// No images.
    None,
    /// The left eye only: `observation.images.{camera}_left`.
    Left,
    /// Both eyes: `observation.images.{camera}_left` and `_right`.
    #[default]
    Stereo,
}

/// The built-in camera: the G1's head camera at the renderer's default stereo settings, named
/// `ego` so that its keys are `observation.images.ego_left` / `ego_right`.
pub fn default_cameras(fps: f64) -> CamerasFile {
    CamerasFile {
        fps,
        cameras: vec![mate_renderer::rerender::CameraSpec {
            name: "ego".into(),
            mount: "head_camera".into(),
            xyz_m: [0.0; 3],
            rpy_rad: [0.0; 3],
            robots: None,
            stereo: mate_render::StereoConfig::default(),
        }],
    }
}

/// One video feature: its key, camera and eye.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct VideoKey {
    /// `observation.images.{camera}_{eye}`.
    pub key: String,
    /// The camera's name.
    pub camera: String,
    /// Right eye (else left).
    pub right: bool,
    /// Eye width (px).
    pub width: u32,
    /// Eye height (px).
    pub height: u32,
}

/// The video features of `cameras` with `eyes`.
pub fn video_keys(cameras: &CamerasFile, eyes: Eyes) -> Vec<VideoKey> {
    let mut out = Vec::new();
    for c in &cameras.cameras {
        let sides: &[bool] = match eyes {
            Eyes::None => &[],
            Eyes::Left => &[false],
            Eyes::Stereo => &[false, true],
        };
        for &right in sides {
            out.push(VideoKey {
                key: format!(
                    "observation.images.{}_{}",
                    c.name,
                    if right { "right" } else { "left" }
                ),
                camera: c.name.clone(),
                right,
                width: c.stereo.width_px,
                height: c.stereo.height_px,
            });
        }
    }
    out
}

/// Decoded RGB frames of one episode, by (robot, camera) then tick: JPEG bytes as the re-render
/// wrote them (decoded one at a time while encoding, to keep memory to one episode's JPEGs).
pub struct RenderedEpisode {
    frames: BTreeMap<(u32, String), BTreeMap<u64, v1::CameraFrame>>,
}

fn render_err(episode: &Episode, reason: String) -> ExportError {
    ExportError::Render {
        episode: episode.episode_id.clone(),
        reason,
    }
}

/// Re-renders `episode`'s ticks `0..frames` through `cameras` (one frame per tick) in `scratch`.
pub fn render_episode(
    episode: &Episode,
    frames: usize,
    cameras: &CamerasFile,
    workers: usize,
    scratch: &Path,
) -> Result<RenderedEpisode, ExportError> {
    std::fs::create_dir_all(scratch).map_err(crate::lerobot::io_err(scratch))?;
    let input = scratch.join(format!("{}.worlds.mcap", episode.episode_id));
    let output = scratch.join(format!("{}.rendered.mcap", episode.episode_id));
    let _ = std::fs::remove_file(&input);
    let _ = std::fs::remove_file(&output);
    // The merged episode (its files may be several) as one input: start event and world states.
    let mut file = mate_recorder::EpisodeFile::create(&input, mate_recorder::CHUNK_SIZE_BYTES)
        .map_err(|e| render_err(episode, e.to_string()))?;
    let started = v1::Event {
        tick: 0,
        kind: Some(v1::event::Kind::EpisodeStarted(v1::EpisodeStarted {
            episode_id: episode.episode_id.clone(),
            task: episode.task.clone(),
            period_nanos: episode.period_nanos,
            planned_ticks: frames as u64,
            robots: episode
                .roles
                .iter()
                .map(|(r, role)| v1::RobotAssignment {
                    robot_index: *r,
                    role: role.clone(),
                    ..Default::default()
                })
                .collect(),
            ..Default::default()
        })),
        ..Default::default()
    };
    let write =
        |file: &mut mate_recorder::EpisodeFile, topic: &str, schema: &str, bytes: &[u8], t: u64| {
            file.write(
                topic,
                "",
                schema,
                bytes,
                t * episode.period_nanos,
                t * episode.period_nanos,
            )
        };
    write(
        &mut file,
        "/world/events",
        "mate.v1.Event",
        &mate_codec::encode(&started),
        0,
    )
    .map_err(|e| render_err(episode, e.to_string()))?;
    for world in &episode.worlds[..frames] {
        write(
            &mut file,
            "/world/state",
            "mate.v1.WorldState",
            &mate_codec::encode(world),
            world.tick,
        )
        .map_err(|e| render_err(episode, e.to_string()))?;
    }
    file.finish(Vec::new(), Vec::new())
        .map_err(|e| render_err(episode, e.to_string()))?;
    let options = RenderOptions {
        workers: workers.max(1),
        ..RenderOptions::default()
    };
    mate_renderer::rerender::rerender(
        &input,
        cameras,
        &mate_render::Appearance::default(),
        &output,
        &options,
    )
    .map_err(|e| render_err(episode, error_chain(&e)))?;
    let bytes = std::fs::read(&output).map_err(|source| ExportError::Read {
        path: output.clone(),
        source,
    })?;
    let mut out: BTreeMap<(u32, String), BTreeMap<u64, v1::CameraFrame>> = BTreeMap::new();
    let stream =
        mcap::MessageStream::new(&bytes).map_err(|e| render_err(episode, e.to_string()))?;
    for message in stream {
        let message = message.map_err(|e| render_err(episode, e.to_string()))?;
        if message.channel.schema.as_ref().map(|s| s.name.as_str()) != Some("mate.v1.CameraFrame") {
            continue;
        }
        let frame = mate_codec::decode_untagged::<v1::CameraFrame>(&message.data)
            .map_err(|e| render_err(episode, e.to_string()))?;
        out.entry((frame.robot_index, frame.camera.clone()))
            .or_default()
            .insert(frame.tick, frame);
    }
    let _ = std::fs::remove_file(&input);
    let _ = std::fs::remove_file(&output);
    Ok(RenderedEpisode { frames: out })
}

/// `error: cause: cause` of an error and its sources.
pub fn error_chain(e: &dyn std::error::Error) -> String {
    let mut s = e.to_string();
    let mut source = e.source();
    while let Some(c) = source {
        s.push_str(": ");
        s.push_str(&c.to_string());
        source = c.source();
    }
    s
}

/// A decoded side-by-side stereo frame (RGB).
pub struct Decoded(turbojpeg::Image<Vec<u8>>);

/// Decodes a re-rendered frame's JPEG.
pub fn decode(frame: &v1::CameraFrame) -> Result<Decoded, String> {
    turbojpeg::decompress(&frame.data, turbojpeg::PixelFormat::RGB)
        .map(Decoded)
        .map_err(|e| e.to_string())
}

impl Decoded {
    /// The RGB pixels of one eye: the left half of the frame, or the right.
    pub fn eye(&self, right: bool) -> Vec<u8> {
        let image = &self.0;
        let eye_w = image.width / 2;
        let mut out = Vec::with_capacity(eye_w * image.height * 3);
        for row in 0..image.height {
            let start = row * image.pitch + if right { eye_w * 3 } else { 0 };
            out.extend_from_slice(&image.pixels[start..start + eye_w * 3]);
        }
        out
    }
}

/// The RGB pixels of one eye of a side-by-side stereo frame.
pub fn eye_rgb(frame: &v1::CameraFrame, right: bool) -> Result<Vec<u8>, String> {
    decode(frame).map(|d| d.eye(right))
}

impl RenderedEpisode {
    /// The frame of (robot, camera) at `tick`.
    pub fn frame(&self, robot: u32, camera: &str, tick: u64) -> Option<&v1::CameraFrame> {
        self.frames
            .get(&(robot, camera.to_owned()))
            .and_then(|m| m.get(&tick))
    }
}

/// An `ffmpeg` process encoding raw RGB frames into one MP4 file.
pub struct Encoder {
    path: PathBuf,
    child: Child,
    stdin: Option<ChildStdin>,
    frame_bytes: usize,
    /// Frames written.
    pub frames: usize,
}

impl Encoder {
    /// Starts `ffmpeg` writing `path` (`width`×`height` at `fps`). Keyframes every 2 frames, as
    /// LeRobot's encoder sets them, so that random access decodes at most one extra frame.
    pub fn start(
        path: &Path,
        width: u32,
        height: u32,
        fps: u32,
        codec: Codec,
    ) -> Result<Self, ExportError> {
        crate::lerobot::create_parent(path)?;
        let mut cmd = Command::new("ffmpeg");
        cmd.args([
            "-hide_banner",
            "-loglevel",
            "error",
            "-y",
            "-f",
            "rawvideo",
            "-pix_fmt",
            "rgb24",
        ])
        .args([
            "-s",
            &format!("{width}x{height}"),
            "-r",
            &fps.to_string(),
            "-i",
            "-",
        ]);
        match codec {
            Codec::H264 => cmd.args(["-c:v", "libx264", "-preset", "veryfast", "-crf", "18"]),
            Codec::Av1 => cmd.args(["-c:v", "libsvtav1", "-preset", "10", "-crf", "30"]),
        };
        cmd.args(["-g", "2", "-pix_fmt", "yuv420p", "-an"])
            .arg(path)
            .stdin(Stdio::piped())
            .stdout(Stdio::null())
            .stderr(Stdio::piped());
        let mut child = cmd.spawn().map_err(|source| ExportError::Ffmpeg {
            path: path.to_owned(),
            reason: format!("cannot start ffmpeg (apt-get install ffmpeg): {source}"),
        })?;
        let stdin = child.stdin.take();
        Ok(Encoder {
            path: path.to_owned(),
            child,
            stdin,
            frame_bytes: width as usize * height as usize * 3,
            frames: 0,
        })
    }

    /// Encodes one frame.
    pub fn push(&mut self, rgb: &[u8]) -> Result<(), ExportError> {
        if rgb.len() != self.frame_bytes {
            return Err(ExportError::Ffmpeg {
                path: self.path.clone(),
                reason: format!(
                    "frame of {} bytes, {} expected",
                    rgb.len(),
                    self.frame_bytes
                ),
            });
        }
        let stdin = self.stdin.as_mut().ok_or_else(|| ExportError::Ffmpeg {
            path: self.path.clone(),
            reason: "encoder closed".into(),
        })?;
        stdin.write_all(rgb).map_err(|e| ExportError::Ffmpeg {
            path: self.path.clone(),
            reason: format!("ffmpeg stopped reading: {e}"),
        })?;
        self.frames += 1;
        Ok(())
    }

    /// Bytes of the output so far.
    pub fn bytes(&self) -> u64 {
        std::fs::metadata(&self.path).map_or(0, |m| m.len())
    }

    /// Closes the input and waits for the file.
    pub fn finish(mut self) -> Result<usize, ExportError> {
        drop(self.stdin.take());
        let out = self
            .child
            .wait_with_output()
            .map_err(|e| ExportError::Ffmpeg {
                path: self.path.clone(),
                reason: e.to_string(),
            })?;
        if !out.status.success() {
            return Err(ExportError::Ffmpeg {
                path: self.path,
                reason: format!(
                    "{}: {}",
                    out.status,
                    String::from_utf8_lossy(&out.stderr).trim()
                ),
            });
        }
        Ok(self.frames)
    }
}

/// Adds an RGB frame's pixels to per-channel statistics (values 0..255; LeRobot's JSON form
/// scales them to 0..1).
pub fn add_image_stats(stats: &mut Stats, rgb: &[u8]) {
    let mut min = [255u8; 3];
    let mut max = [0u8; 3];
    let mut sum = [0u64; 3];
    let mut sum_sq = [0u64; 3];
    for px in rgb.chunks_exact(3) {
        for c in 0..3 {
            let v = px[c];
            min[c] = min[c].min(v);
            max[c] = max[c].max(v);
            sum[c] += u64::from(v);
            sum_sq[c] += u64::from(v) * u64::from(v);
        }
    }
    let n = (rgb.len() / 3) as u64;
    for c in 0..3 {
        stats.add_summary(
            c,
            f64::from(min[c]),
            f64::from(max[c]),
            sum[c] as f64 / n.max(1) as f64,
            sum_sq[c] as f64 / n.max(1) as f64,
        );
    }
    stats.count_rows(1);
}
