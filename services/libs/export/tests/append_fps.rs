//! `--append` and `--fps` below the tick rate, stated as contracts:
//!
//! - export(A) then append(B) == export(A + B): the same `meta/info.json`, tasks, episode
//!   metadata, `meta/mate_episodes.jsonl` and data rows, statistics equal to rounding; what
//!   differs by design (v3.0 file numbers, EAIS batches, split ranges) is checked for what it
//!   must be instead (docs/decisions/0031-export-append-and-fps.md);
//! - an episode already in the dataset is skipped and listed; another format, fps or feature
//!   set is refused with what differs;
//! - at 25 fps of 50 Hz ticks frame `j` is tick `2j`: its state, the action applied at it, and
//!   the image rendered at it.

use arrow_array::{Array, FixedSizeListArray, Float32Array, Int64Array, RecordBatch};
use mate_export::{ExportError, ExportOptions, Eyes, Format, Robots, Split};
use mate_proto::v1;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

const TICKS: u64 = 24;

fn temp_dir(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("mate-export-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("test dir");
    dir
}

fn write(dir: &Path, name: &str, id: &str, seed: u64, written: std::ops::Range<u64>) -> PathBuf {
    let path = dir.join(name);
    mate_export::fixture::write_episode(&path, id, "bottle-handoff", seed, TICKS, written, None)
        .expect("fixture");
    path
}

/// ep-a whole, ep-b in two files (batch A), ep-c whole (batch B).
fn batches(dir: &Path) -> (Vec<PathBuf>, Vec<PathBuf>) {
    let a = vec![
        write(dir, "ep-a.mcap", "ep-a", 1, 0..TICKS),
        write(dir, "ep-b.mcap", "ep-b", 2, 0..14),
        write(dir, "ep-b.r1.mcap", "ep-b", 2, 10..TICKS),
    ];
    let b = vec![write(dir, "ep-c.mcap", "ep-c", 3, 0..TICKS)];
    (a, b)
}

fn export(
    inputs: &[PathBuf],
    out: &Path,
    options: &ExportOptions,
) -> Result<mate_export::ExportSummary, ExportError> {
    mate_export::export(inputs, out, options, &mut |_| {})
}

fn json(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).expect("read")).expect("json")
}

fn jsonl(path: &Path) -> Vec<Value> {
    std::fs::read_to_string(path)
        .expect("read")
        .lines()
        .map(|l| serde_json::from_str(l).expect("json line"))
        .collect()
}

fn read_parquet(path: &Path) -> Vec<RecordBatch> {
    let file = std::fs::File::open(path).expect("parquet");
    ParquetRecordBatchReaderBuilder::try_new(file)
        .expect("parquet")
        .build()
        .expect("parquet")
        .map(|b| b.expect("parquet"))
        .collect()
}

/// Every number of two JSON values equal to 1e-9 relative, everything else exactly.
fn assert_close(a: &Value, b: &Value, at: &str) {
    match (a, b) {
        (Value::Number(x), Value::Number(y)) => {
            let (x, y) = (x.as_f64().expect("f64"), y.as_f64().expect("f64"));
            assert!(
                (x - y).abs() <= 1e-9 * x.abs().max(y.abs()).max(1.0),
                "{at}: {x} != {y}"
            );
        }
        (Value::Array(x), Value::Array(y)) => {
            assert_eq!(x.len(), y.len(), "{at}");
            for (i, (x, y)) in x.iter().zip(y).enumerate() {
                assert_close(x, y, &format!("{at}[{i}]"));
            }
        }
        (Value::Object(x), Value::Object(y)) => {
            assert_eq!(
                x.keys().collect::<Vec<_>>(),
                y.keys().collect::<Vec<_>>(),
                "{at}"
            );
            for (k, v) in x {
                assert_close(v, &y[k], &format!("{at}.{k}"));
            }
        }
        _ => assert_eq!(a, b, "{at}"),
    }
}

fn options(format: Format) -> ExportOptions {
    ExportOptions {
        format,
        robots: Robots::All,
        eyes: Eyes::None,
        eais: false,
        // One split: a single export orders episodes by split, an append after the old ones.
        split: Split {
            train: 100,
            val: 0,
            test: 0,
        },
        ..ExportOptions::default()
    }
}

