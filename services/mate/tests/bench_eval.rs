//! `mate bench --eval` measures what it says on a short real run: one round-trip sample per tick
//! the policy drove, percentiles in order and above the transport's floor, finite ratios
//! against the raw baselines, and trials that ran in simulated time.

mod common;

use common::MATE;
use std::process::Command;

const TICKS: u64 = 100;

fn number(report: &serde_json::Value, path: &[&str]) -> f64 {
    let mut value = report;
    for key in path {
        value = &value[*key];
    }
    value
        .as_f64()
        .unwrap_or_else(|| panic!("{} is not a number in {report}", path.join(".")))
}

fn assert_percentiles(report: &serde_json::Value, figure: &str) -> (f64, f64) {
    let p50 = number(report, &[figure, "p50_us"]);
    let p99 = number(report, &[figure, "p99_us"]);
    assert!(
        p50.is_finite() && p50 >= 0.0 && p50 <= p99 && p99.is_finite(),
        "{figure}: p50 {p50} us, p99 {p99} us"
    );
    (p50, p99)
}

#[test]
fn bench_eval_reports_a_round_trip_per_tick_and_trials_in_sim_time() {
    let out = Command::new(MATE)
        .args([
            "bench",
            "--eval",
            "--ticks",
            &TICKS.to_string(),
            "--trials",
            "1",
            "--repeats",
            "1",
            "--json",
        ])
        .env("MATE_LOG", "warn")
        .output()
        .expect("mate");
    assert!(
        out.status.success(),
        "mate bench --eval: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: serde_json::Value = serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|e| panic!("no JSON ({e}): {}", String::from_utf8_lossy(&out.stdout)));

    // Every tick of the episode was the policy's: its command applied fresh, matched to its
    // observation.
    assert_eq!(report["round_trip_samples"], TICKS, "{report}");
    let (trip, _) = assert_percentiles(&report, "round_trip");
    let (to_policy, _) = assert_percentiles(&report, "observation_to_policy");
    let (to_applied, _) = assert_percentiles(&report, "answer_to_applied");
    let (reaction, _) = assert_percentiles(&report, "policy_reaction");
    let (one_way, _) = assert_percentiles(&report, "raw_one_way");
    let (ping_pong, _) = assert_percentiles(&report, "raw_ping_pong");
    // The round trip contains both of its halves, and a ping-pong both of its hops.
    assert!(
        trip >= to_policy && trip >= reaction && trip >= to_applied,
        "round trip {trip} us shorter than a part ({to_policy}, {reaction}, {to_applied}): {report}"
    );
    assert!(
        ping_pong >= one_way,
        "ping-pong {ping_pong} us < one-way {one_way} us"
    );
    for ratio in ["ratio_vs_ping_pong", "ratio_vs_one_way"] {
        let r = number(&report, &[ratio]);
        assert!(r.is_finite() && r > 0.0, "{ratio} = {r}");
    }
    assert!(number(&report, &["round_trip_ticks_per_sec"]) > 0.0);

    // One trial of each kind, each ran its ticks in simulated time (or ended on the task).
    for kind in ["policy_trials", "scripted_trials"] {
        let trials = report[kind].as_array().expect(kind);
        assert_eq!(trials.len(), 1, "{kind}: {report}");
        let sim = number(&trials[0], &["sim_secs"]);
        assert!(
            sim > 0.0 && sim <= TICKS as f64 * 0.02 + 1e-9,
            "{kind}: {sim} s of sim time for {TICKS} ticks"
        );
        assert!(number(&trials[0], &["wall_secs"]) > 0.0);
    }
    for figure in [
        "policy_x_real_time",
        "scripted_x_real_time",
        "ratio_policy_vs_scripted",
    ] {
        let x = number(&report, &[figure]);
        assert!(x.is_finite() && x > 0.0, "{figure} = {x}");
    }
}
