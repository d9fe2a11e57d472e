//! The LeRobot on-disk layouts, as LeRobot's own code reads and writes them
//! (`lerobot/datasets/utils.py`, `io_utils.py`, `scripts/convert_dataset_v21_to_v30.py`):
//!
//! - v2.1: `meta/info.json`, `meta/episodes.jsonl`, `meta/tasks.jsonl`,
//!   `meta/episodes_stats.jsonl`, one `data/chunk-{c:03}/episode_{e:06}.parquet` and one
//!   `videos/chunk-{c:03}/{key}/episode_{e:06}.mp4` per episode, 1000 episodes per chunk;
//! - v3.0: `meta/info.json`, `meta/stats.json`, `meta/tasks.parquet` (a pandas frame indexed by
//!   `task`), `meta/episodes/chunk-000/file-000.parquet` (per episode its data file and
//!   `dataset_from_index`/`dataset_to_index`, per video key its file and
//!   `from_timestamp`/`to_timestamp`), episodes packed into `data/chunk-{c:03}/file-{f:03}.parquet`
//!   until a file reaches `data_files_size_in_mb`, and their frames into
//!   `videos/{key}/chunk-{c:03}/file-{f:03}.mp4` until `video_files_size_in_mb`.

use crate::ExportError;
use crate::table::Feature;
use arrow_array::{
    Array, ArrayRef, Float64Array, Int64Array, RecordBatch, StringArray,
    builder::{Float64Builder, ListBuilder, StringBuilder},
};
use arrow_schema::{DataType, Field, Schema};
use parquet::arrow::ArrowWriter;
use parquet::basic::Compression;
use parquet::file::properties::WriterProperties;
use serde_json::{Value, json};
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Episodes (v2.1) or files (v3.0) per chunk folder: LeRobot's `DEFAULT_CHUNK_SIZE`.
pub const CHUNK_SIZE: usize = 1000;
/// LeRobot's `DEFAULT_DATA_FILE_SIZE_IN_MB`.
pub const DATA_FILE_SIZE_MB: u64 = 100;
/// LeRobot's `DEFAULT_VIDEO_FILE_SIZE_IN_MB`.
pub const VIDEO_FILE_SIZE_MB: u64 = 200;

/// v2.1's data path template.
pub const V21_DATA_PATH: &str =
    "data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet";
/// v2.1's video path template.
pub const V21_VIDEO_PATH: &str =
    "videos/chunk-{episode_chunk:03d}/{video_key}/episode_{episode_index:06d}.mp4";
/// v3.0's data path template.
pub const V30_DATA_PATH: &str = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet";
/// v3.0's video path template.
pub const V30_VIDEO_PATH: &str =
    "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4";

/// A v2.1 episode's data file (relative to the dataset root).
pub fn v21_data_file(episode_index: usize) -> PathBuf {
    PathBuf::from(format!(
        "data/chunk-{:03}/episode_{episode_index:06}.parquet",
        episode_index / CHUNK_SIZE
    ))
}

/// A v2.1 episode's video file for `key`.
pub fn v21_video_file(episode_index: usize, key: &str) -> PathBuf {
    PathBuf::from(format!(
        "videos/chunk-{:03}/{key}/episode_{episode_index:06}.mp4",
        episode_index / CHUNK_SIZE
    ))
}

/// (chunk, file) of the `n`-th v3.0 file.
pub fn v30_chunk_file(n: usize) -> (usize, usize) {
    (n / CHUNK_SIZE, n % CHUNK_SIZE)
}

/// A v3.0 data file.
pub fn v30_data_file(n: usize) -> PathBuf {
    let (c, f) = v30_chunk_file(n);
    PathBuf::from(format!("data/chunk-{c:03}/file-{f:03}.parquet"))
}

/// A v3.0 video file for `key`.
pub fn v30_video_file(n: usize, key: &str) -> PathBuf {
    let (c, f) = v30_chunk_file(n);
    PathBuf::from(format!("videos/{key}/chunk-{c:03}/file-{f:03}.mp4"))
}

pub(crate) fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> ExportError + '_ {
    move |source| ExportError::Write {
        path: path.to_owned(),
        source,
    }
}

pub(crate) fn create_parent(path: &Path) -> Result<(), ExportError> {
    if let Some(parent) = path.parent() {
        std::fs::create_dir_all(parent).map_err(io_err(parent))?;
    }
    Ok(())
}

