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
//! no half-written dataset. An existing dataset is refused unless `overwrite` or `append`
//! ([`append`]) is asked.
//!
//! The dataset fps may be the tick rate or any rate that divides it (one frame every `k`
//! ticks, [`trajectory`]).
//!
//! Layering: this library reads episodes through `mate-codec`, re-renders through
//! `mate-renderer` and computes EAIS through `mate-eais-worker`; those are service crates, so
//! this crate sits beside the services (it is used only by the `mate` composition root).

pub mod append;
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
            let (n, mut w) = match self.data.take() {
                Some((n, w)) if w.bytes() < limit => (n, w),
                full => {
                    if let Some((_, w)) = full {
                        w.finish()?;
                    }
                    let n = self.next_data_file;
                    self.next_data_file += 1;
                    let path = self.root.join(lerobot::v30_data_file(n));
                    (n, Parquet::create(&path, table::schema(&self.layout))?)
                }
            };
            w.write(&batch)?;
            self.data = Some((n, w));
            n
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
            let mut buffer = Vec::new();
            for &tick in &t.ticks {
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
                        let input = video::PixelInput::for_eye(key.width, key.height);
                        let d =
                            video::decode(frame, input).map_err(|reason| ExportError::Render {
                                episode: t.episode_id.clone(),
                                reason: format!("frame at tick {tick} does not decode: {reason}"),
                            })?;
                        decoded.insert(key.camera.as_str(), d);
                    }
                    let d = &decoded[key.camera.as_str()];
                    d.add_eye_stats(key.right, &mut image_stats[k]);
                    buffer.clear();
                    d.eye_frame(key.right, &mut buffer);
                    if let Some((_, enc)) = self.videos.encoders.get_mut(&key.key) {
                        enc.push(&buffer)?;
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
            let enc = Encoder::start(
                &path,
                key.width,
                key.height,
                self.fps,
                self.options.codec,
                video::PixelInput::for_eye(key.width, key.height),
            )?;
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
    if options.append && options.overwrite {
        return Err(ExportError::Append {
            path: out_dir.to_owned(),
            reason: "append and overwrite exclude each other".into(),
        });
    }
    let exists = out_dir
        .read_dir()
        .map(|mut d| d.next().is_some())
        .unwrap_or(false);
    if exists && !options.overwrite && !options.append {
        return Err(ExportError::Exists {
            path: out_dir.to_owned(),
        });
    }
    let existing = if exists && options.append {
        let e = append::Existing::load(out_dir)?;
        if e.format() != options.format {
            return Err(ExportError::Append {
                path: out_dir.to_owned(),
                reason: format!(
                    "it is {}, not {}",
                    e.info["codebase_version"].as_str().unwrap_or("?"),
                    match options.format {
                        Format::LeRobotV21 => "v2.1",
                        Format::LeRobotV3 => "v3.0",
                    }
                ),
            });
        }
        if let Some(fps) = options.fps
            && fps != e.fps
        {
            return Err(ExportError::Append {
                path: out_dir.to_owned(),
                reason: format!("it is at {} fps, not {fps}", e.fps),
            });
        }
        Some(e)
    } else {
        None
    };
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
            Ok(e) => match existing.as_ref().and_then(|x| x.ids.get(&e.episode_id)) {
                Some(index) => skipped.push(Skipped {
                    episode: e.episode_id.clone(),
                    files: e.files.clone(),
                    reason: format!("already in the dataset (episode_index {index})"),
                }),
                None => episodes.push(e),
            },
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
    // One dataset has one fps: asked, the existing dataset's, or the first episode's tick rate.
    // Each episode takes every k-th tick, k its own tick rate over the fps.
    let fps = options
        .fps
        .or(existing.as_ref().map(|e| e.fps))
        .or_else(|| {
            episodes
                .first()
                .map(|e| (1e9 / e.period_nanos.max(1) as f64).round() as u32)
        })
        .unwrap_or(50);
    let mut keep = Vec::new();
    let mut strides = Vec::new();
    let mut fps_error = None;
    for e in episodes {
        match trajectory::frame_stride(e.period_nanos, fps) {
            Ok(k) => {
                keep.push(e);
                strides.push(k);
            }
            Err(err) => {
                skipped.push(Skipped {
                    episode: e.episode_id.clone(),
                    files: e.files.clone(),
                    reason: err.to_string(),
                });
                fps_error.get_or_insert(err);
            }
        }
    }
    let mut episodes = keep;
    if episodes.is_empty() {
        return Err(match fps_error {
            Some(e) => ExportError::Fps(e),
            None => ExportError::NoEpisodes {
                skipped: skipped.len(),
            },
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
    // the dataset's widest (appending: the dataset's own, which the new ones must fit).
    let mut trajectories: Vec<Vec<Trajectory>> = Vec::with_capacity(episodes.len());
    for (e, stride) in episodes.iter().zip(&strides) {
        trajectories.push(
            focal_robots(e, options.robots)
                .into_iter()
                .filter_map(|r| trajectory::trajectory(e, r, *stride))
                .collect(),
        );
    }
    let widest = SceneWidths::of(trajectories.iter().flatten());
    let layout = match &existing {
        Some(x) => {
            if widest.objects > x.scene.objects || widest.articulations > x.scene.articulations {
                return Err(ExportError::Append {
                    path: out_dir.to_owned(),
                    reason: format!(
                        "these episodes' scenes need {} object and {} articulation values per frame, the dataset has {} and {}",
                        widest.objects,
                        widest.articulations,
                        x.scene.objects,
                        x.scene.articulations
                    ),
                });
            }
            Layout {
                scene: x.scene,
                eais: manifest.is_some(),
            }
        }
        None => Layout {
            scene: widest,
            eais: manifest.is_some(),
        },
    };
    let mut cameras = options
        .cameras
        .clone()
        .unwrap_or_else(|| video::default_cameras(f64::from(fps)));
    cameras.fps = f64::from(fps);
    let keys = video::video_keys(&cameras, options.eyes);
    let features = dataset_features(&layout, &keys, options.codec, fps);
    if let Some(x) = &existing {
        x.check_features(out_dir, &lerobot::features_json(&features))?;
    }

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
        next_data_file: existing.as_ref().map_or(0, |x| x.next_data_file),
        videos: VideoFiles {
            encoders: BTreeMap::new(),
            next_file: existing
                .as_ref()
                .map(|x| x.next_video_file.clone())
                .unwrap_or_default(),
        },
        metas: existing
            .as_ref()
            .map(|x| x.metas.clone())
            .unwrap_or_default(),
        totals: existing
            .as_ref()
            .map(|x| x.totals.clone())
            .unwrap_or_default(),
        frames: existing.as_ref().map_or(0, append::Existing::frames),
    };
    let first_new = writer.metas.len();
    let mut tasks: Vec<String> = existing
        .as_ref()
        .map(|x| x.tasks.clone())
        .unwrap_or_default();
    let mut split_of: Vec<String> = existing
        .as_ref()
        .map(append::Existing::splits)
        .unwrap_or_default();
    let mut missing_instructions = Vec::new();
    let mut exported = Vec::new();
    let mut eais_json = Vec::new();
    let mut render_secs = 0.0;
    let mut recorded_secs = 0.0;
    for (done, &i) in order.iter().enumerate() {
        let e = &mut episodes[i];
        let rendered = match trajectories[i].first() {
            Some(t) if !keys.is_empty() => {
                let t0 = Instant::now();
                let r = video::render_episode(
                    e,
                    &t.ticks,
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
            }
            _ => None,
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
            let stride = strides[i];
            let columns = manifest
                .as_ref()
                .map(|_| eais::columns(entry, t.len(), horizon, stride));
            let episode_index = writer.metas.len();
            let from = writer.frames;
            writer.write_trajectory(t, task_index, &task, columns.as_ref(), rendered.as_ref())?;
            if manifest.is_some() {
                let json =
                    |e| eais::trajectory_json(e, episode_index, from, t.len(), horizon, stride);
                let mut j = json(entry);
                j["uniform_windows"] = json(uniform)["windows"].clone();
                j["episode_id"] = serde_json::json!(t.episode_id);
                j["robot"] = serde_json::json!(t.robot);
                j["frame_stride"] = serde_json::json!(stride);
                eais_json.push(j);
            }
            split_of.push(parts[i].name().to_owned());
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
    if metas.len() == first_new {
        return Err(ExportError::NoEpisodes {
            skipped: skipped.len(),
        });
    }
    let splits = append::split_ranges(&split_of);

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
    let mut mate_episodes: Vec<serde_json::Value> = existing
        .as_ref()
        .map(|x| x.episodes.clone())
        .unwrap_or_default();
    for e in &exported {
        mate_episodes.push(serde_json::to_value(e).map_err(|e| ExportError::Write {
            path: staging.join(append::MATE_EPISODES),
            source: std::io::Error::other(e),
        })?);
    }
    lerobot::write_jsonl(&staging.join(append::MATE_EPISODES), &mate_episodes)?;
    lerobot::write_json(&staging.join("meta/info.json"), &info)?;
    lerobot::write_json(
        &staging.join("meta/modality.json"),
        &modality::modality_json(&key_names),
    )?;
    if let Some((m, _)) = &manifest {
        let batch = serde_json::json!({
            "episodes": format!("{first_new}:{}", metas.len()),
            "scales": m.scales,
            "params": m.params,
        });
        let old = existing.as_ref().and_then(|x| x.eais.clone());
        let plan = match old {
            Some(mut old) => {
                if !old["batches"].is_array() {
                    old["batches"] = serde_json::json!([{
                        "episodes": format!("0:{first_new}"),
                        "scales": old["scales"].clone(),
                        "params": old["params"].clone(),
                    }]);
                }
                if let Some(b) = old["batches"].as_array_mut() {
                    b.push(batch);
                }
                if let Some(list) = old["episodes"].as_array_mut() {
                    list.extend(eais_json);
                }
                old
            }
            None => serde_json::json!({
                "version": m.version,
                "params": m.params,
                "scales": m.scales,
                "batches": [batch],
                "episodes": eais_json,
            }),
        };
        lerobot::write_json(&staging.join("meta/eais.json"), &plan)?;
    }
    if existing.is_some() {
        append::publish(&staging, out_dir)?;
        let _ = std::fs::remove_dir_all(&staging);
    } else {
        if out_dir.exists() {
            std::fs::remove_dir_all(out_dir).map_err(lerobot::io_err(out_dir))?;
        }
        std::fs::rename(&staging, out_dir).map_err(lerobot::io_err(out_dir))?;
    }
    guard.0 = None;
    let frames: usize = exported.iter().map(|e| e.frames).sum();
    let wall_secs = start.elapsed().as_secs_f64();
    Ok(ExportSummary {
        out_dir: out_dir.to_owned(),
        format: options.format,
        fps,
        episodes: exported,
        appended_to: first_new,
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

/// Every feature of the dataset in column order: the table's, then the video keys'.
fn dataset_features(
    layout: &Layout,
    keys: &[VideoKey],
    codec: Codec,
    fps: u32,
) -> Vec<(String, table::Feature)> {
    let mut features = table::features(layout);
    for k in keys {
        features.push((
            k.key.clone(),
            table::Feature {
                dtype: "video",
                shape: vec![k.height as usize, k.width as usize, 3],
                names: Some(serde_json::json!(["height", "width", "channels"])),
                info: Some(serde_json::json!({
                    "video.height": k.height,
                    "video.width": k.width,
                    "video.codec": codec.name(),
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
    features
}

fn writer_frames(metas: &[EpisodeMeta]) -> usize {
    metas.iter().map(|m| m.length).sum()
}
