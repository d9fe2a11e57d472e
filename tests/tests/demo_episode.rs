//! The newcomer's path: a scripted two-robot lockstep episode, recorded, and decoded by a
//! third-party reader (Python `mcap` + `mcap-protobuf-support`).

use mate_proto::v1;
use mate_tests::{demo_episode, repo_root, temp_dir, within};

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
