//! One operator, one humanoid: conflicting claims are refused with a reason before any episode.

use mate_gateway::{GatewayConfig, GatewayError, claim};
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
    // The whole token is 128 bits from the OS RNG; the u64 commands carry is its first 8 bytes.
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
    // A rejoin of the same device on the same robot is accepted with a new token.
    let rejoin = within(10, claim(&session, &keys, &gw(0, "quest-1", "claims")))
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
