//! What the console's browser tests share: headless Chromium driven over the DevTools
//! protocol, and the console URL (address and operator token) a gateway prints at start.

#![allow(dead_code)]

use futures_util::{SinkExt, StreamExt};
use serde_json::{Value, json};
use std::io::{BufRead, Read, Write};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use tokio_tungstenite::tungstenite::Message;

pub type Ws =
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

/// A minimal DevTools Protocol client: one page target, request/response by id.
pub struct Cdp {
    ws: Ws,
    next_id: u64,
}

impl Cdp {
    pub async fn call(&mut self, method: &str, params: Value) -> Value {
        match self.try_call(method, params).await {
            Ok(result) => result,
            Err(error) => panic!("{method} failed: {error}"),
        }
    }

    /// A call, its error answer as `Err`.
    pub async fn try_call(&mut self, method: &str, params: Value) -> Result<Value, Value> {
        self.next_id += 1;
        let id = self.next_id;
        let request = json!({"id": id, "method": method, "params": params}).to_string();
        self.ws
            .send(Message::Text(request.into()))
            .await
            .expect("cdp send");
        let deadline = Instant::now() + Duration::from_secs(20);
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            let msg = tokio::time::timeout(left, self.ws.next())
                .await
                .unwrap_or_else(|_| panic!("no answer to {method}"))
                .expect("cdp closed")
                .expect("cdp read");
            let Message::Text(text) = msg else { continue };
            let v: Value = serde_json::from_str(text.as_str()).expect("cdp json");
            if v["id"] == id {
                return match v.get("error") {
                    Some(error) => Err(error.clone()),
                    None => Ok(v["result"].clone()),
                };
            }
        }
    }

    /// Evaluates `expr`; `None` when it threw or the page was between documents.
    pub async fn try_eval(&mut self, expr: &str) -> Option<Value> {
        let r = self
            .try_call(
                "Runtime.evaluate",
                json!({"expression": expr, "returnByValue": true, "awaitPromise": true}),
            )
            .await
            .ok()?;
        r.get("exceptionDetails")
            .is_none()
            .then(|| r["result"]["value"].clone())
    }

    /// Evaluates `expr` in the page and returns its value (promises awaited).
    pub async fn eval(&mut self, expr: &str) -> Value {
        let r = self
            .call(
                "Runtime.evaluate",
                json!({"expression": expr, "returnByValue": true, "awaitPromise": true}),
            )
            .await;
        assert!(r.get("exceptionDetails").is_none(), "{expr}: {r}");
        r["result"]["value"].clone()
    }

    /// Polls `expr` until it is true.
    pub async fn wait_for(&mut self, expr: &str, timeout: Duration) {
        let deadline = Instant::now() + timeout;
        while Instant::now() < deadline {
            if self.try_eval(expr).await == Some(Value::Bool(true)) {
                return;
            }
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
        let status = self
            .try_eval(
                "JSON.stringify(window.mateConsole ? mateConsole.lastStatus : window.hostile)",
            )
            .await;
        panic!("timed out waiting for `{expr}`; last status {status:?}");
    }

    pub async fn key(&mut self, kind: &str, code: &str, key: &str, vk: u32) {
        self.call(
            "Input.dispatchKeyEvent",
            json!({"type": kind, "code": code, "key": key, "windowsVirtualKeyCode": vk}),
        )
        .await;
    }

    /// Loads `url` in the page and waits until its document is there.
    pub async fn navigate(&mut self, url: &str) {
        self.call("Page.navigate", json!({ "url": url })).await;
        let base = url.split('#').next().unwrap_or(url);
        self.wait_for(
            &format!(
                "location.href.startsWith({}) && document.readyState === 'complete'",
                json!(base)
            ),
            Duration::from_secs(20),
        )
        .await;
    }

    pub async fn base(&mut self) -> (f64, f64, f64) {
        let b = self.eval("mateConsole.lastStatus.base").await;
        let f = |k: &str| b[k].as_f64().expect("base field");
        (f("x_m"), f("y_m"), f("yaw_rad"))
    }
}

