//! The console's socket from a client's side, in one process: who gets in, who drives, what
//! is refused and counted. No authority runs; only the console's own controls are used.

use super::access::{MAX_CLIENTS, OperatorToken, PROTOCOL, TOKEN_PROTOCOL_PREFIX};
use super::*;
use futures_util::{SinkExt, StreamExt};
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::{self, Message as WsMessage};

type Client =
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

const SECRET: &str = "test-token-0123456789";
const STEP: Duration = Duration::from_secs(10);

struct Console {
    addr: SocketAddr,
    shutdown: Shutdown,
    _session: mate_mesh::Session,
}

impl Drop for Console {
    fn drop(&mut self) {
        self.shutdown.trigger();
    }
}

async fn console() -> Console {
    let session = mate_mesh::MeshConfig::embedded()
        .open()
        .await
        .expect("session");
    let keys = Keys::new("console-test").expect("keys");
    let (input, _) = watch::channel(StampedInput::default());
    let (_, source_status) = watch::channel(SourceStatus::default());
    let (_, telemetry) = watch::channel(DriveTelemetry::default());
    let links = ConsoleLinks {
        input: Arc::new(input),
        source_status,
        telemetry,
    };
    let shutdown = Shutdown::new();
    let started = serve(
        "127.0.0.1:0",
        None,
        OperatorToken::from_secret(SECRET).expect("token"),
        session.clone(),
        keys,
        0,
        links,
        shutdown.clone(),
    )
    .await
    .expect("console");
    assert_eq!(
        started.url,
        format!("http://{}/", started.addr),
        "a file token is not printed"
    );
    Console {
        addr: started.addr,
        shutdown,
        _session: session,
    }
}

/// Opens `/ws` with these headers; the HTTP status of a refusal as `Err`.
async fn open(
    addr: SocketAddr,
    origin: Option<&str>,
    protocols: Option<&str>,
) -> Result<Client, u16> {
    let mut request = format!("ws://{addr}/ws")
        .into_client_request()
        .expect("request");
    let headers = request.headers_mut();
    if let Some(origin) = origin {
        headers.insert("origin", origin.parse().expect("origin"));
    }
    if let Some(protocols) = protocols {
        headers.insert(
            "sec-websocket-protocol",
            protocols.parse().expect("protocols"),
        );
    }
    match tokio::time::timeout(STEP, tokio_tungstenite::connect_async(request))
        .await
        .expect("connect in time")
    {
        Ok((client, _)) => Ok(client),
        Err(tungstenite::Error::Http(response)) => Err(response.status().as_u16()),
        Err(other) => panic!("unexpected connect error: {other}"),
    }
}

fn with_token(secret: &str) -> String {
    format!("{PROTOCOL}, {TOKEN_PROTOCOL_PREFIX}{secret}")
}

async fn operator(addr: SocketAddr) -> Client {
    open(
        addr,
        Some(&format!("http://{addr}")),
        Some(&with_token(SECRET)),
    )
    .await
    .expect("the operator gets in")
}

/// The next JSON text message whose `type` is `kind`.
async fn next_of(client: &mut Client, kind: &str) -> serde_json::Value {
    let deadline = Instant::now() + STEP;
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        let message = tokio::time::timeout(left, client.next())
            .await
            .unwrap_or_else(|_| panic!("no `{kind}` message"))
            .expect("open")
            .expect("read");
        if let WsMessage::Text(text) = message {
            let v: serde_json::Value = serde_json::from_str(text.as_str()).expect("json");
            if v["type"] == kind {
                return v;
            }
        }
    }
}

/// The next status message for which `check` holds.
async fn status_where(
    client: &mut Client,
    check: impl Fn(&serde_json::Value) -> bool,
) -> serde_json::Value {
    let deadline = Instant::now() + STEP;
    loop {
        assert!(Instant::now() < deadline, "no status as expected");
        let status = next_of(client, "status").await;
        if check(&status) {
            return status;
        }
    }
}

