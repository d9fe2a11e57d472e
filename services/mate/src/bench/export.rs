//! `mate bench --export`: training-export throughput, each figure beside baselines measured in
//! the same run on the same frames.
//!
//! Episodes: fixture episodes of `bottle-handoff` (`mate_export::fixture`, a real world stepped,
//! the recorder's file format), exported at the tick rate for the focal robot, so a dataset
//! second is a recorded second. Figures, medians of `repeats` runs:
//!
//! - parquet only (no images): the whole export (read, EAIS, parquet, metadata);
//! - parquet + stereo video (H.264 as `mate export` writes it), with rendering: the whole
//!   export, the offline re-render of every frame included;
//! - the same without rendering: its wall time less the time spent in the re-render (the export
//!   renders an episode, then writes it: the rest is what a dataset of frames already rendered
//!   costs);
//! - x264 alone: `ffmpeg` encoding the dataset's own frames (decoded beforehand to a raw 4:2:0
//!   file) with the export's settings, both eyes at once as the export runs them (the ceiling
//!   of any writer feeding x264 these frames on this machine), and with `-preset veryfast`;
//! - LeRobot's writer (`LeRobotDataset.create` + `add_frame` + `save_episode`, through
//!   `tests/python/bench_lerobot_writer.py` in the Python given) on the same frames, same codec,
//!   when a LeRobot virtualenv is given; else the comparison is said to be skipped.

use super::{median, tempdir};
use anyhow::Context;
use mate_export::{Codec, ExportOptions, Eyes, Format, Robots};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Instant;

/// Export bench settings.
#[derive(Debug, Clone)]
pub struct ExportBench {
    /// Ticks per fixture episode.
    pub ticks: u64,
    /// Fixture episodes.
    pub episodes: usize,
    /// Runs per figure (medians reported).
    pub repeats: usize,
    /// Each eye's width (px).
    pub width_px: u32,
    /// Each eye's height (px).
    pub height_px: u32,
    /// Render worker threads.
    pub render_workers: usize,
    /// A Python with LeRobot installed, for its writer on the same frames.
    pub lerobot_python: Option<PathBuf>,
}

impl Default for ExportBench {
    fn default() -> Self {
        ExportBench {
            ticks: 250,
            episodes: 2,
            repeats: 3,
            width_px: 640,
            height_px: 480,
            render_workers: 1,
            lerobot_python: None,
        }
    }
}

/// Frames/s and × real time of one kind of run, medians.
struct Figure {
    frames_per_sec: f64,
    realtime: f64,
}

fn figure(frames: usize, fps: f64, secs: &mut [f64]) -> Figure {
    let s = median(secs);
    Figure {
        frames_per_sec: frames as f64 / s,
        realtime: frames as f64 / fps / s,
    }
}

fn line(out: &mut String, what: &str, f: &Figure) {
    let _ = writeln!(
        out,
        "  {what:<48} {:>9.1} frames/s {:>8.2}x real time",
        f.frames_per_sec, f.realtime
    );
}

/// Decodes the first video file of `key` in the v3 dataset `root` to a raw 4:2:0 file.
fn raw_frames(root: &Path, key: &str, out: &Path) -> anyhow::Result<()> {
    let video = root.join(format!("videos/{key}/chunk-000/file-000.mp4"));
    let status = Command::new("ffmpeg")
        .args(["-v", "error", "-y", "-i"])
        .arg(&video)
        .args(["-f", "rawvideo", "-pix_fmt", "yuv420p"])
        .arg(out)
        .status()
        .context("ffmpeg (apt-get install ffmpeg)")?;
    anyhow::ensure!(status.success(), "ffmpeg cannot decode {}", video.display());
    Ok(())
}