/// Writes `value` as pretty JSON.
pub(crate) fn write_json(path: &Path, value: &Value) -> Result<(), ExportError> {
    create_parent(path)?;
    let text = serde_json::to_string_pretty(value).map_err(|e| ExportError::Write {
        path: path.to_owned(),
        source: std::io::Error::other(e),
    })?;
    std::fs::write(path, text + "\n").map_err(io_err(path))
}

/// Writes one JSON object per line.
pub(crate) fn write_jsonl(path: &Path, values: &[Value]) -> Result<(), ExportError> {
    create_parent(path)?;
    let mut text = String::new();
    for v in values {
        text.push_str(&v.to_string());
        text.push('\n');
    }
    std::fs::write(path, text).map_err(io_err(path))
}

/// A parquet writer for `schema`, Snappy-compressed as pyarrow writes LeRobot's files.
pub(crate) struct Parquet {
    path: PathBuf,
    writer: ArrowWriter<std::fs::File>,
}

impl Parquet {
    pub(crate) fn create(path: &Path, schema: Arc<Schema>) -> Result<Self, ExportError> {
        create_parent(path)?;
        let file = std::fs::File::create(path).map_err(io_err(path))?;
        let props = WriterProperties::builder()
            .set_compression(Compression::SNAPPY)
            .build();
        let writer = ArrowWriter::try_new(file, schema, Some(props)).map_err(|source| {
            ExportError::Parquet {
                path: path.to_owned(),
                source,
            }
        })?;
        Ok(Parquet {
            path: path.to_owned(),
            writer,
        })
    }

    pub(crate) fn write(&mut self, batch: &RecordBatch) -> Result<(), ExportError> {
        self.writer
            .write(batch)
            .map_err(|source| ExportError::Parquet {
                path: self.path.clone(),
                source,
            })
    }

    /// Bytes written so far (row groups flushed plus the one in memory).
    pub(crate) fn bytes(&self) -> u64 {
        (self.writer.bytes_written() + self.writer.in_progress_size()) as u64
    }

    pub(crate) fn finish(self) -> Result<(), ExportError> {
        self.writer
            .close()
            .map(|_| ())
            .map_err(|source| ExportError::Parquet {
                path: self.path,
                source,
            })
    }
}

/// One exported trajectory's metadata.
#[derive(Debug, Clone)]
pub(crate) struct EpisodeMeta {
    pub index: usize,
    pub task: String,
    pub length: usize,
    pub from_index: usize,
    /// v3.0: its data file number.
    pub data_file: usize,
    /// v3.0: per video key, its file number and time span in that file (s).
    pub videos: BTreeMap<String, (usize, f64, f64)>,
    /// Per feature, its statistics in LeRobot's JSON form.
    pub stats: BTreeMap<String, Value>,
}

/// What `meta/info.json` says besides the counters.
pub(crate) struct InfoInput<'a> {
    pub v3: bool,
    pub fps: u32,
    pub features: &'a [(String, Feature)],
    pub total_episodes: usize,
    pub total_frames: usize,
    pub total_tasks: usize,
    pub video_keys: usize,
    pub splits: &'a BTreeMap<String, String>,
}

/// The `features` object of `meta/info.json`.
pub(crate) fn features_json(features: &[(String, Feature)]) -> serde_json::Map<String, Value> {
    features
        .iter()
        .map(|(k, f)| (k.clone(), serde_json::to_value(f).unwrap_or(Value::Null)))
        .collect()
}

pub(crate) fn info_json(input: &InfoInput<'_>) -> Value {
    let features = features_json(input.features);
    let has_video = input.video_keys > 0;
    if input.v3 {
        json!({
            "codebase_version": "v3.0",
            "robot_type": "unitree_g1",
            "total_episodes": input.total_episodes,
            "total_frames": input.total_frames,
            "total_tasks": input.total_tasks,
            "chunks_size": CHUNK_SIZE,
            "data_files_size_in_mb": DATA_FILE_SIZE_MB,
            "video_files_size_in_mb": VIDEO_FILE_SIZE_MB,
            "fps": input.fps,
            "splits": input.splits,
            "data_path": V30_DATA_PATH,
            "video_path": if has_video { json!(V30_VIDEO_PATH) } else { Value::Null },
            "features": features,
        })
    } else {
        json!({
            "codebase_version": "v2.1",
            "robot_type": "unitree_g1",
            "total_episodes": input.total_episodes,
            "total_frames": input.total_frames,
            "total_tasks": input.total_tasks,
            "total_videos": input.total_episodes * input.video_keys,
            "total_chunks": input.total_episodes.div_ceil(CHUNK_SIZE).max(1),
            "chunks_size": CHUNK_SIZE,
            "fps": input.fps,
            "splits": input.splits,
            "data_path": V21_DATA_PATH,
            "video_path": if has_video { json!(V21_VIDEO_PATH) } else { Value::Null },
            "features": features,
        })
    }
}