#[test]
fn v21_export_then_append_equals_one_export_of_both() {
    let dir = temp_dir("append-v21");
    let (a, b) = batches(&dir);
    let both: Vec<PathBuf> = a.iter().chain(&b).cloned().collect();
    let options = options(Format::LeRobotV21);
    let one = dir.join("one");
    export(&both, &one, &options).expect("one export");
    let two = dir.join("two");
    export(&a, &two, &options).expect("first batch");
    let append = ExportOptions {
        append: true,
        ..options.clone()
    };
    // ep-a again is listed as skipped; ep-c is added.
    let inputs: Vec<PathBuf> = b.iter().chain(&a[..1]).cloned().collect();
    let s = export(&inputs, &two, &append).expect("append");
    assert_eq!(s.appended_to, 4);
    assert_eq!(s.episodes.len(), 2, "{s:?}");
    assert!(s.episodes.iter().all(|e| e.episode_id == "ep-c"));
    assert_eq!(s.episodes[0].episode_index, 4);
    assert_eq!(s.skipped.len(), 1);
    assert_eq!(s.skipped[0].episode, "ep-a");
    assert!(
        s.skipped[0].reason.contains("already in the dataset"),
        "{}",
        s.skipped[0].reason
    );

    for f in [
        "meta/info.json",
        "meta/tasks.jsonl",
        "meta/episodes.jsonl",
        "meta/mate_episodes.jsonl",
        "meta/modality.json",
    ] {
        assert_eq!(
            std::fs::read_to_string(one.join(f)).expect("one"),
            std::fs::read_to_string(two.join(f)).expect("two"),
            "{f}"
        );
    }
    let stats_one = jsonl(&one.join("meta/episodes_stats.jsonl"));
    let stats_two = jsonl(&two.join("meta/episodes_stats.jsonl"));
    assert_close(
        &Value::Array(stats_one),
        &Value::Array(stats_two),
        "episodes_stats",
    );
    for e in 0..6 {
        let f = format!("data/chunk-000/episode_{e:06}.parquet");
        assert_eq!(
            read_parquet(&one.join(&f)),
            read_parquet(&two.join(&f)),
            "{f}"
        );
    }
    assert!(!dir.join("two.partial").exists());
    let _ = std::fs::remove_dir_all(dir);
}

fn ints(batch: &RecordBatch, key: &str) -> Vec<i64> {
    batch
        .column_by_name(key)
        .unwrap_or_else(|| panic!("no {key}"))
        .as_any()
        .downcast_ref::<Int64Array>()
        .expect("int64")
        .values()
        .to_vec()
}

/// Rows of every data file, in file order, without the columns named in `except`.
fn data_rows(root: &Path, except: &[&str]) -> Vec<RecordBatch> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(root.join("data/chunk-000"))
        .expect("data")
        .map(|e| e.expect("data").path())
        .collect();
    files.sort();
    files
        .iter()
        .flat_map(|f| read_parquet(f))
        .map(|b| {
            let keep: Vec<usize> = (0..b.num_columns())
                .filter(|i| !except.contains(&b.schema().field(*i).name().as_str()))
                .collect();
            b.project(&keep).expect("project")
        })
        .collect()
}

#[test]
fn v3_append_continues_indices_merges_stats_and_adds_an_eais_batch() {
    let dir = temp_dir("append-v3");
    let (a, b) = batches(&dir);
    let both: Vec<PathBuf> = a.iter().chain(&b).cloned().collect();
    let options = ExportOptions {
        eais: true,
        ..options(Format::LeRobotV3)
    };
    let one = dir.join("one");
    export(&both, &one, &options).expect("one export");
    let two = dir.join("two");
    export(&a, &two, &options).expect("first batch");
    let append = ExportOptions {
        append: true,
        ..options.clone()
    };
    export(&b, &two, &append).expect("append");

    let info_one = json(&one.join("meta/info.json"));
    let info_two = json(&two.join("meta/info.json"));
    assert_eq!(info_one, info_two);
    assert_eq!(info_two["total_episodes"], 6);
    // Same tasks and rows; the EAIS columns of ep-c come from its own batch's plan.
    let eais = ["eais.weight", "eais.multiplicity"];
    let rows_one = data_rows(&one, &eais);
    let rows_two = data_rows(&two, &eais);
    assert_eq!(table_text(&rows_one), table_text(&rows_two));
    // The new episodes went into a new data file; offsets continue.
    let eps = read_parquet(&two.join("meta/episodes/chunk-000/file-000.parquet"));
    assert_eq!(ints(&eps[0], "episode_index"), (0..6).collect::<Vec<_>>());
    assert_eq!(ints(&eps[0], "data/file_index"), vec![0, 0, 0, 0, 1, 1]);
    let from = ints(&eps[0], "dataset_from_index");
    let to = ints(&eps[0], "dataset_to_index");
    assert_eq!(from[0], 0);
    for i in 1..6 {
        assert_eq!(from[i], to[i - 1]);
    }
    let eps_one = read_parquet(&one.join("meta/episodes/chunk-000/file-000.parquet"));
    assert_eq!(ints(&eps_one[0], "dataset_to_index"), to);
    // Dataset statistics by combined moments equal the one export's to rounding, but for the
    // EAIS columns (another plan for ep-c).
    let mut stats_one = json(&one.join("meta/stats.json"));
    let mut stats_two = json(&two.join("meta/stats.json"));
    for k in eais {
        stats_one.as_object_mut().expect("stats").remove(k);
        stats_two.as_object_mut().expect("stats").remove(k);
    }
    assert_close(&stats_one, &stats_two, "stats.json");
    // meta/eais.json: every episode, indices of the dataset, two batches.
    let plan = json(&two.join("meta/eais.json"));
    let batches = plan["batches"].as_array().expect("batches");
    assert_eq!(batches.len(), 2);
    assert_eq!(batches[0]["episodes"], "0:4");
    assert_eq!(batches[1]["episodes"], "4:6");
    let entries = plan["episodes"].as_array().expect("episodes");
    assert_eq!(entries.len(), 6);
    for (i, e) in entries.iter().enumerate() {
        assert_eq!(e["episode_index"], i);
        assert_eq!(e["dataset_from_index"], from[i]);
    }
    assert_eq!(entries[4]["episode_id"], "ep-c");
    let _ = std::fs::remove_dir_all(dir);
}

