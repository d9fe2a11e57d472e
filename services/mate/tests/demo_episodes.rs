//! `mate demo --episodes N` runs N episodes on one mesh whose gateways stay up: each episode is
//! played from its start (the scripted pilot restarts with the episode's seed, the gateway hands
//! it the new episode's states from tick 0), so every episode is the single-episode demo of its
//! seed, byte for byte.

mod common;

use common::{MATE, mcap_files, temp_dir, world_states};
use std::path::Path;
use std::process::Command;

fn demo(out: &Path, args: &[&str]) -> Vec<serde_json::Value> {
    let run = Command::new(MATE)
        .args(["demo", "--task", "bottle-handoff", "--json", "--out"])
        .arg(out)
        .args(args)
        .env("MATE_LOG", "warn")
        .output()
        .expect("mate demo");
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let episodes: serde_json::Value = serde_json::from_slice(&run.stdout).expect("json");
    episodes.as_array().expect("one entry per episode").clone()
}

fn file_of_seed(dir: &Path, seed: u64) -> std::path::PathBuf {
    let prefix = format!("bottle-handoff-s{seed}-");
    mcap_files(dir)
        .into_iter()
        .find(|f| {
            f.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with(&prefix))
        })
        .unwrap_or_else(|| panic!("no recording of seed {seed} in {}", dir.display()))
}

#[test]
fn every_episode_of_a_multi_episode_demo_is_the_single_demo_of_its_seed() {
    let dir = temp_dir("demo-episodes");
    let (many, one) = (dir.join("many"), dir.join("one"));
    let episodes = demo(&many, &["--episodes", "2", "--seed", "1"]);
    assert_eq!(episodes.len(), 2);
    for e in &episodes {
        assert_eq!(e["outcome"], "EPISODE_OUTCOME_SUCCESS", "{e}");
        assert_eq!(e["complete"], true, "{e}");
    }
    demo(&one, &["--seed", "2"]);
    let (second, alone) = (
        world_states(&file_of_seed(&many, 2)),
        world_states(&file_of_seed(&one, 2)),
    );
    assert!(second.len() > 100, "{} world states", second.len());
    assert_eq!(second.len(), alone.len());
    let first_diff = second.iter().zip(&alone).position(|(a, b)| a != b);
    assert_eq!(
        first_diff, None,
        "the second episode is not the demo of seed 2"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
