//! The authority against one hostile gateway: a flood on its own robot's key, padded commands,
//! names that would be paths. Each test runs the authority in-process on an embedded session.
//!
//! The tests run on one runtime worker on purpose (Zenoh refuses the current-thread runtime):
//! Zenoh hands a put to a subscriber of the same session inside the put, so a burst of puts
//! lands in the authority's queues before its task runs again, which is what a stalled tick
//! loop sees.

use mate_codec::{encode, encoding_of};
use mate_keyspace::Keys;
use mate_mesh::{MeshConfig, Shutdown, query, subscribe};
use mate_proto::domain::BodyCommand;
use mate_proto::v1;
use std::time::Duration;

const WAIT: Duration = Duration::from_secs(10);

struct Running {
    session: mate_mesh::Session,
    keys: Keys,
    shutdown: Shutdown,
    authority: tokio::task::JoinHandle<Result<(), mate_authority::AuthorityError>>,
}

async fn start(session_id: &str) -> Running {
    let session = MeshConfig::embedded().open().await.expect("session");
    let shutdown = Shutdown::new();
    let config = mate_authority::AuthorityConfig {
        session: session_id.into(),
        lockstep_timeout_secs: 0.3,
        ..Default::default()
    };
    let authority = tokio::spawn(mate_authority::run(
        config,
        session.clone(),
        shutdown.clone(),
    ));
    let keys = Keys::new(session_id).expect("keys");
    mate_mesh::wait_for_alive(&session, &keys, mate_keyspace::Role::Authority, 1, WAIT)
        .await
        .expect("authority alive");
    Running {
        session,
        keys,
        shutdown,
        authority,
    }
}

impl Running {
    async fn claim(&self, robot: u32, device: &str) -> v1::ClaimReply {
        let request = v1::ClaimRequest {
            robot_index: robot,
            device_id: device.into(),
            operator: "test".into(),
            session: self.keys.session().into(),
            ..Default::default()
        };
        let reply: v1::ClaimReply = query(
            &self.session,
            &self.keys.control_claim_robot(robot),
            &request,
            WAIT,
        )
        .await
        .expect("claim reply");
        assert!(reply.accepted, "{}", reply.reason);
        reply
    }

    async fn episode(&self, start: v1::EpisodeStart) -> v1::EpisodeControlReply {
        let request = v1::EpisodeControl {
            action: Some(v1::episode_control::Action::Start(start)),
        };
        query(&self.session, &self.keys.control_episode(), &request, WAIT)
            .await
            .expect("episode reply")
    }

    async fn put(&self, robot: u32, bytes: Vec<u8>) {
        self.session
            .put(self.keys.robot_cmd(robot), bytes)
            .encoding(encoding_of::<v1::Command>())
            .await
            .expect("put");
    }

    async fn stop(self) {
        self.shutdown.trigger();
        tokio::time::timeout(WAIT, self.authority)
            .await
            .expect("authority stops")
            .expect("join")
            .expect("authority");
        let _ = self.session.close().await;
    }
}

fn command(
    robot: u32,
    device: &str,
    reply: &v1::ClaimReply,
    seq: u64,
    target_tick: u64,
) -> v1::Command {
    v1::Command {
        robot_index: robot,
        device_id: device.into(),
        seq,
        target_tick,
        enable: true,
        claim_token_v2: reply.claim_token_v2.clone(),
        body: Some(v1::WholeBodyCommand::from(&BodyCommand::default())),
        ..Default::default()
    }
}

/// Waits for the end of the running episode on `events`.
async fn ended(events: &mut mate_mesh::Subscription) -> v1::EpisodeEnded {
    tokio::time::timeout(WAIT, async {
        loop {
            let sample = events.rx.recv().await.expect("events");
            if let Ok(v1::Event {
                kind: Some(v1::event::Kind::EpisodeEnded(ended)),
                ..
            }) = sample.decode::<v1::Event>()
            {
                return ended;
            }
        }
    })
    .await
    .expect("episode ends")
}

