//! Offline re-render leases over Zenoh, every renderer its own `mate renderer` process on
//! loopback. Contract: for one episode, cameras file and chunking, `mate render --pool` through
//! one renderer process == through two == the thread mode (`--workers`), byte for byte; and
//! SIGKILL of one of two renderers while it holds leases re-issues them (the report counts at
//! least one re-issue, where an undisturbed run counts none) with the output still identical.
//! A lease that does not validate gets an error reply and the worker keeps serving.

mod common;

use common::{MATE, Procs, endpoint, spawn, temp_dir};
use mate_keyspace::{Keys, Role};
use mate_proto::v1;
use std::path::Path;
use std::process::Command;
use std::time::Duration;

const CAMERAS: &str = r#"
fps = 30.0
[[camera]]
name = "head_small"
mount = "head_camera"
stereo = { width_px = 160, height_px = 120, horizontal_fov_rad = 1.6, baseline_m = 0.08 }

[[camera]]
name = "wrist"
mount = "left_wrist_yaw_link"
xyz_m = [0.05, 0.0, 0.0]
robots = [1]
stereo = { width_px = 96, height_px = 72 }
"#;

const APPEARANCE: &str = "sky_rgb = [0.2, 0.2, 0.2]\n[colors]\nbottle = [0.0, 1.0, 0.0]\n";

/// 60 ticks: 36 camera ticks, 3 frames each (head of both robots, wrist of robot 1).
const TICKS: u64 = 60;
const FRAMES: u64 = 36 * 3;
/// 27 chunks, so that a job is still running after two of them.
const CHUNK_FRAMES: usize = 4;
const CHUNKS: u64 = FRAMES.div_ceil(CHUNK_FRAMES as u64);

/// The episode, its cameras and appearance files, and the thread mode's output.
fn prepare(dir: &Path) -> Vec<u8> {
    mate_renderer::synthetic::write_episode(
        &dir.join("episode.mcap"),
        "ep-lease",
        "bottle-handoff",
        5,
        TICKS,
    )
    .expect("episode");
    std::fs::write(dir.join("cameras.toml"), CAMERAS).expect("cameras");
    std::fs::write(dir.join("appearance.toml"), APPEARANCE).expect("appearance");
    let cameras = mate_renderer::rerender::CamerasFile::from_toml_str(CAMERAS).expect("cameras");
    let appearance: mate_render::Appearance = toml::from_str(APPEARANCE).expect("appearance");
    let out = dir.join("threads.mcap");
    let options = mate_renderer::rerender::RenderOptions {
        workers: 1,
        chunk_frames: CHUNK_FRAMES,
        ..Default::default()
    };
    let report = mate_renderer::rerender::rerender(
        &dir.join("episode.mcap"),
        &cameras,
        &appearance,
        &out,
        &options,
    )
    .expect("thread render");
    assert_eq!(report.frames, FRAMES);
    std::fs::read(out).expect("output")
}

fn renderer(session: &str, ep: &str, id: &str) -> std::process::Child {
    spawn(&[
        "renderer",
        "--session",
        session,
        "--connect",
        ep,
        "--id",
        id,
    ])
}

/// `mate render --pool` as its own process; returns its report line.
fn render_pool(dir: &Path, session: &str, ep: &str, out: &str, min_workers: usize) -> String {
    let output = Command::new(MATE)
        .args(["render"])
        .arg(dir.join("episode.mcap"))
        .arg("--cameras")
        .arg(dir.join("cameras.toml"))
        .arg("--appearance")
        .arg(dir.join("appearance.toml"))
        .arg("--out")
        .arg(dir.join(out))
        .args([
            "--chunk-frames",
            &CHUNK_FRAMES.to_string(),
            "--pool",
            "--min-workers",
            &min_workers.to_string(),
            "--session",
            session,
            "--connect",
            ep,
        ])
        .env("MATE_LOG", "warn")
        .output()
        .expect("mate render");
    let stdout = String::from_utf8_lossy(&output.stdout).into_owned();
    assert!(
        output.status.success(),
        "mate render --pool failed: {stdout}{}",
        String::from_utf8_lossy(&output.stderr)
    );
    println!("{stdout}");
    stdout
}

