//! One TLS link carrying heavy traffic both ways at once: what broke zenoh-link-tls 1.10.2.
//!
//! Upstream's TLS link let the transport's TX task write and its RX task read the same rustls
//! connection concurrently (eclipse-zenoh/zenoh#2557); under load that corrupted the connection
//! state and our site router died of SIGILL. `services/patches/zenoh-link-tls` serialises each
//! poll. This test drives both directions of one mutually authenticated link hard, with
//! certificates from `deploy/tls/gen-certs.sh`, and checks that every message of each direction
//! arrives, in order, and that the link stays up. A data race is not certain to show in any one
//! run, so this guards the patched path rather than proving the race gone; the Compose WAN
//! scenario is where the crash was seen (services/patches/README.md).

use mate_tests::{repo_root, temp_dir};
use std::process::Command;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};
use zenoh::Wait;

const MESSAGES: u64 = 400;
const PAYLOAD_BYTES: usize = 200_000;

fn tls_config(
    dir: &std::path::Path,
    cn: &str,
    listen: Option<&str>,
    connect: Option<&str>,
) -> zenoh::Config {
    // The same TLS section `mate acl` writes for the deployment's identities.
    let tls = mate_deploy_policy::tls_section(dir.to_str().expect("utf-8"), cn, listen.is_some());
    let json = serde_json::json!({
        "mode": "peer",
        "listen": { "endpoints": listen.into_iter().collect::<Vec<_>>() },
        "connect": { "endpoints": connect.into_iter().collect::<Vec<_>>() },
        "scouting": { "multicast": { "enabled": false }, "gossip": { "enabled": false } },
        "transport": { "link": { "tls": tls } },
    });
    zenoh::Config::from_json5(&json.to_string()).expect("zenoh config")
}

/// Counts messages on `key` and checks they come in the order they were put (first byte = seq).
fn count_in_order(session: &zenoh::Session, key: &str) -> (Arc<AtomicU64>, Arc<AtomicU64>) {
    let (received, disordered) = (Arc::new(AtomicU64::new(0)), Arc::new(AtomicU64::new(0)));
    let (r, o) = (received.clone(), disordered.clone());
    session
        .declare_subscriber(key)
        .callback(move |sample| {
            let bytes = sample.payload().to_bytes();
            let seq = u64::from_le_bytes(bytes[..8].try_into().expect("8 bytes"));
            if seq != r.fetch_add(1, Ordering::AcqRel) {
                o.fetch_add(1, Ordering::AcqRel);
            }
        })
        .background()
        .wait()
        .expect("subscriber");
    (received, disordered)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn one_tls_link_carries_heavy_traffic_both_ways_at_once() {
    if Command::new("openssl").arg("version").output().is_err() {
        eprintln!("SKIPPED: no openssl to make the test certificates");
        return;
    }
    let dir = temp_dir("tls-links");
    let out = Command::new(repo_root().join("deploy/tls/gen-certs.sh"))
        .arg(&dir)
        .args(["localhost", "peer-b"])
        .output()
        .expect("run gen-certs.sh");
    assert!(
        out.status.success(),
        "gen-certs.sh: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .expect("a free port")
        .local_addr()
        .expect("addr")
        .port();
    let listen = format!("tls/localhost:{port}");
    let a = zenoh::open(tls_config(&dir, "localhost", Some(&listen), None))
        .await
        .expect("open a");
    let b = zenoh::open(tls_config(&dir, "peer-b", None, Some(&listen)))
        .await
        .expect("open b");
    let (to_b, disordered_b) = count_in_order(&b, "tls-test/a2b");
    let (to_a, disordered_a) = count_in_order(&a, "tls-test/b2a");
    tokio::time::sleep(Duration::from_millis(300)).await;

    let started = Instant::now();
    let send = |session: zenoh::Session, key: &'static str| {
        tokio::spawn(async move {
            let publisher = session
                .declare_publisher(key)
                .congestion_control(zenoh::qos::CongestionControl::Block)
                .reliability(zenoh::qos::Reliability::Reliable)
                .await
                .expect("publisher");
            let mut payload = vec![0xA5u8; PAYLOAD_BYTES];
            for seq in 0..MESSAGES {
                payload[..8].copy_from_slice(&seq.to_le_bytes());
                publisher.put(payload.clone()).await.expect("put");
            }
        })
    };
    let (ab, ba) = (
        send(a.clone(), "tls-test/a2b"),
        send(b.clone(), "tls-test/b2a"),
    );
    ab.await.expect("a sends");
    ba.await.expect("b sends");
    while (to_a.load(Ordering::Acquire) < MESSAGES || to_b.load(Ordering::Acquire) < MESSAGES)
        && started.elapsed() < Duration::from_secs(60)
    {
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let secs = started.elapsed().as_secs_f64();
    let (got_a, got_b) = (to_a.load(Ordering::Acquire), to_b.load(Ordering::Acquire));
    println!(
        "FIGURES tls_links: {got_b} + {got_a} of 2 × {MESSAGES} messages of {PAYLOAD_BYTES} B \
         both ways over one TLS link in {secs:.2} s ({:.0} MB/s each way)",
        MESSAGES as f64 * PAYLOAD_BYTES as f64 / secs / 1e6
    );
    assert_eq!(
        (got_b, got_a),
        (MESSAGES, MESSAGES),
        "every message, each way"
    );
    assert_eq!(
        (
            disordered_b.load(Ordering::Acquire),
            disordered_a.load(Ordering::Acquire)
        ),
        (0, 0),
        "in order"
    );
    // And the peers are still linked.
    let peers_of_b: Vec<_> = b.info().peers_zid().await.collect();
    assert_eq!(peers_of_b, vec![a.zid()], "b still linked to a");
    let _ = std::fs::remove_dir_all(&dir);
}
