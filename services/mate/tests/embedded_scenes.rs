//! An installed `mate` away from its checkout: with no scene folder on disk it runs on the scene
//! and robot files built into it (`mate_scene::read_scene_file`), and a folder on disk, when
//! there is one, still wins.

use std::process::Command;

fn mate() -> Command {
    Command::new(env!("CARGO_BIN_EXE_mate"))
}

#[test]
fn without_a_scene_folder_the_embedded_tasks_list_and_run() {
    let tmp = std::env::temp_dir().join(format!("mate-embedded-{}", std::process::id()));
    let missing = tmp.join("no-such-folder");
    let out = mate()
        .args(["tasks", "--json"])
        .env("MATE_SCENES", &missing)
        .output()
        .expect("mate runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let tasks: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    let names: Vec<&str> = tasks
        .as_array()
        .expect("array")
        .iter()
        .filter_map(|t| t["name"].as_str())
        .collect();
    for task in ["bottle-handoff", "push-hospital-bed"] {
        assert!(names.contains(&task), "{names:?}");
    }

    // A short episode: the world loads the G1 robot file from the binary too.
    let episodes = tmp.join("episodes");
    let out = mate()
        .args(["demo", "--ticks", "30", "--out"])
        .arg(&episodes)
        .env("MATE_SCENES", &missing)
        .output()
        .expect("mate runs");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("complete: true"), "{stdout}");

    // A folder on disk overrides: one scene file there is the whole list.
    let folder = tmp.join("scenes");
    std::fs::create_dir_all(&folder).unwrap();
    let repo = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../sim-scenes");
    std::fs::copy(
        repo.join("bottle-relay.toml"),
        folder.join("bottle-relay.toml"),
    )
    .unwrap();
    let out = mate()
        .args(["tasks", "--json"])
        .env("MATE_SCENES", &folder)
        .output()
        .expect("mate runs");
    let tasks: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    assert_eq!(tasks.as_array().map(Vec::len), Some(1), "{tasks}");
    let _ = std::fs::remove_dir_all(&tmp);
}
