//! The policy protocol end to end: a gateway serving a policy drives robot 1 of `bottle-handoff`
//! while the scripted partner drives robot 0, on a mesh that listens on loopback TCP.
//!
//! - The real third-party client: a Python policy (`python/mate_client`, eclipse-zenoh) answers
//!   with action chunks; every tick of robot 1 is its action, none is held or rejected.
//! - Hostile answers (NaN, short, far out of range, another episode) sent before each good one
//!   are rejected and counted, and the world never holds a NaN.

use mate::inproc::{InProcessMesh, MeshPlan};
use mate::orchestrate::{EpisodeRequest, run_episode};
use mate_gateway::GatewayConfig;
use mate_gateway::operator::Operator;
use mate_gateway::policy::{PolicyConfig, PolicyCounters};
use mate_keyspace::Keys;
use mate_mesh::{MeshConfig, Publisher, Shutdown};
use mate_proto::v1;
use mate_tests::{messages, repo_root, temp_dir, within};
use std::io::BufRead;
use std::sync::Arc;
use std::sync::atomic::Ordering;

const SESSION: &str = "policy";
const TICKS: u64 = 120;

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .expect("port")
        .local_addr()
        .expect("addr")
        .port()
}

struct Run {
    result: mate::orchestrate::EpisodeResult,
    counters: Arc<PolicyCounters>,
}

/// One lockstep episode with robot 1 behind a policy gateway; `policy` is started once the
/// mesh listens on `endpoint` and must be serving when it returns.
async fn episode_with_policy<F, Fut>(out: &std::path::Path, policy: F) -> Run
where
    F: FnOnce(mate_mesh::Session, String) -> Fut,
    Fut: std::future::Future<Output = ()>,
{
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let session = MeshConfig::loopback(&[&endpoint], &[])
        .open()
        .await
        .expect("session");
    let plan = MeshPlan {
        session: SESSION.into(),
        task: "bottle-handoff".into(),
        out_dir: Some(out.to_owned()),
        gateways: vec![0],
        seed: 0,
        renderers: 1,
        eais: false,
    };
    let mesh = InProcessMesh::start(&session, &plan);
    policy(session.clone(), endpoint).await;
    let counters = Arc::new(PolicyCounters::default());
    let shutdown = Shutdown::new();
    let gateway = {
        let config = GatewayConfig {
            session: SESSION.into(),
            robot: 1,
            device_id: "policy-1".into(),
            ..GatewayConfig::default()
        };
        let operator = Operator::Policy(
            PolicyConfig {
                timeout_secs: 30.0,
                execution_horizon: 4,
                camera: Some("head_stereo".into()),
                reask_secs: 0.5,
            },
            counters.clone(),
        );
        tokio::spawn(mate_gateway::run(
            config,
            operator,
            session.clone(),
            shutdown.clone(),
        ))
    };
    let request = EpisodeRequest {
        task: String::new(),
        seed: 0,
        ticks: TICKS,
        mode: v1::TickMode::Lockstep,
        gateways: 2,
        wait_manifest: false,
        tags: Vec::new(),
    };
    let result = run_episode(&session, &Keys::new(SESSION).expect("keys"), &request)
        .await
        .expect("episode");
    shutdown.trigger();
    gateway.await.expect("gateway task").expect("gateway");
    mesh.stop().await.expect("mesh");
    let _ = session.close().await;
    Run { result, counters }
}

