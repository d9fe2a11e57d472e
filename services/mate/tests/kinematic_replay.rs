//! Kinematic state replay end to end: a lockstep bottle-handoff episode is recorded with both
//! robots scripted; then robot 0 is driven by `mate gateway --kinematic <episode>` (its recorded
//! states imposed tick by tick by the authority) while robot 1 stays scripted, in a world whose
//! bottle the seed put elsewhere. Robot 0's joint positions and base pose in the new recording
//! are the original's at every tick, every one of its states says it was imposed, and
//! `mate replay --check` reproduces the new recording byte for byte. The control: command replay
//! (`--replay`) of the same robot in the same world departs from the recording.

mod common;

use common::{MATE, Procs, endpoint, episode, mcap_files, spawn, temp_dir, terminate};
use mate_proto::v1;
use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;
use std::time::Duration;

const SESSION: &str = "kinematic";
const TICKS: u64 = 150;

/// Robot `robot`'s recorded states by tick.
fn states(path: &Path, robot: u32) -> BTreeMap<u64, v1::RobotState> {
    common::recorded(path, "mate.v1.RobotState")
        .iter()
        .map(|data| mate_codec::decode_untagged::<v1::RobotState>(data).expect("state"))
        .filter(|s| s.robot_index == robot)
        .map(|s| (s.tick, s))
        .collect()
}

/// Base position (m), orientation (x, y, z, w) and body joint positions (rad) of a state.
fn pose_and_joints(s: &v1::RobotState) -> Vec<f64> {
    let pose = s.world_from_base.expect("pose");
    let (p, q) = (pose.position_m.expect("p"), pose.orientation.expect("q"));
    let mut out = vec![p.x, p.y, p.z, q.x, q.y, q.z, q.w];
    out.extend(&s.body_joint_position_rad);
    out
}

/// The one episode file in `dir` that is none of `known`.
fn newest(dir: &Path, known: &[&std::path::PathBuf]) -> std::path::PathBuf {
    let files: Vec<_> = mcap_files(dir)
        .into_iter()
        .filter(|f| !known.contains(&f))
        .collect();
    assert_eq!(files.len(), 1, "{files:?}");
    files[0].clone()
}

#[test]
fn a_kinematically_replayed_robot_follows_its_recorded_states_at_every_tick() {
    let (ep, out) = (endpoint(), temp_dir("kinematic"));
    let out_arg = out.to_str().expect("utf-8");
    let mut procs = Procs(Vec::new());
    procs.0.push(spawn(&[
        "authority",
        "--session",
        SESSION,
        "--listen",
        &ep,
        "--task",
        "bottle-handoff",
    ]));
    std::thread::sleep(Duration::from_millis(300));
    let join = ["--session", SESSION, "--connect", ep.as_str()];
    procs.0.push(spawn(
        &[&["recorder", "--out", out_arg][..], &join].concat(),
    ));
    procs
        .0
        .push(spawn(&[&["gateway", "--robot", "0"][..], &join].concat()));
    procs
        .0
        .push(spawn(&[&["gateway", "--robot", "1"][..], &join].concat()));
    episode(SESSION, &ep, 5, TICKS);
    let recorded = mcap_files(&out);
    assert_eq!(recorded.len(), 1, "{recorded:?}");
    let original = recorded[0].clone();

    // The scripted gateway of robot 0 leaves; a kinematic replay of its recording takes over.
    terminate(&procs.0[2]);
    let _ = procs.0[2].wait();
    let original_arg = original.to_str().expect("utf-8").to_owned();
    procs.0.push(spawn(
        &[
            &[
                "gateway",
                "--robot",
                "0",
                "--kinematic",
                original_arg.as_str(),
            ][..],
            &join,
        ]
        .concat(),
    ));
    std::thread::sleep(Duration::from_millis(500));
    // Another seed: the bottle stands elsewhere, so the world around robot 0 is not the one it
    // was recorded in.
    episode(SESSION, &ep, 6, TICKS);
    let replayed = newest(&out, &[&original]);

    // The control: command replay of the same robot in the same world. Closed-loop physics
    // departs from the recording once the partner's hand meets the moved bottle.
    let kinematic_gateway = procs.0.len() - 1;
    terminate(&procs.0[kinematic_gateway]);
    let _ = procs.0[kinematic_gateway].wait();
    procs.0.push(spawn(
        &[
            &["gateway", "--robot", "0", "--replay", original_arg.as_str()][..],
            &join,
        ]
        .concat(),
    ));
    std::thread::sleep(Duration::from_millis(500));
    episode(SESSION, &ep, 6, TICKS);
    drop(procs);
    let command_replayed = newest(&out, &[&original, &replayed]);

    let (want, got) = (states(&original, 0), states(&replayed, 0));
    assert_eq!(want.len() as u64, TICKS + 1, "the original ran its ticks");
    assert_eq!(
        got.keys().collect::<Vec<_>>(),
        want.keys().collect::<Vec<_>>(),
        "the kinematic episode ran the same ticks"
    );
    // Robot 0 moved in the recording (it reaches for the bottle): matching it is not trivial.
    let (first, last) = (pose_and_joints(&want[&0]), pose_and_joints(&want[&TICKS]));
    let moved = first
        .iter()
        .zip(&last)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(moved > 0.1, "robot 0 moved {moved} at most");
    let mut worst = 0.0f64;
    for (tick, w) in &want {
        let g = &got[tick];
        for (i, (a, b)) in pose_and_joints(w)
            .iter()
            .zip(pose_and_joints(g))
            .enumerate()
        {
            let d = (a - b).abs();
            worst = worst.max(d);
            assert!(
                d < 1e-6,
                "tick {tick}, value {i}: recorded {a}, replayed {b}"
            );
        }
        // Tick 0 is the initial state; every later state was imposed.
        assert_eq!(g.imposed, *tick > 0, "tick {tick}");
        assert!(!w.imposed);
    }
    eprintln!("largest difference of robot 0's pose and joints: {worst:e}");
    let control = states(&command_replayed, 0);
    let departed = want
        .iter()
        .filter_map(|(tick, w)| Some((w, control.get(tick)?)))
        .flat_map(|(w, c)| {
            pose_and_joints(w)
                .into_iter()
                .zip(pose_and_joints(c))
                .map(|(a, b)| (a - b).abs())
        })
        .fold(0.0, f64::max);
    eprintln!("command replay in the same world departs by up to {departed:e}");
    assert!(
        departed > 1e-4,
        "command replay matched too ({departed:e}): the comparison would not see a broken imposition"
    );
    // The world around it was another one: robot 0 followed its states, not the physics.
    let (a, b) = (
        common::recorded(&original, "mate.v1.WorldState"),
        common::recorded(&replayed, "mate.v1.WorldState"),
    );
    assert_ne!(a[0], b[0], "another seed, another bottle");
    // The recorded commands carry the imposed states, and the recording replays byte for byte.
    let imposing = common::recorded(&replayed, "mate.v1.Command")
        .iter()
        .map(|d| mate_codec::decode_untagged::<v1::Command>(d).expect("command"))
        .filter(|c| c.robot_index == 0 && c.imposed_state.is_some())
        .count();
    assert!(imposing as u64 >= TICKS, "{imposing} imposing commands");
    let check = Command::new(MATE)
        .args(["replay", "--check"])
        .arg(&replayed)
        .env("MATE_LOG", "warn")
        .output()
        .expect("replay --check");
    assert!(
        check.status.success(),
        "{}",
        String::from_utf8_lossy(&check.stdout)
    );
    let _ = std::fs::remove_dir_all(out);
}
