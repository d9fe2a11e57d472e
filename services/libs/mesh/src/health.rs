//! Liveness and readiness from a service's own state, served over HTTP for Kubernetes probes.
//!
//! A service holds a [`Health`] (a cheap clone) and says two things through it:
//!
//! - **ready** or **not ready, and why** ([`Health::set_ready`], [`Health::set_not_ready`]): the
//!   service decides, from what it has done (declared its queryables, subscribed, opened its
//!   device, claimed its robot), not from the outside;
//! - **alive**: its main loop calls [`Health::beat`] on every turn and wakes at least every
//!   [`BEAT_EVERY`] to do so. A heartbeat older than the stale bound ([`STALE_AFTER`] by default)
//!   means the loop is stuck: liveness fails, and readiness with it.
//!
//! [`listen`] serves `GET /livez` and `GET /readyz` (`HEAD` too) on a TCP listener: 200 or 503
//! with a small JSON body (`service`, `state`, `reason`, `since_beat_secs`). The server is a
//! hand-written HTTP/1.1 subset, one request per connection: it reads at most
//! [`MAX_REQUEST_BYTES`] within [`READ_TIMEOUT`], answers anything it cannot parse with 400 and
//! keeps serving, and holds at most [`MAX_CONNECTIONS`] connections at once, so hostile input
//! costs a bounded amount of memory and time and never ends the server.

use crate::Shutdown;
use std::future::Future;
use std::net::SocketAddr;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};

/// How old a heartbeat may be before the service counts as stuck. Long enough for the slowest
/// legitimate pause of a main loop (a recorder closing an episode repairs it from the
/// authority's history with queries of up to 5 s each; a lockstep tick waits up to its timeout),
/// short enough that Kubernetes restarts a hung service within a minute (with the manifests'
/// probe period of 10 s and 3 failures).
pub const STALE_AFTER: Duration = Duration::from_secs(30);

/// The longest a main loop may sleep between heartbeats: loops that wait for input add a timer
/// of this length to their `select!`, so an idle service still beats.
pub const BEAT_EVERY: Duration = Duration::from_secs(1);

/// The largest request head read (request line and headers). A kubelet probe is about 150
/// bytes; anything longer is refused with 400.
pub const MAX_REQUEST_BYTES: usize = 1024;

/// How long one connection may take to send its request head; a client that sends nothing (or
/// a byte at a time) loses its connection after this.
pub const READ_TIMEOUT: Duration = Duration::from_secs(2);

/// Connections served at once; one more is closed at once, so a flood of slow clients cannot
/// grow memory (the probes retry).
pub const MAX_CONNECTIONS: usize = 32;

/// Why the health endpoint could not start.
#[derive(Debug, thiserror::Error)]
pub enum HealthError {
    /// The listen address could not be bound.
    #[error("cannot listen for health probes on {addr}")]
    Bind {
        /// The address asked for.
        addr: String,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
}

/// A service's health, shared between the service (which updates it) and the server (which
/// reports it). Cloning shares the same state.
#[derive(Debug, Clone)]
pub struct Health {
    inner: Arc<Inner>,
}

#[derive(Debug)]
struct Inner {
    service: String,
    origin: Instant,
    /// Nanoseconds from `origin` to the last heartbeat.
    last_beat_nanos: AtomicU64,
    stale_after: Duration,
    /// `None` when ready; else why not.
    not_ready: Mutex<Option<String>>,
}

/// What [`Health`] says at one moment.
#[derive(Debug, Clone, PartialEq)]
pub struct Report {
    /// The service's name.
    pub service: String,
    /// The heartbeat is fresher than the stale bound.
    pub live: bool,
    /// The service said it is ready (and has not taken it back).
    pub ready: bool,
    /// Why it is not ready, or empty.
    pub reason: String,
    /// Seconds since the last heartbeat.
    pub since_beat_secs: f64,
}

impl Health {
    /// A service that is alive (a heartbeat now) and not ready yet ("starting").
    pub fn new(service: &str) -> Self {
        Self::with_stale_after(service, STALE_AFTER)
    }