fn table_text(batches: &[RecordBatch]) -> Vec<Vec<String>> {
    // Rows as text per column: equal datasets give equal tables whatever the batch sizes.
    let mut out = Vec::new();
    for b in batches {
        for row in 0..b.num_rows() {
            out.push(
                (0..b.num_columns())
                    .map(|c| format!("{:?}", b.column(c).slice(row, 1)))
                    .collect(),
            );
        }
    }
    out
}

#[test]
fn append_refuses_another_format_fps_or_features_and_splits_keep_their_episodes() {
    let dir = temp_dir("append-refuse");
    let (a, b) = batches(&dir);
    let out = dir.join("dataset");
    let base = ExportOptions {
        eais: true,
        ..options(Format::LeRobotV21)
    };
    export(&a, &out, &base).expect("first batch");
    let info_before = std::fs::read_to_string(out.join("meta/info.json")).expect("info");
    let refused = |o: ExportOptions, want: &str| {
        let err = export(&b, &out, &o).expect_err("refused");
        let text = mate_export::video_error_chain(&err);
        assert!(matches!(err, ExportError::Append { .. }), "{text}");
        assert!(text.contains(want), "{text}");
    };
    let append = ExportOptions {
        append: true,
        ..base.clone()
    };
    refused(
        ExportOptions {
            format: Format::LeRobotV3,
            ..append.clone()
        },
        "v2.1",
    );
    refused(
        ExportOptions {
            fps: Some(25),
            ..append.clone()
        },
        "50 fps",
    );
    refused(
        ExportOptions {
            eais: false,
            ..append.clone()
        },
        "eais.multiplicity",
    );
    assert_eq!(
        std::fs::read_to_string(out.join("meta/info.json")).expect("info"),
        info_before
    );
    // Without --append the dataset is refused as before.
    assert!(matches!(
        export(&b, &out, &base),
        Err(ExportError::Exists { .. })
    ));
    // Splits: the old episodes keep theirs; each split lists its episode ranges.
    let split = ExportOptions {
        split: Split {
            train: 50,
            val: 50,
            test: 0,
        },
        ..append
    };
    let before = jsonl(&out.join("meta/mate_episodes.jsonl"));
    let s = export(&b, &out, &split).expect("append");
    let after = jsonl(&out.join("meta/mate_episodes.jsonl"));
    assert_eq!(&after[..before.len()], &before[..]);
    let info = json(&out.join("meta/info.json"));
    let mut covered = Vec::new();
    for (_, ranges) in info["splits"].as_object().expect("splits") {
        for r in ranges.as_str().expect("ranges").split(',') {
            let (x, y) = r.split_once(':').expect("a:b");
            covered.extend(x.parse::<usize>().expect("a")..y.parse::<usize>().expect("b"));
        }
    }
    covered.sort();
    assert_eq!(covered, (0..4 + s.episodes.len()).collect::<Vec<_>>());
    let _ = std::fs::remove_dir_all(dir);
}

fn rows(batch: &RecordBatch, key: &str) -> Vec<Vec<f32>> {
    let list = batch
        .column_by_name(key)
        .expect("column")
        .as_any()
        .downcast_ref::<FixedSizeListArray>()
        .expect("list");
    (0..list.len())
        .map(|i| {
            list.value(i)
                .as_any()
                .downcast_ref::<Float32Array>()
                .expect("f32")
                .values()
                .to_vec()
        })
        .collect()
}

fn recorded_states(file: &Path, robot: u32) -> BTreeMap<u64, v1::RobotState> {
    let bytes = std::fs::read(file).expect("mcap");
    let mut out = BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).expect("mcap") {
        let m = m.expect("mcap");
        if m.channel.schema.as_ref().expect("schema").name == "mate.v1.RobotState" {
            let s: v1::RobotState = mate_codec::decode_untagged(&m.data).expect("state");
            if s.robot_index == robot {
                out.insert(s.tick, s);
            }
        }
    }
    out
}

