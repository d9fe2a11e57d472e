//! `mate eval` through the policy protocol: the scripted pilot served as a policy succeeds on the
//! seeds where `mate demo` succeeds (the harness adds no failure), the zero policy never does,
//! and the report's files say so.

mod common;

use common::{MATE, temp_dir};
use std::process::Command;

fn mate_json(args: &[&str]) -> serde_json::Value {
    let out = Command::new(MATE)
        .args(args)
        .env("MATE_LOG", "warn")
        .output()
        .expect("mate");
    assert!(
        out.status.success(),
        "mate {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "mate {args:?} printed no JSON ({e}): {}",
            String::from_utf8_lossy(&out.stdout)
        )
    })
}

fn path(dir: &std::path::Path, name: &str) -> String {
    dir.join(name).to_str().expect("utf-8").to_owned()
}

#[test]
fn the_scripted_pilot_as_a_policy_succeeds_where_the_demo_does_and_zero_never() {
    let dir = temp_dir("eval");
    let mut successes = 0;
    for seed in ["1", "2"] {
        let demo = mate_json(&[
            "demo",
            "--task",
            "bottle-handoff",
            "--seed",
            seed,
            "--json",
            "--out",
            &path(&dir, &format!("demo-{seed}")),
        ]);
        let demo_success = demo[0]["outcome"] == "EPISODE_OUTCOME_SUCCESS";
        let out = dir.join(format!("scripted-{seed}"));
        let report = mate_json(&[
            "eval",
            "--task",
            "bottle-handoff",
            "--policy",
            "scripted",
            "--trials",
            "1",
            "--seed",
            seed,
            "--no-image",
            "--json",
            "--out",
            &path(&out, ""),
        ]);
        let eval_success = report["results"][0]["outcome"] == "success";
        assert_eq!(
            eval_success, demo_success,
            "seed {seed}: the policy harness changed the outcome: {report}\ndemo: {demo}"
        );
        successes += usize::from(eval_success);
        for name in ["report.json", "trials.csv", "success.svg"] {
            assert!(out.join(name).is_file(), "{name}");
        }
        assert!(!report["stages"].as_array().expect("stages").is_empty());
    }
    assert!(successes > 0, "no success on either seed");

    let zero = mate_json(&[
        "eval",
        "--task",
        "bottle-handoff",
        "--policy",
        "zero",
        "--trials",
        "1",
        "--ticks",
        "300",
        "--no-image",
        "--json",
        "--out",
        &path(&dir, "zero"),
    ]);
    assert_eq!(zero["successes"], 0, "{zero}");
    assert_eq!(zero["trials"], 1);

    // Stage-conditioned: the recorded demo of seed 1 replays up to the tick its focal robot
    // received the bottle (the `transport` stage's entry), where the policy takes over; the
    // trial's world there is the recording's, byte for byte.
    let demo = dir.join("demo-1");
    let recorded_receive = stage_tick(&demo, "receive");
    let staged = mate_json(&[
        "eval",
        "--task",
        "bottle-handoff",
        "--policy",
        "scripted",
        "--trials",
        "1",
        "--partners",
        &path(&demo, ""),
        "--stage",
        "transport",
        "--no-image",
        "--json",
        "--out",
        &path(&dir, "staged"),
    ]);
    let trial = &staged["results"][0];
    assert_eq!(trial["trial"]["start_tick"], recorded_receive, "{staged}");
    assert_eq!(trial["handover_identical"], true, "{staged}");
    assert_eq!(staged["handovers_identical"], 1);
    // The trial is an ordinary episode, tagged as an evaluation in its manifest.
    let recording = dir.join("staged/trials").join(format!(
        "{}.mcap",
        trial["episode"].as_str().expect("episode")
    ));
    let inspection = mate_json(&["inspect", "--json", recording.to_str().expect("utf-8")]);
    let tags: Vec<String> = serde_json::from_str(
        inspection["metadata"]["mate.episode"]["tags"]
            .as_str()
            .unwrap_or_else(|| panic!("no tags in {inspection}")),
    )
    .expect("tags are a JSON list");
    assert_eq!(tags[0], "evaluation", "{tags:?}");
    assert!(
        tags.contains(&"eval-policy=scripted".to_owned()),
        "{tags:?}"
    );
    assert!(
        tags.contains(&format!("eval-start-tick={recorded_receive}")),
        "{tags:?}"
    );
    assert_eq!(staged["start_stage"], "transport");
    assert_eq!(staged["skill"]["stage"], "transport");
    // The scripted pilot caught up with the recording it made goes on as it did: the demo of
    // seed 1 succeeded, so does its stage-conditioned trial.
    assert_eq!(staged["skill"]["reached"], 1, "{staged}");
    assert_eq!(trial["outcome"], "success", "{staged}");
    // Stages reached before the handover are the recording's, not the policy's.
    let reached: Vec<&str> = trial["stages_reached"]
        .as_array()
        .expect("stages")
        .iter()
        .filter_map(|s| s.as_str())
        .collect();
    assert!(!reached.contains(&"receive"), "{reached:?}");
    // A stage without an entry is refused with the reason.
    let out = Command::new(MATE)
        .args([
            "eval",
            "--task",
            "bottle-handoff",
            "--policy",
            "zero",
            "--partners",
            &path(&demo, ""),
            "--stage",
            "receive",
            "--out",
            &path(&dir, "refused"),
        ])
        .output()
        .expect("mate");
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("declares no entry"), "{stderr}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// The tick at which the focal robot reached `stage` in the one recording in `dir` (its
/// `StageReached` event, read with the mcap crate).
fn stage_tick(dir: &std::path::Path, stage: &str) -> u64 {
    let file = common::mcap_files(dir)
        .into_iter()
        .next()
        .expect("a recording");
    common::recorded(&file, "mate.v1.Event")
        .iter()
        .filter_map(|m| mate_codec::decode_untagged::<mate_proto::v1::Event>(m).ok())
        .find_map(|e| match e.kind {
            Some(mate_proto::v1::event::Kind::Stage(s)) if s.name == stage && s.role == "focal" => {
                Some(e.tick)
            }
            _ => None,
        })
        .unwrap_or_else(|| panic!("the demo never reached {stage}"))
}

/// The real third-party client on every task: a Python policy (`python/mate_client`'s runner,
/// eclipse-zenoh), started by `mate eval` per trial, answers every observation of the focal
/// robot for 100 lockstep ticks: the trial runs out of ticks instead of timing out.
#[test]
fn a_python_policy_drives_the_focal_robot_of_every_task() {
    let dir = temp_dir("eval-python");
    let example = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../python/mate_client/examples/hold_policy.py");
    let policy = format!(
        "cmd:python3 -m mate_client.runner {}:HoldPolicy 4 --robot {{robot}} --session {{session}} --connect {{endpoint}} --idle-exit-secs 5",
        example.to_str().expect("utf-8")
    );
    for task in [
        "bottle-handoff",
        "bottle-into-cart",
        "bottle-relay",
        "coke-in-refrigerator",
        "push-hospital-bed",
    ] {
        let report = mate_json(&[
            "eval",
            "--task",
            task,
            "--policy",
            &policy,
            "--trials",
            "1",
            "--ticks",
            "100",
            "--policy-timeout-secs",
            "30",
            "--no-image",
            "--json",
            "--out",
            &path(&dir, task),
        ]);
        let trial = &report["results"][0];
        assert_eq!(trial["outcome"], "completed", "{task}: {report}");
        assert_eq!(report["role"], "focal");
        // The world waited for the policy: every tick applied a fresh command for the focal
        // robot (a world ticking on without it would show held or safe-hold ticks).
        let focal = mate_scene::load_scene(task)
            .expect("scene")
            .robots
            .iter()
            .position(|r| r.role == "focal")
            .expect("a focal robot") as u32;
        let recording = common::mcap_files(&dir.join(task).join("trials"));
        let statuses: Vec<i32> = common::recorded(&recording[0], "mate.v1.RobotState")
            .iter()
            .filter_map(|m| mate_codec::decode_untagged::<mate_proto::v1::RobotState>(m).ok())
            .filter(|s| s.robot_index == focal && (1..=100).contains(&s.tick))
            .map(|s| s.command_status)
            .collect();
        assert_eq!(statuses.len(), 100, "{task}");
        assert!(
            statuses
                .iter()
                .all(|&s| s == mate_proto::v1::CommandStatus::Fresh as i32),
            "{task}: not every tick applied the policy's command: {statuses:?}"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}