/// All robots once shared one 4096-deep command queue, so a flood on one robot's key could fill
/// it and crowd out the other robots' commands; each robot now has its own. This runs a flood
/// on robot 0's key through an episode start (the world of another task is built) and its tick:
/// robot 1's one command still applies. (In-process, the old shared queue kept up with this
/// flood too, so the test guards the behaviour; it did not fail on the old code.)
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_flood_on_one_robots_key_does_not_starve_the_other_robot() {
    let mesh = start("fair").await;
    let r0 = mesh.claim(0, "dev0").await;
    let r1 = mesh.claim(1, "dev1").await;
    let mut events = subscribe(&mesh.session, mesh.keys.world_events(), 1024)
        .await
        .expect("events");
    let (session, keys) = (mesh.session.clone(), mesh.keys.clone());
    let starting = tokio::spawn(async move {
        let request = v1::EpisodeControl {
            action: Some(v1::episode_control::Action::Start(v1::EpisodeStart {
                task: "bottle-handoff".into(),
                seed: 1,
                ticks: 1,
                mode: v1::TickMode::Lockstep as i32,
                ..Default::default()
            })),
        };
        query::<_, v1::EpisodeControlReply>(&session, &keys.control_episode(), &request, WAIT)
            .await
            .expect("episode reply")
    });
    // Robot 0's gateway floods its own key, from two tasks, with commands that fail the token
    // check while the authority builds the articulated world and runs the tick.
    let mut forged = command(0, "dev0", &r0, 1, 1);
    forged.claim_token_v2[15] ^= 2;
    let forged = encode(&forged);
    let flooding = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(true));
    let floods: Vec<_> = (0..2)
        .map(|_| {
            let (session, key) = (mesh.session.clone(), mesh.keys.robot_cmd(0));
            let (forged, flooding) = (forged.clone(), flooding.clone());
            tokio::spawn(async move {
                while flooding.load(std::sync::atomic::Ordering::Relaxed) {
                    for _ in 0..1_000 {
                        let _ = session
                            .put(key.clone(), forged.clone())
                            .encoding(encoding_of::<v1::Command>())
                            .await;
                    }
                    tokio::task::yield_now().await;
                }
            })
        })
        .collect();
    tokio::time::sleep(Duration::from_millis(20)).await;
    mesh.put(1, encode(&command(1, "dev1", &r1, 1, 1))).await;
    mesh.put(0, encode(&command(0, "dev0", &r0, 1, 1))).await;
    let started = starting.await.expect("join");
    assert!(started.ok, "{}", started.reason);
    let end = ended(&mut events).await;
    flooding.store(false, std::sync::atomic::Ordering::Relaxed);
    for flood in floods {
        flood.await.expect("flood");
    }
    assert_eq!(end.command_stats[1].applied, 1, "{end:?}");
    assert!(end.command_stats[0].rejected > 0, "{end:?}");
    mesh.stop().await;
}

/// The history kept accepted commands as they came: unknown-field padding included (a gateway
/// could fill the 30 s history with it) and the claim token in clear (the recorder writes what
/// the history holds into repaired files).
#[tokio::test(flavor = "multi_thread", worker_threads = 1)]
async fn the_history_keeps_commands_re_encoded_without_padding_or_token() {
    let mesh = start("history").await;
    let r0 = mesh.claim(0, "dev0").await;
    let mut events = subscribe(&mesh.session, mesh.keys.world_events(), 1024)
        .await
        .expect("events");
    let started = mesh
        .episode(v1::EpisodeStart {
            seed: 1,
            ticks: 2,
            mode: v1::TickMode::Lockstep as i32,
            ..Default::default()
        })
        .await;
    assert!(started.ok, "{}", started.reason);
    let clean = encode(&command(0, "dev0", &r0, 1, 1));
    let mut padded = clean.clone();
    // Field 100, length-delimited, 100 000 bytes: unknown to mate.v1.Command.
    padded.extend_from_slice(&[0xA2, 0x06, 0xA0, 0x8D, 0x06]);
    padded.extend(std::iter::repeat_n(0u8, 100_000));
    mesh.put(0, padded).await;
    mesh.put(0, encode(&command(0, "dev0", &r0, 2, 2))).await;
    let end = ended(&mut events).await;
    assert_eq!(end.command_stats[0].applied, 2, "{end:?}");
    let history: v1::HistoryReply = query(
        &mesh.session,
        &mesh.keys.control_history(),
        &v1::HistoryRequest {
            episode_id: started.episode_id.clone(),
            from_tick: 0,
            to_tick: 10,
        },
        WAIT,
    )
    .await
    .expect("history");
    let commands: Vec<&v1::HistorySample> = history
        .samples
        .iter()
        .filter(|s| s.schema == "mate.v1.Command")
        .collect();
    assert_eq!(commands.len(), 2);
    for sample in commands {
        assert!(
            sample.payload.len() < 10_000,
            "{} bytes",
            sample.payload.len()
        );
        let cmd: v1::Command = mate_codec::decode_untagged(&sample.payload).expect("command");
        assert_eq!(cmd.claim_token, 0, "the token is not kept");
        assert!(cmd.claim_token_v2.is_empty(), "the token is not kept");
        assert_eq!(cmd.device_id, "dev0");
    }
    mesh.stop().await;
}

/// Task names become `sim-scenes/<task>.toml` and episode ids file names: a name that is a
/// path, or `..`, is refused with a reason.
#[tokio::test(flavor = "multi_thread", worker_threads = 1)]
async fn task_names_and_episode_ids_that_are_paths_are_refused() {
    let mesh = start("names").await;
    for (task, episode_id) in [
        ("../sim-scenes/bottle-handoff", ""),
        ("/etc/passwd", ""),
        ("", ".."),
        ("", "a..b"),
        ("", &"e".repeat(200)),
    ] {
        let reply = mesh
            .episode(v1::EpisodeStart {
                task: task.into(),
                episode_id: episode_id.into(),
                ticks: 1,
                ..Default::default()
            })
            .await;
        assert!(!reply.ok, "{task:?} {episode_id:?} accepted");
        assert!(
            reply.reason.contains("task") || reply.reason.contains("episode id"),
            "{}",
            reply.reason
        );
    }
    mesh.stop().await;
}
