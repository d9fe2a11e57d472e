//! Helpers of the end-to-end tests: run a whole mesh in-process, read recordings back.

use mate::inproc::{InProcessMesh, MeshPlan};
use mate::orchestrate::{EpisodeRequest, EpisodeResult, run_episode};
use mate_keyspace::Keys;
use mate_mesh::MeshConfig;
use mate_proto::v1;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// A fresh folder under the system temp dir.
pub fn temp_dir(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!(
        "mate-e2e-{tag}-{}-{}",
        std::process::id(),
        mate_mesh::wall_nanos()
    ));
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

/// Runs `future` with a deadline: every end-to-end await is bounded.
pub async fn within<T>(secs: u64, future: impl std::future::Future<Output = T>) -> T {
    tokio::time::timeout(Duration::from_secs(secs), future)
        .await
        .expect("timed out")
}

/// Runs one scripted two-robot episode on an embedded session, as `mate demo` does.
pub async fn demo_episode(
    out: &Path,
    seed: u64,
    ticks: u64,
    mode: v1::TickMode,
) -> anyhow::Result<EpisodeResult> {
    task_episode("open-floor", out, seed, ticks, mode).await
}

/// Runs one scripted episode of `task` with a scripted gateway per robot of its scene.
pub async fn task_episode(
    task: &str,
    out: &Path,
    seed: u64,
    ticks: u64,
    mode: v1::TickMode,
) -> anyhow::Result<EpisodeResult> {
    let mut results = task_episodes(task, out, &[(seed, ticks)], mode).await?;
    Ok(results.remove(0))
}

/// Runs scripted episodes of `task` one after the other on one mesh (one authority session, as
/// an operator collecting several episodes), each `(seed, ticks)`, with a scripted gateway per
/// robot of its scene.
pub async fn task_episodes(
    task: &str,
    out: &Path,
    episodes: &[(u64, u64)],
    mode: v1::TickMode,
) -> anyhow::Result<Vec<EpisodeResult>> {
    let robots = mate_scene::load_scene(task)?.robots.len() as u32;
    let session = MeshConfig::embedded().open().await?;
    let plan = MeshPlan {
        session: "e2e".into(),
        task: task.into(),
        out_dir: Some(out.to_owned()),
        gateways: (0..robots).collect(),
        seed: episodes.first().map_or(0, |e| e.0),
        renderers: 1,
        eais: false,
    };
    let mesh = InProcessMesh::start(&session, &plan);
    let keys = Keys::new("e2e")?;
    let mut results = Vec::new();
    let mut failure = None;
    for &(seed, ticks) in episodes {
        let request = EpisodeRequest {
            task: String::new(),
            seed,
            ticks,
            mode,
            gateways: robots as usize,
            wait_manifest: false,
            tags: Vec::new(),
        };
        match run_episode(&session, &keys, &request).await {
            Ok(result) => results.push(result),
            Err(e) => {
                failure = Some(e);
                break;
            }
        }
    }
    mesh.stop().await?;
    let _ = session.close().await;
    match failure {
        Some(e) => Err(e),
        None => Ok(results),
    }
}

/// Every message of `schema` in an episode file, as (log time, payload), in file order.
pub fn messages(path: &Path, schema: &str) -> Vec<(u64, Vec<u8>)> {
    let bytes = std::fs::read(path).expect("read episode");
    let stream =
        mcap::MessageStream::new_with_options(&bytes, enumset::EnumSet::empty()).expect("mcap");
    stream
        .map(|m| m.expect("message"))
        .filter(|m| m.channel.schema.as_ref().is_some_and(|s| s.name == schema))
        .map(|m| (m.log_time, m.data.into_owned()))
        .collect()
}

/// The world-state payloads of an episode file, in tick order.
pub fn world_states(path: &Path) -> Vec<Vec<u8>> {
    messages(path, "mate.v1.WorldState")
        .into_iter()
        .map(|(_, p)| p)
        .collect()
}

/// Scene files with exactly `robots` robots (every task of two humanoids), sorted.
pub fn scenes_with_robots(robots: usize) -> Vec<String> {
    mate_scene::scene_names()
        .into_iter()
        .filter(|task| mate_scene::load_scene(task).is_ok_and(|s| s.robots.len() == robots))
        .collect()
}

/// Path of the repository root.
pub fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}
