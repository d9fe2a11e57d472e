//! The operator console: an HTTP + WebSocket server inside the gateway, and the page it serves.
//!
//! `GET /` is one self-contained page (`index.html`, compiled in with `include_str!`, no
//! front-end build step). `GET /ws` is a WebSocket, opened only by a page of the console's own
//! origin that presents the operator token ([`access`]: 403 for another origin, 401 without the
//! token, 503 past [`access::MAX_CLIENTS`]). The first client drives; the others are view-only.
//! - browser → gateway, JSON text ([`message::parse`], bounded; anything else is refused with a
//!   `{"type":"refused"}` reply and counted): `{"type":"desktop",…}` ([`DesktopInput`]),
//!   `{"type":"xr",…}` ([`XrFrame`], sent at the headset's frame rate), `{"type":"calibrate"}`,
//!   `{"type":"drive"}` (take the driver role when free) and
//!   `{"type":"episode","action":"ready"|"start"|"stop"|"discard"|"reset", "ticks":…,"seed":…}`;
//!   from a view-only client every one but `drive` is refused and counted;
//! - gateway → browser: `{"type":"role","role":"driver"|"viewer"}` on connecting and on every
//!   change, a JSON `status` text message 20 times a second (tick, command age and status, clock
//!   offset, episode state, stage, warnings, episode counter and amortized time per successful
//!   episode, base pose and joints, the console's clients and refusals), and each new camera
//!   frame of the robot as a binary message `[u32 LE header length][header JSON][image bytes]`.
//!
//! The console binds `127.0.0.1:8080` unless told otherwise ([`DEFAULT_BIND`]); another address
//! is logged as a warning. WebXR needs a secure context: `http://localhost` is one, so the page
//! works on the machine running the gateway (and on a headset whose port is forwarded to it,
//! e.g. `adb reverse tcp:8080 tcp:8080`). For a headset on the network, give the console a
//! certificate and key ([`tls`], `--console-cert`/`--console-key`) and it serves HTTPS and
//! `wss:`.

pub mod access;
pub mod message;
#[cfg(test)]
mod socket_tests;
pub mod source;
pub mod tls;

use axum::extract::State;
use axum::extract::ws::{Message, WebSocket, WebSocketUpgrade};
use axum::http::{HeaderMap, StatusCode, header};
use axum::response::{Html, IntoResponse, Response};
use axum::routing::get;
use futures_util::{SinkExt, StreamExt};
use mate_keyspace::Keys;
use mate_mesh::{MeshError, Shutdown, query, subscribe, subscribe_latest};
use mate_proto::v1;
use serde::Deserialize;
use serde_json::json;
use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};
use tokio::sync::watch;

use access::{Counters, OperatorToken, Refused, Role, Roles, Seat};
use message::{ClientMessage, EpisodeAction};
use source::{OperatorInput, SourceStatus, StampedInput};

#[cfg(doc)]
use crate::retarget::{DesktopInput, XrFrame};

/// The page, served as is.
pub const INDEX_HTML: &str = include_str!("index.html");

/// Where a bare `--console` serves: loopback only, the port WebXR set-ups forward.
pub const DEFAULT_BIND: &str = "127.0.0.1:8080";

/// What a started console tells its caller.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ConsoleStarted {
    /// The bound address.
    pub addr: SocketAddr,
    /// The page's URL; with a generated token it carries it (`#token=…`, a fragment, so the
    /// browser never sends it in a request line, a log or a `Referer`).
    pub url: String,
}

/// What the command loop tells the console (clock estimate, commands sent).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct DriveTelemetry {
    /// Authority minus gateway clock (ns).
    pub clock_offset_nanos: i64,
    /// Round trip of the best clock sample (ns).
    pub clock_delay_nanos: i64,
    /// Commands published.
    pub commands_sent: u64,
    /// How many ticks ahead the last command aimed (realtime lead over the round trip).
    pub lead_ticks: u64,
}