fn robot_states(path: &str, robot: u32) -> Vec<v1::RobotState> {
    messages(std::path::Path::new(path), "mate.v1.RobotState")
        .into_iter()
        .map(|(_, bytes)| mate_codec::decode_untagged::<v1::RobotState>(&bytes).expect("state"))
        .filter(|s| s.robot_index == robot)
        .collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_python_policy_drives_the_robot_with_action_chunks() {
    let out = temp_dir("policy-python");
    let client = repo_root().join("python/mate_client");
    let mut child = None;
    let run = within(
        240,
        episode_with_policy(&out, |_, endpoint| {
            let mut process = std::process::Command::new("python3")
                .args([
                    "-m",
                    "mate_client.runner",
                    "examples/hold_policy.py:HoldPolicy",
                ])
                .arg("4")
                .args(["--robot", "1", "--session", SESSION, "--connect", &endpoint])
                .args(["--idle-exit-secs", "3"])
                .current_dir(&client)
                .env("PYTHONPATH", &client)
                .stdout(std::process::Stdio::piped())
                .stderr(std::process::Stdio::piped())
                .spawn()
                .expect("python3 (the test venv of tests/python/requirements.txt)");
            // Serving once it says so (its subscriber is declared).
            let stderr = process.stderr.take().expect("stderr");
            let mut lines = std::io::BufReader::new(stderr).lines();
            let ready = lines
                .by_ref()
                .map_while(Result::ok)
                .any(|l| l.contains("serving robot 1"));
            assert!(
                ready,
                "the Python policy did not start (is eclipse-zenoh installed?)"
            );
            child = Some(process);
            async {}
        }),
    )
    .await;
    let output = child
        .expect("child")
        .wait_with_output()
        .expect("python exits when idle");
    assert!(output.status.success(), "python: {output:?}");
    let counts: serde_json::Value =
        serde_json::from_slice(output.stdout.trim_ascii()).expect("counts json");

    let c = &run.counters;
    assert!(run.result.closed.complete, "{}", run.result);
    // Chunks of 4 executed whole: one observation per 4 ticks, every tick a step of the policy.
    let observations = c.observations.load(Ordering::Relaxed);
    assert!(
        (TICKS / 4..=TICKS / 4 + 2).contains(&observations),
        "{observations} observations for {TICKS} ticks"
    );
    assert_eq!(c.accepted.load(Ordering::Relaxed), observations);
    assert_eq!(c.rejected(), 0);
    assert_eq!(c.timeouts.load(Ordering::Relaxed), 0);
    assert!(c.steps_applied.load(Ordering::Relaxed) >= TICKS - 1);
    assert_eq!(counts["answers"], observations);
    assert_eq!(counts["episodes"], 1);
    // What the world applied to robot 1 is the policy's: hold still at the standing height.
    let states = robot_states(&run.result.closed.path, 1);
    assert!(states.len() as u64 >= TICKS);
    for s in states.iter().filter(|s| s.tick > 0) {
        let cmd = s.applied_command.as_ref().expect("applied");
        assert_eq!((cmd.base_vx_mps, cmd.base_yaw_rate_radps), (0.0, 0.0));
        assert!(
            (cmd.base_height_m - 0.778).abs() < 1e-6,
            "{}",
            cmd.base_height_m
        );
    }
    let _ = std::fs::remove_dir_all(out);
}

/// Before each good answer, four bad ones: all refused, counted, and absent from the world.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn hostile_policy_answers_are_rejected_counted_and_never_reach_the_world() {
    let out = temp_dir("policy-hostile");
    let stop = Shutdown::new();
    let policy_stop = stop.clone();
    let run = within(
        240,
        episode_with_policy(&out, |_, endpoint| async move {
            // A client of its own, connected over TCP as any external policy is.
            let session = MeshConfig::loopback(&[], &[&endpoint])
                .open()
                .await
                .expect("policy session");
            let keys = Keys::new(SESSION).expect("keys");
            let obs = mate_mesh::subscribe(&session, keys.policy_observation(1), 64)
                .await
                .expect("subscribe");
            let answers = Publisher::<v1::PolicyAction>::declare(&session, keys.policy_action(1))
                .await
                .expect("publisher");
            tokio::spawn(async move {
                // Moved whole: a block capturing only `obs.rx` would leave the subscriber behind,
                // dropped (undeclared) with the enclosing block.
                let (_session, mut obs) = (session, obs);
                loop {
                    let received = tokio::select! {
                        _ = policy_stop.wait() => break,
                        Some(r) = obs.rx.recv() => r,
                    };
                    let o: v1::PolicyObservation = received.decode().expect("observation");
                    let mut hold = vec![0.0f32; 78];
                    hold[3] = 0.778;
                    hold[6..35].copy_from_slice(&o.state[0..29]);
                    hold[64..78].copy_from_slice(&o.state[29..43]);
                    let good = v1::PolicyAction {
                        episode_id: o.episode_id.clone(),
                        robot_index: 1,
                        observation_seq: o.seq,
                        start_tick: o.target_tick,
                        steps: 1,
                        action: hold.clone(),
                    };
                    let mut nan = good.clone();
                    nan.action[10] = f32::NAN;
                    let mut short = good.clone();
                    short.action.truncate(77);
                    let mut wild = good.clone();
                    wild.action[0] = 1e9;
                    let mut other = good.clone();
                    other.episode_id = "someone-else".into();
                    for answer in [nan, short, wild, other, good] {
                        answers.put(&answer).await.expect("put");
                    }
                }
            });
        }),
    )
    .await;
    stop.trigger();
    let c = &run.counters;
    let observations = c.observations.load(Ordering::Relaxed);
    assert!(
        observations >= TICKS - 1,
        "{observations} observations; {c:?}; {}",
        run.result
    );
    // Exactly one good answer per observation is taken (a copy of one asked again arrives after
    // its tick and is stale); every bad one is refused, copies included.
    assert_eq!(c.accepted.load(Ordering::Relaxed), observations);
    for (name, counter) in [
        ("non-finite", &c.rejected_non_finite),
        ("shape", &c.rejected_shape),
        ("out of range", &c.rejected_out_of_range),
        ("stale", &c.rejected_stale),
    ] {
        assert!(counter.load(Ordering::Relaxed) >= observations, "{name}");
    }
    assert_eq!(c.timeouts.load(Ordering::Relaxed), 0);
    for s in robot_states(&run.result.closed.path, 1) {
        let Some(cmd) = s.applied_command else {
            continue;
        };
        assert!(
            cmd.base_vx_mps.abs() < 1e-9,
            "a wild answer reached the world"
        );
        assert!(
            cmd.body_joint_target_rad.iter().all(|v| v.is_finite())
                && s.body_joint_position_rad.iter().all(|v| v.is_finite()),
            "NaN in the world at tick {}",
            s.tick
        );
    }
    let _ = std::fs::remove_dir_all(out);
}
