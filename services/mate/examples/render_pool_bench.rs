//! Benchmarks of the renderer pool's two other figures (the per-worker stereo frame rate is
//! `cargo run -p mate-render --example render_bench`):
//!
//! 1. offline re-render, 1 vs 2 workers: a synthetic episode of every scene (its world stepped
//!    `ticks` ticks, bodies shifted each tick so every frame differs), head camera of every
//!    robot at 30 fps, medians of `repeats` runs, ratio 2 workers / 1 worker;
//! 2. motion-to-frame latency on loopback: the mesh (authority, scripted gateways, recorder, one
//!    renderer) on one session, an observer on a second session joined over loopback TCP; for
//!    every frame the observer receives, the time from receiving the tick it shows to receiving
//!    the frame (p50, p90, p99), in a `realtime` episode of `open-floor` (the scripted operators
//!    topple the G1 of the task scenes within seconds).
//!
//! `cargo run -p mate --example render_pool_bench -- [ticks] [repeats]`

#![allow(clippy::unwrap_used, clippy::print_stdout)]

use mate::inproc::{InProcessMesh, MeshPlan};
use mate::orchestrate::{EpisodeRequest, run_episode};
use mate_keyspace::{Key, Keys};
use mate_mesh::MeshConfig;
use mate_proto::v1;
use std::collections::BTreeMap;
use std::path::Path;
use std::time::{Duration, Instant};

fn percentile(values: &mut [f64], p: f64) -> f64 {
    values.sort_by(f64::total_cmp);
    values[((values.len() - 1) as f64 * p).round() as usize]
}

fn write_episode(path: &Path, task: &str, ticks: u64) {
    mate_renderer::synthetic::write_episode(path, &format!("bench-{task}"), task, 1, ticks)
        .unwrap();
}

fn offline(ticks: u64, repeats: usize) {
    let dir = std::env::temp_dir().join(format!("mate-render-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let cameras = mate_renderer::rerender::CamerasFile::from_toml_str(
        "[[camera]]\nname = \"head_rerender\"\nmount = \"head_camera\"\n",
    )
    .unwrap();
    println!(
        "offline re-render, {ticks} ticks, head camera 640x480 stereo at 30 fps, {repeats} repeats"
    );
    for task in mate_scene::scene_names() {
        let input = dir.join(format!("{task}.mcap"));
        write_episode(&input, &task, ticks);
        let mut fps: BTreeMap<usize, Vec<f64>> = BTreeMap::new();
        let mut frames = 0;
        for r in 0..repeats {
            for workers in [1, 2] {
                let out = dir.join(format!("{task}-{workers}-{r}.mcap"));
                let options = mate_renderer::rerender::RenderOptions {
                    workers,
                    ..Default::default()
                };
                let report = mate_renderer::rerender::rerender(
                    &input,
                    &cameras,
                    &Default::default(),
                    &out,
                    &options,
                )
                .unwrap();
                frames = report.frames;
                fps.entry(workers)
                    .or_default()
                    .push(report.frames as f64 / report.wall_secs);
                let _ = std::fs::remove_file(out);
            }
        }
        let one = percentile(fps.get_mut(&1).unwrap(), 0.5);
        let two = percentile(fps.get_mut(&2).unwrap(), 0.5);
        println!(
            "{task:>16}: {frames} frames | 1 worker {one:6.1} frames/s | 2 workers {two:6.1} frames/s | ratio {:.2}",
            two / one
        );
    }
    let _ = std::fs::remove_dir_all(dir);
}

async fn latency(ticks: u64) {
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let mesh_session = MeshConfig::loopback(&[&endpoint], &[])
        .open()
        .await
        .unwrap();
    let observer = MeshConfig::loopback(&[], &[&endpoint])
        .open()
        .await
        .unwrap();
    let out = std::env::temp_dir().join(format!("mate-latency-bench-{}", std::process::id()));
    std::fs::create_dir_all(&out).unwrap();
    let plan = MeshPlan {
        session: "rbench".into(),
        task: "open-floor".into(),
        out_dir: Some(out.clone()),
        gateways: vec![0, 1],
        seed: 1,
        renderers: 1,
        eais: false,
    };
    let mesh = InProcessMesh::start(&mesh_session, &plan);
    let keys = Keys::new("rbench").unwrap();
    let mut frames = mate_mesh::subscribe(&observer, keys.camera_all(), 4096)
        .await
        .unwrap();
    let mut tick_sub = mate_mesh::subscribe(&observer, keys.tick(), 4096)
        .await
        .unwrap();
    tokio::time::sleep(Duration::from_millis(300)).await;
    let request = EpisodeRequest {
        task: String::new(),
        seed: 1,
        ticks,
        mode: v1::TickMode::Realtime,
        gateways: 2,
        wait_manifest: false,
        tags: Vec::new(),
    };
    let episode = tokio::spawn({
        let s = mesh_session.clone();
        let keys = keys.clone();
        async move { run_episode(&s, &keys, &request).await }
    });
    let mut tick_at: BTreeMap<u64, Instant> = BTreeMap::new();
    let mut latency_ms = Vec::new();
    let mut per_robot: BTreeMap<u32, usize> = BTreeMap::new();
    let start = Instant::now();
    while !episode.is_finished() {
        tokio::select! {
            Some(s) = tick_sub.rx.recv() => {
                let tick: v1::Tick = s.decode().unwrap();
                tick_at.entry(tick.seq).or_insert_with(Instant::now);
            }
            Some(s) = frames.rx.recv() => {
                let now = Instant::now();
                let Ok(parsed) = mate_keyspace::parse(&s.key) else { continue };
                let Key::Camera(robot, _) = parsed.key else { continue };
                let frame: v1::CameraFrame = s.decode().unwrap();
                *per_robot.entry(robot).or_default() += 1;
                if let Some(t) = tick_at.get(&frame.tick) {
                    latency_ms.push((now - *t).as_secs_f64() * 1e3);
                }
            }
            _ = tokio::time::sleep(Duration::from_millis(50)) => {}
        }
    }
    let wall = start.elapsed().as_secs_f64();
    episode.await.unwrap().unwrap();
    mesh.stop().await.unwrap();
    let _ = std::fs::remove_dir_all(out);
    let n = latency_ms.len();
    println!(
        "motion-to-frame (tick received -> its frame received, loopback, realtime, 2 robots): p50 {:.1} ms, p90 {:.1} ms, p99 {:.1} ms over {n} frames; frames/s per robot {:?} over {wall:.1} s",
        percentile(&mut latency_ms, 0.5),
        percentile(&mut latency_ms, 0.9),
        percentile(&mut latency_ms, 0.99),
        per_robot
            .iter()
            .map(|(r, c)| (*r, (*c as f64 / wall * 10.0).round() / 10.0))
            .collect::<Vec<_>>()
    );
}

fn main() {
    let mut args = std::env::args().skip(1);
    let ticks: u64 = args.next().and_then(|a| a.parse().ok()).unwrap_or(250);
    let repeats: usize = args.next().and_then(|a| a.parse().ok()).unwrap_or(3);
    offline(ticks, repeats);
    let runtime = tokio::runtime::Runtime::new().unwrap();
    runtime.block_on(latency(ticks.max(250)));
}
