//! A hostile gateway: one gateway's identity, with its robot legitimately claimed (the right
//! token), puts on its own keys everything it can (every other schema on its `cmd` key, images
//! claiming huge sizes, oversized commands, floods, forged target ticks, `seq = u64::MAX`,
//! claims and leaves naming the other robot or forged tokens) for a whole episode, while the
//! other robot's gateway drives normally. The recording is complete and verifies, the other
//! robot applies every command, nothing restarts, and the refusals are counted (the
//! authority's per robot, the recorder's per key).
//!
//! `hostile_commands.rs` is the outsider's attack (no claim, wrong device or token); this is the
//! insider's, whose commands pass the token check.

use mate::inproc::{InProcessMesh, MeshPlan};
use mate::orchestrate::{EpisodeRequest, run_episode};
use mate_codec::{encode, encoding_of};
use mate_keyspace::{Keys, Role};
use mate_mesh::{MeshConfig, query, subscribe};
use mate_proto::domain::BodyCommand;
use mate_proto::v1;
use mate_tests::{messages, temp_dir, within};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

const TICKS: u64 = 200;

fn command(token: &[u8], seq: u64, target_tick: u64) -> v1::Command {
    v1::Command {
        robot_index: 0,
        device_id: "hostile-0".into(),
        seq,
        target_tick,
        enable: true,
        body: Some(v1::WholeBodyCommand::from(&BodyCommand::default())),
        claim_token_v2: token.to_vec(),
        ..Default::default()
    }
}