#[test]
fn at_25_fps_frame_j_is_tick_2j_and_fps_that_do_not_divide_are_refused() {
    let dir = temp_dir("fps");
    let file = write(&dir, "ep-a.mcap", "ep-a", 1, 0..TICKS);
    let cameras = mate_renderer::rerender::CamerasFile::from_toml_str(
        "[[camera]]\nname = \"ego\"\nstereo = { width_px = 160, height_px = 120, horizontal_fov_rad = 1.2, baseline_m = 0.06 }\n",
    )
    .expect("cameras");
    let out = dir.join("dataset");
    let options = ExportOptions {
        format: Format::LeRobotV21,
        robots: Robots::Focal,
        eyes: Eyes::Left,
        cameras: Some(cameras.clone()),
        fps: Some(25),
        ..ExportOptions::default()
    };
    let s = export(std::slice::from_ref(&file), &out, &options).expect("export at 25 fps");
    let frames = (TICKS as usize - 1).div_ceil(2);
    assert_eq!(s.frames, frames);
    assert_eq!(s.fps, 25);
    let info = json(&out.join("meta/info.json"));
    assert_eq!(info["fps"], 25);
    assert_eq!(
        info["features"]["observation.images.ego_left"]["info"]["video.fps"],
        25
    );
    let e = &s.episodes[0];
    let b = &read_parquet(&out.join("data/chunk-000/episode_000000.parquet"))[0];
    assert_eq!(b.num_rows(), frames);
    let recorded = recorded_states(&file, e.robot);
    let state = rows(b, "observation.state");
    let action = rows(b, "action");
    for j in 0..frames {
        let tick = 2 * j as u64;
        let want = mate_export::trajectory::state46_of(&recorded[&tick]).map(|v| v as f32);
        assert_eq!(state[j], want.to_vec(), "frame {j}");
        let next = &recorded[&(tick + 1)];
        let want =
            mate_export::trajectory::action78_of(next.applied_command.as_ref()).map(|v| v as f32);
        assert_eq!(action[j], want.to_vec(), "frame {j}");
    }
    let timestamps = b
        .column_by_name("timestamp")
        .expect("timestamp")
        .as_any()
        .downcast_ref::<Float32Array>()
        .expect("f32")
        .values()
        .to_vec();
    assert_eq!(timestamps[1], 0.04);
    assert_eq!(
        ints(b, "frame_index"),
        (0..frames as i64).collect::<Vec<_>>()
    );
    // The video's frame j is the render of tick 2j (rendered with every tick, to show that
    // rendering only the kept ticks changes no image).
    let video = out.join("videos/chunk-000/observation.images.ego_left/episode_000000.mp4");
    let decoded = std::process::Command::new("ffmpeg")
        .args(["-v", "error", "-i"])
        .arg(&video)
        .args(["-f", "rawvideo", "-pix_fmt", "rgb24", "-"])
        .output()
        .expect("ffmpeg (apt-get install ffmpeg)")
        .stdout;
    let frame_bytes = 160 * 120 * 3;
    assert_eq!(decoded.len(), frames * frame_bytes);
    let episode = mate_export::episode::read_episodes(std::slice::from_ref(&file), |_, _| {})
        .remove(0)
        .expect("episode");
    let all: Vec<u64> = (0..TICKS - 1).collect();
    let rendered =
        mate_export::video::render_episode(&episode, &all, &cameras, 1, &dir.join("render-check"))
            .expect("render");
    for j in 0..frames {
        let want = mate_export::video::eye_rgb(
            rendered.frame(e.robot, "ego", 2 * j as u64).expect("frame"),
            false,
        )
        .expect("jpeg");
        let got = &decoded[j * frame_bytes..(j + 1) * frame_bytes];
        let mse: f64 = want
            .iter()
            .zip(got)
            .map(|(x, y)| (f64::from(*x) - f64::from(*y)).powi(2))
            .sum::<f64>()
            / want.len() as f64;
        let db = 10.0 * (255.0f64 * 255.0 / mse.max(1e-12)).log10();
        assert!(db >= 35.0, "frame {j}: {db:.1} dB");
    }
    // 30 fps does not divide 50 Hz: refused with the valid choices.
    let err = export(
        std::slice::from_ref(&file),
        &dir.join("thirty"),
        &ExportOptions {
            fps: Some(30),
            eyes: Eyes::None,
            ..options
        },
    )
    .expect_err("30 fps refused");
    let text = mate_export::video_error_chain(&err);
    assert!(matches!(err, ExportError::Fps(_)), "{text}");
    assert!(
        text.contains("valid --fps: [50, 25, 10, 5, 2, 1]"),
        "{text}"
    );
    let _ = std::fs::remove_dir_all(dir);
}
