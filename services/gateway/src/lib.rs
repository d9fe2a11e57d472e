//! The operator gateway: one operator device bound to one robot.
//!
//! [`run`] waits for the authority, estimates its clock offset (NTP-style exchanges on
//! `control/clock`, refreshed every second), claims (robot index, device id) on `control/claim`
//! and then, for every tick the authority publishes, asks its [`operator::OperatorSource`] for
//! the command aimed at the next tick and publishes it on its robot's `cmd` key, stamped with
//! the target tick, its wall time and the offset estimate so the authority can measure its age.
//! A refused claim ends the gateway with the authority's reason before any command is sent.
//!
//! The caller picks the source ([`operator::Operator`]): the operator console served over HTTP +
//! WebSocket ([`console`], commands retargeted through the IK in [`retarget`]), the replay of a
//! recorded robot's commands ([`replay::Replay`]), the kinematic replay of its recorded states
//! ([`kinematic::Kinematic`]: each command carries the state the authority imposes), a learned
//! policy over the policy protocol
//! ([`policy`]: observations out, actions and action chunks back, over Zenoh), or a source it
//! builds itself once the claim names the robot's role (the composition root's scripted pilots).

pub mod console;
pub mod kinematic;
pub mod operator;
pub mod pacer;
pub mod policy;
pub mod replay;
pub mod retarget;

use mate_keyspace::{Keys, Role};
use mate_mesh::clock::{ClockFilter, ClockSample};
use mate_mesh::{
    Lane, MeshConfig, MeshError, Publisher, Shutdown, query, query_on, subscribe, wall_nanos,
};
use mate_proto::v1;
use operator::{Claimed, Operator, OperatorSource};
use serde::Deserialize;
use std::time::Duration;

/// Gateway settings (`mate gateway --config gateway.toml`).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GatewayConfig {
    /// Session id.
    pub session: String,
    /// Robot to claim.
    pub robot: u32,
    /// Operator device id (unique in the session).
    pub device_id: String,
    /// Operator name for the manifest.
    pub operator: String,
    /// Seed handed to the operator source the caller builds ([`operator::Claimed::seed`]).
    pub seed: u64,
    /// How long to wait for the authority at start-up (s).
    pub connect_timeout_secs: f64,
    /// How many copies of each command to send, one per command lane ([`mate_mesh::Lane`]):
    /// 1 (the default: a LAN or one process, where a copy is pure overhead) to 3. Behind a
    /// multi-link router hop (`mate acl`'s site router) each copy crosses on its own link, and a
    /// command is late only when all of them stall; the authority keeps the first to arrive.
    pub command_copies: u8,
    /// Where the claim's token is kept across restarts; `None` (the default): a file in the
    /// temporary folder named after the session, the authority's instance, the robot and the
    /// device ([`claim_token_path`]). A gateway that restarts within its claim's lease takes
    /// its robot back with the token it finds there; it writes every token it is given (mode
    /// 0600) and removes the file when it leaves.
    pub claim_token_file: Option<std::path::PathBuf>,
    /// Serve `/livez` and `/readyz` here (e.g. `0.0.0.0:8081`; [`mate_mesh::health`]); `None`
    /// (the default): no health endpoint.
    pub health_listen: Option<String>,
    /// How to join the mesh.
    pub mesh: MeshConfig,
}

impl Default for GatewayConfig {
    fn default() -> Self {
        Self {
            session: "default".into(),
            robot: 0,
            device_id: "scripted-0".into(),
            operator: "scripted".into(),
            seed: 0,
            connect_timeout_secs: 10.0,
            command_copies: 1,
            claim_token_file: None,
            health_listen: None,
            mesh: MeshConfig::default(),
        }
    }
}

