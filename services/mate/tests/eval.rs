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
    let _ = std::fs::remove_dir_all(&dir);
}
