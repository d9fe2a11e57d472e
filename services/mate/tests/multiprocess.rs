//! Every service as its own OS process over loopback Zenoh gives the same episode as the
//! in-process mesh: the world-state payloads of both recordings are byte-identical.

use mate::inproc::{InProcessMesh, MeshPlan};
use mate::orchestrate::{EpisodeRequest, run_episode};
use mate_keyspace::Keys;
use mate_mesh::MeshConfig;
use mate_proto::v1;
mod common;

use common::{MATE, Procs as Killed, spawn, temp_dir, world_states};
use std::path::PathBuf;
use std::process::Command;
use std::time::Duration;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn separate_processes_record_the_same_episode_as_one_process() {
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .expect("port")
        .local_addr()
        .expect("addr")
        .port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let out = temp_dir("procs");
    let out_arg = out.to_str().expect("utf-8 path");
    let common = ["--session", "mp"];
    let connect = ["--connect", endpoint.as_str()];
    let mut procs = Killed(Vec::new());
    procs.0.push(spawn(
        &[&["authority", "--listen", endpoint.as_str()][..], &common].concat(),
    ));
    std::thread::sleep(Duration::from_millis(300));
    procs.0.push(spawn(
        &[&["recorder", "--out", out_arg][..], &common, &connect].concat(),
    ));
    procs.0.push(spawn(
        &[
            &["gateway", "--robot", "0", "--seed", "4"][..],
            &common,
            &connect,
        ]
        .concat(),
    ));
    procs.0.push(spawn(
        &[
            &["gateway", "--robot", "1", "--seed", "4"][..],
            &common,
            &connect,
        ]
        .concat(),
    ));
    let episode = Command::new(MATE)
        .args(
            [
                &[
                    "episode",
                    "--seed",
                    "4",
                    "--ticks",
                    "200",
                    "--gateways",
                    "2",
                ][..],
                &common,
                &connect,
            ]
            .concat(),
        )
        .env("MATE_LOG", "warn")
        .output()
        .expect("run mate episode");
    let stdout = String::from_utf8_lossy(&episode.stdout).into_owned();
    assert!(
        episode.status.success(),
        "mate episode failed: {stdout}{}",
        String::from_utf8_lossy(&episode.stderr)
    );
    let path = PathBuf::from(stdout.lines().next().expect("path line").trim());
    assert!(stdout.contains("201/201 recorded, 0 missing"), "{stdout}");
    assert!(stdout.contains("400 applied"), "{stdout}");
    drop(procs);

    // The same episode with every service on one embedded session.
    let local_out = temp_dir("inproc");
    let session = MeshConfig::embedded().open().await.expect("session");
    let plan = MeshPlan {
        session: "mp".into(),
        task: "open-floor".into(),
        out_dir: Some(local_out.clone()),
        gateways: vec![0, 1],
        seed: 4,
        renderers: 0,
        eais: false,
    };
    let mesh = InProcessMesh::start(&session, &plan);
    let request = EpisodeRequest {
        task: String::new(),
        seed: 4,
        ticks: 200,
        mode: v1::TickMode::Lockstep,
        gateways: 2,
        wait_manifest: false,
        tags: Vec::new(),
    };
    let local = tokio::time::timeout(
        Duration::from_secs(60),
        run_episode(&session, &Keys::new("mp").expect("keys"), &request),
    )
    .await
    .expect("timeout")
    .expect("in-process episode");
    mesh.stop().await.expect("stop");
    let (remote_states, local_states) = (
        world_states(&path),
        world_states(local.closed.path.as_ref()),
    );
    assert_eq!(remote_states.len(), 201);
    let inspection = mate_recorder::inspect::inspect(&path).expect("inspect");
    let commands: u64 = inspection
        .channels
        .values()
        .filter(|c| c.schema == "mate.v1.Command")
        .map(|c| c.messages)
        .sum();
    assert_eq!(
        commands, 400,
        "the recorder must get the gateways' commands across processes"
    );
    assert_eq!(
        remote_states, local_states,
        "processes over loopback and one process must record the same world"
    );
    let _ = std::fs::remove_dir_all(out);
    let _ = std::fs::remove_dir_all(local_out);
}