/// `GET path` on 127.0.0.1:`port`, the body as text. Reads until the body has its
/// `Content-Length` (DevTools' HTTP server keeps the connection open) or the server closes.
pub fn http_get(port: u16, path: &str) -> Option<String> {
    let mut s = std::net::TcpStream::connect(("127.0.0.1", port)).ok()?;
    s.set_read_timeout(Some(Duration::from_secs(2))).ok()?;
    write!(
        s,
        "GET {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nConnection: close\r\n\r\n"
    )
    .ok()?;
    let mut data = Vec::new();
    let mut buf = [0u8; 8192];
    loop {
        let n = match s.read(&mut buf) {
            Ok(0) | Err(_) => break,
            Ok(n) => n,
        };
        data.extend_from_slice(&buf[..n]);
        let text = String::from_utf8_lossy(&data);
        if let Some((head, body)) = text.split_once("\r\n\r\n") {
            let length = head.lines().find_map(|l| {
                let (k, v) = l.split_once(':')?;
                k.eq_ignore_ascii_case("content-length")
                    .then(|| v.trim().parse::<usize>().ok())?
            });
            if length.is_some_and(|n| body.len() >= n) {
                break;
            }
        }
    }
    let text = String::from_utf8_lossy(&data).into_owned();
    text.split_once("\r\n\r\n").map(|(_, body)| body.to_owned())
}

pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .expect("port")
        .local_addr()
        .expect("addr")
        .port()
}

/// The Chromium binary, if one is installed.
pub fn chromium() -> Option<String> {
    ["chromium", "chromium-browser", "google-chrome"]
        .into_iter()
        .find(|b| {
            Command::new(b)
                .arg("--version")
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .status()
                .is_ok_and(|s| s.success())
        })
        .map(str::to_owned)
}

pub struct Browser(pub Child);

impl Drop for Browser {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Starts headless Chromium on `url` and connects to its page over the DevTools protocol.
pub async fn open_page(
    chrome: &str,
    dir: &std::path::Path,
    url: &str,
    extra: &[&str],
) -> (Browser, Cdp) {
    let devtools_port = free_port();
    let profile = dir.join(format!("chromium-profile-{devtools_port}"));
    let browser = Browser(
        Command::new(chrome)
            .args([
                "--headless=new",
                "--no-sandbox",
                "--disable-gpu",
                "--disable-dev-shm-usage",
                "--no-first-run",
                "--window-size=1280,720",
                &format!("--remote-debugging-port={devtools_port}"),
                &format!("--user-data-dir={}", profile.display()),
            ])
            .args(extra)
            .arg(url)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("start chromium"),
    );
    let deadline = Instant::now() + Duration::from_secs(30);
    let page_ws = loop {
        let targets = http_get(devtools_port, "/json/list")
            .and_then(|b| serde_json::from_str::<Value>(&b).ok());
        let page = targets.as_ref().and_then(|t| {
            t.as_array()?
                .iter()
                .find(|t| t["type"] == "page")
                .and_then(|t| t["webSocketDebuggerUrl"].as_str().map(str::to_owned))
        });
        if let Some(url) = page {
            break url;
        }
        assert!(
            Instant::now() < deadline,
            "chromium's DevTools never answered"
        );
        std::thread::sleep(Duration::from_millis(200));
    };
    let (ws, _) = tokio_tungstenite::connect_async(page_ws.as_str())
        .await
        .expect("devtools websocket");
    (browser, Cdp { ws, next_id: 0 })
}

/// What `mate gateway --console` printed: `operator console: <url>`.
pub struct ConsoleUrl {
    /// The whole URL, `#token=…` included when the token was generated.
    pub url: String,
    /// `host:port`.
    pub addr: String,
    /// The port.
    pub port: u16,
    /// The generated token, if the URL carries one.
    pub token: Option<String>,
}

/// Reads the console URL off the gateway's captured stdout (waits up to `timeout`); the rest
/// of its stdout is drained in a thread of its own.
pub fn console_url(gateway: &mut Child, timeout: Duration) -> ConsoleUrl {
    let stdout = gateway
        .stdout
        .take()
        .expect("the gateway's stdout is captured");
    let (tx, rx) = std::sync::mpsc::sync_channel(1);
    std::thread::Builder::new()
        .name("gateway-stdout".into())
        .spawn(move || {
            for line in std::io::BufReader::new(stdout).lines() {
                let Ok(line) = line else { break };
                if let Some(url) = line.strip_prefix("operator console: ") {
                    let _ = tx.try_send(url.trim().to_owned());
                }
            }
        })
        .expect("stdout thread");
    let url = rx
        .recv_timeout(timeout)
        .expect("the gateway printed its console URL");
    let rest = url.split_once("://").expect("scheme").1;
    let (addr, tail) = rest.split_once('/').expect("path");
    let token = tail.strip_prefix("#token=").map(str::to_owned);
    let port = addr
        .rsplit(':')
        .next()
        .and_then(|p| p.parse().ok())
        .expect("port");
    ConsoleUrl {
        url: url.clone(),
        addr: addr.to_owned(),
        port,
        token,
    }
}

pub fn base64_decode(text: &str) -> Vec<u8> {
    use base64::Engine;
    base64::engine::general_purpose::STANDARD
        .decode(text)
        .expect("base64")
}