    /// As [`Health::new`], with its own stale bound.
    pub fn with_stale_after(service: &str, stale_after: Duration) -> Self {
        Self {
            inner: Arc::new(Inner {
                service: service.to_owned(),
                origin: Instant::now(),
                last_beat_nanos: AtomicU64::new(0),
                stale_after,
                not_ready: Mutex::new(Some("starting".into())),
            }),
        }
    }

    /// The main loop made a turn.
    pub fn beat(&self) {
        let nanos = u64::try_from(self.inner.origin.elapsed().as_nanos()).unwrap_or(u64::MAX);
        self.inner.last_beat_nanos.store(nanos, Ordering::Relaxed);
    }

    /// The service can do its work.
    pub fn set_ready(&self) {
        *self.not_ready() = None;
    }

    /// The service cannot do its work now, for `reason` (shown in the probe's body).
    pub fn set_not_ready(&self, reason: impl Into<String>) {
        *self.not_ready() = Some(reason.into());
    }

    /// The state now.
    pub fn report(&self) -> Report {
        let now = self.inner.origin.elapsed();
        let last = Duration::from_nanos(self.inner.last_beat_nanos.load(Ordering::Relaxed));
        let since_beat = now.saturating_sub(last);
        let reason = self.not_ready().clone();
        Report {
            service: self.inner.service.clone(),
            live: since_beat <= self.inner.stale_after,
            ready: reason.is_none(),
            reason: reason.unwrap_or_default(),
            since_beat_secs: since_beat.as_secs_f64(),
        }
    }

    /// Awaits `work`, beating every [`BEAT_EVERY`] meanwhile: for a main loop that hands a long
    /// job to another thread and waits for it, still responsive (a stuck job is not detected).
    pub async fn beat_while<F: Future>(&self, work: F) -> F::Output {
        let mut work = std::pin::pin!(work);
        let mut every = tokio::time::interval(BEAT_EVERY);
        loop {
            tokio::select! {
                out = &mut work => {
                    self.beat();
                    return out;
                }
                _ = every.tick() => self.beat(),
            }
        }
    }

    fn not_ready(&self) -> std::sync::MutexGuard<'_, Option<String>> {
        // The guarded value is a plain Option: a panic elsewhere cannot leave it half written.
        self.inner
            .not_ready
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }
}

/// A running health endpoint; dropping it stops it.
#[derive(Debug)]
pub struct Server {
    addr: SocketAddr,
    task: tokio::task::JoinHandle<()>,
}

impl Server {
    /// The address it listens on (the real port when port 0 was asked for).
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// `http://ADDR`, the base of `/livez` and `/readyz`.
    pub fn url(&self) -> String {
        format!("http://{}", self.addr)
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        self.task.abort();
    }
}

/// Serves `health` on `addr` (e.g. `0.0.0.0:8081`, or port 0 for any free port) until
/// `shutdown` or until the returned [`Server`] is dropped. Services log [`Server::url`]
/// (`health endpoint on http://ADDR`): that line is how a caller that asked for port 0 (a test
/// starting a service process) learns the port.
pub async fn listen(addr: &str, health: Health, shutdown: Shutdown) -> Result<Server, HealthError> {
    let bind_error = |source| HealthError::Bind {
        addr: addr.to_owned(),
        source,
    };
    let listener = TcpListener::bind(addr).await.map_err(bind_error)?;
    let bound = listener.local_addr().map_err(bind_error)?;
    let task = tokio::spawn(accept_loop(listener, health, shutdown));
    Ok(Server { addr: bound, task })
}

/// [`listen`] when the service's config names an address (`health_listen`), else nothing.
pub async fn listen_if_configured(
    addr: Option<&str>,
    health: &Health,
    shutdown: &Shutdown,
) -> Result<Option<Server>, HealthError> {
    match addr {
        Some(addr) => listen(addr, health.clone(), shutdown.clone())
            .await
            .map(Some),
        None => Ok(None),
    }
}

