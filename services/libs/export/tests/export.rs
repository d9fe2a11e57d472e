//! Exports written episodes (the recorder's file format, a real world stepped) and reads the
//! dataset back: every frame's state and action equal the recording's (as f32), a resumed
//! episode's two files are one episode, an incomplete one is skipped and listed, an existing
//! dataset is refused, and the images are the re-render's, one per tick, in MP4 files whose
//! frame counts equal the parquet rows.

use arrow_array::{Array, BooleanArray, FixedSizeListArray, Float32Array, Int64Array, RecordBatch};
use mate_export::{ExportOptions, Eyes, Format, Robots};
use mate_proto::v1;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

const TICKS: u64 = 24;

fn temp_dir(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("mate-export-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// ep-a whole, ep-b in two files, ep-gap with tick 10 missing.
fn episodes(dir: &Path) -> Vec<PathBuf> {
    let w = |name: &str, id: &str, seed, written, skip| {
        let path = dir.join(name);
        mate_export::fixture::write_episode(
            &path,
            id,
            "bottle-handoff",
            seed,
            TICKS,
            written,
            skip,
        )
        .unwrap();
        path
    };
    vec![
        w("ep-a.mcap", "ep-a", 1, 0..TICKS, None),
        w("ep-b.mcap", "ep-b", 2, 0..14, None),
        w("ep-b.r1.mcap", "ep-b", 2, 10..TICKS, None),
        w("ep-gap.mcap", "ep-gap", 3, 0..TICKS, Some(10)),
    ]
}

fn read_parquet(path: &Path) -> Vec<RecordBatch> {
    let file = std::fs::File::open(path).unwrap();
    ParquetRecordBatchReaderBuilder::try_new(file)
        .unwrap()
        .build()
        .unwrap()
        .map(|b| b.unwrap())
        .collect()
}

fn rows(batch: &RecordBatch, key: &str) -> Vec<Vec<f32>> {
    let list = batch
        .column_by_name(key)
        .unwrap()
        .as_any()
        .downcast_ref::<FixedSizeListArray>()
        .unwrap();
    (0..list.len())
        .map(|i| {
            let v = list.value(i);
            v.as_any()
                .downcast_ref::<Float32Array>()
                .unwrap()
                .values()
                .to_vec()
        })
        .collect()
}

fn ints(batch: &RecordBatch, key: &str) -> Vec<i64> {
    batch
        .column_by_name(key)
        .unwrap()
        .as_any()
        .downcast_ref::<Int64Array>()
        .unwrap()
        .values()
        .to_vec()
}

/// The recording's robot states of `robot`, by tick, over all the files given.
fn recorded_states(files: &[PathBuf], robot: u32) -> BTreeMap<u64, v1::RobotState> {
    let mut out = BTreeMap::new();
    for f in files {
        let bytes = std::fs::read(f).unwrap();
        for m in mcap::MessageStream::new(&bytes).unwrap() {
            let m = m.unwrap();
            if m.channel.schema.as_ref().unwrap().name == "mate.v1.RobotState" {
                let s: v1::RobotState = mate_codec::decode_untagged(&m.data).unwrap();
                if s.robot_index == robot {
                    out.entry(s.tick).or_insert(s);
                }
            }
        }
    }
    out
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

#[test]
fn v21_export_equals_the_recording_and_skips_the_incomplete_episode() {
    let dir = temp_dir("v21");
    let files = episodes(&dir);
    let out = dir.join("dataset");
    let options = ExportOptions {
        format: Format::LeRobotV21,
        robots: Robots::All,
        eyes: Eyes::None,
        instructions: BTreeMap::from([(
            ("bottle-handoff".to_owned(), "focal".to_owned()),
            "take the bottle from your partner".to_owned(),
        )]),
        ..ExportOptions::default()
    };
    let summary = mate_export::export(&[dir.clone()], &out, &options, &mut |_| {}).unwrap();
    // Two joint episodes with two robots each; ep-gap is listed, not written.
    assert_eq!(summary.episodes.len(), 4, "{summary:?}");
    assert_eq!(summary.skipped.len(), 1);
    assert_eq!(summary.skipped[0].episode, "ep-gap");
    assert!(
        summary.skipped[0].reason.contains("incomplete"),
        "{}",
        summary.skipped[0].reason
    );
    assert_eq!(summary.frames, 4 * (TICKS as usize - 1));
    let info = json(&out.join("meta/info.json"));
    assert_eq!(info["codebase_version"], "v2.1");
    assert_eq!(info["total_episodes"], 4);
    assert_eq!(
        info["features"]["observation.state"]["shape"],
        serde_json::json!([46])
    );
    assert_eq!(info["features"]["action"]["shape"], serde_json::json!([78]));
    assert_eq!(
        info["features"]["observation.state_psi0"]["shape"],
        serde_json::json!([43])
    );
    assert!(info["features"]["partner.object_positions"].is_object());
    let episodes_jsonl = std::fs::read_to_string(out.join("meta/episodes.jsonl")).unwrap();
    assert_eq!(episodes_jsonl.lines().count(), 4);
    let tasks = std::fs::read_to_string(out.join("meta/tasks.jsonl")).unwrap();
    assert!(tasks.contains("take the bottle from your partner"));
    assert_eq!(
        std::fs::read_to_string(out.join("meta/episodes_stats.jsonl"))
            .unwrap()
            .lines()
            .count(),
        4
    );
    assert!(out.join("meta/modality.json").exists());
    assert!(out.join("meta/eais.json").exists());

    let mut index = 0i64;
    for e in &summary.episodes {
        let path = out.join(format!(
            "data/chunk-000/episode_{:06}.parquet",
            e.episode_index
        ));
        let batches = read_parquet(&path);
        assert_eq!(batches.len(), 1);
        let b = &batches[0];
        assert_eq!(b.num_rows(), e.frames);
        let recorded_files: Vec<PathBuf> = files
            .iter()
            .filter(|f| {
                f.file_name()
                    .unwrap()
                    .to_str()
                    .unwrap()
                    .starts_with(&e.episode_id)
            })
            .cloned()
            .collect();
        let recorded = recorded_states(&recorded_files, e.robot);
        let state = rows(b, "observation.state");
        let action = rows(b, "action");
        let state43 = rows(b, "observation.state_psi0");
        let status = ints(b, "command_status");
        for t in 0..e.frames {
            let want =
                mate_export::trajectory::state46_of(&recorded[&(t as u64)]).map(|v| v as f32);
            assert_eq!(
                state[t],
                want.to_vec(),
                "{} robot {} frame {t}",
                e.episode_id,
                e.robot
            );
            assert_eq!(state43[t], want[..43].to_vec());
            let next = &recorded[&(t as u64 + 1)];
            let want = mate_export::trajectory::action78_of(next.applied_command.as_ref())
                .map(|v| v as f32);
            assert_eq!(action[t], want.to_vec());
            assert_eq!(status[t], i64::from(next.command_status));
        }
        assert_eq!(
            ints(b, "frame_index"),
            (0..e.frames as i64).collect::<Vec<_>>()
        );
        assert_eq!(ints(b, "index")[0], index);
        index += e.frames as i64;
        let done = b
            .column_by_name("next.done")
            .unwrap()
            .as_any()
            .downcast_ref::<BooleanArray>()
            .unwrap();
        assert!(done.value(e.frames - 1) && !done.value(0));
    }
    // An existing dataset is refused, and replaced only when asked.
    let again = mate_export::export(&[dir.clone()], &out, &options, &mut |_| {});
    assert!(matches!(
        again,
        Err(mate_export::ExportError::Exists { .. })
    ));
    let overwrite = ExportOptions {
        overwrite: true,
        robots: Robots::Focal,
        ..options
    };
    let s = mate_export::export(&[dir.clone()], &out, &overwrite, &mut |_| {}).unwrap();
    assert_eq!(s.episodes.len(), 2);
    assert!(s.episodes.iter().all(|e| e.role == "focal"));
    assert_eq!(json(&out.join("meta/info.json"))["total_episodes"], 2);
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn v3_export_packs_episodes_with_offsets_and_videos_have_one_frame_per_row() {
    let dir = temp_dir("v3");
    let files = episodes(&dir);
    let cameras = mate_renderer::rerender::CamerasFile::from_toml_str(
        "[[camera]]\nname = \"ego\"\nstereo = { width_px = 64, height_px = 48, horizontal_fov_rad = 1.2, baseline_m = 0.06 }\n",
    )
    .unwrap();
    let out = dir.join("dataset");
    let options = ExportOptions {
        format: Format::LeRobotV3,
        robots: Robots::All,
        eyes: Eyes::Stereo,
        cameras: Some(cameras),
        ..ExportOptions::default()
    };
    let summary = mate_export::export(&files[..3], &out, &options, &mut |_| {}).unwrap();
    assert_eq!(summary.episodes.len(), 4, "{summary:?}");
    assert_eq!(
        summary.video_keys,
        vec![
            "observation.images.ego_left",
            "observation.images.ego_right"
        ]
    );
    let info = json(&out.join("meta/info.json"));
    assert_eq!(info["codebase_version"], "v3.0");
    assert!(out.join("meta/tasks.parquet").exists());
    assert!(out.join("meta/stats.json").exists());
    let data = read_parquet(&out.join("data/chunk-000/file-000.parquet"));
    let total: usize = data.iter().map(RecordBatch::num_rows).sum();
    assert_eq!(total, summary.frames);
    let eps = read_parquet(&out.join("meta/episodes/chunk-000/file-000.parquet"));
    let from = ints(&eps[0], "dataset_from_index");
    let to = ints(&eps[0], "dataset_to_index");
    assert_eq!(from[0], 0);
    assert_eq!(*to.last().unwrap() as usize, summary.frames);
    for key in &summary.video_keys {
        let video = out.join(format!("videos/{key}/chunk-000/file-000.mp4"));
        assert_eq!(count_frames(&video), summary.frames, "{key}");
    }
    let _ = std::fs::remove_dir_all(dir);
}

/// Frames of a video as ffprobe counts them by decoding.
fn count_frames(video: &Path) -> usize {
    let out = std::process::Command::new("ffprobe")
        .args([
            "-v",
            "error",
            "-count_frames",
            "-select_streams",
            "v:0",
            "-show_entries",
            "stream=nb_read_frames",
            "-of",
            "csv=p=0",
        ])
        .arg(video)
        .output()
        .expect("ffprobe (apt-get install ffmpeg)");
    String::from_utf8_lossy(&out.stdout).trim().parse().unwrap()
}
