//! A hostile web page against the operator console, in headless Chromium.
//!
//! The console's WebSocket drives a robot and starts, stops and discards episodes, and a
//! browser lets any page it shows open a socket to `127.0.0.1`. Checked, against a real
//! `mate gateway --console` on port 0 (its URL and generated token read off its stdout):
//! - a page served from another origin (another port) cannot open the socket, not even with the
//!   leaked token, nor without it, nor with a guessed one (the upgrade is refused: 403);
//! - a page from the console's own origin without the token cannot either (401), and says so;
//! - with the token it connects; while another client drives it is view-only (its banner says
//!   so, its controls are refused and counted), it takes the role once that client leaves, and
//!   then it drives: ready, start, `W` walks the robot forward;
//! - the console's status counts every refusal by reason.

mod common;
mod console_page;

use common::{Procs, endpoint, spawn, spawn_captured, temp_dir};
use console_page::{Cdp, chromium, console_url, open_page};
use futures_util::StreamExt;
use serde_json::{Value, json};
use std::io::{Read, Write};
use std::time::Duration;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;

/// Opens sockets to `ws_url` with three subprotocol lists, reports what each got.
const ATTEMPTS_JS: &str = r#"
window.hostile = { attempts: {} };
window.attempt = (wsUrl, name, protocols) => new Promise((resolve) => {
  const r = { opened: false, closed: false, code: null, messages: 0 };
  window.hostile.attempts[name] = r;
  let ws;
  try { ws = new WebSocket(wsUrl, protocols); } catch (e) { r.error = String(e); r.closed = true; resolve(r); return; }
  ws.onopen = () => { r.opened = true; ws.send(JSON.stringify({ type: "episode", action: "ready" })); };
  ws.onmessage = () => { r.messages++; };
  ws.onclose = (ev) => { r.closed = true; r.code = ev.code; resolve(r); };
  setTimeout(() => resolve(r), 5000);
});
window.attemptAll = (wsUrl, token) => Promise.all([
  attempt(wsUrl, "with_token", ["mate-console.v1", "mate-token." + token]),
  attempt(wsUrl, "without_token", []),
  attempt(wsUrl, "guessed_token", ["mate-console.v1", "mate-token.00000000000000000000000000000000"]),
]).then(() => window.hostile);
"#;

/// Serves `page` to every request on a port of its own: another origin than the console's.
fn serve_hostile_page(page: String) -> u16 {
    let listener = std::net::TcpListener::bind("127.0.0.1:0").expect("bind");
    let port = listener.local_addr().expect("addr").port();
    std::thread::Builder::new()
        .name("hostile-page".into())
        .spawn(move || {
            for stream in listener.incoming() {
                let Ok(mut stream) = stream else { continue };
                let _ = stream.set_read_timeout(Some(Duration::from_secs(2)));
                let mut buf = [0u8; 4096];
                let _ = stream.read(&mut buf);
                let _ = write!(
                    stream,
                    "HTTP/1.1 200 OK\r\nContent-Type: text/html\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{page}",
                    page.len()
                );
            }
        })
        .expect("page thread");
    port
}

fn assert_all_refused(report: &Value, context: &str) {
    let attempts = report["attempts"].as_object().expect("attempts");
    assert_eq!(attempts.len(), 3, "{context}: {report}");
    for (name, r) in attempts {
        assert_eq!(
            r["opened"], false,
            "{context}: `{name}` opened the console's socket: {report}"
        );
        assert_eq!(
            r["messages"], 0,
            "{context}: `{name}` got messages: {report}"
        );
        assert_eq!(
            r["closed"], true,
            "{context}: `{name}` was neither refused nor opened: {report}"
        );
    }
}

