//! Collection efficiency in the episode manifest: one operator session collects a short attempt
//! that does not succeed, then a successful one; the manifest of each says what it cost (the
//! reset before it counted from the previous episode's end), and only the success counts towards
//! the session's wall time per success, as the paper counts it.

use mate_proto::v1;
use mate_recorder::inspect::{Collection, inspect};
use mate_tests::{task_episodes, temp_dir, within};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_manifest_counts_resets_and_leaves_failed_attempts_out() {
    let out = temp_dir("collection");
    // Seed 0 of bottle-handoff succeeds (the README's demo); 40 ticks of it cannot.
    let results = within(
        300,
        task_episodes(
            "bottle-handoff",
            &out,
            &[(0, 40), (0, 2_000)],
            v1::TickMode::Lockstep,
        ),
    )
    .await
    .expect("episodes");
    let [short, full] = &results[..] else {
        panic!("two episodes, got {}", results.len())
    };
    assert_ne!(short.ended.outcome, v1::EpisodeOutcome::Success as i32);
    assert_eq!(
        full.ended.outcome,
        v1::EpisodeOutcome::Success as i32,
        "{}",
        full.ended.reason
    );
    let collection = |r: &mate::orchestrate::EpisodeResult| -> Collection {
        let inspection = inspect(std::path::Path::new(&r.closed.path)).expect("inspect");
        inspection
            .collection
            .unwrap_or_else(|| panic!("{}: no collection figures", r.closed.path))
    };
    let (a, b) = (collection(short), collection(full));
    let run_secs = |r: &mate::orchestrate::EpisodeResult| {
        (r.ended.end_wall_nanos - r.started.start_wall_nanos) as f64 / 1e9
    };

    assert!(!a.counted);
    assert_eq!(a.session_successes, 0);
    assert_eq!(a.session_wall_per_success_secs, None);
    // The session's first attempt: its reset is its own set-up, from the start request.
    assert!(a.reset_secs >= 0.0 && a.reset_secs < 5.0, "{a:?}");
    assert!((a.collection_secs - a.reset_secs - run_secs(short)).abs() < 0.01);

    // The second attempt's reset runs from the first one's end to its own start.
    let gap_secs = (full.started.start_wall_nanos - short.ended.end_wall_nanos) as f64 / 1e9;
    assert!(
        (b.reset_secs - gap_secs).abs() < 0.01,
        "{b:?} vs {gap_secs}"
    );
    assert!((b.collection_secs - b.reset_secs - run_secs(full)).abs() < 0.01);
    assert!(b.counted);
    assert_eq!(b.session_successes, 1);
    // The failed attempt is left out: wall time per success is the success's own cost.
    let per_success = b.session_wall_per_success_secs.expect("per success");
    assert!((per_success - b.collection_secs).abs() < 0.002, "{b:?}");
    let _ = std::fs::remove_dir_all(out);
}
