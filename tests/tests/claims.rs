//! One operator, one humanoid: conflicting claims are refused with a reason before any episode.

use mate_gateway::{
    GatewayConfig, GatewayError, claim, claim_kept, claim_token_path, claim_with, load_claim_token,
};
use mate_keyspace::Keys;
use mate_mesh::{MeshConfig, Shutdown};
use mate_tests::within;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn conflicting_device_robot_or_session_is_refused() {
    let session = MeshConfig::embedded().open().await.expect("session");
    let shutdown = Shutdown::new();
    let config = mate_authority::AuthorityConfig {
        session: "claims".into(),
        ..Default::default()
    };
    let authority = tokio::spawn(mate_authority::run(
        config,
        session.clone(),
        shutdown.clone(),
    ));
    let keys = Keys::new("claims").expect("keys");
    within(
        10,
        mate_mesh::wait_for_alive(
            &session,
            &keys,
            mate_keyspace::Role::Authority,
            1,
            std::time::Duration::from_secs(10),
        ),
    )
    .await
    .expect("authority");
    let gw = |robot: u32, device: &str, session_id: &str| GatewayConfig {
        session: session_id.into(),
        robot,
        device_id: device.into(),
        ..Default::default()
    };

    let first = within(10, claim(&session, &keys, &gw(0, "quest-1", "claims")))
        .await
        .expect("first claim");
    assert!(first.accepted);
    assert_eq!(first.role, "pusher");
    // The whole token is 128 bits from the OS RNG; the deprecated u64 is its first 8 bytes.
    assert_eq!(first.claim_token_v2.len(), 16, "a 128-bit token");
    let mut low = [0u8; 8];
    low.copy_from_slice(&first.claim_token_v2[..8]);
    assert_eq!(first.claim_token, u64::from_le_bytes(low) | 1);
    let refused = |r: Result<_, GatewayError>| match r {
        Err(GatewayError::Refused { reason, .. }) => reason,
        other => panic!("expected a refusal, got {other:?}"),
    };
    let same_device =
        refused(within(10, claim(&session, &keys, &gw(1, "quest-1", "claims"))).await);
    assert!(
        same_device.contains("already drives robot 0"),
        "{same_device}"
    );
    let taken = refused(within(10, claim(&session, &keys, &gw(0, "quest-2", "claims"))).await);
    assert!(taken.contains("already claimed"), "{taken}");
    let unknown = refused(within(10, claim(&session, &keys, &gw(0, "quest-3", "elsewhere"))).await);
    assert!(unknown.contains("unknown session"), "{unknown}");
    let no_robot = refused(within(10, claim(&session, &keys, &gw(9, "quest-4", "claims"))).await);
    assert!(no_robot.contains("does not exist"), "{no_robot}");
    // The same device without the claim's token does not take the robot back (device ids are
    // not secret); with it, it does, and gets a new token.
    let no_token = refused(within(10, claim(&session, &keys, &gw(0, "quest-1", "claims"))).await);
    assert!(no_token.contains("needs the claim's token"), "{no_token}");
    let rejoin = within(
        10,
        claim_with(
            &session,
            &keys,
            &gw(0, "quest-1", "claims"),
            &first.claim_token_v2,
        ),
    )
    .await
    .expect("rejoin");
    assert_ne!(rejoin.claim_token, first.claim_token);
    assert_ne!(rejoin.claim_token_v2, first.claim_token_v2);
    // A refusal carries no token.
    let taken = within(
        10,
        mate_mesh::query::<_, mate_proto::v1::ClaimReply>(
            &session,
            &keys.control_claim_robot(0),
            &mate_proto::v1::ClaimRequest {
                robot_index: 0,
                device_id: "quest-9".into(),
                operator: "x".into(),
                session: "claims".into(),
                ..Default::default()
            },
            std::time::Duration::from_secs(5),
        ),
    )
    .await
    .expect("reply");
    assert!(!taken.accepted);
    assert!(taken.claim_token_v2.is_empty() && taken.claim_token == 0);

    shutdown.trigger();
    within(10, authority)
        .await
        .expect("join")
        .expect("authority");
    let _ = session.close().await;
}