#[test]
fn pool_output_is_the_thread_modes_through_one_or_two_renderers() {
    let (ep, dir) = (endpoint(), temp_dir("lease"));
    let session = "lease";
    let reference = prepare(&dir);
    let mut procs = Procs(vec![spawn(&["router", "--listen", &ep])]);
    std::thread::sleep(Duration::from_millis(300));
    procs.0.push(renderer(session, &ep, "lease-a"));
    let one = render_pool(&dir, session, &ep, "one.mcap", 1);
    assert!(
        one.contains(&format!("{FRAMES} frames")) && one.contains("by 1 workers"),
        "{one}"
    );
    procs.0.push(renderer(session, &ep, "lease-b"));
    let two = render_pool(&dir, session, &ep, "two.mcap", 2);
    // Both workers had leases from the start (two each in flight); none failed.
    assert!(
        two.contains("by 2 workers") && two.contains("(0 re-issued)"),
        "{two}"
    );
    assert!(
        std::fs::read(dir.join("one.mcap")).expect("one") == reference,
        "one renderer process: the output differs from the thread mode's"
    );
    assert!(
        std::fs::read(dir.join("two.mcap")).expect("two") == reference,
        "two renderer processes: the output differs from the thread mode's"
    );

    // Bad leases get error replies, and the worker keeps serving.
    let runtime = tokio::runtime::Runtime::new().expect("runtime");
    runtime.block_on(async {
        let zenoh = mate_mesh::MeshConfig::loopback(&[], &[&ep])
            .open()
            .await
            .expect("session");
        let keys = Keys::new(session).expect("keys");
        mate_mesh::wait_for_alive(&zenoh, &keys, Role::Renderer, 2, Duration::from_secs(10))
            .await
            .expect("renderers");
        let key = keys.render_lease("lease-a").expect("key");
        let camera = v1::RenderCamera {
            name: "c".into(),
            mount: "head_camera".into(),
            width_px: 16,
            height_px: 12,
            horizontal_fov_rad: f64::NAN,
            near_m: 0.05,
            far_m: 40.0,
            ..Default::default()
        };
        let bad = [
            v1::RenderLease::default(),
            v1::RenderLease {
                job_id: "j".into(),
                scene: "../../etc/passwd".into(),
                scene_sha256: "0".repeat(64),
                cameras: vec![camera.clone()],
                jpeg_quality: 80,
                frames: vec![v1::RenderFrameJob::default()],
                worlds: vec![v1::WorldState::default()],
                ..Default::default()
            },
            v1::RenderLease {
                job_id: "j".into(),
                scene: "bottle-handoff".into(),
                scene_sha256: "0".repeat(64),
                cameras: vec![camera],
                jpeg_quality: 80,
                frames: vec![v1::RenderFrameJob::default()],
                worlds: vec![v1::WorldState::default()],
                ..Default::default()
            },
        ];
        for lease in &bad {
            let reply = mate_mesh::query::<_, v1::RenderedChunk>(
                &zenoh,
                &key,
                lease,
                Duration::from_secs(10),
            )
            .await;
            match reply {
                Err(mate_mesh::MeshError::ReplyError { message, .. }) => {
                    assert!(message.contains("invalid lease"), "{message}");
                }
                other => panic!("a bad lease was answered {other:?}"),
            }
        }
        let alive = mate_mesh::alive_ids(&zenoh, &keys, Role::Renderer)
            .await
            .expect("alive");
        assert!(alive.contains(&"lease-a".to_owned()), "{alive:?}");
        let _ = zenoh.close().await;
    });
    // And it still renders: the same file once more.
    render_pool(&dir, session, &ep, "again.mcap", 2);
    assert!(std::fs::read(dir.join("again.mcap")).expect("again") == reference);
    drop(procs);
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn killing_one_of_two_renderers_mid_job_reissues_its_leases() {
    let (ep, dir) = (endpoint(), temp_dir("lease-kill"));
    let session = "leasekill";
    let reference = prepare(&dir);
    let mut procs = Procs(vec![spawn(&["router", "--listen", &ep])]);
    std::thread::sleep(Duration::from_millis(300));
    procs.0.push(renderer(session, &ep, "kill-a"));
    let victim = renderer(session, &ep, "kill-b");
    let (progress_tx, progress) = std::sync::mpsc::sync_channel::<u64>(64);
    // SIGKILL the second renderer once two chunks are done: 25 are left, and each worker holds
    // two leases whenever chunks are pending.
    let killer = std::thread::Builder::new()
        .name("killer".into())
        .spawn(move || {
            let mut victim = victim;
            let mut killed_at = None;
            while let Ok(done) = progress.recv() {
                if killed_at.is_none() && done >= 2 {
                    victim.kill().expect("kill");
                    killed_at = Some(done);
                }
            }
            let _ = victim.kill();
            let _ = victim.wait();
            killed_at
        })
        .expect("killer thread");
    let runtime = tokio::runtime::Runtime::new().expect("runtime");
    let report = runtime.block_on(async {
        let zenoh = mate_mesh::MeshConfig::loopback(&[], &[&ep])
            .open()
            .await
            .expect("session");
        let keys = Keys::new(session).expect("keys");
        let cameras =
            mate_renderer::rerender::CamerasFile::from_toml_str(CAMERAS).expect("cameras");
        let appearance: mate_render::Appearance = toml::from_str(APPEARANCE).expect("appearance");
        let options = mate_renderer::rerender::RenderOptions {
            chunk_frames: CHUNK_FRAMES,
            ..Default::default()
        };
        let pool = mate_renderer::rerender::PoolOptions {
            min_workers: 2,
            progress: Some(progress_tx),
            ..Default::default()
        };
        let report = mate_renderer::rerender::rerender_pool(
            &zenoh,
            &keys,
            &dir.join("episode.mcap"),
            &cameras,
            &appearance,
            &dir.join("killed.mcap"),
            &options,
            &pool,
        )
        .await
        .expect("pool render");
        drop(pool);
        let _ = zenoh.close().await;
        report
    });
    let killed_at = killer.join().expect("killer");
    println!("{report}; killed after {killed_at:?} chunks");
    let killed_at = killed_at.expect("the renderer was never killed");
    assert!(killed_at < CHUNKS, "killed after the job");
    assert!(
        report.leases_reissued >= 1,
        "the dead renderer's leases were not re-issued: {report}"
    );
    assert_eq!(report.frames, FRAMES);
    assert!(
        std::fs::read(dir.join("killed.mcap")).expect("killed") == reference,
        "with a renderer killed mid-job the output differs from the thread mode's"
    );
    drop(procs);
    let _ = std::fs::remove_dir_all(dir);
}