/// v2.1's `meta/episodes.jsonl`, `meta/tasks.jsonl` and `meta/episodes_stats.jsonl`.
pub(crate) fn write_v21_meta(
    root: &Path,
    episodes: &[EpisodeMeta],
    tasks: &[String],
) -> Result<(), ExportError> {
    let lines: Vec<Value> = episodes
        .iter()
        .map(|e| json!({"episode_index": e.index, "tasks": [e.task], "length": e.length}))
        .collect();
    write_jsonl(&root.join("meta/episodes.jsonl"), &lines)?;
    let lines: Vec<Value> = tasks
        .iter()
        .enumerate()
        .map(|(i, t)| json!({"task_index": i, "task": t}))
        .collect();
    write_jsonl(&root.join("meta/tasks.jsonl"), &lines)?;
    let lines: Vec<Value> = episodes
        .iter()
        .map(|e| json!({"episode_index": e.index, "stats": e.stats}))
        .collect();
    write_jsonl(&root.join("meta/episodes_stats.jsonl"), &lines)
}

/// The pandas metadata that makes `pd.read_parquet` restore `index_column` as the frame's
/// index (LeRobot's `load_tasks` reads `meta/tasks.parquet` so).
fn pandas_metadata(index_column: &str, columns: &[(&str, &str)]) -> String {
    let mut cols: Vec<Value> = columns
        .iter()
        .map(|(name, ty)| {
            json!({"name": name, "field_name": name, "pandas_type": ty, "numpy_type": ty, "metadata": null})
        })
        .collect();
    cols.push(json!({"name": index_column, "field_name": index_column, "pandas_type": "unicode", "numpy_type": "object", "metadata": null}));
    json!({
        "index_columns": [index_column],
        "column_indexes": [{"name": null, "field_name": null, "pandas_type": "unicode", "numpy_type": "object", "metadata": {"encoding": "UTF-8"}}],
        "columns": cols,
        "creator": {"library": "mate-export", "version": env!("CARGO_PKG_VERSION")},
        "pandas_version": "2.2.3",
    })
    .to_string()
}

/// v3.0's `meta/tasks.parquet`: `task_index` indexed by `task`.
pub(crate) fn write_v30_tasks(root: &Path, tasks: &[String]) -> Result<(), ExportError> {
    let metadata = HashMap::from([(
        "pandas".to_owned(),
        pandas_metadata("task", &[("task_index", "int64")]),
    )]);
    let schema = Arc::new(
        Schema::new(vec![
            Field::new("task_index", DataType::Int64, false),
            Field::new("task", DataType::Utf8, false),
        ])
        .with_metadata(metadata),
    );
    let batch = RecordBatch::try_new(
        schema.clone(),
        vec![
            Arc::new(Int64Array::from(
                (0..tasks.len() as i64).collect::<Vec<_>>(),
            )),
            Arc::new(StringArray::from(tasks.to_vec())),
        ],
    )
    .map_err(|source| ExportError::Arrow { source })?;
    let path = root.join("meta/tasks.parquet");
    let mut w = Parquet::create(&path, schema)?;
    w.write(&batch)?;
    w.finish()
}

fn f64_list(rows: Vec<Vec<f64>>) -> ArrayRef {
    let mut b = ListBuilder::new(Float64Builder::new());
    for r in rows {
        b.values().append_slice(&r);
        b.append(true);
    }
    Arc::new(b.finish())
}