/// A gateway that restarts within its claim's lease takes its robot back with the token it kept
/// (`claim_kept`, as `mate_gateway::run` claims); another token, or none, is refused while the
/// lease lives; once the lease ran out (no command, no liveliness of the gateway) anyone may
/// claim the robot. Before, the same device id took the robot back without any token.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_restarted_gateway_takes_its_robot_back_with_its_saved_token() {
    let session = MeshConfig::embedded().open().await.expect("session");
    let shutdown = Shutdown::new();
    let lease_secs = 1.5;
    let config = mate_authority::AuthorityConfig {
        session: "reclaim".into(),
        claim_lease_secs: lease_secs,
        stale_limit_secs: 0.2,
        ..Default::default()
    };
    let authority = tokio::spawn(mate_authority::run(
        config,
        session.clone(),
        shutdown.clone(),
    ));
    let keys = Keys::new("reclaim").expect("keys");
    within(
        10,
        mate_mesh::wait_for_alive(
            &session,
            &keys,
            mate_keyspace::Role::Authority,
            1,
            std::time::Duration::from_secs(10),
        ),
    )
    .await
    .expect("authority");
    let dir = std::env::temp_dir().join(format!("mate-reclaim-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let file = dir.join("robot0.token");
    let _ = std::fs::remove_file(&file);
    let gw = |device: &str| GatewayConfig {
        session: "reclaim".into(),
        robot: 0,
        device_id: device.into(),
        claim_token_file: Some(file.clone()),
        ..Default::default()
    };
    // First run: no file, a first claim; the token is kept.
    assert!(load_claim_token(&file).expect("load").is_empty());
    let first = within(10, claim_kept(&session, &keys, &gw("gw-0"), 7))
        .await
        .expect("first claim");
    let saved = load_claim_token(&file).expect("load");
    assert_eq!(saved, first.claim_token_v2);
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt as _;
        let mode = std::fs::metadata(&file).expect("meta").permissions().mode();
        assert_eq!(
            mode & 0o077,
            0,
            "the token file is the owner's only: {mode:o}"
        );
    }
    // "Restart": a new process finds the file; another token or none is refused meanwhile.
    let refused = |r: Result<_, GatewayError>| match r {
        Err(GatewayError::Refused { reason, .. }) => reason,
        other => panic!("expected a refusal, got {other:?}"),
    };
    let mut forged = saved.clone();
    forged[0] ^= 0x80;
    let no_config = GatewayConfig {
        claim_token_file: None,
        ..gw("gw-0")
    };
    let wrong = refused(within(10, claim_with(&session, &keys, &no_config, &forged)).await);
    assert!(wrong.contains("needs the claim's token"), "{wrong}");
    let other = refused(within(10, claim_with(&session, &keys, &gw("gw-9"), &saved)).await);
    assert!(other.contains("already claimed"), "{other}");
    let back = within(10, claim_kept(&session, &keys, &gw("gw-0"), 7))
        .await
        .expect("the restarted gateway takes its robot back");
    assert_eq!(back.robot_index, 0);
    assert_ne!(back.claim_token_v2, first.claim_token_v2, "a new token");
    assert_eq!(load_claim_token(&file).expect("load"), back.claim_token_v2);
    // The spent token is not a key any more.
    let spent = refused(within(10, claim_with(&session, &keys, &no_config, &saved)).await);
    assert!(spent.contains("needs the claim's token"), "{spent}");
    // Nobody renews the claim (no command, no liveliness): after the lease anyone may claim.
    tokio::time::sleep(std::time::Duration::from_secs_f64(lease_secs + 1.5)).await;
    let anyone = within(
        10,
        claim(
            &session,
            &keys,
            &GatewayConfig {
                claim_token_file: None,
                ..gw("gw-9")
            },
        ),
    )
    .await
    .expect("after the lease the robot is free");
    assert!(anyone.accepted);
    // A damaged token file is no token (a first claim), never a crash.
    std::fs::write(&file, "not hex at all").expect("write");
    assert!(load_claim_token(&file).expect("load").is_empty());
    // By default the file is named after the session, the authority's instance, the robot and
    // the device, in the temporary folder, with no path separator from the device id.
    let default = claim_token_path(
        &GatewayConfig {
            claim_token_file: None,
            ..gw("../quest/1")
        },
        0xab,
    );
    assert_eq!(default.parent(), Some(std::env::temp_dir().as_path()));
    let name = default.file_name().and_then(|n| n.to_str()).expect("name");
    assert_eq!(
        name,
        "mate-claim-reclaim-00000000000000ab-robot0-.._quest_1.token"
    );

    shutdown.trigger();
    within(10, authority)
        .await
        .expect("join")
        .expect("authority");
    let _ = session.close().await;
    let _ = std::fs::remove_dir_all(&dir);
}
