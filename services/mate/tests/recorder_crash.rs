//! The recorder survives what kills other recorders: kill -9 mid-episode then a restart (the files
//! verify, the restarted one backfilled from history), a restart after the history has dropped the
//! episode's first ticks (the earlier file holds them), and SIGTERM (the file is finalized with
//! its manifest, marked incomplete).

mod common;

use common::{MATE, Procs, endpoint, mcap_files, spawn, spawn_captured, temp_dir, terminate};
use std::process::Command;
use std::time::Duration;

fn mesh(endpoint: &str, out: &str) -> Procs {
    mesh_with(endpoint, out, &[])
}

/// The mesh, the authority started with `authority_args` added.
fn mesh_with(endpoint: &str, out: &str, authority_args: &[&str]) -> Procs {
    let mut procs = Procs(Vec::new());
    let mut args = vec!["authority", "--session", "crash", "--listen", endpoint];
    args.extend_from_slice(authority_args);
    procs.0.push(spawn(&args));
    std::thread::sleep(Duration::from_millis(300));
    for robot in ["0", "1"] {
        procs.0.push(spawn(&[
            "gateway",
            "--session",
            "crash",
            "--connect",
            endpoint,
            "--robot",
            robot,
        ]));
    }
    procs.0.push(spawn_recorder(endpoint, out));
    procs
}

/// A recorder of the session writing into `out`.
fn spawn_recorder(endpoint: &str, out: &str) -> std::process::Child {
    spawn(&[
        "recorder",
        "--session",
        "crash",
        "--connect",
        endpoint,
        "--out",
        out,
    ])
}

/// The output of `mate episode`, which must have succeeded.
fn succeeded(run: std::process::Child) -> String {
    let output = run.wait_with_output().expect("episode");
    let stdout = String::from_utf8_lossy(&output.stdout).into_owned();
    assert!(output.status.success(), "episode: {stdout}");
    stdout
}

fn episode(endpoint: &str) -> std::process::Child {
    spawn_captured(&[
        "episode",
        "--session",
        "crash",
        "--connect",
        endpoint,
        "--pace",
        "realtime",
        "--ticks",
        "300",
        "--seed",
        "9",
    ])
}

#[test]
fn kill_9_then_restart_loses_no_tick_and_both_files_verify() {
    let (ep, out) = (endpoint(), temp_dir("kill9"));
    let out_arg = out.to_str().expect("utf-8");
    let mut procs = mesh(&ep, out_arg);
    let run = episode(&ep);
    std::thread::sleep(Duration::from_millis(3500));
    let recorder = procs.0.pop().expect("recorder");
    let mut recorder = recorder;
    recorder.kill().expect("kill -9");
    recorder.wait().expect("reap");
    std::thread::sleep(Duration::from_millis(800));
    procs.0.push(spawn_recorder(&ep, out_arg));
    let stdout = succeeded(run);
    assert!(
        stdout.contains("301/301 recorded, 0 missing"),
        "the restarted recorder must backfill: {stdout}"
    );
    drop(procs);

    let files = mcap_files(&out);
    assert_eq!(
        files.len(),
        2,
        "the killed file and the resumed one: {files:?}"
    );
    let cut = files
        .iter()
        .find(|p| !p.to_string_lossy().contains(".r1."))
        .expect("original");
    let resumed = files
        .iter()
        .find(|p| p.to_string_lossy().contains(".r1."))
        .expect("resumed");
    let both = Command::new(MATE)
        .arg("verify")
        .args(&files)
        .output()
        .expect("verify");
    assert!(
        both.status.success(),
        "{}",
        String::from_utf8_lossy(&both.stdout)
    );
    let alone = mate_recorder::verify::verify(std::slice::from_ref(cut)).expect("verify cut");
    assert!(
        !alone.files[0].finalized,
        "a killed writer cannot have finalized"
    );
    assert!(
        alone.files[0].messages > 0,
        "finished chunks of the killed file stay readable"
    );
    assert_eq!(alone.files[0].decode_errors, 0);
    let resumed_alone =
        mate_recorder::verify::verify(std::slice::from_ref(resumed)).expect("verify resumed");
    assert!(resumed_alone.ok, "{resumed_alone}");
    let recovered = out.join("recovered.mcap");
    let status = Command::new(MATE)
        .arg("recover")
        .arg(cut)
        .arg("--out")
        .arg(&recovered)
        .status()
        .expect("recover");
    assert!(status.success());
    let check = mate_recorder::verify::verify(&[recovered]).expect("verify recovered");
    assert!(check.files[0].finalized);
    assert_eq!(
        check.files[0].messages, alone.files[0].messages,
        "recover keeps every readable message"
    );
    let _ = std::fs::remove_dir_all(out);
}

