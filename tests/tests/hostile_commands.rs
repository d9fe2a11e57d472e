//! Malformed and hostile commands are rejected and counted; the episode goes on and the world
//! never holds a NaN.

use mate::inproc::{InProcessMesh, MeshPlan};
use mate::orchestrate::{EpisodeRequest, run_episode};
use mate_codec::{encode, encoding_of};
use mate_keyspace::Keys;
use mate_mesh::{MeshConfig, subscribe};
use mate_proto::domain::BodyCommand;
use mate_proto::v1;
use mate_tests::{messages, temp_dir, within};

fn command(robot: u32, device: &str, target_tick: u64, seq: u64) -> v1::Command {
    v1::Command {
        robot_index: robot,
        device_id: device.into(),
        seq,
        target_tick,
        enable: true,
        body: Some(v1::WholeBodyCommand::from(&BodyCommand {
            base_vx_mps: 1.0,
            ..BodyCommand::default()
        })),
        ..Default::default()
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn hostile_commands_are_rejected_counted_and_harmless() {
    let out = temp_dir("hostile");
    let session = MeshConfig::embedded().open().await.expect("session");
    let plan = MeshPlan {
        session: "e2e".into(),
        task: "open-floor".into(),
        out_dir: Some(out.clone()),
        gateways: vec![0, 1],
        seed: 5,
        renderers: 0,
        eais: false,
    };
    let mesh = InProcessMesh::start(&session, &plan);
    let keys = Keys::new("e2e").expect("keys");
    // The attacker answers every tick with a volley of bad commands aimed at the next one.
    let mut ticks = subscribe(&session, keys.tick(), 1024).await.expect("ticks");
    let attacker = session.clone();
    let attack_keys = keys.clone();
    let attack = tokio::spawn(async move {
        let mut sent = 0u64;
        while let Some(sample) = ticks.rx.recv().await {
            let Ok(tick) = sample.decode::<v1::Tick>() else {
                continue;
            };
            let next = tick.seq + 1;
            let put = |key: String, bytes: Vec<u8>, enc: zenoh::bytes::Encoding| {
                let s = attacker.clone();
                async move { s.put(key, bytes).encoding(enc).await.expect("put") }
            };
            let cmd0 = attack_keys.robot_cmd(0);
            put(
                cmd0.clone(),
                vec![0xff, 0xff, 0xff, 0xff, 0x0f, 0x01, 0x02],
                encoding_of::<v1::Command>(),
            )
            .await;
            put(
                cmd0.clone(),
                encode(&command(0, "intruder", next, u64::MAX - 1)),
                encoding_of::<v1::Command>(),
            )
            .await;
            let mut nan = command(0, "scripted-0", next, u64::MAX - 2);
            nan.body.as_mut().expect("body").body_joint_target_rad[3] = f64::NAN;
            put(cmd0.clone(), encode(&nan), encoding_of::<v1::Command>()).await;
            put(
                attack_keys.robot_cmd(7),
                encode(&command(7, "scripted-0", next, 1)),
                encoding_of::<v1::Command>(),
            )
            .await;
            put(
                attack_keys.robot_cmd(1),
                encode(&command(0, "scripted-0", next, 1)),
                encoding_of::<v1::Command>(),
            )
            .await;
            put(
                cmd0,
                encode(&v1::Tick::default()),
                encoding_of::<v1::Tick>(),
            )
            .await;
            sent += 6;
        }
        sent
    });
    let request = EpisodeRequest {
        task: String::new(),
        seed: 5,
        ticks: 200,
        mode: v1::TickMode::Lockstep,
        gateways: 2,
        wait_manifest: false,
        tags: Vec::new(),
    };
    let result = within(120, run_episode(&session, &keys, &request))
        .await
        .expect("episode");
    mesh.stop().await.expect("stop");
    attack.abort();
    let _ = session.close().await;

    assert!(result.closed.complete, "{result}");
    let r0 = &result.ended.command_stats[0];
    let r1 = &result.ended.command_stats[1];
    // Both robots keep their real operator's commands on every tick.
    assert_eq!((r0.applied, r1.applied), (200, 200), "{result}");
    // Per tick, four bad commands are attributable to robot 0 (garbage, intruder, NaN, wrong
    // schema); the attacker may lag the lockstep ticks, so at least half of its volleys must land.
    assert!(
        r0.rejected >= 4 * 100,
        "robot 0 rejected only {} ({result})",
        r0.rejected
    );
    for (_, payload) in messages(result.closed.path.as_ref(), "mate.v1.WorldState") {
        let world: v1::WorldState = mate_codec::decode_untagged(&payload).expect("world state");
        for body in &world.bodies {
            let p = body
                .world_from_body
                .as_ref()
                .and_then(|p| p.position_m.as_ref())
                .expect("pose");
            assert!(
                p.x.is_finite() && p.y.is_finite() && p.z.is_finite(),
                "non-finite {} at tick {}",
                body.name,
                world.tick
            );
        }
    }
    for (_, payload) in messages(result.closed.path.as_ref(), "mate.v1.RobotState") {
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
