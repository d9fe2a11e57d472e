//! The newcomer's path: a scripted two-robot lockstep episode, recorded, and decoded by a
//! third-party reader (Python `mcap` + `mcap-protobuf-support`).

use mate_proto::v1;
use mate_tests::{demo_episode, repo_root, task_episode, temp_dir, within};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn demo_episode_decodes_completely_with_third_party_reader() {
    let out = temp_dir("demo");
    let result = within(120, demo_episode(&out, 3, 250, v1::TickMode::Lockstep))
        .await
        .expect("episode");
    assert!(result.closed.complete, "{result}");
    assert_eq!(result.closed.ticks_recorded, 251);
    assert!(result.closed.missing_ticks.is_empty());
    let applied: u64 = result.ended.command_stats.iter().map(|s| s.applied).sum();
    assert_eq!(
        applied, 500,
        "every robot gets a fresh command every tick in lockstep"
    );
    let script = repo_root().join("tests/python/check_episode.py");
    let output = std::process::Command::new("python3")
        .arg(&script)
        .arg(&result.closed.path)
        .arg("--robots")
        .arg("2")
        .output()
        .expect(
            "python3 must be installed (.ci/run installs it with tests/python/requirements.txt)",
        );
    assert!(
        output.status.success(),
        "third-party reader failed: {}{}",
        String::from_utf8_lossy(&output.stdout),
        String::from_utf8_lossy(&output.stderr)
    );
    let summary: serde_json::Value = serde_json::from_slice(&output.stdout).expect("json summary");
    assert_eq!(summary["ticks"], 251);
    assert_eq!(summary["robot_states"], 502);
    assert_eq!(summary["commands"], 500);
    let _ = std::fs::remove_dir_all(out);
}

/// Every scene under `sim-scenes/` (each task as it lands) records an episode that the
/// third-party reader decodes completely.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_scene_records_an_episode_the_third_party_reader_decodes() {
    let scenes = mate_scene::scene_names();
    assert!(!scenes.is_empty());
    for task in scenes {
        let robots = mate_scene::load_scene(&task).expect("scene").robots.len();
        let out = temp_dir(&format!("scene-{task}"));
        let result = within(
            180,
            task_episode(&task, &out, 1, 100, v1::TickMode::Lockstep),
        )
        .await
        .unwrap_or_else(|e| panic!("{task}: {e:#}"));
        assert!(result.closed.complete, "{task}: {result}");
        let output = std::process::Command::new("python3")
            .arg(repo_root().join("tests/python/check_episode.py"))
            .arg(&result.closed.path)
            .arg("--robots")
            .arg(robots.to_string())
            .output()
            .expect("python3");
        assert!(
            output.status.success(),
            "{task}: {}{}",
            String::from_utf8_lossy(&output.stdout),
            String::from_utf8_lossy(&output.stderr)
        );
        let _ = std::fs::remove_dir_all(out);
    }
}