/// The authority keeps 2 s of history; the recorder is stopped 3.5 s into the episode and
/// restarted at once. The resumed file cannot hold the first ticks, the earlier file does: the
/// recording (both) is complete and the resumed file's manifest says where the rest is.
#[test]
fn a_restart_after_the_history_moved_on_is_completed_by_the_earlier_file() {
    let (ep, out, cfg_dir) = (endpoint(), temp_dir("late"), temp_dir("late-cfg"));
    let config = cfg_dir.join("authority.toml");
    std::fs::write(&config, "history_secs = 2.0\n").expect("config");
    let out_arg = out.to_str().expect("utf-8");
    let mut procs = mesh_with(&ep, out_arg, &["--config", config.to_str().expect("utf-8")]);
    let run = episode(&ep);
    std::thread::sleep(Duration::from_millis(3500));
    let recorder = procs.0.pop().expect("recorder");
    terminate(&recorder);
    let mut recorder = recorder;
    assert!(recorder.wait().expect("recorder exit").success());
    procs.0.push(spawn_recorder(&ep, out_arg));
    let stdout = succeeded(run);
    assert!(stdout.contains("301/301 recorded, 0 missing"), "{stdout}");
    drop(procs);

    let files = mcap_files(&out);
    assert_eq!(files.len(), 2, "{files:?}");
    let resumed = files
        .iter()
        .find(|p| p.to_string_lossy().contains(".r1."))
        .expect("resumed");
    let manifest = &mate_recorder::inspect::inspect(resumed)
        .expect("inspect")
        .metadata["mate.episode"];
    assert_eq!(manifest["complete"], "true", "{manifest:?}");
    let in_file: u64 = manifest["ticks_in_this_file"].parse().expect("count");
    let from_earlier: u64 = manifest["ticks_from_earlier_files"].parse().expect("count");
    let resumed_from: u64 = manifest["resumed_from_tick"].parse().expect("tick");
    assert!(
        resumed_from > 0 && from_earlier > 0,
        "the history must have moved on before the restart: {manifest:?}"
    );
    assert_eq!(in_file + from_earlier, 301, "{manifest:?}");
    let original = files.iter().find(|p| *p != resumed).expect("original");
    let name = original.file_name().expect("name").to_string_lossy();
    assert!(
        manifest["earlier_files"].contains(name.as_ref()),
        "{manifest:?}"
    );
    assert!(stdout.contains("resumed"), "{stdout}");
    // Alone, the resumed file lacks the first ticks; with the earlier file nothing is missing.
    let alone = mate_recorder::verify::verify(std::slice::from_ref(resumed)).expect("verify");
    assert_eq!(alone.missing_ticks.len() as u64, from_earlier, "{alone}");
    let both = mate_recorder::verify::verify(&files).expect("verify");
    assert!(both.ok && both.missing_ticks.is_empty(), "{both}");
    let _ = std::fs::remove_dir_all(out);
    let _ = std::fs::remove_dir_all(cfg_dir);
}

#[test]
fn sigterm_finalizes_the_file_with_its_manifest() {
    let (ep, out) = (endpoint(), temp_dir("sigterm"));
    let out_arg = out.to_str().expect("utf-8");
    let mut procs = mesh(&ep, out_arg);
    let run = episode(&ep);
    std::thread::sleep(Duration::from_millis(2500));
    let mut recorder = procs.0.pop().expect("recorder");
    terminate(&recorder);
    let status = recorder.wait().expect("recorder exit");
    assert!(
        status.success(),
        "the recorder drains on SIGTERM and exits cleanly: {status}"
    );
    let _ = run.wait_with_output();
    drop(procs);
    let files = mcap_files(&out);
    assert_eq!(files.len(), 1);
    let inspection = mate_recorder::inspect::inspect(&files[0]).expect("inspect");
    assert!(
        inspection.finalized,
        "SIGTERM must leave a finalized file, not an empty or cut one"
    );
    let manifest = &inspection.metadata["mate.episode"];
    assert_eq!(manifest["complete"], "false");
    assert!(
        manifest["problems"].contains("shut down before the episode ended"),
        "{manifest:?}"
    );
    let ticks: u64 = manifest["ticks_recorded"].parse().expect("ticks");
    assert!(ticks > 50, "ticks recorded before SIGTERM: {ticks}");
    let _ = std::fs::remove_dir_all(out);
}