/// Why the gateway stopped.
#[derive(Debug, thiserror::Error)]
pub enum GatewayError {
    /// A Zenoh operation failed.
    #[error("mesh failure")]
    Mesh(#[from] MeshError),
    /// The scene the authority runs cannot drive this gateway's operator source.
    #[error("scene `{task}` cannot be scripted: {reason}")]
    Scene {
        /// The scene's task.
        task: String,
        /// Why.
        reason: String,
    },
    /// The authority refused the claim.
    #[error("claim of robot {robot} as `{device}` refused: {reason}")]
    Refused {
        /// Robot asked for.
        robot: u32,
        /// Device id used.
        device: String,
        /// The authority's reason.
        reason: String,
    },
    /// The operator console could not start.
    #[error("operator console failed")]
    Console(#[from] console::ConsoleError),
    /// The recording to replay could not be loaded.
    #[error("cannot replay")]
    Replay(#[from] replay::ReplayError),
    /// The retargeting IK could not be built.
    #[error("cannot build the retargeter")]
    Retarget(#[from] retarget::RetargetError),
    /// `command_copies` is not 1 or 2.
    #[error("command_copies must be 1, 2 or 3, not {0}")]
    CommandCopies(u8),
    /// The health endpoint could not start.
    #[error("health endpoint")]
    Health(#[from] mate_mesh::health::HealthError),
}

/// What a gateway did, reported when it stops.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct GatewayReport {
    /// Commands published.
    pub commands_sent: u64,
    /// Ticks received.
    pub ticks_seen: u64,
    /// Times the gateway claimed its robot again from a restarted authority.
    pub reclaims: u64,
    /// Realtime targets not commanded because their slot was nearer than the one-way delay
    /// when their turn came (at an episode's start, or after the gateway was held up;
    /// [`pacer::Pacer::due`]).
    pub targets_skipped: u64,
    /// Last clock estimate: authority minus gateway clock (ns) and round trip (ns).
    pub clock_offset_nanos: i64,
    /// Round-trip delay of the best clock sample (ns).
    pub clock_delay_nanos: i64,
}

/// One clock-sync exchange.
async fn clock_exchange(
    session: &mate_mesh::Session,
    keys: &Keys,
) -> Result<(ClockSample, v1::ClockSyncReply), MeshError> {
    let t0 = wall_nanos();
    // On the realtime lane: a sample taken behind a stalled bulk link would inflate the lead.
    let reply: v1::ClockSyncReply = query_on(
        session,
        &keys.control_clock(),
        &v1::ClockSyncRequest {
            client_send_nanos: t0,
        },
        Duration::from_secs(2),
        Lane::Realtime,
    )
    .await?;
    let t3 = wall_nanos();
    let sample = ClockSample {
        t0,
        t1: reply.server_receive_nanos,
        t2: reply.server_send_nanos,
        t3,
    };
    Ok((sample, reply))
}

/// Claims robot `config.robot` for `config.device_id`; a refusal is an error carrying the reason.
pub async fn claim(
    session: &mate_mesh::Session,
    keys: &Keys,
    config: &GatewayConfig,
) -> Result<v1::ClaimReply, GatewayError> {
    claim_with(session, keys, config, &[]).await
}

/// [`claim`] showing `held`, the token of this device's claim on the robot (empty: none): a
/// claim that still lives goes back to the holder of its token, with a new token.
pub async fn claim_with(
    session: &mate_mesh::Session,
    keys: &Keys,
    config: &GatewayConfig,
    held: &[u8],
) -> Result<v1::ClaimReply, GatewayError> {
    let request = v1::ClaimRequest {
        robot_index: config.robot,
        device_id: config.device_id.clone(),
        operator: config.operator.clone(),
        session: config.session.clone(),
        claim_token_v2: held.to_vec(),
    };
    let reply: v1::ClaimReply = query(
        session,
        &keys.control_claim_robot(config.robot),
        &request,
        Duration::from_secs(5),
    )
    .await?;
    if reply.accepted {
        Ok(reply)
    } else {
        Err(GatewayError::Refused {
            robot: config.robot,
            device: config.device_id.clone(),
            reason: reply.reason,
        })
    }
}

/// Runs the gateway until `shutdown`, driving its robot from `operator`.
pub async fn run(
    config: GatewayConfig,
    operator: Operator,
    session: mate_mesh::Session,
    shutdown: Shutdown,
) -> Result<GatewayReport, GatewayError> {
    let (health, health_server) =
        mate_mesh::health::start("gateway", config.health_listen.as_deref(), &shutdown).await?;
    if let Some(server) = &health_server {
        tracing::info!("health endpoint on {}", server.url());
    }
    let keys = Keys::new(&config.session).map_err(MeshError::from)?;
    let timeout = Duration::from_secs_f64(config.connect_timeout_secs);
    health.set_not_ready("waiting for the authority");
    mate_mesh::wait_for_alive(&session, &keys, Role::Authority, 1, timeout).await?;
    let (mut filter, mut instance, period_nanos) = synced_clock(&session, &keys).await?;
    let mut claimed = claim_kept(&session, &keys, &config, instance).await?;
    let scene: v1::SceneDescription = query(
        &session,
        &keys.control_scene(),
        &v1::SceneDescription::default(),
        Duration::from_secs(5),
    )
    .await?;
    let period_secs = if period_nanos > 0 {
        period_nanos as f64 / 1e9
    } else {
        mate_proto::DEFAULT_PERIOD_SECS
    };
    let (telemetry_tx, telemetry_rx) =
        tokio::sync::watch::channel(console::DriveTelemetry::default());
    let mut source: Box<dyn OperatorSource> = match operator {
        Operator::Console {
            bind,
            tls,
            token,
            started,
        } => {
            let (input_tx, input_rx) =
                tokio::sync::watch::channel(console::source::StampedInput::default());
            let (status_tx, status_rx) =
                tokio::sync::watch::channel(console::source::SourceStatus::default());
            let source = console::source::ConsoleSource::new(input_rx, status_tx, period_secs)?;
            let links = console::ConsoleLinks {
                input: std::sync::Arc::new(input_tx),
                source_status: status_rx,
                telemetry: telemetry_rx,
            };
            let console = console::serve(
                &bind,
                tls.as_ref(),
                token,
                session.clone(),
                keys.clone(),
                config.robot,
                links,
                shutdown.clone(),
            )
            .await?;
            if let Some(started) = started {
                // The caller may have stopped listening; the console serves all the same.
                let _ = started.send(console);
            }
            Box::new(source)
        }
        Operator::Replay(file) => {
            let replay = replay::Replay::from_file(&file, config.robot)?;
            tracing::info!(file = %file.display(), commands = replay.len(), last_tick = replay.last_tick(), "replaying");
            Box::new(replay)
        }
        Operator::Kinematic(file) => {
            let kinematic = kinematic::Kinematic::from_file(&file, config.robot)?;
            tracing::info!(file = %file.display(), states = kinematic.len(), last_tick = kinematic.last_tick(), "replaying states");
            Box::new(kinematic)
        }
        Operator::Policy(policy, counters) => Box::new(
            policy::PolicySource::declare(
                &session,
                &keys,
                config.robot,
                &scene,
                &claimed.role,
                policy,
                counters,
            )
            .await?,
        ),
        Operator::Build(make) => make(&Claimed {
            scene: &scene,
            role: &claimed.role,
            robot: config.robot,
            seed: config.seed,
            period_secs,
        })
        .map_err(|reason| GatewayError::Scene {
            task: scene.task.clone(),
            reason,
        })?,
    };
    tracing::info!(robot = config.robot, device = %config.device_id, role = %claimed.role, task = %scene.task, "claimed");
    let mut report = GatewayReport::default();
    let mut failure = None;
    loop {
        health.set_ready();
        let driven = drive(
            &session,
            &keys,
            &config,
            &claimed.claim_token_v2,
            filter,
            instance,
            source.as_mut(),
            Some(&telemetry_tx),
            &mut report,
            shutdown.clone(),
            &health,
        )
        .await;
        match driven {
            Ok(DriveEnd::AuthorityRestarted) => {}
            Ok(DriveEnd::Shutdown) => break,
            Err(err) => {
                failure = Some(err);
                break;
            }
        }
        // Another authority answers (the one we claimed from restarted): it knows no claim, so
        // sync the clock afresh and claim again.
        tracing::info!(robot = config.robot, "a new authority: claiming again");
        health.set_not_ready("the authority restarted: claiming again");
        // Waiting for the new authority is this loop's work: it stays alive meanwhile.
        let rejoined = tokio::select! {
            _ = shutdown.wait() => None,
            rejoined = health.beat_while(rejoin(&session, &keys, &config, &claimed.claim_token_v2)) => Some(rejoined),
        };
        let Some(((new_filter, new_instance, _), new_claim)) = rejoined else {
            break;
        };
        forget_claim_token(&claim_token_path(&config, instance));
        keep_claim_token(&claim_token_path(&config, new_instance), &new_claim);
        (filter, instance, claimed) = (new_filter, new_instance, new_claim);
        report.reclaims += 1;
        tracing::info!(
            robot = config.robot,
            reclaims = report.reclaims,
            "claimed again"
        );
    }
    let leave = v1::LeaveRequest {
        robot_index: config.robot,
        device_id: config.device_id.clone(),
        claim_token_v2: claimed.claim_token_v2.clone(),
    };
    if let Err(err) = query::<_, v1::LeaveReply>(
        &session,
        &keys.control_leave_robot(config.robot),
        &leave,
        Duration::from_secs(1),
    )
    .await
    {
        tracing::debug!(error = %err, "leave not acknowledged");
    }
    if failure.is_none() {
        forget_claim_token(&claim_token_path(&config, instance));
    }
    failure.map_or(Ok(report), Err)
}

/// Where the claim's token is kept: `config.claim_token_file`, or by default
/// `<temp dir>/mate-claim-<session>-<authority instance>-robot<r>-<device>.token` (characters
/// other than letters, digits, `-`, `_` and `.` as `_`). The authority's instance is in the
/// name so that gateways of different meshes on one machine never read each other's token; a
/// restarted authority knows no claim, so its gateways need none.
pub fn claim_token_path(config: &GatewayConfig, authority_instance: u64) -> std::path::PathBuf {
    if let Some(path) = &config.claim_token_file {
        return path.clone();
    }
    let name: String = format!(
        "mate-claim-{}-{authority_instance:016x}-robot{}-{}.token",
        config.session, config.robot, config.device_id
    )
    .chars()
    .map(|c| {
        if c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.') {
            c
        } else {
            '_'
        }
    })
    .collect();
    std::env::temp_dir().join(name)
}

/// Claims as [`claim_with`], showing the token an earlier run of this gateway kept
/// ([`claim_token_path`]), and keeps the token it is given: a gateway restarted within its
/// claim's lease takes its robot back.
pub async fn claim_kept(
    session: &mate_mesh::Session,
    keys: &Keys,
    config: &GatewayConfig,
    authority_instance: u64,
) -> Result<v1::ClaimReply, GatewayError> {
    let path = claim_token_path(config, authority_instance);
    let held = load_claim_token(&path).unwrap_or_else(|err| {
        tracing::warn!(file = %path.display(), error = %err, "claim token file unreadable: claiming without");
        Vec::new()
    });
    let reply = claim_with(session, keys, config, &held).await?;
    keep_claim_token(&path, &reply);
    Ok(reply)
}

fn keep_claim_token(path: &std::path::Path, reply: &v1::ClaimReply) {
    if let Err(err) = save_claim_token(path, &reply.claim_token_v2) {
        // Driving goes on; only a restart within the lease would need the file.
        tracing::warn!(file = %path.display(), error = %err, "claim token not kept");
    }
}

fn forget_claim_token(path: &std::path::Path) {
    if let Err(err) = std::fs::remove_file(path)
        && err.kind() != std::io::ErrorKind::NotFound
    {
        tracing::warn!(file = %path.display(), error = %err, "claim token file not removed");
    }
}

/// The token kept in `path` by an earlier run (hex, 32 digits); empty when there is no file or
/// it holds no token (a claim without a token is a first claim, never an error).
pub fn load_claim_token(path: &std::path::Path) -> std::io::Result<Vec<u8>> {
    let text = match std::fs::read_to_string(path) {
        Ok(text) => text,
        Err(err) if err.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(err) => return Err(err),
    };
    let hex = text.trim();
    let token: Option<Vec<u8>> = (hex.len() == 32)
        .then(|| {
            (0..16)
                .map(|i| u8::from_str_radix(hex.get(2 * i..2 * i + 2)?, 16).ok())
                .collect()
        })
        .flatten();
    Ok(token.unwrap_or_default())
}

/// Writes `token` into `path` (hex), readable by its owner only, replacing the file whole (a
/// crash mid-write leaves the previous token, never half of one).
pub fn save_claim_token(path: &std::path::Path, token: &[u8]) -> std::io::Result<()> {
    use std::io::Write as _;
    let hex: String = token.iter().map(|b| format!("{b:02x}")).collect();
    let partial = path.with_extension("partial");
    let mut options = std::fs::OpenOptions::new();
    options.write(true).create(true).truncate(true);
    #[cfg(unix)]
    std::os::unix::fs::OpenOptionsExt::mode(&mut options, 0o600);
    let mut file = options.open(&partial)?;
    file.write_all(hex.as_bytes())?;
    file.sync_all()?;
    std::fs::rename(&partial, path)
}

/// A clock filter primed with eight exchanges, the instance of the authority that answered and
/// its control period (ns).
async fn synced_clock(
    session: &mate_mesh::Session,
    keys: &Keys,
) -> Result<(ClockFilter, u64, u64), GatewayError> {
    let mut filter = ClockFilter::new(8);
    let (mut instance, mut period_nanos) = (0, 0);
    for _ in 0..8 {
        let (sample, reply) = clock_exchange(session, keys).await?;
        filter.add(sample);
        instance = reply.authority_instance;
        period_nanos = reply.period_nanos;
    }
    Ok((filter, instance, period_nanos))
}

/// Waits for an authority, then syncs the clock and claims; retries every second until both
/// succeed (a restarting authority answers its liveliness before its queryables).
async fn rejoin(
    session: &mate_mesh::Session,
    keys: &Keys,
    config: &GatewayConfig,
    held: &[u8],
) -> ((ClockFilter, u64, u64), v1::ClaimReply) {
    loop {
        let attempt = async {
            mate_mesh::wait_for_alive(session, keys, Role::Authority, 1, Duration::from_secs(1))
                .await?;
            let filter = synced_clock(session, keys).await?;
            let claimed = claim_with(session, keys, config, held).await?;
            Ok::<_, GatewayError>((filter, claimed))
        };
        match attempt.await {
            Ok(joined) => return joined,
            Err(err) => {
                tracing::debug!(error = %mate_mesh::error_chain(&err), "rejoin failed, retrying");
                tokio::time::sleep(Duration::from_secs(1)).await;
            }
        }
    }
}

/// Why [`drive`] returned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DriveEnd {
    /// The gateway was asked to stop.
    Shutdown,
    /// The clock exchanges are answered by another authority than the one claimed from.
    AuthorityRestarted,
}

/// How often the clock offset and round trip are measured again. Four times a second keeps the
/// eight-sample window at two seconds: a path that got slower or jittery shows within a second.
pub const CLOCK_REFRESH: Duration = Duration::from_millis(250);

/// The command loop: one command per target ([`pacer::Pacer`]), clock refreshed every
/// [`CLOCK_REFRESH`], until `shutdown` or until another authority instance than `instance` answers the
/// clock exchanges (the one claimed from restarted); counts go into `report`,
/// and what it does is reported on `telemetry` (the console's status bar) when given. Each
/// turn of the loop beats `health`.
#[allow(clippy::too_many_arguments)]
pub async fn drive(
    session: &mate_mesh::Session,
    keys: &Keys,
    config: &GatewayConfig,
    token: &[u8],
    mut filter: ClockFilter,
    instance: u64,
    source: &mut dyn OperatorSource,
    telemetry: Option<&tokio::sync::watch::Sender<console::DriveTelemetry>>,
    report: &mut GatewayReport,
    shutdown: Shutdown,
    health: &mate_mesh::health::Health,
) -> Result<DriveEnd, GatewayError> {
    let alive_id = format!("robot{}", config.robot);
    let _alive = mate_mesh::declare_alive(session, keys, Role::Gateway, &alive_id).await?;
    let copies = usize::from(config.command_copies);
    if !(1..=Lane::COMMAND.len()).contains(&copies) {
        return Err(GatewayError::CommandCopies(config.command_copies));
    }
    let lanes = &Lane::COMMAND[..copies];
    let mut publishers: Vec<Publisher<v1::Command>> = Vec::with_capacity(lanes.len());
    for lane in lanes {
        publishers.push(Publisher::declare_on(session, keys.robot_cmd(config.robot), *lane).await?);
    }
    let mut ticks = subscribe(session, keys.tick(), 256).await?;
    let mut states = subscribe(session, keys.robot_state(config.robot), 256).await?;
    let mut worlds = if source.wants_world() {
        Some(subscribe(session, keys.world_state(), 256).await?)
    } else {
        None
    };
    // Clock refresh runs beside the command loop so that a slow exchange never delays a command.
    // It also notices a restarted authority: its replies carry another instance.
    let (clock_tx, clock_rx) = tokio::sync::watch::channel(filter.estimate());
    let (restarted_tx, mut restarted) = tokio::sync::oneshot::channel::<u64>();
    let refresher = {
        let (session, keys, shutdown) = (session.clone(), keys.clone(), shutdown.clone());
        tokio::spawn(async move {
            let mut refresh = tokio::time::interval(CLOCK_REFRESH);
            refresh.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
            loop {
                tokio::select! {
                    _ = shutdown.wait() => break,
                    _ = refresh.tick() => match clock_exchange(&session, &keys).await {
                        Ok((_, reply)) if reply.authority_instance != instance => {
                            let _ = restarted_tx.send(reply.authority_instance);
                            break;
                        }
                        Ok((sample, _)) => {
                            filter.add(sample);
                            clock_tx.send_replace(filter.estimate());
                        }
                        Err(err) => tracing::debug!(error = %err, "clock exchange failed"),
                    },
                }
            }
        })
    };
    let mut end = DriveEnd::Shutdown;
    let mut latest_state: Option<v1::RobotState> = None;
    // The tick of the newest state handed to the operator source: each state is handed once.
    let mut state_handed: Option<u64> = None;
    let mut seq = wall_nanos();
    let mut pacer = pacer::Pacer::default();
    let mut arrivals = pacer::Arrivals::default();
    // The newest tick heard: its episode and mode frame every command.
    let mut newest: Option<v1::Tick> = None;
    loop {
        health.beat();
        let schedule =
            pacer::Schedule::from_estimate(clock_rx.borrow().as_ref()).learned(&arrivals);
        let send_in = pacer
            .next_send_at(&schedule)
            .map(|at| Duration::from_nanos(at.saturating_sub(wall_nanos() as i64).max(0) as u64));
        let target = tokio::select! {
            _ = shutdown.wait() => break,
            _ = tokio::time::sleep(mate_mesh::health::BEAT_EVERY) => None,
            Ok(answered_by) = &mut restarted => {
                tracing::info!(robot = config.robot, instance = answered_by, "the authority restarted");
                end = DriveEnd::AuthorityRestarted;
                break;
            }
            Some(sample) = states.rx.recv() => {
                if let Ok(state) = sample.decode::<v1::RobotState>() {
                    arrivals.answered(&state);
                    latest_state = Some(state);
                }
                None
            }
            Some(sample) = ticks.rx.recv() => {
                let Ok(tick) = sample.decode::<v1::Tick>() else { continue };
                report.ticks_seen += 1;
                let target = pacer.heard(&tick);
                if newest.as_ref().is_none_or(|n| n.episode_id != tick.episode_id || tick.seq > n.seq) {
                    // A new episode's ticks start again at 0: its states are new to the source.
                    if newest.as_ref().is_some_and(|n| n.episode_id != tick.episode_id) {
                        state_handed = None;
                    }
                    newest = Some(tick);
                }
                target
            }
            _ = tokio::time::sleep(send_in.unwrap_or(Duration::from_secs(3600))), if send_in.is_some() => {
                let (target, skipped) = pacer
                    .due(wall_nanos() as i64, &schedule)
                    .expect("a send time implies a target");
                report.targets_skipped += skipped;
                Some(target)
            }
        };
        let (Some(target_tick), Some(tick)) = (target, newest.as_ref()) else {
            continue;
        };
        // States of a tick are published before the tick itself: take them first.
        while let Ok(s) = states.rx.try_recv() {
            if let Ok(state) = s.decode::<v1::RobotState>() {
                arrivals.answered(&state);
                latest_state = Some(state);
            }
        }
        if let Some(worlds) = worlds.as_mut() {
            let mut latest = None;
            while let Ok(w) = worlds.rx.try_recv() {
                if let Ok(world) = w.decode::<v1::WorldState>() {
                    latest = Some(world);
                }
            }
            if let Some(world) = latest {
                source.observe_world(&world);
            }
        }
        // The newest state of this episode's timeline that the source has not seen yet; none
        // when nothing newer came in (the source then coasts on what it knows).
        let fresh = latest_state
            .as_ref()
            .filter(|s| s.tick < target_tick && state_handed.is_none_or(|h| s.tick > h));
        state_handed = fresh.map(|s| s.tick).or(state_handed);
        if let Some(preparing) = source.prepare(target_tick, fresh, tick) {
            tokio::select! {
                _ = shutdown.wait() => break,
                () = preparing => {}
            }
        }
        let body = source.command(target_tick, fresh);
        let imposed_state = source
            .imposed_state(target_tick)
            .map(|state| v1::KinematicState::from(&state));
        let lead = target_tick.saturating_sub(tick.seq + 1);
        let estimate = *clock_rx.borrow();
        let offset = estimate.map_or(0, |e| e.offset_nanos);
        seq += 1;
        let command = v1::Command {
            robot_index: config.robot,
            device_id: config.device_id.clone(),
            seq,
            target_tick,
            sent_wall_nanos: wall_nanos(),
            clock_offset_nanos: offset,
            enable: true,
            body: Some(v1::WholeBodyCommand::from(&body)),
            claim_token: 0,
            claim_token_v2: token.to_vec(),
            imposed_state,
        };
        if let Some(slot) = pacer.slot_nanos(target_tick) {
            arrivals.sent(seq, slot - (command.sent_wall_nanos as i64 + offset));
        }
        let bytes = mate_codec::encode(&command);
        for publisher in &publishers {
            publisher.put_encoded(bytes.clone()).await?;
        }
        report.commands_sent += 1;
        if let Some(telemetry) = &telemetry {
            telemetry.send_replace(console::DriveTelemetry {
                clock_offset_nanos: offset,
                clock_delay_nanos: estimate.map_or(0, |e| e.delay_nanos),
                commands_sent: report.commands_sent,
                lead_ticks: lead,
            });
        }
    }
    refresher.abort();
    if let Some(estimate) = *clock_rx.borrow() {
        report.clock_offset_nanos = estimate.offset_nanos;
        report.clock_delay_nanos = estimate.delay_nanos;
    }
    Ok(end)
}
