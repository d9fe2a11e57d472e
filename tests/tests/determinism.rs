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
