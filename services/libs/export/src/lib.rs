//! Recorded episodes to training datasets (`mate export`): every (joint episode, robot) of the
//! recordings becomes one LeRobot episode (v2.1 or v3.0 layout) with GR00T's
//! `meta/modality.json`, the model-facing view of the paper:
//!
//! - `observation.state` (46-D) and `action` (78-D) exactly as `mate_proto::layout` (GR00T
//!   `unitree_g1_sonic` order), `observation.state_psi0` (43-D: the state without projected
//!   gravity, a view `layout` does not declare), `timestamp`, `frame_index`, `episode_index`,
//!   `index`, `task_index`, `next.done`, `stage_index` (`WorldState.stage`) and `command_status`
//!   (`CommandStatus` of the frame's action: 1 fresh, 2 held, 3 safe hold, 4 late) so users can
//!   filter; the frame/action convention is in [`trajectory`];
//! - the partner-conditioned scene as separate `partner.*` columns (object positions,
//!   articulation positions, the partner's base pose), never in `observation.*`;
//! - `observation.images.{camera}_left` / `_right` (`ego_left` / `ego_right` with the built-in
//!   camera), one frame per tick from the offline re-render ([`video`]), MP4 H.264 yuv420p (AV1
//!   when asked) through Debian's `ffmpeg`;
//! - the task instruction of the robot's (task, role) from the caller;
//! - splits by joint episode ([`split`]), EAIS re-indexed to dataset frames ([`eais`]),
//!   statistics in one pass ([`stats`]).
//!
//! An episode that cannot be read whole (a file unreadable, a tick missing in every file, no
//! start event) or rendered is skipped and listed in [`ExportSummary::skipped`] with its files
//! and reason; nothing of it reaches the dataset. The dataset is written into
//! `{out}.partial` and renamed into place only when complete, so an export that fails leaves
//! no half-written dataset. An existing dataset is refused unless `overwrite` is asked.
//!
//! Layering: this library reads episodes through `mate-codec`, re-renders through
//! `mate-renderer` and computes EAIS through `mate-eais-worker`; those are service crates, so
//! this crate sits beside the services (it is used only by the `mate` composition root).

pub mod eais;
pub mod episode;
pub mod fixture;
pub mod lerobot;
pub mod modality;
mod options;
pub mod split;
pub mod stats;
mod summary;
pub mod table;
pub mod trajectory;
pub mod video;

pub use options::{ExportError, ExportOptions, Format, Robots};
pub use split::{Part, Split};
pub use summary::{ExportSummary, ExportedEpisode, Progress, Skipped};
pub use video::error_chain as video_error_chain;
pub use video::{Codec, Eyes};

use episode::Episode;
use lerobot::{EpisodeMeta, Parquet};
use stats::Stats;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;
use table::{Layout, Placement, SceneWidths};
use trajectory::Trajectory;
use video::{Encoder, VideoKey};

fn focal_robots(e: &Episode, robots: Robots) -> Vec<u32> {
    match robots {
        Robots::All => e.states.keys().copied().collect(),
        Robots::Focal => {
            let focal = e
                .roles
                .iter()
                .find(|(_, role)| role.as_str() == "focal")
                .map(|(r, _)| *r)
                .or_else(|| e.states.keys().next().copied());
            focal.into_iter().collect()
        }
    }
}

/// Per video key, the encoder of the file being written (v3.0: the file is shared by the
/// episodes packed into it) and its frame count so far.
struct VideoFiles {
    encoders: BTreeMap<String, (usize, Encoder)>,
    next_file: BTreeMap<String, usize>,
}

/// The dataset files being written.
struct Writer<'a> {
    root: PathBuf,
    options: &'a ExportOptions,
    layout: Layout,
    fps: u32,
    keys: Vec<VideoKey>,
    data: Option<(usize, Parquet)>,
    next_data_file: usize,
    videos: VideoFiles,
    metas: Vec<EpisodeMeta>,
    totals: BTreeMap<String, Stats>,
    frames: usize,
}

