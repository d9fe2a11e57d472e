//! `mate demo --episodes N` runs N episodes on one mesh whose gateways stay up: each episode is
//! played from its start (the scripted pilot restarts, the gateway hands it the new episode's
//! states from tick 0), so every episode succeeds as a single-episode demo does.

mod common;

use common::{MATE, temp_dir};
use std::process::Command;

#[test]
fn every_episode_of_a_multi_episode_demo_is_played_from_its_start() {
    let dir = temp_dir("demo-episodes");
    let out = Command::new(MATE)
        .args(["demo", "--task", "bottle-handoff", "--episodes", "2"])
        .args(["--seed", "1", "--json", "--out"])
        .arg(&dir)
        .env("MATE_LOG", "warn")
        .output()
        .expect("mate demo");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let episodes: serde_json::Value = serde_json::from_slice(&out.stdout).expect("json");
    let episodes = episodes.as_array().expect("one entry per episode");
    assert_eq!(episodes.len(), 2);
    for e in episodes {
        assert_eq!(e["outcome"], "EPISODE_OUTCOME_SUCCESS", "{e}");
        assert_eq!(e["complete"], true, "{e}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
