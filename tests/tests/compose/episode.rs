//! An episode end to end, then a clean shutdown: every recording verifies.

use super::harness::*;
use std::time::{Duration, Instant};

#[test]
fn compose_episode_records_and_a_clean_shutdown_leaves_every_recording_verified() {
    let test = "compose_episode";
    if !docker_ready(test) {
        return;
    }
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    let mesh = Mesh::up("ep");
    let began = Instant::now();
    let output = mesh.episode(500, "lockstep");
    let episode_secs = began.elapsed().as_secs_f64();
    println!("{output}");
    // A second episode is still running when everything is stopped: the recorder must finalize
    // it on SIGTERM, so every file verifies.
    let mut args = vec![
        "run", "-d", "console", "episode", "--ticks", "100000", "--pace", "realtime",
    ];
    let client = Mesh::client_args("console");
    args.extend(client.iter().map(String::as_str));
    mesh.compose_ok(&args);
    std::thread::sleep(Duration::from_secs(6));
    mesh.compose_ok(&["stop", "-t", "20"]);
    let dir = mesh.recordings();
    let episodes = episode_files(&dir);
    println!(
        "FIGURES {test}: first episode 500 ticks lockstep in {episode_secs:.1} s (wall, incl. start-up of the console)"
    );
    assert!(
        episodes.len() >= 2,
        "expected the finished and the stopped episode: {episodes:?}"
    );
    for (episode, files) in &episodes {
        let verdict = verify(files);
        println!(
            "FIGURES {test}: {episode}: {} files, {}/{} ticks, {} missing, ok {}",
            files.len(),
            verdict.ticks_covered,
            verdict.ticks_expected,
            verdict.missing_ticks.len(),
            verdict.ok
        );
        assert!(verdict.ok, "{episode} does not verify: {verdict:?}");
        assert!(verdict.missing_ticks.is_empty(), "{episode}: {verdict:?}");
    }
    let finished = episodes
        .values()
        .map(|f| verify(f))
        .find(|v| v.ticks_expected == 501)
        .expect("the 500-tick episode");
    assert_eq!(finished.ticks_covered, 501);
}
