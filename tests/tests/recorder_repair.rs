//! Nothing lost: with 5 % of the recorder's incoming samples dropped, the closed episode still
//! has every tick, repaired from the authority's history, and a third-party reader agrees.

use mate::inproc::{InProcessMesh, MeshPlan};
use mate::orchestrate::{EpisodeRequest, run_episode};
use mate_keyspace::Keys;
use mate_mesh::{MeshConfig, Shutdown};
use mate_proto::v1;
use mate_tests::{repo_root, temp_dir, within};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn five_percent_loss_is_repaired_to_full_coverage() {
    let out = temp_dir("loss");
    let session = MeshConfig::embedded().open().await.expect("session");
    let plan = MeshPlan {
        session: "loss".into(),
        task: "open-floor".into(),
        out_dir: None,
        gateways: vec![0, 1],
        seed: 2,
        renderers: 0,
        eais: false,
    };
    let mesh = InProcessMesh::start(&session, &plan);
    let shutdown = Shutdown::new();
    let recorder = mate_recorder::RecorderConfig {
        session: "loss".into(),
        out_dir: out.clone(),
        inject_loss_fraction: 0.05,
        ..Default::default()
    };
    let rec = tokio::spawn(mate_recorder::run(
        recorder,
        session.clone(),
        shutdown.clone(),
    ));
    let request = EpisodeRequest {
        task: String::new(),
        seed: 2,
        ticks: 600,
        mode: v1::TickMode::Lockstep,
        gateways: 2,
        wait_manifest: false,
        tags: Vec::new(),
    };
    let result = within(
        120,
        run_episode(&session, &Keys::new("loss").expect("keys"), &request),
    )
    .await
    .expect("episode");
    shutdown.trigger();
    within(30, rec).await.expect("join").expect("recorder");
    mesh.stop().await.expect("stop");
    let _ = session.close().await;

    assert!(result.closed.complete, "{result}");
    assert_eq!(result.closed.ticks_recorded, 601, "{result}");
    let inspection = mate_recorder::inspect::inspect(result.closed.path.as_ref()).expect("inspect");
    let manifest = &inspection.metadata["mate.episode"];
    let injected: u64 = manifest["injected_losses"].parse().expect("count");
    let repaired: u64 = manifest["repaired_samples"].parse().expect("count");
    assert!(injected > 100, "loss injection did not happen ({injected})");
    assert!(
        repaired >= injected * 9 / 10,
        "repaired {repaired} of {injected} lost samples"
    );
    assert_eq!(manifest["tick_coverage"], "1.000000");
    let commands: u64 = inspection
        .channels
        .values()
        .filter(|c| c.schema == "mate.v1.Command")
        .map(|c| c.messages)
        .sum();
    assert_eq!(commands, 1200, "lost commands are repaired too");
    let check = std::process::Command::new("python3")
        .arg(repo_root().join("tests/python/check_episode.py"))
        .arg(&result.closed.path)
        .output()
        .expect("python3");
    assert!(
        check.status.success(),
        "{}{}",
        String::from_utf8_lossy(&check.stdout),
        String::from_utf8_lossy(&check.stderr)
    );
    let _ = std::fs::remove_dir_all(out);
}
