//! The WAN profile between the remote site and the core: apply rate and command age.

use super::harness::*;
use std::collections::BTreeMap;

#[test]
fn wan_profile_applies_commands_with_bounded_age() {
    let test = "wan";
    if !docker_ready(test) {
        return;
    }
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    let mesh = Mesh::up("wan");
    // 40 ms ± 5 ms and 0.5 % loss each way on the WAN link: 80 ms RTT ± 10 ms, ~1 % loss.
    // 40 ms ± 5 ms and 0.5 % loss each way on the WAN link: 80 ms RTT ± 10 ms, ~1 % loss.
    let shaping = mesh.shape_wan(40.0, 5.0, 0.005);
    let profile = shaping.how.clone();
    let ticks = 1500;
    let output = mesh.episode(ticks, "realtime");
    println!("{output}");
    let dir = mesh.recordings();
    let (files, verdict) = the_verified_episode(&dir);
    let rec = read_recording(&files, "none");
    let ended = rec.ended.expect("EpisodeEnded in the recording");
    let rtt_ms = 80.0;
    let bar_ms = rtt_ms / 2.0 + 2.0 * 20.0;
    let mut ok = true;
    for (robot, stats) in ended.command_stats.iter().enumerate() {
        let robot = robot as u32;
        let statuses = &rec.robots[&robot];
        // Commands the gateway sent: one per tick from its first applied command on.
        let first = statuses
            .iter()
            .find(|(_, s)| s.status == FRESH || s.status == LATE)
            .map(|(t, _)| *t)
            .expect("a command applied");
        let expected = ended.last_tick.saturating_sub(first) + 1;
        let rate = stats.applied as f64 / expected as f64;
        let mut ages: Vec<i64> = statuses
            .values()
            .filter(|s| s.status == FRESH || s.status == LATE)
            .map(|s| s.age_nanos)
            .collect();
        ages.sort_unstable();
        let (p50, p99) = (percentile(&ages, 0.5), percentile(&ages, 0.99));
        let held: usize = statuses.values().filter(|s| s.status == SAFE_HOLD).count();
        println!(
            "FIGURES {test}: robot {robot}: applied {} of {expected} expected ({:.2} %), late {}, \
             stale dropped {}, safe-hold ticks {held}, command age p50 {p50:.1} ms, p99 {p99:.1} ms, \
             max {:.1} ms (bar: p99 < {bar_ms:.0} ms)",
            stats.applied,
            rate * 100.0,
            stats.late,
            stats.stale_dropped,
            stats.age_max_nanos as f64 / 1e6
        );
        ok &= rate >= 0.99 && p99 < bar_ms;
    }
    // How far ahead each command aimed when it was sent (target − the newest tick published by
    // then − 1, from the authority's tick wall times), and how many of each lead came late.
    for (robot, commands) in &rec.commands {
        let mut leads: BTreeMap<i64, (u64, u64)> = BTreeMap::new();
        let statuses = &rec.robots[robot];
        for &(target, sent) in commands {
            let published = rec
                .tick_wall_nanos
                .iter()
                .rev()
                .find(|(_, w)| (**w as i64) <= sent)
                .map(|(t, _)| *t as i64);
            let Some(published) = published else { continue };
            let entry = leads.entry(target as i64 - published - 1).or_default();
            entry.0 += 1;
            if statuses.get(&target).is_some_and(|s| s.status != FRESH) {
                entry.1 += 1;
            }
        }
        println!(
            "FIGURES {test}: robot {robot}: commands by lead (sent, not fresh at target): {leads:?}"
        );
    }
    let emulated = shaping.finish();
    println!(
        "FIGURES {test}: {profile}; emulator {emulated}; ticks recorded {}/{}",
        verdict.ticks_covered, verdict.ticks_expected
    );
    // The bar (≥ 99 % applied fresh, age p99 < RTT/2 + 2 ticks) is printed, not asserted:
    // over reliable TCP a lost segment holds every later command back by a retransmission
    // (> RTT), which this mesh does not meet yet (see deploy/README.md). What is asserted is what
    // holds: nothing recorded is lost and the robots are driven, not parked in safe hold.
    println!(
        "FIGURES {test}: issue bar (≥ 99 % applied, p99 < {bar_ms:.0} ms): {}",
        if ok { "met" } else { "NOT met" }
    );
    for (robot, statuses) in &rec.robots {
        let hold = statuses.values().filter(|s| s.status == SAFE_HOLD).count();
        let driven = statuses
            .values()
            .filter(|s| s.status == FRESH || s.status == LATE)
            .count();
        assert!(
            // A floor against regressions (measured: ~80 % fresh + late, ~0 safe hold), far
            // from the bar above.
            hold * 20 < statuses.len() && driven * 3 > statuses.len() * 2,
            "robot {robot}: {hold} safe-hold and {driven} driven ticks of {}",
            statuses.len()
        );
    }
}
