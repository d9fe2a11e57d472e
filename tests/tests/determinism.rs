//! Contract: record(seed) == record(seed), compared as bytes of every world-state payload; a
//! different seed gives a different world.

use mate_proto::v1;
use mate_tests::{demo_episode, temp_dir, within, world_states};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn lockstep_runs_with_the_same_seed_record_identical_world_states() {
    let (a, b, c) = (temp_dir("det-a"), temp_dir("det-b"), temp_dir("det-c"));
    let ra = within(120, demo_episode(&a, 11, 300, v1::TickMode::Lockstep))
        .await
        .expect("run a");
    let rb = within(120, demo_episode(&b, 11, 300, v1::TickMode::Lockstep))
        .await
        .expect("run b");
    let rc = within(120, demo_episode(&c, 12, 300, v1::TickMode::Lockstep))
        .await
        .expect("run c");
    let (wa, wb, wc) = (
        world_states(ra.closed.path.as_ref()),
        world_states(rb.closed.path.as_ref()),
        world_states(rc.closed.path.as_ref()),
    );
    assert_eq!(wa.len(), 301);
    assert_eq!(
        wa, wb,
        "same seed, same commands: world states must be byte-identical"
    );
    assert_ne!(wa, wc, "another seed must give another world");
    for dir in [a, b, c] {
        let _ = std::fs::remove_dir_all(dir);
    }
}

/// Contract: replay(record) == record. Each two-robot scene's lockstep recording, and a realtime
/// one (where commands may be late or held), is re-run from its applied commands and every world
/// state must come out byte for byte.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn replaying_a_recording_reproduces_every_world_state() {
    let scenes = mate_tests::scenes_with_robots(2);
    let mut runs: Vec<(String, v1::TickMode)> = scenes
        .into_iter()
        .map(|t| (t, v1::TickMode::Lockstep))
        .collect();
    runs.push(("open-floor".into(), v1::TickMode::Realtime));
    for (task, mode) in runs {
        let out = temp_dir("replay");
        let result = within(120, mate_tests::task_episode(&task, &out, 3, 200, mode))
            .await
            .unwrap_or_else(|e| panic!("{task}: {e:#}"));
        let report =
            mate_authority::replay::replay_check(result.closed.path.as_ref()).expect("replay");
        assert!(report.identical(), "{task} {mode:?}: {report}");
        assert_eq!(
            report.ticks_compared, result.closed.ticks_expected,
            "{task}: {report}"
        );
        let _ = std::fs::remove_dir_all(out);
    }
}
