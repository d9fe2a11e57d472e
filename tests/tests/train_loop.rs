//! The collect → export → train → evaluate loop (`python/mate_train/loop.py`), small: two scripted
//! episodes, a short training of the numpy MLP with EAIS and with uniform sampling, one trial per
//! table cell. The loop runs the real `mate` binary for every step (demo, export, eval) and the
//! trained policies over the policy protocol; the table it writes has every row (scripted, zero,
//! MLP EAIS, MLP uniform, for the full horizon and the `transport` stage start), every
//! rate in [0, 1], the zero policy never succeeds and the MLP answers every observation (no trial
//! of it ends as a policy timeout).
//!
//! Needs the `mate` binary of this build (`cargo build -p mate`, or `MATE_BIN`) and the test
//! venv's `python3` (tests/python/requirements.txt: numpy, pyarrow, eclipse-zenoh) with
//! `python/mate_client` installed.

use mate_tests::{repo_root, temp_dir};
use std::os::unix::process::CommandExt;
use std::path::PathBuf;

/// The small loop takes about 2 minutes on 2 cores; past this it is stuck.
const LIMIT_SECS: u64 = 600;

/// The `mate` binary of this build (target/debug/mate beside the test's own folder), or
/// `MATE_BIN`.
fn mate_bin() -> PathBuf {
    if let Some(path) = std::env::var_os("MATE_BIN") {
        return PathBuf::from(path);
    }
    let exe = std::env::current_exe().expect("test executable");
    let bin = exe
        .parent()
        .and_then(std::path::Path::parent)
        .expect("target dir")
        .join("mate");
    assert!(
        bin.is_file(),
        "{} is missing: `cargo build -p mate` first (or set MATE_BIN)",
        bin.display()
    );
    bin
}

fn rate(value: &serde_json::Value, what: &str) -> f64 {
    let r = value
        .as_f64()
        .unwrap_or_else(|| panic!("{what} is not a number: {value}"));
    assert!((0.0..=1.0).contains(&r), "{what} = {r} is not in [0, 1]");
    r
}

#[test]
fn the_loop_collects_exports_trains_and_evaluates_every_row() {
    let out = temp_dir("train-loop");
    let python = repo_root().join("python");
    // The loop's output goes to a file (no pipe to fill); the test bounds its wall time.
    let log_path = out.with_extension("log");
    let log = std::fs::File::create(&log_path).expect("log file");
    let mut child = std::process::Command::new("python3")
        .args(["-m", "mate_train.loop", "--out"])
        .arg(&out)
        .arg("--mate")
        .arg(mate_bin())
        .args(["--episodes", "2", "--partners", "1", "--trials", "1"])
        .args(["--steps", "40", "--batch", "64", "--hidden", "64"])
        // One stage start of the two the scene declares keeps the test near two minutes.
        .args(["--stages", "transport"])
        .current_dir(&python)
        .env("PYTHONPATH", &python)
        .stdout(log.try_clone().expect("log file"))
        .stderr(log)
        // Its own process group, so that a stuck loop is ended with every `mate` it started.
        .process_group(0)
        .spawn()
        .expect("python3 (the test venv of tests/python/requirements.txt)");
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(LIMIT_SECS);
    let status = loop {
        if let Some(status) = child.try_wait().expect("wait for the loop") {
            break status;
        }
        if std::time::Instant::now() > deadline {
            let _ = std::process::Command::new("kill")
                .args(["-KILL", "--", &format!("-{}", child.id())])
                .status();
            let _ = child.wait();
            panic!(
                "the loop ran past {LIMIT_SECS} s:\n{}",
                std::fs::read_to_string(&log_path).unwrap_or_default()
            );
        }
        std::thread::sleep(std::time::Duration::from_millis(200));
    };
    assert!(
        status.success(),
        "the loop failed:\n{}",
        std::fs::read_to_string(&log_path).unwrap_or_default()
    );
    let table: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("table.json")).expect("table.json"))
            .expect("table.json is JSON");
    let markdown = std::fs::read_to_string(out.join("table.md")).expect("table.md");

    for sampling in ["eais", "uniform"] {
        let t = &table["train"][sampling];
        assert!(
            t["windows_per_epoch"].as_u64().unwrap_or(0) > 0,
            "{sampling}: {t}"
        );
        assert!(
            t["train_loss"].as_f64().is_some_and(f64::is_finite),
            "{sampling}: {t}"
        );
    }

    let stages: Vec<&str> = table["stages"]
        .as_array()
        .expect("stages")
        .iter()
        .map(|s| s.as_str().expect("stage name"))
        .collect();
    assert!(!stages.is_empty(), "the focal role has stages");
    let mut starts = vec!["full"];
    starts.extend(
        table["stage_starts"]
            .as_array()
            .expect("stage_starts")
            .iter()
            .map(|s| s.as_str().expect("stage name")),
    );
    let rows = table["rows"].as_array().expect("rows");
    let policies = [
        ("scripted", None),
        ("zero", None),
        ("mlp", Some("eais")),
        ("mlp", Some("uniform")),
    ];
    assert_eq!(rows.len(), policies.len() * starts.len(), "{table}");
    for start in &starts {
        for (policy, sampling) in policies {
            let row = rows
                .iter()
                .find(|r| {
                    r["policy"] == policy
                        && r["sampling"].as_str() == sampling
                        && r["start"] == *start
                })
                .unwrap_or_else(|| panic!("no row {policy} {sampling:?} {start}"));
            let what = format!("{policy} {sampling:?} {start}");
            assert_eq!(row["trials"], 1, "{what}");
            let success = rate(&row["success_rate"], &format!("{what} success"));
            if *start == "full" {
                for stage in &stages {
                    rate(&row["stages"][*stage], &format!("{what} {stage}"));
                }
            } else {
                rate(&row["skill_rate"], &format!("{what} skill"));
            }
            if policy == "zero" {
                assert_eq!(success, 0.0, "the zero policy succeeded: {row}");
            }
            if policy == "mlp" {
                let failures = row["failures"].as_object().expect("failures");
                assert!(
                    !failures.contains_key("policy timeout"),
                    "the trained policy did not answer: {row}"
                );
            }
        }
    }
    for name in [
        "| scripted |",
        "| zero |",
        "| mlp | eais |",
        "| mlp | uniform |",
    ] {
        assert!(
            markdown.contains(name),
            "table.md lacks {name}:\n{markdown}"
        );
    }
}
