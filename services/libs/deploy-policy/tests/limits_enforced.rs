//! The size and rate limits `mate acl` writes are enforced by a Zenoh router running them: the
//! site router generated from the deployment's own assignment (TLS and access control taken out,
//! on loopback TCP) drops a put above its key's limit, a message above the transport's bound and
//! a gateway's second claim within 100 ms, and passes everything else. The clients are plain, so
//! what is dropped is dropped by the router.

use serde_json::{Value, json};
use std::sync::mpsc;
use std::time::Duration;
use zenoh::Wait;

const SESSION: &str = "compose";

/// The generated config `name` for `deploy/config/assignment.toml`, with TLS and access control
/// taken out, listening on `listen` and connecting to `connect`.
fn generated(name: &str, listen: &[&str], connect: &[&str]) -> zenoh::Config {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../../deploy/config/assignment.toml");
    let assignment = mate_deploy_policy::Assignment::load(&path).expect("the assignment");
    assert_eq!(assignment.session, SESSION);
    let files = mate_deploy_policy::generate(&assignment, "/tls").expect("generate");
    let (_, text) = files
        .iter()
        .find(|(file, _)| file == name)
        .unwrap_or_else(|| panic!("no {name}"));
    let mut config: Value =
        serde_json::from_str(text.split_once('\n').expect("header").1).expect("generated JSON");
    config["listen"] = json!({ "endpoints": listen });
    config["connect"]["endpoints"] = json!(connect);
    config
        .as_object_mut()
        .expect("an object")
        .remove("access_control");
    config["transport"]["link"]
        .as_object_mut()
        .expect("link")
        .remove("tls");
    zenoh::Config::from_json5(&config.to_string()).expect("a Zenoh config")
}

/// The site router of `deploy/config/assignment.toml`, on `tcp/127.0.0.1:0`, and its address.
fn site_router() -> (zenoh::Session, String) {
    let config = generated("router-site.json5", &["tcp/127.0.0.1:0"], &[]);
    let router = zenoh::open(config).wait().expect("open the router");
    let locator = router
        .info()
        .locators()
        .wait()
        .into_iter()
        .map(|l| l.to_string())
        .find(|l| l.starts_with("tcp/"))
        .expect("a TCP locator");
    (router, locator)
}

/// Sizes (key, bytes) of what arrives on the session's keys until a put on `clock/tick`.
fn received_until_marker(rx: &mpsc::Receiver<(String, usize)>) -> Vec<(String, usize)> {
    let marker = key("clock/tick");
    let mut received = Vec::new();
    loop {
        let got = rx
            .recv_timeout(Duration::from_secs(10))
            .expect("the marker put arrives");
        if got.0 == marker {
            return received;
        }
        received.push(got);
    }
}

fn subscribe_all(session: &zenoh::Session) -> mpsc::Receiver<(String, usize)> {
    let (tx, rx) = mpsc::sync_channel::<(String, usize)>(64);
    session
        .declare_subscriber(key("**"))
        .callback(move |sample| {
            let _ = tx.try_send((sample.key_expr().to_string(), sample.payload().len()));
        })
        .background()
        .wait()
        .expect("subscriber");
    std::thread::sleep(Duration::from_millis(500));
    rx
}

/// A client of `router` with Zenoh's defaults (no limits of its own).
fn plain_client(router: &str) -> zenoh::Session {
    let config = json!({
        "mode": "client",
        "connect": { "endpoints": [router] },
        "scouting": { "multicast": { "enabled": false }, "gossip": { "enabled": false } },
    });
    zenoh::open(zenoh::Config::from_json5(&config.to_string()).expect("config"))
        .wait()
        .expect("open a client")
}

fn key(rest: &str) -> String {
    format!("mate/v1/{SESSION}/{rest}")
}

#[test]
fn the_site_router_drops_puts_above_their_keys_limit_and_passes_the_rest() {
    let (_router, address) = site_router();
    let (publisher, subscriber) = (plain_client(&address), plain_client(&address));
    let rx = subscribe_all(&subscriber);

    let cmd = key("robot/0/cmd");
    let camera = key("robot/0/camera/head_stereo");
    let unlisted = key("not/in/the/keyspace");
    // Declared, as the mesh's publishers are: the router resolves the key from its id.
    let command_publisher = publisher
        .declare_publisher(&cmd)
        .congestion_control(zenoh::qos::CongestionControl::Block)
        .wait()
        .expect("publisher");
    for bytes in [800, 4096, 4097, 1 << 20] {
        command_publisher.put(vec![7u8; bytes]).wait().expect("put");
    }
    let puts: [(&str, usize); 4] = [
        (&camera, mate_deploy_policy::limits::WORST_CAMERA_JPEG_BYTES),
        (&camera, (2 << 20) + 1),
        // No per-key rule: only the transport's 4 MiB bound applies.
        (&unlisted, 3 << 20),
        (&unlisted, 5 << 20),
    ];
    for (k, bytes) in puts {
        publisher
            .put(k, vec![7u8; bytes])
            .congestion_control(zenoh::qos::CongestionControl::Block)
            .wait()
            .expect("put");
    }
    publisher
        .put(key("clock/tick"), vec![1u8; 60])
        .wait()
        .expect("put");

    let expected = vec![
        (cmd.clone(), 800),
        (cmd.clone(), 4096),
        (
            camera.clone(),
            mate_deploy_policy::limits::WORST_CAMERA_JPEG_BYTES,
        ),
        (unlisted.clone(), 3 << 20),
    ];
    assert_eq!(received_until_marker(&rx), expected);
}

#[test]
fn a_gateway_on_its_generated_config_does_not_send_an_oversized_command() {
    let (_router, address) = site_router();
    let gateway = zenoh::open(generated("client-gateway-alice.json5", &[], &[&address]))
        .wait()
        .expect("open the gateway");
    let listener = plain_client(&address);
    let rx = subscribe_all(&listener);
    let cmd = key("robot/0/cmd");
    let publisher = gateway.declare_publisher(&cmd).wait().expect("publisher");
    for bytes in [700, 5000, 900] {
        publisher.put(vec![7u8; bytes]).wait().expect("put");
    }
    gateway
        .put(key("clock/tick"), vec![1u8; 60])
        .wait()
        .expect("put");
    assert_eq!(
        received_until_marker(&rx),
        [(cmd.clone(), 700), (cmd.clone(), 900)]
    );
}

#[test]
fn the_site_router_lets_a_gateway_claim_at_most_ten_times_a_second() {
    let (_router, address) = site_router();
    let (gateway, authority) = (plain_client(&address), plain_client(&address));
    let claim = key("control/claim/0");
    let (tx, rx) = mpsc::sync_channel::<()>(64);
    let reply_key = claim.clone();
    let _queryable = authority
        .declare_queryable(&claim)
        .callback(move |query| {
            let _ = tx.try_send(());
            let _ = query.reply(&reply_key, vec![0u8; 16]).wait();
        })
        .wait()
        .expect("queryable");
    std::thread::sleep(Duration::from_millis(500));

    let ask = || {
        gateway
            .get(&claim)
            .timeout(Duration::from_millis(500))
            .callback(|_| {})
            .wait()
            .expect("get");
    };
    // A burst of five: one reaches the authority.
    for _ in 0..5 {
        ask();
    }
    std::thread::sleep(Duration::from_millis(300));
    let burst = rx.try_iter().count();
    // 300 ms later, past the 100 ms interval: the next one does too.
    ask();
    std::thread::sleep(Duration::from_millis(300));
    let later = rx.try_iter().count();
    assert_eq!((burst, later), (1, 1));
}
