//! `--append`: new episodes added to a dataset this library wrote, as if they had been exported
//! with it, except for what cannot be the same (docs/decisions/0031-export-append-and-fps.md):
//!
//! - the dataset is read back ([`Existing::load`]): `meta/info.json` (format, fps, features),
//!   the tasks, the episodes' metadata and statistics, `meta/mate_episodes.jsonl` (which recorded
//!   episode and robot each dataset episode is, and its split) and `meta/eais.json`;
//! - the new episodes must give exactly the dataset's features (same columns, widths, names,
//!   video keys, codec and size) at its fps and in its format, else the append is refused with
//!   what differs; a recorded episode already in the dataset is skipped and listed;
//! - `episode_index`, `index` and the task indices continue; statistics merge by combined
//!   moments ([`crate::stats::Stats::from_json`]); v3.0 data and video files of the new episodes
//!   start new files (a parquet or MP4 file is never rewritten);
//! - each new episode's split is ranked among the new episodes (an episode's split never
//!   changes once written), so a split may become several episode ranges (`"0:9,12:20"`);
//! - the EAIS plan of the new episodes is computed over them (its scales are theirs) and listed
//!   as a new batch in `meta/eais.json`.
//!
//! Publishing ([`publish`]) moves the new data and video files into the dataset first (none of
//! them exists there: their names are new), then the metadata files, `meta/info.json` last: an
//! append that fails before leaves the dataset's metadata as it was.

use crate::lerobot::{self, EpisodeMeta};
use crate::stats::Stats;
use crate::table::SceneWidths;
use crate::{ExportError, Format};
use arrow_array::{
    Array, Float64Array, Int64Array, ListArray, RecordBatch, StringArray, cast::AsArray,
};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use serde_json::Value;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// Per dataset episode, which recorded episode and robot it is and its split.
pub(crate) const MATE_EPISODES: &str = "meta/mate_episodes.jsonl";

/// What an existing dataset holds, read back for an append.
pub(crate) struct Existing {
    /// Its `meta/info.json`.
    pub info: Value,
    /// Its fps.
    pub fps: u32,
    /// Its episodes' metadata, in episode order.
    pub metas: Vec<EpisodeMeta>,
    /// Its tasks, by task index.
    pub tasks: Vec<String>,
    /// Dataset-wide statistics (v3.0 `meta/stats.json`; v2.1 keeps none).
    pub totals: BTreeMap<String, Stats>,
    /// The lines of `meta/mate_episodes.jsonl`.
    pub episodes: Vec<Value>,
    /// Recorded episode id → its first dataset episode index.
    pub ids: BTreeMap<String, usize>,
    /// Its `meta/eais.json`.
    pub eais: Option<Value>,
    /// Scene column widths of its features.
    pub scene: SceneWidths,
    /// v3.0: the next data file number.
    pub next_data_file: usize,
    /// v3.0: per video key, its next file number.
    pub next_video_file: BTreeMap<String, usize>,
}

fn err(path: &Path, reason: impl Into<String>) -> ExportError {
    ExportError::Append {
        path: path.to_owned(),
        reason: reason.into(),
    }
}

fn read_json(path: &Path) -> Result<Value, ExportError> {
    let text = std::fs::read_to_string(path).map_err(|source| ExportError::Read {
        path: path.to_owned(),
        source,
    })?;
    serde_json::from_str(&text).map_err(|e| err(path, format!("not JSON: {e}")))
}

fn read_jsonl(path: &Path) -> Result<Vec<Value>, ExportError> {
    let text = std::fs::read_to_string(path).map_err(|source| ExportError::Read {
        path: path.to_owned(),
        source,
    })?;
    text.lines()
        .filter(|l| !l.trim().is_empty())
        .map(|l| serde_json::from_str(l).map_err(|e| err(path, format!("not JSON lines: {e}"))))
        .collect()
}