/// What every service does first: its [`Health`] (alive, "starting"), served on `addr` when its
/// config names one (`health_listen`). Keep the server for the service's life; the caller logs
/// [`Server::url`] (the deploy tests find a port-0 endpoint by that line).
pub async fn start(
    service: &str,
    addr: Option<&str>,
    shutdown: &Shutdown,
) -> Result<(Health, Option<Server>), HealthError> {
    let health = Health::new(service);
    let server = listen_if_configured(addr, &health, shutdown).await?;
    Ok((health, server))
}

async fn accept_loop(listener: TcpListener, health: Health, shutdown: Shutdown) {
    let permits = Arc::new(tokio::sync::Semaphore::new(MAX_CONNECTIONS));
    loop {
        let accepted = tokio::select! {
            _ = shutdown.wait() => return,
            accepted = listener.accept() => accepted,
        };
        let stream = match accepted {
            Ok((stream, _)) => stream,
            Err(_) => {
                // Out of file descriptors and the like: wait instead of spinning on the error
                // (the probes that fail meanwhile say so; this crate does not log).
                tokio::time::sleep(Duration::from_millis(100)).await;
                continue;
            }
        };
        // Over the limit the connection is dropped (closed) unanswered.
        let Ok(permit) = permits.clone().try_acquire_owned() else {
            continue;
        };
        let health = health.clone();
        tokio::spawn(async move {
            answer(stream, &health).await;
            drop(permit);
        });
    }
}

/// What a request asks for, or the status it gets instead.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Request {
    Live {
        head: bool,
    },
    Ready {
        head: bool,
    },
    /// 400, 404, 405 or 408.
    Refused(u16),
    /// The peer closed (or the read failed) before a whole head: nobody to answer.
    Gone,
}

async fn answer(mut stream: TcpStream, health: &Health) {
    let request = match tokio::time::timeout(READ_TIMEOUT, read_head(&mut stream)).await {
        Ok(Ok(head)) => parse(&head),
        Ok(Err(refused)) => refused,
        Err(_) => Request::Refused(408),
    };
    let (status, body, head) = match request {
        Request::Live { head } => {
            let report = health.report();
            let state = if report.live { "live" } else { "stale" };
            (
                if report.live { 200 } else { 503 },
                body(&report, state),
                head,
            )
        }
        Request::Ready { head } => {
            let report = health.report();
            let (status, state) = match (report.live, report.ready) {
                (false, _) => (503, "stale"),
                (true, false) => (503, "not_ready"),
                (true, true) => (200, "ready"),
            };
            (status, body(&report, state), head)
        }
        Request::Gone => return,
        Request::Refused(status) => (
            status,
            format!("{{\"error\":\"{}\"}}", reason_phrase(status).to_lowercase()),
            false,
        ),
    };
    let mut response = format!(
        "HTTP/1.1 {status} {}\r\nContent-Type: application/json\r\nContent-Length: {}\r\n\
         Cache-Control: no-store\r\nConnection: close\r\n",
        reason_phrase(status),
        body.len()
    );
    if status == 405 {
        response.push_str("Allow: GET, HEAD\r\n");
    }
    response.push_str("\r\n");
    if !head {
        response.push_str(&body);
    }
    // A client that does not read its answer loses it after the same bound.
    let _ = tokio::time::timeout(READ_TIMEOUT, async {
        stream.write_all(response.as_bytes()).await?;
        stream.shutdown().await
    })
    .await;
    if matches!(request, Request::Refused(status) if status != 408) {
        linger(&mut stream).await;
    }
}

/// Reads and drops what a refused client still sends (at most 64 KiB, for at most a second):
/// a socket closed with unread input makes the kernel send a reset, which can destroy the 400
/// before the client has read it.
async fn linger(stream: &mut TcpStream) {
    let mut left = 64 * 1024usize;
    let mut chunk = [0u8; 1024];
    let _ = tokio::time::timeout(Duration::from_secs(1), async {
        while left > 0 {
            match stream.read(&mut chunk).await {
                Ok(0) | Err(_) => break,
                Ok(n) => left = left.saturating_sub(n),
            }
        }
    })
    .await;
}

