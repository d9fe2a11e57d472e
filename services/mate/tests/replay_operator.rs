//! The replay operator source re-drives a robot from a recording: a lockstep episode whose
//! robot 0 is driven by `mate gateway --replay <episode>` (robot 1 by the same scripted operator
//! as before) reproduces the recorded world states byte for byte.

mod common;

use common::{Procs, endpoint, episode, mcap_files, spawn, temp_dir, terminate, world_states};
use std::time::Duration;

#[test]
fn a_replayed_robot_reproduces_its_recorded_episode() {
    let (ep, out) = (endpoint(), temp_dir("replay-op"));
    let out_arg = out.to_str().expect("utf-8");
    let mut procs = Procs(Vec::new());
    procs.0.push(spawn(&[
        "authority",
        "--session",
        "replay",
        "--listen",
        &ep,
    ]));
    std::thread::sleep(Duration::from_millis(300));
    let join = ["--session", "replay", "--connect", ep.as_str()];
    procs.0.push(spawn(
        &[&["recorder", "--out", out_arg][..], &join].concat(),
    ));
    procs
        .0
        .push(spawn(&[&["gateway", "--robot", "0"][..], &join].concat()));
    procs
        .0
        .push(spawn(&[&["gateway", "--robot", "1"][..], &join].concat()));
    episode("replay", &ep, 5, 200);
    let recorded = mcap_files(&out);
    assert_eq!(recorded.len(), 1, "{recorded:?}");
    let original = recorded[0].clone();

    // The scripted gateway of robot 0 leaves (SIGTERM drains and releases its claim); a replay
    // gateway takes robot 0 over.
    terminate(&procs.0[2]);
    let _ = procs.0[2].wait();
    let original_arg = original.to_str().expect("utf-8").to_owned();
    procs.0.push(spawn(
        &[
            &["gateway", "--robot", "0", "--replay", original_arg.as_str()][..],
            &join,
        ]
        .concat(),
    ));
    std::thread::sleep(Duration::from_millis(500));
    episode("replay", &ep, 5, 200);
    drop(procs);

    let files = mcap_files(&out);
    let replayed = files
        .iter()
        .find(|f| **f != original)
        .expect("the replayed episode's file");
    let (a, b) = (world_states(&original), world_states(replayed));
    assert_eq!(a.len(), 201);
    assert_eq!(a.len(), b.len());
    let first_diff = a.iter().zip(&b).position(|(x, y)| x != y);
    assert_eq!(first_diff, None, "world states differ from the recording");
    let _ = std::fs::remove_dir_all(out);
}