fn read_parquet(path: &Path) -> Result<Vec<RecordBatch>, ExportError> {
    let file = std::fs::File::open(path).map_err(|source| ExportError::Read {
        path: path.to_owned(),
        source,
    })?;
    let reader = ParquetRecordBatchReaderBuilder::try_new(file)
        .and_then(|b| b.build())
        .map_err(|e| err(path, e.to_string()))?;
    reader
        .map(|b| b.map_err(|e| err(path, e.to_string())))
        .collect()
}

/// The columns of a metadata parquet file, read by name.
struct Columns<'a> {
    path: &'a Path,
    batch: &'a RecordBatch,
}

impl Columns<'_> {
    fn column(&self, name: &str) -> Result<&dyn Array, ExportError> {
        self.batch
            .column_by_name(name)
            .map(|c| c.as_ref())
            .ok_or_else(|| err(self.path, format!("no column `{name}`")))
    }

    fn ints(&self, name: &str) -> Result<Vec<i64>, ExportError> {
        let c = self.column(name)?;
        c.as_any()
            .downcast_ref::<Int64Array>()
            .map(|a| a.values().to_vec())
            .ok_or_else(|| err(self.path, format!("column `{name}` is not int64")))
    }

    fn floats(&self, name: &str) -> Result<Vec<f64>, ExportError> {
        let c = self.column(name)?;
        c.as_any()
            .downcast_ref::<Float64Array>()
            .map(|a| a.values().to_vec())
            .ok_or_else(|| err(self.path, format!("column `{name}` is not float64")))
    }

    fn strings(&self, name: &str) -> Result<Vec<String>, ExportError> {
        let c = self.column(name)?;
        c.as_any()
            .downcast_ref::<StringArray>()
            .map(|a| (0..a.len()).map(|i| a.value(i).to_owned()).collect())
            .ok_or_else(|| err(self.path, format!("column `{name}` is not a string")))
    }

    fn lists(&self, name: &str) -> Result<&ListArray, ExportError> {
        self.column(name)?
            .as_any()
            .downcast_ref::<ListArray>()
            .ok_or_else(|| err(self.path, format!("column `{name}` is not a list")))
    }
}

fn feature_width(features: &serde_json::Map<String, Value>, key: &str) -> usize {
    features
        .get(key)
        .and_then(|f| f["shape"][0].as_u64())
        .unwrap_or(0) as usize
}

impl Existing {
    /// Reads the dataset at `root` back, or says why it cannot take an append.
    pub fn load(root: &Path) -> Result<Existing, ExportError> {
        let info = read_json(&root.join("meta/info.json"))?;
        let fps = info["fps"]
            .as_u64()
            .ok_or_else(|| err(root, "meta/info.json has no fps"))? as u32;
        let features = info["features"]
            .as_object()
            .cloned()
            .ok_or_else(|| err(root, "meta/info.json has no features"))?;
        let video_keys: Vec<String> = features
            .iter()
            .filter(|(_, f)| f["dtype"] == "video")
            .map(|(k, _)| k.clone())
            .collect();
        let mate_path = root.join(MATE_EPISODES);
        if !mate_path.exists() {
            return Err(err(
                root,
                format!(
                    "it has no {MATE_EPISODES} (not written by mate export, or before --append existed): export into a new folder or --overwrite"
                ),
            ));
        }
        let episodes = read_jsonl(&mate_path)?;
        let mut ids = BTreeMap::new();
        for e in &episodes {
            if let (Some(id), Some(i)) = (e["episode_id"].as_str(), e["episode_index"].as_u64()) {
                ids.entry(id.to_owned()).or_insert(i as usize);
            }
        }
        let v3 = match info["codebase_version"].as_str() {
            Some("v3.0") => true,
            Some("v2.1") => false,
            other => {
                return Err(err(
                    root,
                    format!("codebase_version {other:?} is neither v2.1 nor v3.0"),
                ));
            }
        };
        let (metas, tasks, totals) = if v3 {
            load_v30(root, &video_keys)?
        } else {
            load_v21(root)?
        };
        if metas.len() != episodes.len() {
            return Err(err(
                root,
                format!(
                    "{MATE_EPISODES} lists {} episodes, the metadata {}",
                    episodes.len(),
                    metas.len()
                ),
            ));
        }
        let next_data_file = metas.iter().map(|m| m.data_file + 1).max().unwrap_or(0);
        let mut next_video_file = BTreeMap::new();
        for m in &metas {
            for (key, (file, _, _)) in &m.videos {
                let next = next_video_file.entry(key.clone()).or_insert(0);
                *next = (*next).max(file + 1);
            }
        }
        let eais_path = root.join("meta/eais.json");
        let eais = if eais_path.exists() {
            Some(read_json(&eais_path)?)
        } else {
            None
        };
        Ok(Existing {
            scene: SceneWidths {
                objects: feature_width(&features, crate::table::OBJECTS),
                articulations: feature_width(&features, crate::table::ARTICULATIONS),
            },
            info,
            fps,
            metas,
            tasks,
            totals,
            episodes,
            ids,
            eais,
            next_data_file,
            next_video_file,
        })
    }