/// Reads up to the blank line that ends a request head: 400 past [`MAX_REQUEST_BYTES`] (one
/// status for every request the endpoint will not parse), [`Request::Gone`] when the peer
/// closes before sending anything.
async fn read_head(stream: &mut TcpStream) -> Result<Vec<u8>, Request> {
    let mut head = Vec::with_capacity(256);
    let mut chunk = [0u8; 256];
    loop {
        let n = stream.read(&mut chunk).await.map_err(|_| Request::Gone)?;
        if n == 0 {
            // Half a request then EOF (a half-closed socket): the peer may still read a 400.
            return Err(if head.is_empty() {
                Request::Gone
            } else {
                Request::Refused(400)
            });
        }
        head.extend_from_slice(&chunk[..n]);
        if let Some(end) = find_end(&head) {
            head.truncate(end);
            return Ok(head);
        }
        if head.len() > MAX_REQUEST_BYTES {
            return Err(Request::Refused(400));
        }
    }
}

/// Where the head ends (the index of its blank line), with `\r\n` or bare `\n` line ends.
fn find_end(bytes: &[u8]) -> Option<usize> {
    let crlf = bytes.windows(4).position(|w| w == b"\r\n\r\n");
    let lf = bytes.windows(2).position(|w| w == b"\n\n");
    match (crlf, lf) {
        (Some(a), Some(b)) => Some(a.min(b)),
        (a, b) => a.or(b),
    }
    .filter(|end| *end <= MAX_REQUEST_BYTES)
}

/// The route of a request head (request line and header lines, without the blank line).
fn parse(head: &[u8]) -> Request {
    let Ok(text) = std::str::from_utf8(head) else {
        return Request::Refused(400);
    };
    let mut lines = text.split('\n').map(|l| l.strip_suffix('\r').unwrap_or(l));
    let Some(request_line) = lines.next() else {
        return Request::Refused(400);
    };
    let parts: Vec<&str> = request_line.split(' ').collect();
    let [method, target, version] = parts[..] else {
        return Request::Refused(400);
    };
    if !matches!(version, "HTTP/1.0" | "HTTP/1.1") || !target.starts_with('/') {
        return Request::Refused(400);
    }
    if !target.bytes().all(|b| b.is_ascii_graphic()) {
        return Request::Refused(400);
    }
    // Header lines must at least look like headers: `name: value`, a token for the name.
    for line in lines {
        let Some((name, _)) = line.split_once(':') else {
            return Request::Refused(400);
        };
        let token = |b: u8| b.is_ascii_alphanumeric() || b"!#$%&'*+-.^_`|~".contains(&b);
        if name.is_empty() || !name.bytes().all(token) {
            return Request::Refused(400);
        }
    }
    let head = match method {
        "GET" => false,
        "HEAD" => true,
        m if !m.is_empty() && m.bytes().all(|b| b.is_ascii_uppercase()) => {
            return Request::Refused(405);
        }
        _ => return Request::Refused(400),
    };
    let path = target.split_once('?').map_or(target, |(path, _)| path);
    match path {
        "/livez" => Request::Live { head },
        "/readyz" => Request::Ready { head },
        _ => Request::Refused(404),
    }
}

fn reason_phrase(status: u16) -> &'static str {
    match status {
        200 => "OK",
        400 => "Bad Request",
        404 => "Not Found",
        405 => "Method Not Allowed",
        408 => "Request Timeout",
        _ => "Service Unavailable",
    }
}

/// The probe's JSON body.
fn body(report: &Report, state: &str) -> String {
    format!(
        "{{\"service\":{},\"state\":\"{state}\",\"reason\":{},\"since_beat_secs\":{:.3}}}",
        json_string(&report.service),
        json_string(&report.reason),
        report.since_beat_secs
    )
}

