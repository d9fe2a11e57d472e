//! A frozen operator (SIGSTOP on its gateway process) puts its robot in safe hold within the
//! stale limit, the other robot goes on untouched, and after SIGCONT motion resumes only on a
//! fresh command: nothing the gateway computed for the ticks it slept through is applied.
//! A killed gateway (SIGKILL) replaced by a new process that claims the same robot (a rejoin)
//! gives the same: safe hold within the stale limit, then only the new process's commands.

mod common;

use common::{MATE, Procs, endpoint, mcap_files, spawn, temp_dir};
use mate_proto::v1;
use std::process::Command;
use std::time::Duration;

fn signal(pid: u32, sig: &str) {
    assert!(
        Command::new("kill")
            .arg(sig)
            .arg(pid.to_string())
            .status()
            .expect("kill")
            .success()
    );
}

#[test]
fn a_frozen_gateway_is_held_and_resumes_only_fresh() {
    let (ep, out) = (endpoint(), temp_dir("freeze"));
    let out_arg = out.to_str().expect("utf-8");
    let mut procs = Procs(Vec::new());
    procs.0.push(spawn(&[
        "authority",
        "--session",
        "freeze",
        "--listen",
        &ep,
    ]));
    std::thread::sleep(Duration::from_millis(300));
    procs.0.push(spawn(&[
        "recorder",
        "--session",
        "freeze",
        "--connect",
        &ep,
        "--out",
        out_arg,
    ]));
    procs.0.push(spawn(&[
        "gateway",
        "--session",
        "freeze",
        "--connect",
        &ep,
        "--robot",
        "0",
    ]));
    procs.0.push(spawn(&[
        "gateway",
        "--session",
        "freeze",
        "--connect",
        &ep,
        "--robot",
        "1",
    ]));
    let frozen = procs.0[2].id();
    let run = Command::new(MATE)
        .args([
            "episode",
            "--session",
            "freeze",
            "--connect",
            &ep,
            "--pace",
            "realtime",
            "--ticks",
            "250",
            "--seed",
            "2",
        ])
        .env("MATE_LOG", "warn")
        .spawn()
        .expect("episode");
    std::thread::sleep(Duration::from_millis(2500));
    signal(frozen, "-STOP");
    std::thread::sleep(Duration::from_millis(1200));
    signal(frozen, "-CONT");
    let status = run.wait_with_output().expect("episode").status;
    assert!(status.success());
    drop(procs);

    check_hold_and_fresh_resume(&out);
    let _ = std::fs::remove_dir_all(out);
}

/// Robot 0 went into safe hold within the stale limit and left it only on a fresh command newer
/// than anything before the gap; robot 1 was never held and its commands kept their order.
fn check_hold_and_fresh_resume(out: &std::path::Path) {
    let files = mcap_files(out);
    let bytes = std::fs::read(&files[0]).expect("read");
    let mut by_robot: [Vec<(u64, i32, u64)>; 2] = [Vec::new(), Vec::new()];
    for m in mcap::MessageStream::new(&bytes).expect("mcap") {
        let m = m.expect("message");
        if m.channel
            .schema
            .as_ref()
            .is_some_and(|s| s.name == "mate.v1.RobotState")
        {
            let s: v1::RobotState = mate_codec::decode_untagged(&m.data).expect("state");
            by_robot[s.robot_index as usize].push((
                s.tick,
                s.command_status,
                s.applied_command_seq,
            ));
        }
    }
    for r in &mut by_robot {
        // Tick 0 is the initial state, before any command (reported as held).
        r.retain(|&(tick, _, _)| tick > 0);
        r.sort();
    }
    let status_of =
        |x: i32| v1::CommandStatus::try_from(x).unwrap_or(v1::CommandStatus::Unspecified);
    let r0 = &by_robot[0];
    let hold_start = r0
        .iter()
        .position(|&(_, s, _)| status_of(s) == v1::CommandStatus::SafeHold)
        .expect("robot 0 must go into safe hold");
    let last_fresh = r0[..hold_start]
        .iter()
        .rposition(|&(_, s, _)| status_of(s) == v1::CommandStatus::Fresh)
        .expect("fresh before the freeze");
    let gap_ticks = r0[hold_start].0 - r0[last_fresh].0;
    // Held on the last command for at most the stale limit (12 ticks = 240 ms), then safe hold.
    assert!(
        gap_ticks <= 13,
        "safe hold came {gap_ticks} ticks after the last fresh command"
    );
    let release = r0[hold_start..]
        .iter()
        .position(|&(_, s, _)| status_of(s) != v1::CommandStatus::SafeHold)
        .map(|i| i + hold_start)
        .expect("robot 0 must resume");
    assert_eq!(
        status_of(r0[release].1),
        v1::CommandStatus::Fresh,
        "the hold is left only on a fresh command, never on the backlog"
    );
    let seq_before = r0[last_fresh].2;
    assert!(
        r0[release..].iter().all(|&(_, _, seq)| seq > seq_before),
        "a command from before the gap was applied after it"
    );
    let r1 = &by_robot[1];
    assert!(
        r1.iter()
            .all(|&(_, s, _)| status_of(s) != v1::CommandStatus::SafeHold),
        "the other robot must not be held"
    );
    // Its late or held ticks come from the VM's scheduling jitter, spread over the whole episode,
    // so they are not asserted on; its commands keep their order.
    assert!(
        r1.windows(2).all(|w| w[1].2 >= w[0].2),
        "robot 1's applied commands went backwards"
    );
}

#[test]
fn a_killed_gateway_is_held_and_a_rejoining_one_drives_fresh() {
    let (ep, out) = (endpoint(), temp_dir("rejoin"));
    let out_arg = out.to_str().expect("utf-8");
    let mut procs = Procs(Vec::new());
    procs.0.push(spawn(&[
        "authority",
        "--session",
        "rejoin",
        "--listen",
        &ep,
    ]));
    std::thread::sleep(Duration::from_millis(300));
    procs.0.push(spawn(&[
        "recorder",
        "--session",
        "rejoin",
        "--connect",
        &ep,
        "--out",
        out_arg,
    ]));
    let gateway = |robot: &str| {
        spawn(&[
            "gateway",
            "--session",
            "rejoin",
            "--connect",
            &ep,
            "--robot",
            robot,
        ])
    };
    procs.0.push(gateway("0"));
    procs.0.push(gateway("1"));
    let run = Command::new(MATE)
        .args([
            "episode",
            "--session",
            "rejoin",
            "--connect",
            &ep,
            "--pace",
            "realtime",
            "--ticks",
            "300",
            "--seed",
            "3",
        ])
        .env("MATE_LOG", "warn")
        .spawn()
        .expect("episode");
    std::thread::sleep(Duration::from_millis(2500));
    signal(procs.0[2].id(), "-KILL");
    let _ = procs.0[2].wait();
    std::thread::sleep(Duration::from_millis(1000));
    // The same device id claims robot 0 again: the authority rotates the token.
    procs.0.push(gateway("0"));
    let status = run.wait_with_output().expect("episode").status;
    assert!(status.success());
    drop(procs);
    check_hold_and_fresh_resume(&out);
    let _ = std::fs::remove_dir_all(out);
}