    /// The dataset's layout.
    pub fn format(&self) -> Format {
        if self.info["codebase_version"] == "v3.0" {
            Format::LeRobotV3
        } else {
            Format::LeRobotV21
        }
    }

    /// Frames already in the dataset.
    pub fn frames(&self) -> usize {
        self.metas.iter().map(|m| m.length).sum()
    }

    /// The split name of each existing episode, in episode order.
    pub fn splits(&self) -> Vec<String> {
        self.episodes
            .iter()
            .map(|e| e["split"].as_str().unwrap_or("train").to_owned())
            .collect()
    }

    /// Checks that `features` (as `meta/info.json` would list them) are the dataset's; else
    /// the first that differs.
    pub fn check_features(
        &self,
        root: &Path,
        features: &serde_json::Map<String, Value>,
    ) -> Result<(), ExportError> {
        let old = self.info["features"]
            .as_object()
            .cloned()
            .unwrap_or_default();
        let keys: BTreeSet<&String> = old.keys().chain(features.keys()).collect();
        for key in keys {
            let describe = |f: &Value| {
                format!(
                    "{} {}{}",
                    f["dtype"].as_str().unwrap_or("?"),
                    f["shape"],
                    f["info"]["video.codec"]
                        .as_str()
                        .map(|c| format!(" {c}"))
                        .unwrap_or_default()
                )
            };
            match (old.get(key), features.get(key)) {
                (Some(a), Some(b)) if a == b => {}
                (Some(a), Some(b)) => {
                    let (da, db) = (describe(a), describe(b));
                    let what = if da == db {
                        "names or video settings".to_owned()
                    } else {
                        format!("the dataset's is {da}, these episodes' {db}")
                    };
                    return Err(err(root, format!("feature `{key}` differs: {what}")));
                }
                (Some(_), None) => {
                    return Err(err(
                        root,
                        format!("these episodes have no feature `{key}`, the dataset has"),
                    ));
                }
                (None, _) => {
                    return Err(err(
                        root,
                        format!("the dataset has no feature `{key}`, these episodes have"),
                    ));
                }
            }
        }
        Ok(())
    }
}

fn stats_of(e: &Value) -> BTreeMap<String, Value> {
    e["stats"]
        .as_object()
        .map(|m| m.iter().map(|(k, v)| (k.clone(), v.clone())).collect())
        .unwrap_or_default()
}

type Loaded = (Vec<EpisodeMeta>, Vec<String>, BTreeMap<String, Stats>);

/// A video key's columns: key, chunk and file indices, from and to timestamps.
type VideoColumns = (String, Vec<i64>, Vec<i64>, Vec<f64>, Vec<f64>);

