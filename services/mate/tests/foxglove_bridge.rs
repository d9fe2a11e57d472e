//! `mate foxglove` shows a running session to a real Foxglove client: `mate up` (the whole mesh,
//! two scripted robots, a renderer) and `mate foxglove --connect` run as processes; a Python
//! client speaking Foxglove's WebSocket protocol (`foxglove.sdk.v1`, formerly
//! `foxglove.websocket.v1`; the `websockets` package: `tests/python/foxglove_client.py live`)
//! connects to the bridge while an episode runs, subscribes to what is advertised, and decodes a
//! camera frame (`foxglove.CompressedImage`, a JPEG that ffmpeg decodes), a robot state
//! (`mate.v1.RobotState`) and a robot's links (`foxglove.SceneUpdate`). The channels it was advertised are the recording's: every
//! Foxglove topic of the episode file has the same schema live.

mod common;

use common::{MATE, Procs, endpoint, mcap_files, spawn, spawn_captured, temp_dir};
use std::collections::BTreeMap;
use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Command, Stdio};

const SESSION: &str = "fgbridge";

fn repo_root() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."))
}

/// Topic → schema of every channel of an episode file.
fn recorded_channels(path: &Path) -> BTreeMap<String, String> {
    let bytes = std::fs::read(path).expect("episode file");
    let summary = mcap::Summary::read(&bytes)
        .expect("summary")
        .expect("a finished file has one");
    summary
        .channels
        .values()
        .map(|c| {
            let schema = c
                .schema
                .as_ref()
                .map(|s| s.name.clone())
                .unwrap_or_default();
            (c.topic.clone(), schema)
        })
        .collect()
}

#[test]
fn a_foxglove_websocket_client_sees_the_camera_state_and_links_of_a_running_session() {
    let dir = temp_dir("foxglove");
    let ep = endpoint();
    let out = dir.to_string_lossy().into_owned();
    let mut procs = Procs(vec![spawn(&[
        "up",
        "--session",
        SESSION,
        "--listen",
        &ep,
        "--out",
        &out,
        "--gateway",
        "0",
        "--gateway",
        "1",
    ])]);
    let mut bridge = spawn_captured(&[
        "foxglove",
        "--session",
        SESSION,
        "--connect",
        &ep,
        "--bind",
        "127.0.0.1:0",
    ]);
    let mut bridge_out = BufReader::new(bridge.stdout.take().expect("stdout"));
    procs.0.push(bridge);
    let mut line = String::new();
    bridge_out
        .read_line(&mut line)
        .expect("the bridge prints its address");
    let url = line
        .split_whitespace()
        .find(|w| w.starts_with("ws://"))
        .unwrap_or_else(|| panic!("no address in {line:?}"))
        .to_owned();

    let mut client = Command::new("python3")
        .arg(repo_root().join("tests/python/foxglove_client.py"))
        .args(["live", &url, "--timeout", "150"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("python3 must be installed (.ci/run installs tests/python/requirements.txt)");
    let mut client_out = BufReader::new(client.stdout.take().expect("stdout"));
    let mut connected = String::new();
    client_out.read_line(&mut connected).expect("client line");
    if !connected.contains("connected") {
        let output = client.wait_with_output().expect("client");
        panic!(
            "the client did not connect: {connected}{}",
            String::from_utf8_lossy(&output.stderr)
        );
    }

    // Realtime, so that the episode lasts (10 s) while the client subscribes and receives.
    let episode = Command::new(MATE)
        .args([
            "episode",
            "--session",
            SESSION,
            "--connect",
            &ep,
            "--ticks",
            "500",
            "--pace",
            "realtime",
            "--json",
        ])
        .env("MATE_LOG", "warn")
        .output()
        .expect("mate episode");
    assert!(
        episode.status.success(),
        "mate episode failed: {}{}",
        String::from_utf8_lossy(&episode.stdout),
        String::from_utf8_lossy(&episode.stderr)
    );

    let mut summary_line = String::new();
    client_out
        .read_line(&mut summary_line)
        .expect("client summary");
    let output = client.wait_with_output().expect("client");
    assert!(
        output.status.success(),
        "the Foxglove client failed: {summary_line}{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let summary: serde_json::Value = serde_json::from_str(&summary_line).expect("json summary");
    println!("{summary}");
    let seen = &summary["seen"];
    assert_eq!(seen["camera"]["format"], "jpeg", "{summary}");
    assert!(
        seen["camera"]["width"].as_u64().unwrap_or(0) > 0,
        "{summary}"
    );
    assert_eq!(seen["state"]["joints"], 29, "{summary}");
    assert!(
        seen["links"]["entities"].as_u64().unwrap_or(0) > 30,
        "{summary}"
    );
    let live: BTreeMap<String, String> =
        serde_json::from_value(summary["channels"].clone()).expect("channels");
    for topic in [
        "/foxglove/scene",
        "/foxglove/tf",
        "/robot/0/state",
        "/world/state",
    ] {
        assert!(live.contains_key(topic), "{topic} not advertised: {live:?}");
    }

    // The same channels as the recording of the episode.
    let files = mcap_files(&dir);
    assert_eq!(files.len(), 1, "{files:?}");
    let recorded = recorded_channels(&files[0]);
    let foxglove: Vec<&String> = recorded
        .keys()
        .filter(|t| t.starts_with("/foxglove/"))
        .collect();
    assert!(foxglove.len() >= 6, "{recorded:?}");
    for topic in foxglove {
        assert_eq!(
            live.get(topic),
            recorded.get(topic),
            "{topic}: live and recorded schemas differ"
        );
    }
    for (topic, schema) in &live {
        if let Some(in_file) = recorded.get(topic) {
            assert_eq!(in_file, schema, "{topic}");
        }
    }
    drop(procs);
    let _ = std::fs::remove_dir_all(dir);
}