/// v3.0's `meta/episodes/chunk-000/file-000.parquet`, with per-feature `stats/*` columns of the
/// non-video features.
pub(crate) fn write_v30_episodes(
    root: &Path,
    episodes: &[EpisodeMeta],
    video_keys: &[String],
    stat_keys: &[String],
) -> Result<(), ExportError> {
    let mut fields = vec![Field::new("episode_index", DataType::Int64, false)];
    let mut columns: Vec<ArrayRef> = vec![Arc::new(Int64Array::from(
        episodes.iter().map(|e| e.index as i64).collect::<Vec<_>>(),
    ))];
    let mut tasks = ListBuilder::new(StringBuilder::new());
    for e in episodes {
        tasks.values().append_value(&e.task);
        tasks.append(true);
    }
    let tasks = tasks.finish();
    fields.push(Field::new("tasks", tasks.data_type().clone(), true));
    columns.push(Arc::new(tasks));
    let mut int = |name: String, v: Vec<i64>| {
        fields.push(Field::new(name, DataType::Int64, false));
        columns.push(Arc::new(Int64Array::from(v)));
    };
    int(
        "length".into(),
        episodes.iter().map(|e| e.length as i64).collect(),
    );
    int(
        "data/chunk_index".into(),
        episodes
            .iter()
            .map(|e| v30_chunk_file(e.data_file).0 as i64)
            .collect(),
    );
    int(
        "data/file_index".into(),
        episodes
            .iter()
            .map(|e| v30_chunk_file(e.data_file).1 as i64)
            .collect(),
    );
    int(
        "dataset_from_index".into(),
        episodes.iter().map(|e| e.from_index as i64).collect(),
    );
    int(
        "dataset_to_index".into(),
        episodes
            .iter()
            .map(|e| (e.from_index + e.length) as i64)
            .collect(),
    );
    for key in video_keys {
        let file = |e: &EpisodeMeta| e.videos.get(key).map_or(0, |v| v.0);
        int(
            format!("videos/{key}/chunk_index"),
            episodes
                .iter()
                .map(|e| v30_chunk_file(file(e)).0 as i64)
                .collect(),
        );
        int(
            format!("videos/{key}/file_index"),
            episodes
                .iter()
                .map(|e| v30_chunk_file(file(e)).1 as i64)
                .collect(),
        );
    }
    int("meta/episodes/chunk_index".into(), vec![0; episodes.len()]);
    int("meta/episodes/file_index".into(), vec![0; episodes.len()]);
    for key in video_keys {
        for (name, pick) in [("from_timestamp", 1), ("to_timestamp", 2)] {
            fields.push(Field::new(
                format!("videos/{key}/{name}"),
                DataType::Float64,
                false,
            ));
            columns.push(Arc::new(Float64Array::from(
                episodes
                    .iter()
                    .map(|e| {
                        e.videos
                            .get(key)
                            .map_or(0.0, |v| if pick == 1 { v.1 } else { v.2 })
                    })
                    .collect::<Vec<_>>(),
            )));
        }
    }
    for key in stat_keys {
        for stat in ["min", "max", "mean", "std", "count"] {
            let rows: Vec<Vec<f64>> = episodes
                .iter()
                .map(|e| {
                    e.stats
                        .get(key)
                        .and_then(|s| s.get(stat))
                        .and_then(Value::as_array)
                        .map(|a| a.iter().filter_map(Value::as_f64).collect())
                        .unwrap_or_default()
                })
                .collect();
            fields.push(Field::new(
                format!("stats/{key}/{stat}"),
                DataType::List(Arc::new(Field::new("item", DataType::Float64, true))),
                true,
            ));
            columns.push(f64_list(rows));
        }
    }
    let schema = Arc::new(Schema::new(fields));
    let batch = RecordBatch::try_new(schema.clone(), columns)
        .map_err(|source| ExportError::Arrow { source })?;
    let path = root.join("meta/episodes/chunk-000/file-000.parquet");
    let mut w = Parquet::create(&path, schema)?;
    w.write(&batch)?;
    w.finish()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paths_follow_lerobots_templates() {
        assert_eq!(
            v21_data_file(1001),
            PathBuf::from("data/chunk-001/episode_001001.parquet")
        );
        assert_eq!(
            v21_video_file(3, "observation.images.ego_left"),
            PathBuf::from("videos/chunk-000/observation.images.ego_left/episode_000003.mp4")
        );
        assert_eq!(
            v30_data_file(0),
            PathBuf::from("data/chunk-000/file-000.parquet")
        );
        assert_eq!(
            v30_video_file(1000, "k"),
            PathBuf::from("videos/k/chunk-001/file-000.mp4")
        );
    }
}