/// Why the console could not start.
#[derive(Debug, thiserror::Error)]
pub enum ConsoleError {
    /// The bind address is taken or invalid.
    #[error("cannot listen on {addr}")]
    Bind {
        /// The address asked for.
        addr: String,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// A subscription failed.
    #[error("mesh failure")]
    Mesh(#[from] MeshError),
    /// The certificate or key could not be used.
    #[error("console TLS set-up failed")]
    Tls(#[from] tls::TlsError),
}

/// A PEM certificate chain and its private key.
#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TlsFiles {
    /// Certificate chain (PEM).
    pub cert: std::path::PathBuf,
    /// Private key (PEM).
    pub key: std::path::PathBuf,
}

/// The channels between the console, the command loop and the console's operator source.
#[derive(Clone)]
pub struct ConsoleLinks {
    /// Browser input, read by [`source::ConsoleSource`].
    pub input: Arc<watch::Sender<StampedInput>>,
    /// What the source did last tick.
    pub source_status: watch::Receiver<SourceStatus>,
    /// What the command loop reports.
    pub telemetry: watch::Receiver<DriveTelemetry>,
}

#[derive(Clone)]
struct Ctx {
    session: mate_mesh::Session,
    keys: Keys,
    robot: u32,
    links: ConsoleLinks,
    status: watch::Receiver<Arc<String>>,
    camera: watch::Receiver<Option<Arc<Vec<u8>>>>,
    episodes: Arc<std::sync::Mutex<EpisodeBook>>,
    token: Arc<OperatorToken>,
    tls: bool,
    roles: Arc<Roles>,
    counters: Arc<Counters>,
}

/// Episode bookkeeping of this console: counts and the amortized wall time per success.
///
/// As in the paper's collection-efficiency figure, the time of a successful episode runs from
/// the end of the previous episode (or the console's first start) to its end, so it includes the
/// virtual reset and set-up; failed and discarded attempts are excluded (their span is dropped).
#[derive(Debug, Default, Clone, PartialEq)]
pub struct EpisodeBook {
    /// Operator pressed "ready".
    pub ready: bool,
    /// Episodes started (seen on the event stream).
    pub started: u64,
    /// Episodes that ended in success.
    pub succeeded: u64,
    /// Episodes that ran their planned ticks without a success condition.
    pub completed: u64,
    /// Episodes that failed.
    pub failed: u64,
    /// Episodes discarded from this console.
    pub discarded: u64,
    /// Episodes stopped otherwise.
    pub stopped: u64,
    /// Sum of the successful episodes' spans (s).
    pub success_secs: f64,
    /// Start of the current span.
    span_start: Option<Instant>,
    /// Episode this console asked to discard.
    discard_pending: Option<String>,
    /// Current episode and whether it runs.
    pub episode_id: String,
    /// "idle", "running" or the last outcome.
    pub state: String,
    /// Last stage reached.
    pub stage: String,
}

impl EpisodeBook {
    fn on_event(&mut self, event: &v1::Event) {
        use v1::event::Kind;
        match &event.kind {
            Some(Kind::EpisodeStarted(s)) => {
                self.started += 1;
                self.episode_id = s.episode_id.clone();
                self.state = "running".into();
                self.stage.clear();
                self.span_start.get_or_insert_with(Instant::now);
            }
            Some(Kind::EpisodeEnded(e)) => {
                let outcome = v1::EpisodeOutcome::try_from(e.outcome)
                    .unwrap_or(v1::EpisodeOutcome::Unspecified);
                let discarded = self.discard_pending.take().as_deref() == Some(&e.episode_id);
                let span = self.span_start.map(|s| s.elapsed().as_secs_f64());
                self.state = if discarded {
                    self.discarded += 1;
                    "discarded".into()
                } else {
                    match outcome {
                        v1::EpisodeOutcome::Success => {
                            self.succeeded += 1;
                            self.success_secs += span.unwrap_or(0.0);
                            "success".into()
                        }
                        v1::EpisodeOutcome::Completed => {
                            self.completed += 1;
                            "completed".into()
                        }
                        v1::EpisodeOutcome::Failure => {
                            self.failed += 1;
                            format!("failed: {}", e.reason)
                        }
                        _ => {
                            self.stopped += 1;
                            "stopped".into()
                        }
                    }
                };
                self.span_start = Some(Instant::now());
                self.ready = false;
            }
            Some(Kind::Stage(s)) => self.stage = format!("{} {}", s.stage, s.name),
            _ => {}
        }
    }

    /// Mean wall time per successful episode (s), once there is one.
    pub fn amortized_secs(&self) -> Option<f64> {
        (self.succeeded > 0).then(|| self.success_secs / self.succeeded as f64)
    }
}

/// Starts the console on `bind` for robot `robot` (HTTPS when `tls` is given), its socket open
/// to holders of `token`; runs until `shutdown`. Returns the bound address (port 0 picks a
/// free one) and the page's URL.
#[allow(clippy::too_many_arguments)] // one call site, each argument a different thing
pub async fn serve(
    bind: &str,
    tls: Option<&TlsFiles>,
    token: OperatorToken,
    session: mate_mesh::Session,
    keys: Keys,
    robot: u32,
    links: ConsoleLinks,
    shutdown: Shutdown,
) -> Result<ConsoleStarted, ConsoleError> {
    let listener = tokio::net::TcpListener::bind(bind)
        .await
        .map_err(|source| ConsoleError::Bind {
            addr: bind.to_owned(),
            source,
        })?;
    let addr = listener.local_addr().map_err(|source| ConsoleError::Bind {
        addr: bind.to_owned(),
        source,
    })?;
    // Checked before anything is spawned, so a bad certificate fails the gateway at start-up.
    let acceptor = tls.map(|t| tls::acceptor(&t.cert, &t.key)).transpose()?;
    if !addr.ip().is_loopback() {
        tracing::warn!(
            %addr,
            tls = acceptor.is_some(),
            "the operator console listens beyond this machine: anyone who reaches it and holds \
             the operator token drives robot {robot}{}",
            if acceptor.is_some() { "" } else { " (over plain HTTP the token crosses the network in clear)" }
        );
    }
    let counters = Arc::new(Counters::default());
    let roles = Arc::new(Roles::default());
    let (status_tx, status_rx) = watch::channel(Arc::new(String::new()));
    let (camera_tx, camera_rx) = watch::channel(None);
    let episodes = Arc::new(std::sync::Mutex::new(EpisodeBook {
        state: "idle".into(),
        ..EpisodeBook::default()
    }));
    let ctx = Ctx {
        session: session.clone(),
        keys: keys.clone(),
        robot,
        links: links.clone(),
        status: status_rx,
        camera: camera_rx,
        episodes: episodes.clone(),
        token: Arc::new(token.clone()),
        tls: acceptor.is_some(),
        roles: roles.clone(),
        counters: counters.clone(),
    };
    // Subscriptions are declared before the server answers, so the first page load sees data.
    let ticks = subscribe_latest(&session, keys.tick()).await?;
    let state = subscribe_latest(&session, keys.robot_state(robot)).await?;
    let cameras = subscribe_latest(&session, keys.robot_cameras(robot)).await?;
    let events = subscribe(&session, keys.world_events(), 256).await?;
    let monitor = Monitor {
        ticks,
        state,
        cameras,
        events,
        links,
        episodes,
        status_tx,
        camera_tx,
        robot,
        roles,
        counters,
    };
    tokio::spawn(monitor.run(shutdown.clone()));
    let app = axum::Router::new()
        .route("/", get(page))
        .route("/ws", get(ws_upgrade))
        .with_state(ctx);
    let scheme = if acceptor.is_some() { "https" } else { "http" };
    match acceptor {
        Some(acceptor) => {
            let listener =
                tls::TlsListener::new(listener, acceptor).map_err(|source| ConsoleError::Bind {
                    addr: bind.to_owned(),
                    source,
                })?;
            tokio::spawn(async move {
                let served = axum::serve(listener, app)
                    .with_graceful_shutdown(async move { shutdown.wait().await })
                    .await;
                if let Err(err) = served {
                    tracing::warn!(error = %err, "console server stopped");
                }
            });
        }
        None => {
            tokio::spawn(async move {
                let served = axum::serve(listener, app)
                    .with_graceful_shutdown(async move { shutdown.wait().await })
                    .await;
                if let Err(err) = served {
                    tracing::warn!(error = %err, "console server stopped");
                }
            });
        }
    }
    // An unspecified bind address is reachable on loopback too: the URL names that.
    let shown = match addr.ip() {
        std::net::IpAddr::V4(ip) if ip.is_unspecified() => {
            SocketAddr::from((std::net::Ipv4Addr::LOCALHOST, addr.port()))
        }
        std::net::IpAddr::V6(ip) if ip.is_unspecified() => {
            SocketAddr::from((std::net::Ipv6Addr::LOCALHOST, addr.port()))
        }
        _ => addr,
    };
    let url = if token.generated() {
        format!("{scheme}://{shown}/#token={}", token.secret())
    } else {
        format!("{scheme}://{shown}/")
    };
    tracing::info!(%addr, robot, token_generated = token.generated(), "operator console listening");
    Ok(ConsoleStarted { addr, url })
}

/// The page, never framed by another page (a frame would let it click the console's buttons
/// under a decoy) and never naming itself in a `Referer`.
async fn page() -> impl IntoResponse {
    (
        [
            (header::CONTENT_SECURITY_POLICY, "frame-ancestors 'none'"),
            (header::X_FRAME_OPTIONS, "DENY"),
            (header::REFERRER_POLICY, "no-referrer"),
        ],
        Html(INDEX_HTML),
    )
}

struct Monitor {
    ticks: mate_mesh::Latest,
    state: mate_mesh::Latest,
    cameras: mate_mesh::Latest,
    events: mate_mesh::Subscription,
    links: ConsoleLinks,
    episodes: Arc<std::sync::Mutex<EpisodeBook>>,
    status_tx: watch::Sender<Arc<String>>,
    camera_tx: watch::Sender<Option<Arc<Vec<u8>>>>,
    robot: u32,
    roles: Arc<Roles>,
    counters: Arc<Counters>,
}

impl Monitor {
    /// Folds the mesh streams into the status message (20 Hz) and the newest camera frame.
    async fn run(mut self, shutdown: Shutdown) {
        let mut every = tokio::time::interval(Duration::from_millis(50));
        every.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
        loop {
            tokio::select! {
                _ = shutdown.wait() => break,
                Some(sample) = self.events.rx.recv() => {
                    if let Ok(event) = sample.decode::<v1::Event>()
                        && let Ok(mut book) = self.episodes.lock()
                    {
                        book.on_event(&event);
                    }
                }
                Ok(()) = self.cameras.rx.changed() => {
                    let frame = self.cameras.rx.borrow_and_update().as_ref()
                        .and_then(|s| s.decode::<v1::CameraFrame>().ok());
                    if let Some(frame) = frame {
                        self.camera_tx.send_replace(Some(Arc::new(camera_message(&frame))));
                    }
                }
                _ = every.tick() => {
                    let status = self.status();
                    self.status_tx.send_replace(Arc::new(status.to_string()));
                }
            }
        }
    }

    fn status(&self) -> serde_json::Value {
        let tick = self
            .ticks
            .rx
            .borrow()
            .as_ref()
            .and_then(|s| s.decode::<v1::Tick>().ok());
        let state = self
            .state
            .rx
            .borrow()
            .as_ref()
            .and_then(|s| s.decode::<v1::RobotState>().ok());
        let source = self.links.source_status.borrow().clone();
        let telemetry = *self.links.telemetry.borrow();
        let book = self.episodes.lock().map(|b| b.clone()).unwrap_or_default();
        let mut warnings: Vec<String> = Vec::new();
        let command_status = state.as_ref().map_or(v1::CommandStatus::Unspecified, |s| {
            v1::CommandStatus::try_from(s.command_status).unwrap_or(v1::CommandStatus::Unspecified)
        });
        match command_status {
            v1::CommandStatus::SafeHold => warnings.push("SAFE HOLD: no fresh command".into()),
            v1::CommandStatus::Late => warnings.push("commands arrive late".into()),
            _ => {}
        }
        if source.input_stale {
            warnings.push("operator input stale: base stopped".into());
        }
        if source.ik_failed {
            warnings.push("IK step failed: posture held".into());
        }
        if tick.is_none() {
            warnings.push("no tick from the authority".into());
        }
        let base = state
            .as_ref()
            .and_then(|s| s.world_from_base.as_ref())
            .map(|p| {
                let (x, y, z) = p
                    .position_m
                    .as_ref()
                    .map_or((0.0, 0.0, 0.0), |v| (v.x, v.y, v.z));
                let yaw = p.orientation.as_ref().map_or(0.0, |q| {
                    (2.0 * (q.w * q.z + q.x * q.y)).atan2(1.0 - 2.0 * (q.y * q.y + q.z * q.z))
                });
                json!({"x_m": x, "y_m": y, "z_m": z, "yaw_rad": yaw})
            });
        let (clients, driven) = self.roles.occupancy();
        json!({
            "type": "status",
            "robot": self.robot,
            "console": {
                "clients": clients,
                "driver": driven,
                "refused": self.counters.to_json(),
            },
            "tick": tick.as_ref().map(|t| t.seq),
            "mode": tick.as_ref().map(|t| mate_proto::domain::Pacing::from_wire(t.mode).name()),
            "episode_id": tick.as_ref().map(|t| t.episode_id.clone()),
            "episode_state": book.state,
            "stage": book.stage,
            "ready": book.ready,
            "command_status": command_status.as_str_name(),
            "command_age_ms": state.as_ref().map(|s| s.command_age_nanos as f64 / 1e6),
            "applied_seq": state.as_ref().map(|s| s.applied_command_seq),
            "clock_offset_ms": telemetry.clock_offset_nanos as f64 / 1e6,
            "clock_delay_ms": telemetry.clock_delay_nanos as f64 / 1e6,
            "commands_sent": telemetry.commands_sent,
            "lead_ticks": telemetry.lead_ticks,
            "input_mode": source.mode,
            "input_age_ms": source.input_age_ms,
            "ik_solve_us": source.ik_solve_us,
            "wrist_error_m": source.wrist_error_m,
            "base": base,
            "body_rad": state.as_ref().map(|s| s.body_joint_position_rad.clone()),
            "warnings": warnings,
            "episodes": {
                "started": book.started,
                "succeeded": book.succeeded,
                "completed": book.completed,
                "failed": book.failed,
                "discarded": book.discarded,
                "stopped": book.stopped,
                "amortized_secs": book.amortized_secs(),
            },
        })
    }
}

/// `[u32 LE header length][header JSON][image bytes]`.
fn camera_message(frame: &v1::CameraFrame) -> Vec<u8> {
    let header = json!({
        "tick": frame.tick,
        "camera": frame.camera,
        "format": frame.format,
        "width": frame.width,
        "height": frame.height,
    })
    .to_string();
    let mut out = Vec::with_capacity(4 + header.len() + frame.data.len());
    out.extend_from_slice(&(header.len() as u32).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    out.extend_from_slice(&frame.data);
    out
}

/// The upgrade of `/ws`: origin, token and a seat are checked before the socket exists.
async fn ws_upgrade(ws: WebSocketUpgrade, headers: HeaderMap, State(ctx): State<Ctx>) -> Response {
    let admitted = access::admit(
        headers.get(header::ORIGIN).map(|v| v.as_bytes()),
        headers.get(header::HOST).map(|v| v.as_bytes()),
        ctx.tls,
        ws.requested_protocols().map(|v| v.as_bytes()),
        &ctx.token,
    )
    .and_then(|()| ctx.roles.join());
    match admitted {
        Ok((seat, role)) => ws
            .protocols([access::PROTOCOL])
            .max_message_size(message::MAX_MESSAGE_BYTES)
            .max_frame_size(message::MAX_MESSAGE_BYTES)
            .on_upgrade(move |socket| client(socket, ctx, seat, role)),
        Err(why) => {
            ctx.counters.refused(why);
            let origin = headers
                .get(header::ORIGIN)
                .map(|v| String::from_utf8_lossy(v.as_bytes()).into_owned());
            tracing::warn!(?why, ?origin, "console connection refused");
            let (status, text) = match why {
                Refused::Origin => (
                    StatusCode::FORBIDDEN,
                    "this page's origin is not the console's",
                ),
                Refused::Token => (
                    StatusCode::UNAUTHORIZED,
                    "the operator token is missing or wrong",
                ),
                Refused::Full => (StatusCode::SERVICE_UNAVAILABLE, "too many console clients"),
            };
            (status, text).into_response()
        }
    }
}

fn role_message(role: Role) -> Message {
    Message::Text(
        json!({"type": "role", "role": role.name()})
            .to_string()
            .into(),
    )
}

/// One browser connection: status and frames out, input and episode control in.
async fn client(socket: WebSocket, mut ctx: Ctx, seat: Seat, role: Role) {
    let (mut tx, mut rx) = socket.split();
    tracing::info!(role = role.name(), "console client connected");
    if tx.send(role_message(role)).await.is_err() {
        return;
    }
    // The status channel's current value was already seen by earlier clients: show it anyway.
    ctx.status.mark_changed();
    loop {
        tokio::select! {
            changed = ctx.status.changed() => {
                if changed.is_err() { break }
                let text = ctx.status.borrow_and_update().as_str().to_owned();
                // Empty until the monitor's first status (50 ms after start).
                if !text.is_empty() && tx.send(Message::Text(text.into())).await.is_err() { break }
            }
            changed = ctx.camera.changed() => {
                if changed.is_err() { break }
                let frame = ctx.camera.borrow_and_update().clone();
                if let Some(frame) = frame
                    && tx.send(Message::Binary(frame.as_ref().clone().into())).await.is_err()
                {
                    break;
                }
            }
            incoming = rx.next() => {
                // A frame past the size limit ends the connection here (a read error).
                let Some(Ok(incoming)) = incoming else { break };
                let reply = match incoming {
                    Message::Text(text) => received(&ctx, &seat, text.as_str()).await,
                    Message::Binary(bytes) => {
                        ctx.counters.malformed.fetch_add(1, Ordering::Relaxed);
                        Some(refused(&format!("binary message of {} bytes: the console reads JSON text", bytes.len())))
                    }
                    Message::Ping(_) | Message::Pong(_) | Message::Close(_) => None,
                };
                if let Some(reply) = reply
                    && tx.send(reply).await.is_err()
                {
                    break;
                }
            }
        }
    }
    tracing::info!(role = seat.role().name(), "console client disconnected");
    // The seat (and the driver role) frees before the socket closes, so a client that sees the
    // close and connects again finds the role free.
    drop(seat);
}

fn refused(reason: &str) -> Message {
    Message::Text(
        json!({"type": "refused", "reason": reason})
            .to_string()
            .into(),
    )
}

/// One text message of a client: parsed, checked against its role, acted on.
async fn received(ctx: &Ctx, seat: &Seat, text: &str) -> Option<Message> {
    let message = match message::parse(text) {
        Ok(message) => message,
        Err(err) => {
            ctx.counters.malformed.fetch_add(1, Ordering::Relaxed);
            tracing::debug!(error = %err, "console message refused");
            return Some(refused(&err.to_string()));
        }
    };
    if let ClientMessage::Drive = message {
        return Some(role_message(seat.take()));
    }
    if message.drives() && seat.role() != Role::Driver {
        ctx.counters.view_only.fetch_add(1, Ordering::Relaxed);
        // Input arrives at 50 Hz and is dropped quietly; a control is answered.
        return match message {
            ClientMessage::Episode { action, .. } => Some(Message::Text(
                json!({"type": "reply", "action": action.name(), "ok": false,
                       "reason": "view only: another client drives this robot"})
                .to_string()
                .into(),
            )),
            _ => None,
        };
    }
    handle(ctx, message)
        .await
        .map(|reply| Message::Text(reply.to_string().into()))
}

async fn handle(ctx: &Ctx, message: ClientMessage) -> Option<serde_json::Value> {
    match message {
        ClientMessage::Desktop(d) => {
            let calibration = ctx.links.input.borrow().calibration;
            ctx.links.input.send_replace(StampedInput {
                input: OperatorInput::Desktop(d),
                received: Instant::now(),
                calibration,
            });
            None
        }
        ClientMessage::Xr(x) => {
            let calibration = ctx.links.input.borrow().calibration;
            ctx.links.input.send_replace(StampedInput {
                input: OperatorInput::Xr(x),
                received: Instant::now(),
                calibration,
            });
            None
        }
        ClientMessage::Calibrate => {
            ctx.links.input.send_modify(|s| s.calibration += 1);
            None
        }
        ClientMessage::Drive => None,
        ClientMessage::Episode {
            action,
            ticks,
            seed,
        } => Some(episode_control(ctx, action, ticks, seed).await),
    }
}

/// Episode control on the authority's `control/episode`; "ready" and "discard" are the
/// console's own: start is refused until the operator is ready, and discard stops the episode
/// with the reason "discarded by operator" and keeps it out of the success count.
async fn episode_control(
    ctx: &Ctx,
    action: EpisodeAction,
    ticks: u64,
    seed: u64,
) -> serde_json::Value {
    use v1::episode_control::Action;
    let name = action.name();
    let request = match action {
        EpisodeAction::Ready => {
            if let Ok(mut book) = ctx.episodes.lock() {
                book.ready = !book.ready;
            }
            return json!({"type": "reply", "action": name, "ok": true});
        }
        EpisodeAction::Start => {
            let ready = ctx.episodes.lock().map(|b| b.ready).unwrap_or(false);
            if !ready {
                return json!({"type": "reply", "action": name, "ok": false, "reason": "press ready first"});
            }
            Action::Start(v1::EpisodeStart {
                seed,
                mode: v1::TickMode::Realtime as i32,
                ticks,
                ..v1::EpisodeStart::default()
            })
        }
        EpisodeAction::Stop => Action::Stop(v1::EpisodeStop {
            reason: format!("stopped from the console of robot {}", ctx.robot),
        }),
        EpisodeAction::Discard => {
            if let Ok(mut book) = ctx.episodes.lock() {
                book.discard_pending = Some(book.episode_id.clone());
            }
            Action::Stop(v1::EpisodeStop {
                reason: "discarded by operator".into(),
            })
        }
        EpisodeAction::Reset => Action::Reset(v1::EpisodeReset { seed }),
    };
    let reply: Result<v1::EpisodeControlReply, _> = query(
        &ctx.session,
        &ctx.keys.control_episode(),
        &v1::EpisodeControl {
            action: Some(request),
        },
        Duration::from_secs(5),
    )
    .await;
    match reply {
        Ok(r) => {
            json!({"type": "reply", "action": name, "ok": r.ok, "reason": r.reason, "episode_id": r.episode_id})
        }
        Err(err) => {
            json!({"type": "reply", "action": name, "ok": false, "reason": err.to_string()})
        }
    }
}

#[cfg(test)]
mod tests;