async fn authority_instance(session: &mate_mesh::Session, keys: &Keys) -> u64 {
    let reply: v1::ClockSyncReply = query(
        session,
        &keys.control_clock(),
        &v1::ClockSyncRequest::default(),
        Duration::from_secs(5),
    )
    .await
    .expect("clock reply");
    reply.authority_instance
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_hostile_gateway_on_its_own_keys_cannot_spoil_the_episode() {
    let out = temp_dir("hostile-gateway");
    let session = MeshConfig::embedded().open().await.expect("session");
    let plan = MeshPlan {
        session: "hostile-gw".into(),
        task: "open-floor".into(),
        out_dir: Some(out.clone()),
        // Only robot 1 has a scripted gateway; robot 0 is the hostile identity's.
        gateways: vec![1],
        seed: 3,
        renderers: 0,
        eais: false,
    };
    let mesh = InProcessMesh::start(&session, &plan);
    let keys = Keys::new("hostile-gw").expect("keys");
    within(
        15,
        mate_mesh::wait_for_alive(&session, &keys, Role::Authority, 1, Duration::from_secs(15)),
    )
    .await
    .expect("authority");
    let instance = authority_instance(&session, &keys).await;
    // The hostile gateway claims its own robot as any gateway does and shows it is alive.
    let claimed: v1::ClaimReply = query(
        &session,
        &keys.control_claim_robot(0),
        &v1::ClaimRequest {
            robot_index: 0,
            device_id: "hostile-0".into(),
            operator: "mallory".into(),
            session: "hostile-gw".into(),
            ..Default::default()
        },
        Duration::from_secs(5),
    )
    .await
    .expect("claim reply");
    assert!(claimed.accepted, "{}", claimed.reason);
    let token = claimed.claim_token_v2.clone();
    let _alive = mate_mesh::declare_alive(&session, &keys, Role::Gateway, "robot0")
        .await
        .expect("alive");

    // What the recorder says it refused, as it goes.
    let mut statuses = subscribe(&session, keys.recording_status(), 64)
        .await
        .expect("status");
    let refused = Arc::new(AtomicU64::new(0));
    let refused_cmd_key = Arc::new(AtomicU64::new(0));
    let watcher = {
        let (refused, refused_cmd_key) = (refused.clone(), refused_cmd_key.clone());
        // The recorder names a key by its recording topic or its whole key: match the tail.
        let cmd_key = "robot/0/cmd".to_owned();
        tokio::spawn(async move {
            while let Some(sample) = statuses.rx.recv().await {
                if let Ok(status) = sample.decode::<v1::RecorderStatus>() {
                    refused.fetch_max(status.refused_samples, Ordering::Relaxed);
                    let on_cmd: u64 = status
                        .refusals
                        .iter()
                        .filter(|r| r.key.ends_with(&cmd_key))
                        .map(|r| r.count)
                        .sum();
                    refused_cmd_key.fetch_max(on_cmd, Ordering::Relaxed);
                }
            }
        })
    };

    let mut ticks = subscribe(&session, keys.tick(), 1024).await.expect("ticks");
    let (attacker, attack_keys) = (session.clone(), keys.clone());
    let attack = tokio::spawn(async move {
        let cmd0 = attack_keys.robot_cmd(0);
        let put = |bytes: Vec<u8>, enc: zenoh::bytes::Encoding| {
            let (s, key) = (attacker.clone(), cmd0.clone());
            async move { s.put(key, bytes).encoding(enc).await.expect("put") }
        };
        let query_any = |key: String, bytes: Vec<u8>, enc: zenoh::bytes::Encoding| {
            let s = attacker.clone();
            async move {
                // Replies (refusals) are read and dropped; a query may also time out.
                if let Ok(replies) = s
                    .get(key)
                    .payload(bytes)
                    .encoding(enc)
                    .timeout(Duration::from_millis(500))
                    .await
                {
                    while replies.recv_async().await.is_ok() {}
                }
            }
        };
        let mut seq = 1u64;
        let mut volleys = 0u64;
        while let Some(sample) = ticks.rx.recv().await {
            let Ok(tick) = sample.decode::<v1::Tick>() else {
                continue;
            };
            let next = tick.seq + 1;
            volleys += 1;
            // Every other schema on its command key, a forged tick among them, and an image
            // claiming 2^20 × 2^20 rgb8 pixels.
            put(
                encode(&v1::Tick {
                    seq: u64::MAX,
                    ..Default::default()
                }),
                encoding_of::<v1::Tick>(),
            )
            .await;
            put(
                encode(&v1::RobotState {
                    tick: next,
                    ..Default::default()
                }),
                encoding_of::<v1::RobotState>(),
            )
            .await;
            put(
                encode(&v1::WorldState::default()),
                encoding_of::<v1::WorldState>(),
            )
            .await;
            put(encode(&v1::Event::default()), encoding_of::<v1::Event>()).await;
            put(
                encode(&v1::CameraFrame {
                    tick: next,
                    robot_index: 0,
                    camera: "head".into(),
                    format: "rgb8".into(),
                    width: 1 << 20,
                    height: 1 << 20,
                    data: vec![7; 64],
                    renderer_id: "mallory".into(),
                }),
                encoding_of::<v1::CameraFrame>(),
            )
            .await;
            put(
                encode(&v1::RecorderStatus::default()),
                encoding_of::<v1::RecorderStatus>(),
            )
            .await;
            // Garbage tagged as a command, and an untagged command.
            put(vec![0xff; 37], encoding_of::<v1::Command>()).await;
            put(
                encode(&command(&token, seq, next)),
                zenoh::bytes::Encoding::APPLICATION_OCTET_STREAM,
            )
            .await;
            // Forged target ticks with the right token: far ahead, at the end of time, long
            // past; then a flood of its own commands for the next tick.
            for target in [next + 1_000_000, u64::MAX, 0] {
                seq += 1;
                put(
                    encode(&command(&token, seq, target)),
                    encoding_of::<v1::Command>(),
                )
                .await;
            }
            for _ in 0..50 {
                seq += 1;
                put(
                    encode(&command(&token, seq, next)),
                    encoding_of::<v1::Command>(),
                )
                .await;
            }
            // A command naming the other robot on its own key.
            let mut other = command(&token, seq + 1, next);
            other.robot_index = 1;
            put(encode(&other), encoding_of::<v1::Command>()).await;
            if volleys % 20 == 1 {
                // Huge sizes: a command with 10^5-element arrays, 4 MiB of noise.
                let mut huge = command(&token, seq + 1, next);
                if let Some(body) = huge.body.as_mut() {
                    body.body_joint_target_rad = vec![0.5; 100_000];
                }
                put(encode(&huge), encoding_of::<v1::Command>()).await;
                put(vec![0x0a; 4 << 20], encoding_of::<v1::Command>()).await;
                // Claims and leaves on its own keys naming the other robot, a forged token, a
                // device id of 1 MiB.
                query_any(
                    attack_keys.control_claim_robot(0),
                    encode(&v1::ClaimRequest {
                        robot_index: 1,
                        device_id: "hostile-0".into(),
                        session: "hostile-gw".into(),
                        ..Default::default()
                    }),
                    encoding_of::<v1::ClaimRequest>(),
                )
                .await;
                query_any(
                    attack_keys.control_leave_robot(0),
                    encode(&v1::LeaveRequest {
                        robot_index: 1,
                        device_id: "scripted-1".into(),
                        claim_token_v2: token.clone(),
                    }),
                    encoding_of::<v1::LeaveRequest>(),
                )
                .await;
                query_any(
                    attack_keys.control_claim_robot(0),
                    encode(&v1::ClaimRequest {
                        robot_index: 0,
                        device_id: "x".repeat(1 << 20),
                        session: "hostile-gw".into(),
                        claim_token_v2: vec![0; 16],
                        ..Default::default()
                    }),
                    encoding_of::<v1::ClaimRequest>(),
                )
                .await;
            }
            if volleys == TICKS / 2 {
                // Its own sequence window, locked for the rest of its claim.
                put(
                    encode(&command(&token, u64::MAX, next)),
                    encoding_of::<v1::Command>(),
                )
                .await;
            }
        }
    });

    let request = EpisodeRequest {
        task: String::new(),
        seed: 3,
        ticks: TICKS,
        mode: v1::TickMode::Lockstep,
        gateways: 2,
        wait_manifest: false,
        tags: Vec::new(),
    };
    let result = within(240, run_episode(&session, &keys, &request))
        .await
        .expect("episode");
    attack.abort();
    // A recorder status after the episode carries the last counts.
    tokio::time::sleep(Duration::from_millis(1_500)).await;
    let after = authority_instance(&session, &keys).await;
    let reports = mesh.stop().await.expect("every service ends cleanly");
    watcher.abort();
    let _ = session.close().await;

    // Nothing restarted: the same authority, one recording file, the gateway never re-claimed.
    assert_eq!(after, instance, "the authority restarted");
    assert!(
        result.earlier.is_empty(),
        "the recorder restarted: {result}"
    );
    assert_eq!(reports.len(), 1);
    assert_eq!(reports[0].reclaims, 0);
    // The recording is complete and verifies.
    assert!(result.closed.complete, "{result}");
    let path = std::path::PathBuf::from(&result.closed.path);
    let verified = mate_recorder::verify::verify(std::slice::from_ref(&path)).expect("verify");
    assert!(verified.ok, "{verified:?}");
    assert_eq!(verified.ticks_covered, verified.ticks_expected);
    // The other robot applied every one of its commands.
    let r0 = &result.ended.command_stats[0];
    let r1 = &result.ended.command_stats[1];
    assert_eq!(r1.applied, TICKS, "{result}");
    assert_eq!(r1.rejected, 0, "{result}");
    // The hostile robot's refusals were counted: forged ticks, replays, wrong schema, garbage.
    assert!(
        r0.rejected >= 3 * TICKS / 2,
        "robot 0 rejected only {} ({result})",
        r0.rejected
    );
    assert!(
        refused_cmd_key.load(Ordering::Relaxed) >= TICKS,
        "the recorder refused {} samples on robot 0's cmd key ({} in all)",
        refused_cmd_key.load(Ordering::Relaxed),
        refused.load(Ordering::Relaxed)
    );
    // No token and no wrong schema reached the file; every state in it is finite.
    for (_, payload) in messages(&path, "mate.v1.Command") {
        let cmd: v1::Command = mate_codec::decode_untagged(&payload).expect("command");
        assert!(cmd.claim_token_v2.is_empty() && cmd.claim_token == 0);
        assert!(payload.len() < 4_096, "{} bytes", payload.len());
    }
    for (_, payload) in messages(&path, "mate.v1.RobotState") {
        let state: v1::RobotState = mate_codec::decode_untagged(&payload).expect("robot state");
        assert!(
            state
                .body_joint_position_rad
                .iter()
                .chain(&state.hand_joint_position_rad)
                .all(|v| v.is_finite())
        );
    }
    let _ = std::fs::remove_dir_all(out);
}