async fn status(cdp: &mut Cdp) -> Value {
    cdp.eval("mateConsole.lastStatus").await
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_hostile_page_cannot_open_the_console_socket() {
    // Gated explicitly: this test does not pass by skipping.
    let chrome = chromium()
        .expect("no Chromium on this machine (`apt-get install chromium`; .ci/run installs it)");
    let (ep, out) = (endpoint(), temp_dir("console-hostile"));
    let mut procs = Procs(Vec::new());
    procs.0.push(spawn(&[
        "authority",
        "--session",
        "hostile",
        "--listen",
        &ep,
    ]));
    std::thread::sleep(Duration::from_millis(300));
    procs.0.push(spawn(&[
        "gateway",
        "--robot",
        "1",
        "--session",
        "hostile",
        "--connect",
        &ep,
    ]));
    // A bare `--console` would take 127.0.0.1:8080; port 0 keeps parallel tests apart.
    let mut gateway = spawn_captured(&[
        "gateway",
        "--robot",
        "0",
        "--console",
        "127.0.0.1:0",
        "--session",
        "hostile",
        "--connect",
        &ep,
    ]);
    let console = console_url(&mut gateway, Duration::from_secs(30));
    procs.0.push(gateway);
    let token = console.token.clone().expect("a generated token in the URL");
    assert_eq!(token.len(), 32, "128 bits in hex");
    let ws_url = format!("ws://{}/ws", console.addr);

    // 1. A page of another origin, which even knows the token.
    let page = format!(
        "<!doctype html><title>hostile</title><script>{ATTEMPTS_JS}\nwindow.done = attemptAll({}, {});</script>",
        json!(ws_url),
        json!(token)
    );
    let hostile_port = serve_hostile_page(page);
    assert_ne!(hostile_port, console.port);
    let (browser, mut cdp) = open_page(
        &chrome,
        &out,
        &format!("http://127.0.0.1:{hostile_port}/"),
        &[],
    )
    .await;
    cdp.wait_for("!!window.done", Duration::from_secs(20)).await;
    let report = cdp.eval("window.done").await;
    assert_all_refused(&report, "another origin");

    // 2. The console's own origin without the token: the page says it has none, and sockets
    // opened from it without the right token are refused.
    let own = format!("http://{}/", console.addr);
    cdp.navigate(&own).await;
    cdp.wait_for(
        "!!window.mateConsole && !mateConsole.hasToken && !mateConsole.connected && document.getElementById('access').className === 'denied'",
        Duration::from_secs(10),
    )
    .await;
    let text = cdp
        .eval("document.getElementById('access-text').textContent")
        .await;
    assert!(
        text.as_str()
            .is_some_and(|t| t.contains("No operator token")),
        "{text}"
    );
    cdp.eval(ATTEMPTS_JS).await;
    let report = cdp
        .eval(&format!(
            "Promise.all([attempt({0}, 'without_token', ['mate-console.v1']), attempt({0}, 'no_protocols', []), attempt({0}, 'guessed_token', ['mate-console.v1', 'mate-token.0123456789abcdef0123456789abcdef'])]).then(() => window.hostile)",
            json!(ws_url)
        ))
        .await;
    assert_all_refused(&report, "own origin, no token");

    // 3. Another client (no browser, so no Origin, with the token) drives first.
    let mut request = ws_url.as_str().into_client_request().expect("request");
    request.headers_mut().insert(
        "sec-websocket-protocol",
        format!("mate-console.v1, mate-token.{token}")
            .parse()
            .expect("header"),
    );
    let (mut first, _) = tokio_tungstenite::connect_async(request)
        .await
        .expect("a client with the token gets in");
    let role = tokio::time::timeout(Duration::from_secs(10), first.next())
        .await
        .expect("role in time")
        .expect("open")
        .expect("read");
    assert!(
        role.to_text().is_ok_and(|t| t.contains("\"driver\"")),
        "{role:?}"
    );

    // The page with the token connects view-only, shows it, and its control is refused.
    cdp.navigate("about:blank").await;
    cdp.navigate(&console.url).await;
    cdp.wait_for(
        "!!window.mateConsole && mateConsole.connected && mateConsole.role === 'viewer' && !!mateConsole.lastStatus",
        Duration::from_secs(20),
    )
    .await;
    let banner = cdp
        .eval("[document.getElementById('access').className, document.getElementById('access-text').textContent, document.getElementById('take').disabled]")
        .await;
    assert_eq!(banner[0], "viewer", "{banner}");
    assert!(
        banner[1].as_str().is_some_and(|t| t.contains("VIEW ONLY")),
        "{banner}"
    );
    assert_eq!(banner[2], true, "no taking while someone drives");
    cdp.eval("document.getElementById('ready').click(); true")
        .await;
    cdp.wait_for(
        "!!mateConsole.lastReply && mateConsole.lastReply.action === 'ready' && !mateConsole.lastReply.ok && mateConsole.lastStatus.console.refused.view_only >= 1",
        Duration::from_secs(10),
    )
    .await;
    assert_eq!(status(&mut cdp).await["ready"], false);

    // The first client leaves: the page may take the role, and does.
    drop(first);
    cdp.wait_for(
        "!document.getElementById('take').disabled",
        Duration::from_secs(10),
    )
    .await;
    cdp.eval("document.getElementById('take').click(); true")
        .await;
    cdp.wait_for(
        "mateConsole.role === 'driver' && document.getElementById('access').className === ''",
        Duration::from_secs(10),
    )
    .await;

    // It drives: ready, start, hold W.
    cdp.eval("document.getElementById('ready').click(); true")
        .await;
    cdp.wait_for(
        "mateConsole.lastStatus.ready === true",
        Duration::from_secs(5),
    )
    .await;
    cdp.eval("document.getElementById('ticks').value = 1000; document.getElementById('start').click(); true")
        .await;
    cdp.wait_for(
        "mateConsole.lastStatus.episode_state === 'running' && mateConsole.lastStatus.tick > 10 && !!mateConsole.lastStatus.base",
        Duration::from_secs(20),
    )
    .await;
    let (x0, y0, yaw0) = cdp.base().await;
    cdp.key("keyDown", "KeyW", "w", 87).await;
    tokio::time::sleep(Duration::from_millis(1500)).await;
    cdp.key("keyUp", "KeyW", "w", 87).await;
    tokio::time::sleep(Duration::from_millis(300)).await;
    let (x1, y1, _) = cdp.base().await;
    let forward = (x1 - x0) * yaw0.cos() + (y1 - y0) * yaw0.sin();
    assert!(
        forward > 0.1,
        "the page with the token drives: moved {forward:.3} m"
    );
    cdp.eval("document.getElementById('stop').click(); true")
        .await;

    // Every refusal was counted by its reason: three sockets from the hostile origin, three
    // from the console's own without the token, the controls of a viewer.
    let refused = status(&mut cdp).await["console"]["refused"].clone();
    println!("console refusals: {refused}");
    assert_eq!(refused["origin"], 3, "{refused}");
    assert_eq!(refused["token"], 3, "{refused}");
    assert!(refused["view_only"].as_u64() >= Some(1), "{refused}");
    assert_eq!(refused["malformed"], 0, "{refused}");
    drop(cdp);
    drop(browser);
    drop(procs);
    let _ = std::fs::remove_dir_all(out);
}
