//! Images: one frame per exported frame's tick from the offline re-render, encoded to MP4 by
//! Debian's `ffmpeg` fed raw frames on its standard input.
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
//! build to a 35-minute cold build. The process's exit status and stderr are checked.
//!
//! **Why 4:2:0 planes on the pipe.** The re-render's JPEGs are YCbCr 4:2:0, which is what
//! H.264 yuv420p codes: each JPEG is decoded to its planes (no colour conversion, no chroma
//! upsampling), each eye's half cut out, full range mapped to video range by a table, and piped
//! as `yuv420p`, so ffmpeg converts nothing (an RGB pipe costs a YCbCr→RGB conversion here and
//! RGB→YUV in ffmpeg, for the same pixels). Eyes of odd size go as `rgb24`. Image statistics
//! are taken, as LeRobot's `compute_episode_stats` does, on every `long side / 150`-th pixel per
//! axis of images of 300 px or more (`auto_downsample_height_width`), of every frame.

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

/// Re-renders `episode` at `ticks` (in order; the trajectory's frame ticks) through `cameras`,
/// one frame per tick given, in `scratch`. Only those ticks' world states go to the renderer.
pub fn render_episode(
    episode: &Episode,
    ticks: &[u64],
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
            planned_ticks: ticks.last().map_or(0, |t| t + 1),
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
    for world in ticks.iter().filter_map(|t| episode.worlds.get(*t as usize)) {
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
    // Every world state written is a frame: the renderer's own fps selection must keep them
    // all, which the tick rate does (the ticks given are a subset of the recording's).
    let cameras = CamerasFile {
        fps: 1e9 / episode.period_nanos.max(1) as f64,
        ..cameras.clone()
    };
    mate_renderer::rerender::rerender(
        &input,
        &cameras,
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

/// A decoded side-by-side stereo frame: its YCbCr planes as the JPEG holds them (4:2:0, the
/// renderer's), or RGB for an eye size that 4:2:0 cannot split (odd width or height).
pub enum Decoded {
    /// Y, Cb, Cr planes (JFIF full range), 4:2:0.
    Yuv(turbojpeg::YuvImage<Vec<u8>>),
    /// RGB.
    Rgb(turbojpeg::Image<Vec<u8>>),
}

/// How an eye's frames are piped to `ffmpeg`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PixelInput {
    /// Planar 4:2:0 in video (limited) range: what the encoder codes, so ffmpeg converts
    /// nothing.
    Yuv420,
    /// Packed RGB (ffmpeg converts to yuv420p).
    Rgb24,
}

impl PixelInput {
    /// The input of an eye of `width`×`height`: 4:2:0 planes need even sizes.
    pub fn for_eye(width: u32, height: u32) -> Self {
        if width.is_multiple_of(2) && height.is_multiple_of(2) {
            PixelInput::Yuv420
        } else {
            PixelInput::Rgb24
        }
    }

    fn ffmpeg_name(self) -> &'static str {
        match self {
            PixelInput::Yuv420 => "yuv420p",
            PixelInput::Rgb24 => "rgb24",
        }
    }

    /// Bytes of one frame of `width`×`height`.
    pub fn frame_bytes(self, width: u32, height: u32) -> usize {
        let (w, h) = (width as usize, height as usize);
        match self {
            PixelInput::Yuv420 => w * h + 2 * (w / 2) * (h / 2),
            PixelInput::Rgb24 => w * h * 3,
        }
    }
}

/// Decodes a re-rendered frame's JPEG for `input`: to its YCbCr planes (no colour conversion,
/// no chroma upsampling) or to RGB.
pub fn decode(frame: &v1::CameraFrame, input: PixelInput) -> Result<Decoded, String> {
    match input {
        PixelInput::Yuv420 => {
            let yuv = turbojpeg::decompress_to_yuv(&frame.data).map_err(|e| e.to_string())?;
            if yuv.subsamp != turbojpeg::Subsamp::Sub2x2 {
                return Err(format!(
                    "JPEG chroma subsampling {:?}, 4:2:0 expected",
                    yuv.subsamp
                ));
            }
            Ok(Decoded::Yuv(yuv))
        }
        PixelInput::Rgb24 => turbojpeg::decompress(&frame.data, turbojpeg::PixelFormat::RGB)
            .map(Decoded::Rgb)
            .map_err(|e| e.to_string()),
    }
}

/// Full-range (JFIF) luma to video range: `16 + 219·y/255`.
const fn luma_lut() -> [u8; 256] {
    let mut t = [0u8; 256];
    let mut i = 0;
    while i < 256 {
        t[i] = ((16 * 255 + 219 * i + 127) / 255) as u8;
        i += 1;
    }
    t
}

/// Full-range (JFIF) chroma to video range: `128 + 224·(c − 128)/255`.
const fn chroma_lut() -> [u8; 256] {
    let mut t = [0u8; 256];
    let mut i = 0;
    while i < 256 {
        t[i] = ((128 * 255 + 224 * i + 127 - 224 * 128) / 255) as u8;
        i += 1;
    }
    t
}

static LUMA: [u8; 256] = luma_lut();
static CHROMA: [u8; 256] = chroma_lut();

/// LeRobot's image statistics stride (`auto_downsample_height_width`): images of 300 px or more
/// on their long side are sampled every `long side / 150` pixels per axis.
fn stats_stride(width: usize, height: usize) -> usize {
    let long = width.max(height);
    if long < 300 { 1 } else { (long / 150).max(1) }
}

impl Decoded {
    fn width(&self) -> usize {
        match self {
            Decoded::Yuv(y) => y.width,
            Decoded::Rgb(i) => i.width,
        }
    }

    fn height(&self) -> usize {
        match self {
            Decoded::Yuv(y) => y.height,
            Decoded::Rgb(i) => i.height,
        }
    }

    /// The RGB pixels of one eye: the left half of the frame, or the right (decoded as RGB).
    pub fn eye(&self, right: bool) -> Vec<u8> {
        match self {
            Decoded::Rgb(image) => {
                let eye_w = image.width / 2;
                let mut out = Vec::with_capacity(eye_w * image.height * 3);
                for row in 0..image.height {
                    let start = row * image.pitch + if right { eye_w * 3 } else { 0 };
                    out.extend_from_slice(&image.pixels[start..start + eye_w * 3]);
                }
                out
            }
            Decoded::Yuv(_) => {
                let (w, h) = (self.width() / 2, self.height());
                let mut out = Vec::with_capacity(w * h * 3);
                for y in 0..h {
                    for x in 0..w {
                        out.extend(self.rgb_at(right, x, y));
                    }
                }
                out
            }
        }
    }

    /// The RGB value of the eye's pixel (x, y) (YCbCr: JFIF's conversion, nearest chroma).
    fn rgb_at(&self, right: bool, x: usize, y: usize) -> [u8; 3] {
        let eye_w = self.width() / 2;
        let x = x + if right { eye_w } else { 0 };
        match self {
            Decoded::Rgb(i) => {
                let p = y * i.pitch + x * 3;
                [i.pixels[p], i.pixels[p + 1], i.pixels[p + 2]]
            }
            Decoded::Yuv(img) => {
                let (yw, yh) = img.y_size();
                let (cw, ch) = img.uv_size();
                let luma = f32::from(img.pixels[y * yw + x]);
                let c = (y / 2) * cw + x / 2;
                let cb = f32::from(img.pixels[yw * yh + c]) - 128.0;
                let cr = f32::from(img.pixels[yw * yh + cw * ch + c]) - 128.0;
                let clamp = |v: f32| v.round().clamp(0.0, 255.0) as u8;
                [
                    clamp(luma + 1.402 * cr),
                    clamp(luma - 0.344_136 * cb - 0.714_136 * cr),
                    clamp(luma + 1.772 * cb),
                ]
            }
        }
    }

    /// Appends one eye's frame as `ffmpeg` takes it ([`PixelInput`]: video-range 4:2:0 planes
    /// cut from the JPEG's own planes, or RGB) to `out`.
    pub fn eye_frame(&self, right: bool, out: &mut Vec<u8>) {
        match self {
            Decoded::Rgb(_) => out.extend_from_slice(&self.eye(right)),
            Decoded::Yuv(img) => {
                let (yw, yh) = img.y_size();
                let (cw, ch) = img.uv_size();
                let (w, h) = (img.width / 2, img.height);
                let luma = &img.pixels[..yw * yh];
                let x0 = if right { w } else { 0 };
                for row in luma.chunks_exact(yw).take(h) {
                    out.extend(row[x0..x0 + w].iter().map(|v| LUMA[*v as usize]));
                }
                for plane in 0..2 {
                    let start = yw * yh + plane * cw * ch;
                    let chroma = &img.pixels[start..start + cw * ch];
                    let x0 = if right { w / 2 } else { 0 };
                    for row in chroma.chunks_exact(cw).take(h / 2) {
                        out.extend(row[x0..x0 + w / 2].iter().map(|v| CHROMA[*v as usize]));
                    }
                }
            }
        }
    }

    /// Adds one eye's RGB statistics (values 0..255; LeRobot's JSON form scales them to 0..1)
    /// over LeRobot's sample of its pixels ([`stats_stride`]).
    pub fn add_eye_stats(&self, right: bool, stats: &mut Stats) {
        let (w, h) = (self.width() / 2, self.height());
        let step = stats_stride(w, h);
        let mut min = [255u8; 3];
        let mut max = [0u8; 3];
        let mut sum = [0u64; 3];
        let mut sum_sq = [0u64; 3];
        let mut n = 0u64;
        for y in (0..h).step_by(step) {
            for x in (0..w).step_by(step) {
                let px = self.rgb_at(right, x, y);
                for c in 0..3 {
                    let v = px[c];
                    min[c] = min[c].min(v);
                    max[c] = max[c].max(v);
                    sum[c] += u64::from(v);
                    sum_sq[c] += u64::from(v) * u64::from(v);
                }
                n += 1;
            }
        }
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
}

/// The RGB pixels of one eye of a side-by-side stereo frame (the JPEG decoded to RGB).
pub fn eye_rgb(frame: &v1::CameraFrame, right: bool) -> Result<Vec<u8>, String> {
    decode(frame, PixelInput::Rgb24).map(|d| d.eye(right))
}

impl RenderedEpisode {
    /// The frame of (robot, camera) at `tick`.
    pub fn frame(&self, robot: u32, camera: &str, tick: u64) -> Option<&v1::CameraFrame> {
        self.frames
            .get(&(robot, camera.to_owned()))
            .and_then(|m| m.get(&tick))
    }
}

/// The encoder settings of `ffmpeg` after its input: codec, quality, keyframes, output pixel
/// format. Keyframes every 2 frames, as LeRobot's encoder sets them, so that random access
/// decodes at most one extra frame. H.264: CRF 18 as LeRobot's h264 setting, preset
/// [`H264_PRESET`].
pub fn codec_args(codec: Codec) -> Vec<&'static str> {
    let mut args = match codec {
        Codec::H264 => vec!["-c:v", "libx264", "-preset", H264_PRESET, "-crf", "18"],
        Codec::Av1 => vec!["-c:v", "libsvtav1", "-preset", "10", "-crf", "30"],
    };
    args.extend(["-g", "2", "-pix_fmt", "yuv420p", "-an"]);
    args
}

/// libx264's preset for [`Codec::H264`]: `ultrafast`. On the re-render's 640×480 stereo frames,
/// x264 alone (both eyes at once, 2 cores) encodes 2.9× as many frames per second as with
/// `veryfast` (207 against 71 stereo frames/s, same run, load average 6), at CRF 18 the same
/// quality (55.8 against 54.5 dB PSNR to the frames encoded), files 2.2× larger; against the
/// re-render at 160×120 the lowest frame PSNR is 37.4 dB (`veryfast`: 35.2 dB, its deblocking
/// blurs small images) (docs/decisions/0031-export-append-and-fps.md). With keyframes every 2
/// frames there is little for the slower presets' motion search to win.
pub const H264_PRESET: &str = "ultrafast";

/// An `ffmpeg` process encoding raw frames into one MP4 file.
pub struct Encoder {
    path: PathBuf,
    child: Child,
    stdin: Option<ChildStdin>,
    frame_bytes: usize,
    /// Frames written.
    pub frames: usize,
}

impl Encoder {
    /// Starts `ffmpeg` writing `path` (`width`×`height` at `fps`) from frames piped as
    /// `input`, with [`codec_args`].
    pub fn start(
        path: &Path,
        width: u32,
        height: u32,
        fps: u32,
        codec: Codec,
        input: PixelInput,
    ) -> Result<Self, ExportError> {
        crate::lerobot::create_parent(path)?;
        let mut cmd = Command::new("ffmpeg");
        cmd.args(["-hide_banner", "-loglevel", "error", "-y", "-f", "rawvideo"])
            .args(["-pix_fmt", input.ffmpeg_name()])
            .args([
                "-s",
                &format!("{width}x{height}"),
                "-r",
                &fps.to_string(),
                "-i",
                "-",
            ])
            .args(codec_args(codec))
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
            frame_bytes: input.frame_bytes(width, height),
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
