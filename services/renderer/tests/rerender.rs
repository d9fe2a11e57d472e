//! The offline re-render's thread mode (`mate render --workers`): the same episode re-rendered
//! by 1 worker, by 2 workers, and by 2 workers of which one dies holding a lease, gives the same
//! file byte for byte, with a frame for every camera tick of every camera and robot.

use mate_proto::DEFAULT_PERIOD_NANOS as PERIOD_NANOS;
use mate_proto::v1;
use std::path::{Path, PathBuf};

/// A fresh folder.
fn temp_dir(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!(
        "mate-renderer-{tag}-{}-{}",
        std::process::id(),
        mate_mesh::wall_nanos()
    ));
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

/// A short episode of a task scene: its start event and `ticks` world states, as the recorder
/// writes them (`mate_renderer::synthetic`).
fn write_episode(path: &Path, ticks: u64) {
    mate_renderer::synthetic::write_episode(path, "ep-rerender", "bottle-handoff", 5, ticks)
        .expect("episode");
}

const CAMERAS: &str = r#"
fps = 30.0
[[camera]]
name = "head_wide"
mount = "head_camera"
stereo = { width_px = 320, height_px = 240, horizontal_fov_rad = 1.6, baseline_m = 0.08 }

[[camera]]
name = "wrist"
mount = "left_wrist_yaw_link"
xyz_m = [0.05, 0.0, 0.0]
robots = [1]
stereo = { width_px = 160, height_px = 120 }
"#;

#[test]
fn rerender_output_is_the_same_whatever_the_workers() {
    let dir = temp_dir("rerender");
    let input = dir.join("episode.mcap");
    let ticks = 40;
    write_episode(&input, ticks);
    let cameras = mate_renderer::rerender::CamerasFile::from_toml_str(CAMERAS).expect("cameras");
    let appearance: mate_render::Appearance =
        toml::from_str("sky_rgb = [0.2, 0.2, 0.2]\n[colors]\nbottle = [0.0, 1.0, 0.0]\n")
            .expect("appearance");
    // Different chunkings too: the output must depend on neither.
    let runs = [
        ("one", 1, 7, None),
        ("two", 2, 5, None),
        ("two-one-dies", 2, 2, Some((0, 1))),
    ];
    let mut outputs = Vec::new();
    for (name, workers, chunk_frames, kill) in runs {
        let out = dir.join(format!("{name}.mcap"));
        let options = mate_renderer::rerender::RenderOptions {
            workers,
            chunk_frames,
            kill_worker_at_lease: kill,
            ..Default::default()
        };
        let report =
            mate_renderer::rerender::rerender(&input, &cameras, &appearance, &out, &options)
                .expect("render");
        println!("{name}: {report}");
        if kill.is_some() {
            assert!(
                report.leases_reissued >= 1,
                "the dead worker's lease was not re-issued"
            );
        }
        outputs.push((report, std::fs::read(&out).expect("output")));
    }
    // 40 ticks at 30 fps of 50 Hz: 24 camera ticks; head_wide for both robots, wrist for robot 1.
    let camera_ticks =
        mate_renderer::rerender::camera_ticks(&(0..ticks).collect::<Vec<_>>(), PERIOD_NANOS, 30.0);
    assert_eq!(camera_ticks.len(), 24);
    assert_eq!(outputs[0].0.frames, 24 * 3);
    for (report, bytes) in &outputs[1..] {
        assert_eq!(report.frames, outputs[0].0.frames);
        assert!(*bytes == outputs[0].1, "the output depends on the workers");
    }
    // The new channels: frames at every camera tick, each stamped with its tick, and one
    // calibration per stream; the input's world states are all still there.
    let mut frames: std::collections::BTreeMap<String, Vec<u64>> = Default::default();
    let (mut calibrations, mut worlds) = (0, 0);
    let mut distinct = std::collections::BTreeSet::new();
    for m in mcap::MessageStream::new(&outputs[0].1).expect("mcap") {
        let m = m.expect("message");
        match m.channel.schema.as_ref().map(|s| s.name.as_str()) {
            Some("mate.v1.CameraFrame") => {
                let f: v1::CameraFrame = mate_codec::decode_untagged(&m.data).expect("frame");
                assert_eq!(m.log_time, f.tick * PERIOD_NANOS);
                assert_eq!(f.format, "jpeg");
                let (_, w, h) = mate_render::decode_rgb(&f.data).expect("jpeg");
                assert_eq!((w, h), (f.width, f.height));
                distinct.insert(f.data.clone());
                frames
                    .entry(m.channel.topic.clone())
                    .or_default()
                    .push(f.tick);
            }
            Some("mate.v1.CameraCalibration") => calibrations += 1,
            Some("mate.v1.WorldState") => worlds += 1,
            _ => {}
        }
    }
    assert_eq!(worlds, ticks);
    assert_eq!(calibrations, 3);
    assert_eq!(frames.len(), 3, "{:?}", frames.keys());
    for (topic, t) in &frames {
        assert_eq!(t, &camera_ticks, "{topic}");
    }
    assert_eq!(frames["/robot/1/camera/wrist"].len(), 24);
    assert!(
        distinct.len() > 24,
        "the frames do not change with the world"
    );
    let _ = std::fs::remove_dir_all(dir);
}
