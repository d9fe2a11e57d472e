//! Faults in one episode: renderer killed, gateway partitioned, recorder restarted, site
//! router killed; 0 ticks lost in the recording.

use super::harness::*;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::Command;
use std::time::Duration;

#[test]
fn faults_lose_no_recorded_tick() {
    let test = "faults";
    if !docker_ready(test) {
        return;
    }
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    let mesh = Mesh::up("flt");
    let ticks = 2500u64; // 50 s realtime
    let mut args = vec![
        "run", "-d", "console", "episode", "--pace", "realtime", "--ticks",
    ];
    let tick_arg = ticks.to_string();
    args.push(&tick_arg);
    let client = Mesh::client_args("console");
    args.extend(client.iter().map(String::as_str));
    let console = mesh.compose_ok(&args).trim().to_owned();
    let wall = || mate_mesh::wall_nanos() as u64;
    let mut faults: Vec<(&str, u64, u64)> = Vec::new(); // (what, start wall, end wall)
    std::thread::sleep(Duration::from_secs(8));

    let t = wall();
    mesh.compose_ok(&["kill", "renderer-1"]);
    faults.push(("kill renderer-1", t, wall()));
    std::thread::sleep(Duration::from_secs(5));

    // A partition, not a disconnect: every packet in and out dropped (the TCP link stays open,
    // as when a site's uplink goes dark), from the host in the container's network namespace.
    let t = wall();
    mesh.in_netns(
        "gateway-bob",
        "iptables -I INPUT -j DROP && iptables -I OUTPUT -j DROP",
    );
    std::thread::sleep(Duration::from_secs(2));
    mesh.in_netns(
        "gateway-bob",
        "iptables -D INPUT -j DROP && iptables -D OUTPUT -j DROP",
    );
    faults.push(("partition gateway-bob 2 s", t, wall()));
    std::thread::sleep(Duration::from_secs(7));

    let t = wall();
    mesh.compose_ok(&["restart", "-t", "10", "recorder"]);
    faults.push(("restart recorder", t, wall()));
    std::thread::sleep(Duration::from_secs(7));

    let t = wall();
    mesh.compose_ok(&["kill", "router-site"]);
    std::thread::sleep(Duration::from_secs(2));
    mesh.compose_ok(&["start", "router-site"]);
    faults.push(("kill router-site, start it 2 s later", t, wall()));

    // Wait for the console's episode to finish.
    let state = wait_exited(&console, Duration::from_secs(120));
    let logs = run(Command::new("docker").args(["logs", &console]));
    println!("{}", text(&logs));
    // `mate episode` reports the file that runs to the episode's end (the restarted recorder's
    // `.r1.mcap`, which resumed from the authority's history) and lists the earlier, partial
    // one; it exits 0 only if that file is complete.
    println!("FIGURES faults: console `mate episode` exit: {state}");
    assert!(
        state.ends_with(" 0"),
        "`mate episode` failed: {}",
        text(&logs)
    );
    let dir = mesh.recordings();
    let (files, verdict) = the_verified_episode(&dir);
    let rec = read_recording(&files, "none");
    let tick_at = |wall_nanos: u64| {
        rec.tick_wall_nanos
            .iter()
            .find(|(_, w)| **w >= wall_nanos)
            .map(|(t, _)| *t)
    };
    let cameras_per_tick = camera_ticks(&files);
    for (i, (what, start, end)) in faults.iter().enumerate() {
        let (Some(from), to) = (tick_at(*start), tick_at(*end)) else {
            panic!("fault {what} after the episode");
        };
        let to = to.unwrap_or(from);
        // Per robot: ticks not driven by a fresh or late command from the fault on, up to the
        // next fault or the episode's end, and when driving became steady again.
        let until = faults
            .get(i + 1)
            .and_then(|(_, next, _)| tick_at(*next))
            .unwrap_or(ticks + 1);
        let window = from..until;
        let mut effects = Vec::new();
        for (robot, statuses) in &rec.robots {
            let driven = |t: u64| {
                statuses
                    .get(&t)
                    .is_some_and(|s| s.status == FRESH || s.status == LATE)
            };
            let undriven: Vec<u64> = window.clone().filter(|t| !driven(*t)).collect();
            let hold = statuses
                .range(window.clone())
                .filter(|(_, s)| s.status == SAFE_HOLD)
                .count();
            // Recovery: from the fault's end to the first of 25 driven ticks in a row (0.5 s);
            // undriven ticks after that are counted apart (a stray late command, not the fault).
            let steady = (to..until).find(|t| (*t..*t + 25).all(driven));
            let stray = steady.map_or(0, |at| undriven.iter().filter(|t| **t >= at).count());
            effects.push(format!(
                "robot {robot}: {} undriven ticks ({hold} safe hold), {}",
                undriven.len(),
                match steady {
                    _ if undriven.is_empty() => "never undriven".into(),
                    Some(at) => format!(
                        "driven again {:.2} s after the fault ended ({stray} stray undriven ticks later)",
                        at.saturating_sub(to) as f64 * mate_proto::DEFAULT_PERIOD_SECS
                    ),
                    None => "not driven steadily again before the next fault".into(),
                }
            ));
        }
        let frames: u64 = (from..from + 250)
            .map(|t| cameras_per_tick.get(&t).copied().unwrap_or(0))
            .sum();
        let before: u64 = (from.saturating_sub(250)..from)
            .map(|t| cameras_per_tick.get(&t).copied().unwrap_or(0))
            .sum();
        println!(
            "FIGURES {test}: {what} at tick {from}..{to}: {}; camera frames in the 5 s after {frames} (5 s before {before})",
            effects.join("; ")
        );
    }
    println!(
        "FIGURES {test}: {} files, ticks recorded {}/{}, missing {}",
        files.len(),
        verdict.ticks_covered,
        verdict.ticks_expected,
        verdict.missing_ticks.len()
    );
    assert_eq!(verdict.ticks_covered, ticks + 1);
    assert!(
        files.len() >= 2,
        "the restarted recorder writes a second file"
    );
}

/// Camera frames recorded per tick.
fn camera_ticks(files: &[PathBuf]) -> BTreeMap<u64, u64> {
    let mut per_tick = BTreeMap::new();
    for file in files {
        let bytes = std::fs::read(file).expect("read");
        for message in mcap::MessageStream::new(&bytes).expect("mcap") {
            let message = message.expect("message");
            if message
                .channel
                .schema
                .as_ref()
                .is_some_and(|s| s.name == "mate.v1.CameraFrame")
            {
                *per_tick
                    .entry(message.log_time / mate_proto::DEFAULT_PERIOD_NANOS)
                    .or_insert(0) += 1;
            }
        }
    }
    per_tick
}
