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
    std::fs::create_dir_all(&dir).expect("export test");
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
        .expect("export test");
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
    let file = std::fs::File::open(path).expect("export test");
    ParquetRecordBatchReaderBuilder::try_new(file)
        .expect("export test")
        .build()
        .expect("export test")
        .map(|b| b.expect("export test"))
        .collect()
}

fn rows(batch: &RecordBatch, key: &str) -> Vec<Vec<f32>> {
    let list = batch
        .column_by_name(key)
        .expect("export test")
        .as_any()
        .downcast_ref::<FixedSizeListArray>()
        .expect("export test");
    (0..list.len())
        .map(|i| {
            let v = list.value(i);
            v.as_any()
                .downcast_ref::<Float32Array>()
                .expect("export test")
                .values()
                .to_vec()
        })
        .collect()
}

fn ints(batch: &RecordBatch, key: &str) -> Vec<i64> {
    batch
        .column_by_name(key)
        .expect("export test")
        .as_any()
        .downcast_ref::<Int64Array>()
        .expect("export test")
        .values()
        .to_vec()
}

/// The recording's robot states of `robot`, by tick, over all the files given.
fn recorded_states(files: &[PathBuf], robot: u32) -> BTreeMap<u64, v1::RobotState> {
    let mut out = BTreeMap::new();
    for f in files {
        let bytes = std::fs::read(f).expect("export test");
        for m in mcap::MessageStream::new(&bytes).expect("export test") {
            let m = m.expect("export test");
            if m.channel.schema.as_ref().expect("export test").name == "mate.v1.RobotState" {
                let s: v1::RobotState = mate_codec::decode_untagged(&m.data).expect("export test");
                if s.robot_index == robot {
                    out.entry(s.tick).or_insert(s);
                }
            }
        }
    }
    out
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).expect("export test")).expect("export test")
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
    let summary = mate_export::export(std::slice::from_ref(&dir), &out, &options, &mut |_| {})
        .expect("export test");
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
    let episodes_jsonl =
        std::fs::read_to_string(out.join("meta/episodes.jsonl")).expect("export test");
    assert_eq!(episodes_jsonl.lines().count(), 4);
    let tasks = std::fs::read_to_string(out.join("meta/tasks.jsonl")).expect("export test");
    assert!(tasks.contains("take the bottle from your partner"));
    assert_eq!(
        std::fs::read_to_string(out.join("meta/episodes_stats.jsonl"))
            .expect("export test")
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
                    .expect("export test")
                    .to_str()
                    .expect("export test")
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
            .expect("export test")
            .as_any()
            .downcast_ref::<BooleanArray>()
            .expect("export test");
        assert!(done.value(e.frames - 1) && !done.value(0));
    }
    // An existing dataset is refused, and replaced only when asked.
    let again = mate_export::export(std::slice::from_ref(&dir), &out, &options, &mut |_| {});
    assert!(matches!(
        again,
        Err(mate_export::ExportError::Exists { .. })
    ));
    let overwrite = ExportOptions {
        overwrite: true,
        robots: Robots::Focal,
        ..options
    };
    let s = mate_export::export(std::slice::from_ref(&dir), &out, &overwrite, &mut |_| {})
        .expect("export test");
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
        "[[camera]]\nname = \"ego\"\nstereo = { width_px = 160, height_px = 120, horizontal_fov_rad = 1.2, baseline_m = 0.06 }\n",
    )
    .expect("export test");
    let out = dir.join("dataset");
    let options = ExportOptions {
        format: Format::LeRobotV3,
        robots: Robots::All,
        eyes: Eyes::Stereo,
        cameras: Some(cameras),
        ..ExportOptions::default()
    };
    let summary =
        mate_export::export(&files[..3], &out, &options, &mut |_| {}).expect("export test");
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
    assert_eq!(*to.last().expect("export test") as usize, summary.frames);
    for key in &summary.video_keys {
        let video = out.join(format!("videos/{key}/chunk-000/file-000.mp4"));
        assert_eq!(count_frames(&video), summary.frames, "{key}");
    }
    // The images are the offline re-render's, one per tick: the video decodes to them within
    // codec error (PSNR >= 35 dB per frame) for every frame of ep-a's robots.
    let ep_a = mate_export::episode::read_episodes(&files[..1], |_, _| {})
        .remove(0)
        .expect("ep-a reads");
    let rendered = mate_export::video::render_episode(
        &ep_a,
        &(0..ep_a.ticks() as u64 - 1).collect::<Vec<_>>(),
        &mate_renderer::rerender::CamerasFile {
            fps: 50.0,
            ..options.cameras.clone().expect("cameras")
        },
        1,
        &dir.join("render-check"),
    )
    .expect("re-render");
    for (key, right) in [
        ("observation.images.ego_left", false),
        ("observation.images.ego_right", true),
    ] {
        let decoded = decode_rgb(&out.join(format!("videos/{key}/chunk-000/file-000.mp4")));
        let frame_bytes = 160 * 120 * 3;
        let mut offset = 0;
        let mut min_db = f64::INFINITY;
        for e in &summary.episodes {
            if e.episode_id == "ep-a" {
                for t in 0..e.frames {
                    let want = mate_export::video::eye_rgb(
                        rendered.frame(e.robot, "ego", t as u64).unwrap_or_else(|| {
                            panic!("no rendered frame robot {} tick {t}", e.robot)
                        }),
                        right,
                    )
                    .expect("jpeg");
                    let start = (offset + t) * frame_bytes;
                    let got = &decoded[start..start + frame_bytes];
                    let db = psnr(&want, got);
                    assert!(db >= 35.0, "{key} robot {} frame {t}: {db:.1} dB", e.robot);
                    min_db = min_db.min(db);
                }
            }
            offset += e.frames;
        }
        eprintln!("{key}: lowest PSNR {min_db:.1} dB");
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
    String::from_utf8_lossy(&out.stdout)
        .trim()
        .parse()
        .expect("export test")
}

/// Every frame of a video as RGB bytes, decoded by ffmpeg.
fn decode_rgb(video: &Path) -> Vec<u8> {
    let out = std::process::Command::new("ffmpeg")
        .args(["-v", "error", "-i"])
        .arg(video)
        .args(["-f", "rawvideo", "-pix_fmt", "rgb24", "-"])
        .output()
        .expect("ffmpeg (apt-get install ffmpeg)");
    assert!(out.status.success());
    out.stdout
}

/// Peak signal-to-noise ratio of two 8-bit images (dB).
fn psnr(a: &[u8], b: &[u8]) -> f64 {
    let mse: f64 = a
        .iter()
        .zip(b)
        .map(|(x, y)| (f64::from(*x) - f64::from(*y)).powi(2))
        .sum::<f64>()
        / a.len() as f64;
    if mse == 0.0 {
        f64::INFINITY
    } else {
        10.0 * (255.0f64 * 255.0 / mse).log10()
    }
}