/// Seconds for x264 to encode every raw file of `raws` at once (one `ffmpeg` each) with the
/// export's H.264 settings, the preset replaced by `preset` when given.
fn x264_secs(
    raws: &[PathBuf],
    bench: &ExportBench,
    fps: u32,
    preset: Option<&str>,
) -> anyhow::Result<f64> {
    let mut args: Vec<&str> = mate_export::video::codec_args(Codec::H264);
    if let (Some(p), Some(i)) = (preset, args.iter().position(|a| *a == "-preset")) {
        args[i + 1] = p;
    }
    let size = format!("{}x{}", bench.width_px, bench.height_px);
    let fps = fps.to_string();
    let began = Instant::now();
    let mut children = Vec::new();
    for raw in raws {
        children.push(
            Command::new("ffmpeg")
                .args(["-v", "error", "-y", "-f", "rawvideo", "-pix_fmt", "yuv420p"])
                .args(["-s", &size, "-r", &fps, "-i"])
                .arg(raw)
                .args(&args)
                .args(["-f", "mp4"])
                .arg(raw.with_extension("mp4"))
                .stdout(Stdio::null())
                .spawn()
                .context("ffmpeg (apt-get install ffmpeg)")?,
        );
    }
    for mut c in children {
        anyhow::ensure!(c.wait()?.success(), "ffmpeg failed");
    }
    Ok(began.elapsed().as_secs_f64())
}

/// LeRobot's writer on the dataset at `root`: (frames, seconds).
fn lerobot_secs(python: &Path, root: &Path, scratch: &Path) -> anyhow::Result<(usize, f64)> {
    let script =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/python/bench_lerobot_writer.py");
    let out = Command::new(python)
        .arg(&script)
        .arg(root)
        .args(["--codec", "h264", "--out"])
        .arg(scratch)
        .output()
        .with_context(|| format!("cannot run {}", python.display()))?;
    anyhow::ensure!(
        out.status.success(),
        "{} {}: {}",
        python.display(),
        script.display(),
        String::from_utf8_lossy(&out.stderr).trim()
    );
    let text = String::from_utf8_lossy(&out.stdout);
    let last = text.lines().next_back().unwrap_or_default();
    let v: serde_json::Value =
        serde_json::from_str(last).with_context(|| format!("LeRobot bench printed {last:?}"))?;
    Ok((
        v["frames"].as_u64().unwrap_or(0) as usize,
        v["wall_secs"].as_f64().unwrap_or(f64::NAN),
    ))
}

/// Runs the export bench and returns its report, calling `on_round(done)` after each of its
/// `repeats` rounds.
pub fn run(bench: &ExportBench, on_round: &dyn Fn(u64)) -> anyhow::Result<String> {
    let dir = tempdir()?;
    let result = run_in(bench, &dir, on_round);
    let _ = std::fs::remove_dir_all(&dir);
    result
}