fn load_v21(root: &Path) -> Result<Loaded, ExportError> {
    let path = root.join("meta/episodes.jsonl");
    let lines = read_jsonl(&path)?;
    let stats_lines = read_jsonl(&root.join("meta/episodes_stats.jsonl"))?;
    let mut metas = Vec::with_capacity(lines.len());
    let mut from = 0;
    for (i, e) in lines.iter().enumerate() {
        let index = e["episode_index"].as_u64().unwrap_or(u64::MAX) as usize;
        let length = e["length"].as_u64().unwrap_or(0) as usize;
        if index != i || length == 0 {
            return Err(err(&path, format!("line {} is not episode {i}", i + 1)));
        }
        let stats = stats_lines
            .iter()
            .find(|s| s["episode_index"].as_u64() == Some(i as u64))
            .map(stats_of)
            .unwrap_or_default();
        metas.push(EpisodeMeta {
            index,
            task: e["tasks"][0].as_str().unwrap_or_default().to_owned(),
            length,
            from_index: from,
            data_file: index,
            videos: BTreeMap::new(),
            stats,
        });
        from += length;
    }
    let tasks_path = root.join("meta/tasks.jsonl");
    let mut tasks = Vec::new();
    for (i, t) in read_jsonl(&tasks_path)?.iter().enumerate() {
        if t["task_index"].as_u64() != Some(i as u64) {
            return Err(err(&tasks_path, format!("line {} is not task {i}", i + 1)));
        }
        tasks.push(t["task"].as_str().unwrap_or_default().to_owned());
    }
    Ok((metas, tasks, BTreeMap::new()))
}

fn load_v30(root: &Path, video_keys: &[String]) -> Result<Loaded, ExportError> {
    let tasks_path = root.join("meta/tasks.parquet");
    let mut tasks: Vec<(i64, String)> = Vec::new();
    for batch in read_parquet(&tasks_path)? {
        let c = Columns {
            path: &tasks_path,
            batch: &batch,
        };
        tasks.extend(c.ints("task_index")?.into_iter().zip(c.strings("task")?));
    }
    tasks.sort();
    if tasks.iter().enumerate().any(|(i, (t, _))| *t != i as i64) {
        return Err(err(&tasks_path, "task indices are not 0..n"));
    }
    let tasks = tasks.into_iter().map(|(_, t)| t).collect();

    let path = root.join("meta/episodes/chunk-000/file-000.parquet");
    let mut metas = Vec::new();
    for batch in read_parquet(&path)? {
        let c = Columns {
            path: &path,
            batch: &batch,
        };
        let index = c.ints("episode_index")?;
        let length = c.ints("length")?;
        let from = c.ints("dataset_from_index")?;
        let data_chunk = c.ints("data/chunk_index")?;
        let data_file = c.ints("data/file_index")?;
        let task_lists = c.lists("tasks")?;
        let mut videos: Vec<VideoColumns> = Vec::new();
        for key in video_keys {
            videos.push((
                key.clone(),
                c.ints(&format!("videos/{key}/chunk_index"))?,
                c.ints(&format!("videos/{key}/file_index"))?,
                c.floats(&format!("videos/{key}/from_timestamp"))?,
                c.floats(&format!("videos/{key}/to_timestamp"))?,
            ));
        }
        let mut stat_columns: Vec<(String, String, &ListArray)> = Vec::new();
        for field in batch.schema().fields() {
            if let Some(rest) = field.name().strip_prefix("stats/")
                && let Some((key, stat)) = rest.rsplit_once('/')
            {
                stat_columns.push((key.to_owned(), stat.to_owned(), c.lists(field.name())?));
            }
        }
        for row in 0..batch.num_rows() {
            let task = if task_lists.is_null(row) {
                String::new()
            } else {
                let v = task_lists.value(row);
                v.as_string_opt::<i32>()
                    .filter(|s| !s.is_empty())
                    .map(|s| s.value(0).to_owned())
                    .unwrap_or_default()
            };
            let mut stats: BTreeMap<String, Value> = BTreeMap::new();
            for (key, stat, list) in &stat_columns {
                let values: Vec<f64> = list
                    .value(row)
                    .as_any()
                    .downcast_ref::<Float64Array>()
                    .map(|a| a.values().to_vec())
                    .unwrap_or_default();
                let entry = stats
                    .entry(key.clone())
                    .or_insert_with(|| Value::Object(serde_json::Map::new()));
                entry[stat.as_str()] = serde_json::json!(values);
            }
            let file_number =
                |chunk: i64, file: i64| chunk as usize * lerobot::CHUNK_SIZE + file as usize;
            metas.push(EpisodeMeta {
                index: index[row] as usize,
                task,
                length: length[row] as usize,
                from_index: from[row] as usize,
                data_file: file_number(data_chunk[row], data_file[row]),
                videos: videos
                    .iter()
                    .map(|(key, chunk, file, a, b)| {
                        (
                            key.clone(),
                            (file_number(chunk[row], file[row]), a[row], b[row]),
                        )
                    })
                    .collect(),
                stats,
            });
        }
    }
    metas.sort_by_key(|m| m.index);
    let mut next = 0;
    for (i, m) in metas.iter().enumerate() {
        if m.index != i || m.from_index != next {
            return Err(err(
                &path,
                format!("episode {i} is missing or out of place"),
            ));
        }
        next += m.length;
    }
    let stats_path = root.join("meta/stats.json");
    let mut totals = BTreeMap::new();
    if let Some(map) = read_json(&stats_path)?.as_object() {
        for (key, v) in map {
            let s = if video_keys.contains(key) {
                Stats::from_image_json(v)
            } else {
                Stats::from_json(v)
            };
            let s =
                s.ok_or_else(|| err(&stats_path, format!("statistics of `{key}` unreadable")))?;
            totals.insert(key.clone(), s);
        }
    }
    Ok((metas, tasks, totals))
}