impl Writer<'_> {
    fn v3(&self) -> bool {
        self.options.format == Format::LeRobotV3
    }

    fn write_trajectory(
        &mut self,
        t: &Trajectory,
        task_index: usize,
        task: &str,
        eais: Option<&table::EaisColumns>,
        rendered: Option<&video::RenderedEpisode>,
    ) -> Result<(), ExportError> {
        let index = self.metas.len();
        let place = Placement {
            episode_index: index as i64,
            first_index: self.frames as i64,
            task_index: task_index as i64,
        };
        let mut stats = BTreeMap::new();
        let batch = table::batch(t, &self.layout, place, eais, &mut stats)
            .map_err(|source| ExportError::Arrow { source })?;
        let data_file = if self.v3() {
            let limit = lerobot::DATA_FILE_SIZE_MB * 1024 * 1024;
            if self.data.as_ref().is_some_and(|(_, w)| w.bytes() >= limit)
                && let Some((_, w)) = self.data.take()
            {
                w.finish()?;
            }
            if self.data.is_none() {
                let n = self.next_data_file;
                self.next_data_file += 1;
                let path = self.root.join(lerobot::v30_data_file(n));
                self.data = Some((n, Parquet::create(&path, table::schema(&self.layout))?));
            }
            let (n, w) = self.data.as_mut().ok_or(ExportError::AppendUnsupported)?;
            w.write(&batch)?;
            *n
        } else {
            let path = self.root.join(lerobot::v21_data_file(index));
            let mut w = Parquet::create(&path, table::schema(&self.layout))?;
            w.write(&batch)?;
            w.finish()?;
            index
        };
        let mut videos = BTreeMap::new();
        if let Some(rendered) = rendered {
            let keys = self.keys.clone();
            let mut spans = Vec::with_capacity(keys.len());
            for key in &keys {
                spans.push(self.video_encoder(key)?);
            }
            let mut image_stats: Vec<Stats> = keys.iter().map(|_| Stats::new(3)).collect();
            for tick in 0..t.len() as u64 {
                // Each camera's frame is decoded once; its eyes go to their own encoders.
                let mut decoded: BTreeMap<&str, video::Decoded> = BTreeMap::new();
                for (k, key) in keys.iter().enumerate() {
                    if !decoded.contains_key(key.camera.as_str()) {
                        let frame =
                            rendered.frame(t.robot, &key.camera, tick).ok_or_else(|| {
                                ExportError::Render {
                                    episode: t.episode_id.clone(),
                                    reason: format!(
                                        "no re-rendered frame of {} at tick {tick}",
                                        key.camera
                                    ),
                                }
                            })?;
                        let d = video::decode(frame).map_err(|reason| ExportError::Render {
                            episode: t.episode_id.clone(),
                            reason: format!("frame at tick {tick} does not decode: {reason}"),
                        })?;
                        decoded.insert(key.camera.as_str(), d);
                    }
                    let rgb = decoded[key.camera.as_str()].eye(key.right);
                    video::add_image_stats(&mut image_stats[k], &rgb);
                    if let Some((_, enc)) = self.videos.encoders.get_mut(&key.key) {
                        enc.push(&rgb)?;
                    }
                }
            }
            let fps = f64::from(self.fps);
            for ((key, (file, from)), s) in keys.iter().zip(spans).zip(image_stats) {
                videos.insert(
                    key.key.clone(),
                    (file, from as f64 / fps, (from + t.len()) as f64 / fps),
                );
                if !self.v3()
                    && let Some((_, enc)) = self.videos.encoders.remove(&key.key)
                {
                    enc.finish()?;
                }
                stats.insert(key.key.clone(), s);
            }
        }
        let mut stats_json = BTreeMap::new();
        for (key, s) in &stats {
            let is_video = self.keys.iter().any(|k| &k.key == key);
            stats_json.insert(
                key.clone(),
                if is_video {
                    s.to_image_json()
                } else {
                    s.to_json()
                },
            );
            self.totals
                .entry(key.clone())
                .or_insert_with(|| Stats::new(s.width()))
                .merge(s);
        }
        self.metas.push(EpisodeMeta {
            index,
            task: task.to_owned(),
            length: t.len(),
            from_index: self.frames,
            data_file,
            videos,
            stats: stats_json,
        });
        self.frames += t.len();
        Ok(())
    }

    /// The encoder for `key`'s next frames: its file number (v3.0: the packed file; v2.1: the
    /// episode) and the frames already in it.
    fn video_encoder(&mut self, key: &VideoKey) -> Result<(usize, usize), ExportError> {
        let limit = lerobot::VIDEO_FILE_SIZE_MB * 1024 * 1024;
        let full = self
            .videos
            .encoders
            .get(&key.key)
            .is_some_and(|(_, e)| e.bytes() >= limit);
        if full && let Some((_, e)) = self.videos.encoders.remove(&key.key) {
            e.finish()?;
        }
        if !self.videos.encoders.contains_key(&key.key) {
            let (n, path) = if self.v3() {
                let next = self.videos.next_file.entry(key.key.clone()).or_insert(0);
                let n = *next;
                *next += 1;
                (n, self.root.join(lerobot::v30_video_file(n, &key.key)))
            } else {
                let n = self.metas.len();
                (n, self.root.join(lerobot::v21_video_file(n, &key.key)))
            };
            let enc = Encoder::start(&path, key.width, key.height, self.fps, self.options.codec)?;
            self.videos.encoders.insert(key.key.clone(), (n, enc));
        }
        let (n, enc) = &self.videos.encoders[&key.key];
        Ok((*n, enc.frames))
    }

    fn finish(mut self) -> Result<(Vec<EpisodeMeta>, BTreeMap<String, Stats>), ExportError> {
        if let Some((_, w)) = self.data.take() {
            w.finish()?;
        }
        for (_, (_, e)) in std::mem::take(&mut self.videos.encoders) {
            e.finish()?;
        }
        Ok((self.metas, self.totals))
    }
}