async fn send(client: &mut Client, text: &str) {
    client
        .send(WsMessage::Text(text.into()))
        .await
        .expect("send");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_socket_needs_the_token_and_the_consoles_origin() {
    let c = console().await;
    let own = format!("http://{}", c.addr);
    // No token, a wrong one, a token without the protocol name: 401.
    assert_eq!(open(c.addr, Some(&own), None).await.err(), Some(401));
    assert_eq!(open(c.addr, None, Some(PROTOCOL)).await.err(), Some(401));
    let wrong = with_token("test-token-0123456780");
    assert_eq!(
        open(c.addr, Some(&own), Some(&wrong)).await.err(),
        Some(401)
    );
    // Another origin: 403, the right token notwithstanding.
    let token = with_token(SECRET);
    for origin in ["http://127.0.0.1:1", "http://evil.example", "null"] {
        assert_eq!(
            open(c.addr, Some(origin), Some(&token)).await.err(),
            Some(403),
            "{origin}"
        );
    }
    // A non-browser client (no Origin) with the token gets in, and drives.
    let mut client = open(c.addr, None, Some(&token)).await.expect("in");
    assert_eq!(next_of(&mut client, "role").await["role"], "driver");
    let counted = json!({"origin": 3, "token": 3, "full": 0, "malformed": 0, "view_only": 0});
    status_where(&mut client, |s| s["console"]["refused"] == counted).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn one_client_drives_the_others_view_until_it_leaves() {
    let c = console().await;
    let mut driver = operator(c.addr).await;
    assert_eq!(next_of(&mut driver, "role").await["role"], "driver");
    let mut viewer = operator(c.addr).await;
    assert_eq!(next_of(&mut viewer, "role").await["role"], "viewer");

    // The viewer's control is refused with a reason and counted; its input is dropped.
    send(&mut viewer, r#"{"type":"episode","action":"ready"}"#).await;
    let reply = next_of(&mut viewer, "reply").await;
    assert_eq!(
        (reply["ok"].as_bool(), reply["action"].as_str()),
        (Some(false), Some("ready"))
    );
    assert!(
        reply["reason"]
            .as_str()
            .is_some_and(|r| r.contains("view only")),
        "{reply}"
    );
    send(&mut viewer, r#"{"type":"calibrate"}"#).await;
    send(&mut viewer, r#"{"type":"drive"}"#).await;
    assert_eq!(
        next_of(&mut viewer, "role").await["role"],
        "viewer",
        "the role is taken"
    );
    let status = status_where(&mut viewer, |s| s["console"]["refused"]["view_only"] == 2).await;
    assert_eq!(status["ready"], false);
    assert_eq!(
        (
            status["console"]["clients"].as_u64(),
            status["console"]["driver"].as_bool()
        ),
        (Some(2), Some(true))
    );

    // The driver's control goes through.
    send(&mut driver, r#"{"type":"episode","action":"ready"}"#).await;
    assert_eq!(next_of(&mut driver, "reply").await["ok"], true);
    status_where(&mut viewer, |s| s["ready"] == true).await;

    // The driver leaves: the role is free, and the viewer takes it.
    drop(driver);
    status_where(&mut viewer, |s| {
        s["console"]["driver"] == false && s["console"]["clients"] == 1
    })
    .await;
    send(&mut viewer, r#"{"type":"drive"}"#).await;
    assert_eq!(next_of(&mut viewer, "role").await["role"], "driver");
    send(&mut viewer, r#"{"type":"episode","action":"ready"}"#).await;
    assert_eq!(next_of(&mut viewer, "reply").await["ok"], true);
    // A newcomer now views.
    let mut late = operator(c.addr).await;
    assert_eq!(next_of(&mut late, "role").await["role"], "viewer");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn malformed_messages_are_refused_and_counted_and_the_console_lives_on() {
    let c = console().await;
    let mut client = operator(c.addr).await;
    next_of(&mut client, "role").await;
    for text in [
        "not json",
        r#"{"type":"episode","action":"start","ticks":18446744073709551615}"#,
        r#"{"type":"episode","action":"format_disk"}"#,
        r#"{"type":"desktop","base":[1e308,0,0],"left_arm":[0,0,0],"right_arm":[0,0,0],"left_grip":0,"right_grip":0,"recenter":false}"#,
    ] {
        send(&mut client, text).await;
        assert_eq!(
            next_of(&mut client, "refused").await["type"],
            "refused",
            "{text}"
        );
    }
    client
        .send(WsMessage::Binary(vec![0xff; 16].into()))
        .await
        .expect("send");
    next_of(&mut client, "refused").await;
    status_where(&mut client, |s| s["console"]["refused"]["malformed"] == 5).await;

    // Regression: a text message past the limit (up to 64 MiB was read and parsed) ends the
    // connection; the console serves the next one.
    let long = format!(r#"{{"type":"calibrate","pad":"{}"}}"#, "x".repeat(1 << 20));
    let _ = client.send(WsMessage::Text(long.into())).await;
    let closed = tokio::time::timeout(STEP, async {
        loop {
            match client.next().await {
                None | Some(Err(_)) | Some(Ok(WsMessage::Close(_))) => return,
                Some(Ok(_)) => {}
            }
        }
    })
    .await;
    assert!(closed.is_ok(), "the oversized message closes the socket");
    let mut again = operator(c.addr).await;
    assert_eq!(
        next_of(&mut again, "role").await["role"],
        "driver",
        "the role freed"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_console_takes_at_most_max_clients() {
    let c = console().await;
    let mut clients = Vec::new();
    for _ in 0..MAX_CLIENTS {
        let mut client = operator(c.addr).await;
        next_of(&mut client, "role").await;
        clients.push(client);
    }
    let own = format!("http://{}", c.addr);
    assert_eq!(
        open(c.addr, Some(&own), Some(&with_token(SECRET)))
            .await
            .err(),
        Some(503)
    );
    drop(clients.pop());
    // The seat frees when the server notices the close.
    let deadline = Instant::now() + STEP;
    loop {
        match open(c.addr, Some(&own), Some(&with_token(SECRET))).await {
            Ok(_) => break,
            Err(503) if Instant::now() < deadline => {
                tokio::time::sleep(Duration::from_millis(50)).await
            }
            Err(status) => panic!("status {status}"),
        }
    }
}
