//! A physics authority that dies and is started again knows no claims: the gateways notice its
//! liveliness token go, wait for its successor and claim their robots again, so the next
//! episode is driven by both of them without anyone restarting a gateway. Every service is its
//! own OS process, all clients of one router (so the links survive the authority).

mod common;

use common::{MATE, Procs, endpoint, spawn, temp_dir};
use std::process::{Child, Command};
use std::time::Duration;

fn episode(join: &[&str]) -> String {
    let out = Command::new(MATE)
        .args([
            "episode",
            "--seed",
            "3",
            "--ticks",
            "150",
            "--gateways",
            "2",
        ])
        .args(join)
        .env("MATE_LOG", "warn")
        .output()
        .expect("run mate episode");
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "mate episode failed: {stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    stdout
}

fn applied(report: &str) -> Vec<u64> {
    report
        .lines()
        .filter(|l| l.trim_start().starts_with("robot ") && l.contains(" applied"))
        .map(|l| {
            let after = l.split(':').nth(1).expect("robot line");
            after
                .split_whitespace()
                .next()
                .and_then(|n| n.parse().ok())
                .expect("applied count")
        })
        .collect()
}

#[test]
fn gateways_claim_again_when_the_authority_is_restarted() {
    let (ep, out) = (endpoint(), temp_dir("restart"));
    let out_arg = out.to_str().expect("utf-8 path");
    let join = [
        "--session",
        "rs",
        "--mode",
        "client",
        "--connect",
        ep.as_str(),
    ];
    let mut procs = Procs(Vec::new());
    procs.0.push(spawn(&["router", "--listen", ep.as_str()]));
    std::thread::sleep(Duration::from_millis(300));
    let authority = |procs: &mut Procs| -> usize {
        procs.0.push(spawn(&[&["authority"][..], &join].concat()));
        procs.0.len() - 1
    };
    let first = authority(&mut procs);
    procs.0.push(spawn(
        &[&["recorder", "--out", out_arg][..], &join].concat(),
    ));
    for robot in ["0", "1"] {
        procs.0.push(spawn(
            &[&["gateway", "--robot", robot, "--seed", "3"][..], &join].concat(),
        ));
    }
    let before = episode(&join);
    assert_eq!(applied(&before), vec![150, 150], "{before}");

    // Kill the authority outright (no leave, no goodbye) and start another.
    let killed: &mut Child = &mut procs.0[first];
    killed.kill().expect("kill authority");
    killed.wait().expect("reap authority");
    std::thread::sleep(Duration::from_secs(1));
    authority(&mut procs);
    // The gateways rejoin within a second or two of the new token; give them a few.
    std::thread::sleep(Duration::from_secs(4));
    let after = episode(&join);
    assert_eq!(
        applied(&after),
        vec![150, 150],
        "both gateways must drive the new authority's episode: {after}"
    );
    drop(procs);
    let _ = std::fs::remove_dir_all(out);
}