/// Removes the staging folder of an export that did not finish: no half-written dataset stays.
struct StagingGuard(Option<PathBuf>);

impl Drop for StagingGuard {
    fn drop(&mut self) {
        if let Some(dir) = self.0.take() {
            let _ = std::fs::remove_dir_all(dir);
        }
    }
}

fn staging_dir(out: &Path) -> PathBuf {
    let mut name = out
        .file_name()
        .map(|n| n.to_os_string())
        .unwrap_or_default();
    name.push(".partial");
    out.with_file_name(name)
}

/// Exports the episodes in `inputs` (files, or folders of `*.mcap`) into the dataset folder
/// `out_dir`. `progress` is called as files are read, episodes rendered and written.
pub fn export(
    inputs: &[PathBuf],
    out_dir: &Path,
    options: &ExportOptions,
    progress: &mut dyn FnMut(Progress<'_>),
) -> Result<ExportSummary, ExportError> {
    let start = Instant::now();
    if options.append {
        return Err(ExportError::AppendUnsupported);
    }
    let exists = out_dir
        .read_dir()
        .map(|mut d| d.next().is_some())
        .unwrap_or(false);
    if exists && !options.overwrite {
        return Err(ExportError::Exists {
            path: out_dir.to_owned(),
        });
    }
    let files = mate_eais_worker::episode_files(inputs).map_err(ExportError::Inputs)?;
    let mut skipped = Vec::new();
    let mut episodes = Vec::new();
    for result in episode::read_episodes(&files, |done, total| {
        progress(Progress {
            stage: "read",
            done,
            total,
        })
    }) {
        match result {
            Ok(e) => {
                let tick_rate = 1e9 / e.period_nanos as f64;
                match options.fps {
                    Some(fps) if (f64::from(fps) - tick_rate).abs() > 1e-6 => skipped.push(Skipped {
                        episode: e.episode_id.clone(),
                        files: e.files.clone(),
                        reason: format!(
                            "recorded at {tick_rate} ticks/s; only a dataset at the tick rate (one frame per tick) is supported, not {fps} fps"
                        ),
                    }),
                    _ => episodes.push(e),
                }
            }
            Err((files, err)) => skipped.push(Skipped {
                episode: files
                    .first()
                    .map(|f| episode::episode_of_file_name(f))
                    .unwrap_or_default(),
                files,
                reason: video::error_chain(&err),
            }),
        }
    }
    // One dataset has one fps: episodes at another tick rate than the first are skipped.
    let fps_of = |e: &Episode| (1e9 / e.period_nanos as f64).round() as u32;
    let fps = options
        .fps
        .or_else(|| episodes.first().map(fps_of))
        .unwrap_or(50);
    let (keep, other): (Vec<Episode>, Vec<Episode>) =
        episodes.into_iter().partition(|e| fps_of(e) == fps);
    for e in other {
        skipped.push(Skipped {
            episode: e.episode_id.clone(),
            files: e.files.clone(),
            reason: format!(
                "recorded at {} ticks/s, the dataset is at {fps}",
                fps_of(&e)
            ),
        });
    }
    let mut episodes = keep;
    if episodes.is_empty() {
        return Err(ExportError::NoEpisodes {
            skipped: skipped.len(),
        });
    }
    let ids: Vec<String> = episodes.iter().map(|e| e.episode_id.clone()).collect();
    let parts = split::assign(&ids, options.split);
    let mut order: Vec<usize> = (0..episodes.len()).collect();
    order.sort_by_key(|i| (parts[*i], *i));

    let manifest = if options.eais {
        let eais_files: Vec<PathBuf> = order
            .iter()
            .flat_map(|i| episodes[*i].files.clone())
            .collect();
        Some(
            mate_eais_worker::manifest_for_files(&eais_files, &mate_eais::Params::default())
                .map_err(ExportError::Eais)?,
        )
    } else {
        None
    };

    // Trajectories, tasks and scene widths before anything is written: the schema must be
    // the dataset's widest.
    let mut trajectories: Vec<Vec<Trajectory>> = Vec::with_capacity(episodes.len());
    for e in &episodes {
        trajectories.push(
            focal_robots(e, options.robots)
                .into_iter()
                .filter_map(|r| trajectory::trajectory(e, r))
                .collect(),
        );
    }
    let layout = Layout {
        scene: SceneWidths::of(trajectories.iter().flatten()),
        eais: manifest.is_some(),
    };
    let mut cameras = options
        .cameras
        .clone()
        .unwrap_or_else(|| video::default_cameras(f64::from(fps)));
    cameras.fps = f64::from(fps);
    let keys = video::video_keys(&cameras, options.eyes);

    let staging = staging_dir(out_dir);
    if staging.exists() {
        std::fs::remove_dir_all(&staging).map_err(lerobot::io_err(&staging))?;
    }
    std::fs::create_dir_all(&staging).map_err(lerobot::io_err(&staging))?;
    let mut guard = StagingGuard(Some(staging.clone()));
    let mut writer = Writer {
        root: staging.clone(),
        options,
        layout,
        fps,
        keys: keys.clone(),
        data: None,
        next_data_file: 0,
        videos: VideoFiles {
            encoders: BTreeMap::new(),
            next_file: BTreeMap::new(),
        },
        metas: Vec::new(),
        totals: BTreeMap::new(),
        frames: 0,
    };
    let mut tasks: Vec<String> = Vec::new();
    let mut missing_instructions = Vec::new();
    let mut exported = Vec::new();
    let mut split_ranges: BTreeMap<Part, (usize, usize)> = BTreeMap::new();
    let mut eais_json = Vec::new();
    let mut render_secs = 0.0;
    let mut recorded_secs = 0.0;
    for (done, &i) in order.iter().enumerate() {
        let e = &mut episodes[i];
        let rendered = if keys.is_empty() {
            None
        } else {
            let t0 = Instant::now();
            let frames = e.ticks() - 1;
            let r = video::render_episode(
                e,
                frames,
                &cameras,
                options.render_workers,
                &staging.join(".render"),
            );
            render_secs += t0.elapsed().as_secs_f64();
            match r {
                Ok(r) => Some(r),
                Err(err) => {
                    skipped.push(Skipped {
                        episode: e.episode_id.clone(),
                        files: e.files.clone(),
                        reason: video::error_chain(&err),
                    });
                    continue;
                }
            }
        };
        let robot_ids: Vec<u32> = e.states.keys().copied().collect();
        for t in &trajectories[i] {
            let key = (t.task.clone(), t.role.clone());
            let task = match options.instructions.get(&key) {
                Some(s) => s.clone(),
                None => {
                    if !missing_instructions.contains(&key) {
                        missing_instructions.push(key.clone());
                    }
                    format!("{}: {}", t.task, t.role)
                }
            };
            let task_index = match tasks.iter().position(|x| *x == task) {
                Some(p) => p,
                None => {
                    tasks.push(task.clone());
                    tasks.len() - 1
                }
            };
            let position = robot_ids.iter().position(|r| *r == t.robot).unwrap_or(0);
            let entry = manifest
                .as_ref()
                .and_then(|(m, _)| eais::entry(m, &t.episode_id, position));
            let uniform = manifest
                .as_ref()
                .and_then(|(_, u)| eais::entry(u, &t.episode_id, position));
            let horizon = manifest.as_ref().map_or(0, |(m, _)| m.params.horizon);
            let columns = manifest
                .as_ref()
                .map(|_| eais::columns(entry, t.len(), horizon));
            let episode_index = writer.metas.len();
            let from = writer.frames;
            writer.write_trajectory(t, task_index, &task, columns.as_ref(), rendered.as_ref())?;
            if manifest.is_some() {
                let mut j = eais::trajectory_json(entry, episode_index, from, t.len(), horizon);
                j["uniform_windows"] = eais::trajectory_json(
                    uniform,
                    episode_index,
                    from,
                    t.len(),
                    horizon,
                )["windows"]
                    .clone();
                j["episode_id"] = serde_json::json!(t.episode_id);
                j["robot"] = serde_json::json!(t.robot);
                eais_json.push(j);
            }
            let range = split_ranges
                .entry(parts[i])
                .or_insert((episode_index, episode_index));
            range.1 = episode_index + 1;
            recorded_secs += t.len() as f64 * t.period_nanos as f64 / 1e9;
            exported.push(ExportedEpisode {
                episode_index,
                episode_id: t.episode_id.clone(),
                robot: t.robot,
                role: t.role.clone(),
                split: parts[i].name(),
                frames: t.len(),
                task,
            });
        }
        // Free the episode's states once written: a large export holds one episode at a time.
        e.worlds = Vec::new();
        e.states = BTreeMap::new();
        progress(Progress {
            stage: "write",
            done: done + 1,
            total: order.len(),
        });
    }
    let _ = std::fs::remove_dir_all(staging.join(".render"));
    let (metas, totals) = writer.finish()?;
    if metas.is_empty() {
        return Err(ExportError::NoEpisodes {
            skipped: skipped.len(),
        });
    }
    let splits: BTreeMap<String, String> = split_ranges
        .iter()
        .map(|(p, (a, b))| (p.name().to_owned(), format!("{a}:{b}")))
        .collect();

    let mut features = table::features(&layout);
    for k in &keys {
        features.push((
            k.key.clone(),
            table::Feature {
                dtype: "video",
                shape: vec![k.height as usize, k.width as usize, 3],
                names: Some(serde_json::json!(["height", "width", "channels"])),
                info: Some(serde_json::json!({
                    "video.height": k.height,
                    "video.width": k.width,
                    "video.codec": options.codec.name(),
                    "video.pix_fmt": "yuv420p",
                    "video.is_depth_map": false,
                    "is_depth_map": false,
                    "video.fps": fps,
                    "video.channels": 3,
                    "has_audio": false,
                })),
            },
        ));
    }
    let v3 = options.format == Format::LeRobotV3;
    let info = lerobot::info_json(&lerobot::InfoInput {
        v3,
        fps,
        features: &features,
        total_episodes: metas.len(),
        total_frames: writer_frames(&metas),
        total_tasks: tasks.len(),
        video_keys: keys.len(),
        splits: &splits,
    });
    let key_names: Vec<String> = keys.iter().map(|k| k.key.clone()).collect();
    if v3 {
        lerobot::write_v30_tasks(&staging, &tasks)?;
        let stat_keys: Vec<String> = features
            .iter()
            .filter(|(_, f)| f.dtype != "video")
            .map(|(k, _)| k.clone())
            .collect();
        lerobot::write_v30_episodes(&staging, &metas, &key_names, &stat_keys)?;
        let stats: serde_json::Map<String, serde_json::Value> = totals
            .iter()
            .map(|(k, s)| {
                let v = if key_names.contains(k) {
                    s.to_image_json()
                } else {
                    s.to_json()
                };
                (k.clone(), v)
            })
            .collect();
        lerobot::write_json(
            &staging.join("meta/stats.json"),
            &serde_json::Value::Object(stats),
        )?;
    } else {
        lerobot::write_v21_meta(&staging, &metas, &tasks)?;
    }
    lerobot::write_json(&staging.join("meta/info.json"), &info)?;
    lerobot::write_json(
        &staging.join("meta/modality.json"),
        &modality::modality_json(&key_names),
    )?;
    if let Some((m, _)) = &manifest {
        lerobot::write_json(
            &staging.join("meta/eais.json"),
            &serde_json::json!({
                "version": m.version,
                "params": m.params,
                "scales": m.scales,
                "episodes": eais_json,
            }),
        )?;
    }
    if out_dir.exists() {
        std::fs::remove_dir_all(out_dir).map_err(lerobot::io_err(out_dir))?;
    }
    std::fs::rename(&staging, out_dir).map_err(lerobot::io_err(out_dir))?;
    guard.0 = None;
    let frames = writer_frames(&metas);
    let wall_secs = start.elapsed().as_secs_f64();
    Ok(ExportSummary {
        out_dir: out_dir.to_owned(),
        format: options.format,
        episodes: exported,
        skipped,
        frames,
        tasks: tasks.len(),
        video_keys: key_names,
        splits,
        missing_instructions,
        render_secs,
        wall_secs,
        frames_per_sec: frames as f64 / wall_secs.max(1e-9),
        realtime_factor: recorded_secs / wall_secs.max(1e-9),
    })
}

fn writer_frames(metas: &[EpisodeMeta]) -> usize {
    metas.iter().map(|m| m.length).sum()
}