/// `text` as a JSON string literal.
fn json_string(text: &str) -> String {
    use std::fmt::Write;
    let mut out = String::with_capacity(text.len() + 2);
    out.push('"');
    for c in text.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            '\n' => out.push_str("\\n"),
            '\r' => out.push_str("\\r"),
            '\t' => out.push_str("\\t"),
            c if u32::from(c) < 0x20 => {
                let _ = write!(out, "\\u{:04x}", u32::from(c));
            }
            c => out.push(c),
        }
    }
    out.push('"');
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Sends `raw` on a fresh connection and reads the whole answer: (status, body); status 0
    /// when the server closed without answering.
    async fn send(addr: SocketAddr, raw: &[u8]) -> (u16, String) {
        let mut stream = TcpStream::connect(addr).await.expect("connect");
        // The server may answer and close before all of an oversized request is written.
        if stream.write_all(raw).await.is_ok() {
            let _ = stream.shutdown().await;
        }
        let mut answer = Vec::new();
        let read = tokio::time::timeout(Duration::from_secs(10), stream.read_to_end(&mut answer));
        // A reset (a connection over the limit, closed unread) reads as no answer: status 0.
        if read.await.expect("an answer in time").is_err() {
            answer.clear();
        }
        let text = String::from_utf8(answer).expect("UTF-8");
        let status = text
            .strip_prefix("HTTP/1.1 ")
            .and_then(|rest| rest.get(..3))
            .map_or(0, |code| code.parse().expect("a status code"));
        let body = text
            .split_once("\r\n\r\n")
            .map_or("", |(_, b)| b)
            .to_owned();
        (status, body)
    }

    async fn get(addr: SocketAddr, path: &str) -> (u16, String) {
        send(
            addr,
            format!("GET {path} HTTP/1.1\r\nHost: x\r\n\r\n").as_bytes(),
        )
        .await
    }

    async fn started(health: &Health) -> (Server, Shutdown) {
        let shutdown = Shutdown::new();
        let server = listen("127.0.0.1:0", health.clone(), shutdown.clone())
            .await
            .expect("listen");
        (server, shutdown)
    }

    #[tokio::test]
    async fn readiness_follows_what_the_service_says() {
        let health = Health::new("recorder");
        let (server, _shutdown) = started(&health).await;
        let addr = server.addr();
        assert_ne!(addr.port(), 0, "the bound port, not the one asked for");
        let (status, body) = get(addr, "/readyz").await;
        assert_eq!(status, 503);
        assert!(body.contains("\"state\":\"not_ready\""), "{body}");
        assert!(body.contains("\"reason\":\"starting\""), "{body}");
        assert!(body.contains("\"service\":\"recorder\""), "{body}");
        // Alive all the same: not ready is no reason to restart.
        assert_eq!(get(addr, "/livez").await.0, 200);
        health.set_ready();
        let (status, body) = get(addr, "/readyz").await;
        assert_eq!(status, 200, "{body}");
        assert!(
            body.contains("\"state\":\"ready\",\"reason\":\"\""),
            "{body}"
        );
        health.set_not_ready("output folder \"/x\" not writable");
        let (status, body) = get(addr, "/readyz").await;
        assert_eq!(status, 503);
        assert!(
            body.contains(r#""reason":"output folder \"/x\" not writable""#),
            "{body}"
        );
        // A query string is not part of the route.
        assert_eq!(get(addr, "/livez?verbose=1").await.0, 200);
    }

    #[tokio::test]
    async fn a_stale_heartbeat_fails_liveness_and_readiness_until_the_next_beat() {
        let health = Health::with_stale_after("authority", Duration::from_millis(200));
        health.set_ready();
        let (server, _shutdown) = started(&health).await;
        let addr = server.addr();
        assert_eq!(get(addr, "/livez").await.0, 200);
        assert_eq!(get(addr, "/readyz").await.0, 200);
        tokio::time::sleep(Duration::from_millis(400)).await;
        let (status, body) = get(addr, "/livez").await;
        assert_eq!(status, 503);
        assert!(body.contains("\"state\":\"stale\""), "{body}");
        let since: f64 = body
            .split("\"since_beat_secs\":")
            .nth(1)
            .and_then(|rest| rest.trim_end_matches('}').parse().ok())
            .expect("since_beat_secs");
        assert!(since >= 0.4, "{body}");
        let (status, body) = get(addr, "/readyz").await;
        assert_eq!(status, 503, "a stuck service is not ready either");
        assert!(body.contains("\"state\":\"stale\""), "{body}");
        health.beat();
        assert_eq!(get(addr, "/livez").await.0, 200);
        assert_eq!(get(addr, "/readyz").await.0, 200);
    }

    #[tokio::test]
    async fn beating_while_waiting_keeps_a_long_job_alive() {
        let health = Health::with_stale_after("eais-worker", Duration::from_millis(1500));
        let job = tokio::time::sleep(Duration::from_millis(2500));
        health.beat_while(job).await;
        assert!(health.report().live);
        tokio::time::sleep(Duration::from_millis(1800)).await;
        assert!(!health.report().live, "no beats once the wait is over");
    }

    #[tokio::test]
    async fn garbage_and_oversized_requests_get_400_and_the_server_keeps_serving() {
        let health = Health::new("renderer");
        let (server, _shutdown) = started(&health).await;
        let addr = server.addr();
        let oversized = format!(
            "GET /livez HTTP/1.1\r\nX: {}\r\n\r\n",
            "a".repeat(MAX_REQUEST_BYTES)
        );
        let endless = vec![b'A'; 64 * 1024];
        let cases: [(&[u8], u16); 12] = [
            (b"\x00\xff\xfe garbage\r\n\r\n", 400),
            (b"GET\r\n\r\n", 400),
            (b"GET /livez\r\n\r\n", 400),
            (b"GET /livez HTTP/2\r\n\r\n", 400),
            (b"GET livez HTTP/1.1\r\n\r\n", 400),
            (b"GET /livez HTTP/1.1 extra\r\n\r\n", 400),
            (b"GET /livez HTTP/1.1\r\nno colon here\r\n\r\n", 400),
            (b"get /livez HTTP/1.1\r\n\r\n", 400),
            (b"POST /livez HTTP/1.1\r\n\r\n", 405),
            (b"GET /metrics HTTP/1.1\r\n\r\n", 404),
            (oversized.as_bytes(), 400),
            (&endless, 400),
        ];
        for (raw, expected) in cases {
            let (status, body) = send(addr, raw).await;
            let shown = String::from_utf8_lossy(&raw[..raw.len().min(40)]);
            assert_eq!(status, expected, "{shown:?}: {body}");
            assert!(body.starts_with("{\"error\":"), "{shown:?}: {body}");
            assert_eq!(get(addr, "/livez").await.0, 200, "after {shown:?}");
        }
        // Half a request, then the write side closed: refused, not waited on.
        let mut half = TcpStream::connect(addr).await.expect("connect");
        half.write_all(b"GET /liv").await.expect("write");
        half.shutdown().await.expect("half close");
        let mut answer = Vec::new();
        half.read_to_end(&mut answer).await.expect("read");
        assert!(answer.starts_with(b"HTTP/1.1 400 "), "{answer:?}");
        // HEAD: the status and length, no body; bare `\n` line ends are read too.
        let mut stream = TcpStream::connect(addr).await.expect("connect");
        stream
            .write_all(b"HEAD /livez HTTP/1.0\n\n")
            .await
            .expect("write");
        let mut answer = String::new();
        stream.read_to_string(&mut answer).await.expect("read");
        assert!(answer.starts_with("HTTP/1.1 200 OK\r\n"), "{answer}");
        assert!(answer.ends_with("\r\n\r\n"), "no body: {answer}");
        assert!(!answer.contains("Content-Length: 0\r\n"), "{answer}");
    }

    #[tokio::test]
    async fn random_bytes_never_end_the_server() {
        let health = Health::new("gateway");
        health.set_ready();
        let (server, _shutdown) = started(&health).await;
        let addr = server.addr();
        // SplitMix64: the same inputs every run.
        let mut state = 0x5EED_u64;
        let mut next = move || {
            state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = state;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^ (z >> 31)
        };
        let seeds: [&[u8]; 3] = [
            b"GET /readyz HTTP/1.1\r\n",
            b"HEAD /livez HTTP/1.0\r\n",
            b"",
        ];
        for i in 0..300 {
            let mut raw = seeds[i % seeds.len()].to_vec();
            let extra = 1 + (next() % 300) as usize;
            raw.extend((0..extra).map(|_| next() as u8));
            // Every other case ends its head, so the parser (not only the reader) sees it.
            if i % 2 == 0 {
                raw.extend_from_slice(b"\r\n\r\n");
            }
            let mut stream = TcpStream::connect(addr).await.expect("connect");
            stream.write_all(&raw).await.expect("write");
            stream.shutdown().await.expect("half close");
            let mut answer = Vec::new();
            let read =
                tokio::time::timeout(Duration::from_secs(10), stream.read_to_end(&mut answer));
            read.await.expect("answered in time").expect("read");
            let status = answer
                .get(9..12)
                .map(|s| String::from_utf8_lossy(s).into_owned());
            assert!(
                matches!(status.as_deref(), Some("200" | "400" | "404" | "405")),
                "case {i}: {:?}",
                String::from_utf8_lossy(&answer)
            );
        }
        assert_eq!(get(addr, "/readyz").await.0, 200);
    }

    #[tokio::test]
    async fn silent_clients_time_out_and_a_flood_of_them_is_bounded() {
        let health = Health::new("recorder");
        let (server, _shutdown) = started(&health).await;
        let addr = server.addr();
        // Every slot held by a client that sends nothing.
        let mut silent = Vec::new();
        for _ in 0..MAX_CONNECTIONS {
            silent.push(TcpStream::connect(addr).await.expect("connect"));
        }
        tokio::time::sleep(Duration::from_millis(200)).await;
        // One more is closed unanswered at once rather than queued.
        let (status, _) = get(addr, "/livez").await;
        assert_eq!(status, 0, "over the limit: closed");
        // Each silent client gets 408 after the read timeout, and the slots come back.
        let started_at = Instant::now();
        for mut stream in silent {
            let mut answer = Vec::new();
            stream.read_to_end(&mut answer).await.expect("read");
            assert!(answer.starts_with(b"HTTP/1.1 408 "), "{answer:?}");
        }
        let waited = started_at.elapsed();
        assert!(waited < READ_TIMEOUT + Duration::from_secs(2), "{waited:?}");
        // A slot comes back when its task ends, just after the client has read its close.
        tokio::time::sleep(Duration::from_millis(100)).await;
        assert_eq!(get(addr, "/livez").await.0, 200);
    }

    #[tokio::test]
    async fn the_server_stops_on_shutdown_and_when_dropped() {
        let health = Health::new("authority");
        let (server, shutdown) = started(&health).await;
        let addr = server.addr();
        assert_eq!(get(addr, "/livez").await.0, 200);
        shutdown.trigger();
        tokio::time::sleep(Duration::from_millis(100)).await;
        assert!(TcpStream::connect(addr).await.is_err(), "still listening");
        let (server, _shutdown) = started(&health).await;
        let addr = server.addr();
        drop(server);
        tokio::time::sleep(Duration::from_millis(100)).await;
        assert!(TcpStream::connect(addr).await.is_err(), "still listening");
        assert!(
            listen_if_configured(None, &health, &Shutdown::new())
                .await
                .expect("nothing to bind")
                .is_none()
        );
        let taken = listen("127.0.0.1:0", health.clone(), Shutdown::new())
            .await
            .expect("listen");
        let again = listen(&taken.addr().to_string(), health, Shutdown::new()).await;
        assert!(matches!(again, Err(HealthError::Bind { .. })));
    }

    #[test]
    fn reasons_are_escaped_as_json() {
        assert_eq!(json_string("a\"b\\c\nd\u{1}é"), r#""a\"b\\c\nd\u0001é""#);
    }
}