/// `splits` of `meta/info.json` from each episode's split: per split its runs of consecutive
/// episode indices, `"a:b"` (one run, as LeRobot writes it) or `"a:b,c:d"`.
pub(crate) fn split_ranges(parts: &[String]) -> BTreeMap<String, String> {
    let mut runs: BTreeMap<String, Vec<(usize, usize)>> = BTreeMap::new();
    for (i, p) in parts.iter().enumerate() {
        let list = runs.entry(p.clone()).or_default();
        match list.last_mut() {
            Some((_, end)) if *end == i => *end = i + 1,
            _ => list.push((i, i + 1)),
        }
    }
    runs.into_iter()
        .map(|(p, r)| {
            let text: Vec<String> = r.iter().map(|(a, b)| format!("{a}:{b}")).collect();
            (p, text.join(","))
        })
        .collect()
}

fn files_under(dir: &Path, out: &mut Vec<PathBuf>) -> std::io::Result<()> {
    for entry in std::fs::read_dir(dir)? {
        let path = entry?.path();
        if path.is_dir() {
            files_under(&path, out)?;
        } else {
            out.push(path);
        }
    }
    Ok(())
}

/// Moves the files of `staging` into the dataset `root`: data and videos first (refused if any
/// exists there), then `meta/` with `meta/info.json` last.
pub(crate) fn publish(staging: &Path, root: &Path) -> Result<(), ExportError> {
    let mut files = Vec::new();
    files_under(staging, &mut files).map_err(lerobot::io_err(staging))?;
    let rel = |p: &PathBuf| {
        p.strip_prefix(staging)
            .map(Path::to_path_buf)
            .unwrap_or_default()
    };
    let mut files: Vec<PathBuf> = files.iter().map(rel).collect();
    let rank = |p: &Path| {
        if p == Path::new("meta/info.json") {
            2
        } else if p.starts_with("meta") {
            1
        } else {
            0
        }
    };
    files.sort_by_key(|p| (rank(p), p.clone()));
    for f in files.iter().filter(|f| rank(f) == 0) {
        if root.join(f).exists() {
            return Err(err(root, format!("{} exists already", f.display())));
        }
    }
    for f in &files {
        let to = root.join(f);
        lerobot::create_parent(&to)?;
        std::fs::rename(staging.join(f), &to).map_err(lerobot::io_err(&to))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splits_are_runs_of_episode_indices() {
        let parts: Vec<String> = ["train", "train", "val", "train", "test", "test"]
            .map(String::from)
            .to_vec();
        let r = split_ranges(&parts);
        assert_eq!(r["train"], "0:2,3:4");
        assert_eq!(r["val"], "2:3");
        assert_eq!(r["test"], "4:6");
    }
}