fn run_in(bench: &ExportBench, dir: &Path, on_round: &dyn Fn(u64)) -> anyhow::Result<String> {
    let episodes = dir.join("episodes");
    std::fs::create_dir_all(&episodes)?;
    for e in 0..bench.episodes {
        let id = format!("bench-{e}");
        mate_export::fixture::write_episode(
            &episodes.join(format!("{id}.mcap")),
            &id,
            "bottle-handoff",
            e as u64 + 1,
            bench.ticks,
            0..bench.ticks,
            None,
        )
        .map_err(|e| anyhow::anyhow!(mate_export::video_error_chain(&e)))?;
    }
    let mut cameras = mate_export::video::default_cameras(50.0);
    for c in &mut cameras.cameras {
        c.stereo.width_px = bench.width_px;
        c.stereo.height_px = bench.height_px;
    }
    let base = ExportOptions {
        format: Format::LeRobotV3,
        robots: Robots::Focal,
        cameras: Some(cameras),
        render_workers: bench.render_workers,
        overwrite: true,
        ..ExportOptions::default()
    };
    let parquet_only = ExportOptions {
        eyes: Eyes::None,
        ..base.clone()
    };
    let export = |options: &ExportOptions, out: &Path| {
        mate_export::export(std::slice::from_ref(&episodes), out, options, &mut |_| {})
            .map_err(|e| anyhow::anyhow!(mate_export::video_error_chain(&e)))
    };
    let (mut parquet, mut with_render, mut without_render) = (Vec::new(), Vec::new(), Vec::new());
    let (mut ours_x264, mut veryfast, mut lerobot) = (Vec::new(), Vec::new(), Vec::new());
    let mut frames = 0;
    let mut fps = 50;
    let video_out = dir.join("dataset-video");
    let mut raws = Vec::new();
    let mut lerobot_note =
        String::from("skipped: no LeRobot virtualenv given (--lerobot-python PATH)");
    for r in 0..bench.repeats.max(1) {
        let s = export(&parquet_only, &dir.join("dataset-parquet"))?;
        parquet.push(s.wall_secs);
        let s = export(&base, &video_out)?;
        frames = s.frames;
        fps = s.fps;
        with_render.push(s.wall_secs);
        without_render.push(s.wall_secs - s.render_secs);
        if r == 0 {
            for key in &s.video_keys {
                let raw = dir.join(format!("{key}.yuv"));
                raw_frames(&video_out, key, &raw)?;
                raws.push(raw);
            }
        }
        ours_x264.push(x264_secs(&raws, bench, fps, None)?);
        veryfast.push(x264_secs(&raws, bench, fps, Some("veryfast"))?);
        if let Some(python) = &bench.lerobot_python {
            match lerobot_secs(python, &video_out, &dir.join("lerobot")) {
                Ok((n, secs)) if n == frames => lerobot.push(secs),
                Ok((n, _)) => {
                    lerobot_note = format!("failed: LeRobot wrote {n} frames, not {frames}");
                    break;
                }
                Err(e) => {
                    lerobot_note = format!("failed: {e:#}");
                    break;
                }
            }
        }
        on_round(r as u64 + 1);
    }
    let fps_f = f64::from(fps);
    let mut out = String::new();
    let _ = writeln!(
        out,
        "mate bench --export: medians of {} runs; {} episodes x {} ticks of bottle-handoff, focal robot, {frames} frames at {fps} fps; LeRobot v3.0; stereo {}x{} per eye, H.264 (libx264 -preset {} -crf 18 -g 2); {} CPU cores",
        bench.repeats.max(1),
        bench.episodes,
        bench.ticks,
        bench.width_px,
        bench.height_px,
        mate_export::video::H264_PRESET,
        std::thread::available_parallelism().map_or(0, |n| n.get()),
    );
    let parquet = figure(frames, fps_f, &mut parquet);
    let with_render = figure(frames, fps_f, &mut with_render);
    let without_render = figure(frames, fps_f, &mut without_render);
    let x264 = figure(frames, fps_f, &mut ours_x264);
    let slower = figure(frames, fps_f, &mut veryfast);
    line(&mut out, "parquet only (no images)", &parquet);
    line(
        &mut out,
        "parquet + stereo video, rendering included",
        &with_render,
    );
    line(
        &mut out,
        "parquet + stereo video, frames already rendered",
        &without_render,
    );
    line(
        &mut out,
        "baseline: x264 alone, same settings, both eyes",
        &x264,
    );
    line(&mut out, "baseline: x264 alone, -preset veryfast", &slower);
    let _ = writeln!(
        out,
        "  export without rendering / x264 alone: {:.2} (1.00 = the encoder is all the cost)",
        without_render.frames_per_sec / x264.frames_per_sec
    );
    if lerobot.len() == bench.repeats.max(1) {
        let l = figure(frames, fps_f, &mut lerobot);
        line(&mut out, "LeRobot writer, same frames and codec", &l);
        let _ = writeln!(
            out,
            "  ours / LeRobot: {:.1}x frames already rendered, {:.1}x rendering included",
            without_render.frames_per_sec / l.frames_per_sec,
            with_render.frames_per_sec / l.frames_per_sec
        );
    } else {
        let _ = writeln!(out, "  LeRobot writer comparison {lerobot_note}");
    }
    Ok(out)
}
