//! The operator gateway: one operator device bound to one robot.
//!
//! [`run`] waits for the authority, estimates its clock offset (NTP-style exchanges on
//! `control/clock`, refreshed every second), claims (robot index, device id) on `control/claim`
//! and then, for every tick the authority publishes, asks its [`operator::OperatorSource`] for
//! the command aimed at the next tick and publishes it on its robot's `cmd` key, stamped with
//! the target tick, its wall time and the offset estimate so the authority can measure its age.
//! A refused claim ends the gateway with the authority's reason before any command is sent.

pub mod operator;

use mate_keyspace::{Keys, Role};
use mate_mesh::clock::{ClockFilter, ClockSample};
use mate_mesh::{MeshConfig, MeshError, Publisher, Shutdown, query, subscribe, wall_nanos};
use mate_proto::v1;
use operator::OperatorSource;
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
    /// Seed of the scripted operator.
    pub seed: u64,
    /// How long to wait for the authority at start-up (s).
    pub connect_timeout_secs: f64,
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
}

/// What a gateway did, reported when it stops.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct GatewayReport {
    /// Commands published.
    pub commands_sent: u64,
    /// Ticks received.
    pub ticks_seen: u64,
    /// Last clock estimate: authority minus gateway clock (ns) and round trip (ns).
    pub clock_offset_nanos: i64,
    /// Round-trip delay of the best clock sample (ns).
    pub clock_delay_nanos: i64,
}

/// One clock-sync exchange.
async fn clock_exchange(
    session: &mate_mesh::Session,
    keys: &Keys,
) -> Result<ClockSample, MeshError> {
    let t0 = wall_nanos();
    let reply: v1::ClockSyncReply = query(
        session,
        &keys.control_clock(),
        &v1::ClockSyncRequest {
            client_send_nanos: t0,
        },
        Duration::from_secs(2),
    )
    .await?;
    let t3 = wall_nanos();
    Ok(ClockSample {
        t0,
        t1: reply.server_receive_nanos,
        t2: reply.server_send_nanos,
        t3,
    })
}

/// Claims robot `config.robot` for `config.device_id`; a refusal is an error carrying the reason.
pub async fn claim(
    session: &mate_mesh::Session,
    keys: &Keys,
    config: &GatewayConfig,
) -> Result<v1::ClaimReply, GatewayError> {
    let request = v1::ClaimRequest {
        robot_index: config.robot,
        device_id: config.device_id.clone(),
        operator: config.operator.clone(),
        session: config.session.clone(),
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

/// How many ticks beyond the next one a command answering `tick` aims, given the round trip to
/// the authority. In realtime pacing a command must arrive before its tick is stepped, and one
/// that arrives late is applied late and never releases a safe hold; across a WAN (80 ms round
/// trip = 4 ticks) a command aimed at the next tick always arrives late. So it aims the round trip
/// (rounded to whole ticks) further ahead: 10–30 ms of slack for jitter, and its age when applied
/// stays near one tick plus the round trip's remainder. Lockstep and batch wait for the next
/// tick's command: no lead there, nor on a LAN (a round trip under half a tick).
pub fn lead_ticks(tick: &v1::Tick, round_trip_nanos: i64) -> u64 {
    if tick.mode != v1::TickMode::Realtime as i32 || tick.period_nanos == 0 {
        return 0;
    }
    let round_trip = round_trip_nanos.max(0) as u64;
    (round_trip + tick.period_nanos / 2) / tick.period_nanos
}

/// The target of the next command: `wanted`, except that within one episode targets stay
/// contiguous. A round-trip estimate that wobbles across a rounding edge would otherwise flip the
/// lead between two values, aiming two commands at one tick (one dropped) and none at the next
/// (held); so the lead only grows during an episode, at most once per change of the estimate.
fn next_target(last: &mut Option<(String, u64)>, tick: &v1::Tick, wanted: u64) -> u64 {
    let target = match last {
        Some((episode, previous)) if *episode == tick.episode_id && *previous < wanted + 50 => {
            wanted.max(*previous + 1)
        }
        _ => wanted,
    };
    *last = Some((tick.episode_id.clone(), target));
    target
}

/// Runs the gateway with the scripted operator of its robot's role until `shutdown`.
pub async fn run(
    config: GatewayConfig,
    session: mate_mesh::Session,
    shutdown: Shutdown,
) -> Result<GatewayReport, GatewayError> {
    let keys = Keys::new(&config.session).map_err(MeshError::from)?;
    let timeout = Duration::from_secs_f64(config.connect_timeout_secs);
    mate_mesh::wait_for_alive(&session, &keys, Role::Authority, 1, timeout).await?;
    let mut filter = ClockFilter::new(8);
    for _ in 0..8 {
        filter.add(clock_exchange(&session, &keys).await?);
    }
    let claimed = claim(&session, &keys, &config).await?;
    let scene: v1::SceneDescription = query(
        &session,
        &keys.control_scene(),
        &v1::SceneDescription::default(),
        Duration::from_secs(5),
    )
    .await?;
    let period_secs = 0.02;
    let source = operator::Scripted::new(&claimed.role, config.seed, config.robot, period_secs);
    tracing::info!(robot = config.robot, device = %config.device_id, role = %claimed.role, task = %scene.task, "claimed");
    let report = drive(
        &session,
        &keys,
        &config,
        claimed.claim_token,
        filter,
        Box::new(source),
        shutdown,
    )
    .await;
    let leave = v1::LeaveRequest {
        robot_index: config.robot,
        device_id: config.device_id.clone(),
        claim_token: claimed.claim_token,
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
    report
}

/// The command loop: one command per received tick, clock refreshed every second.
pub async fn drive(
    session: &mate_mesh::Session,
    keys: &Keys,
    config: &GatewayConfig,
    token: u64,
    mut filter: ClockFilter,
    mut source: Box<dyn OperatorSource>,
    shutdown: Shutdown,
) -> Result<GatewayReport, GatewayError> {
    let alive_id = format!("robot{}", config.robot);
    let _alive = mate_mesh::declare_alive(session, keys, Role::Gateway, &alive_id).await?;
    let publisher: Publisher<v1::Command> =
        Publisher::declare(session, keys.robot_cmd(config.robot)).await?;
    let mut ticks = subscribe(session, keys.tick(), 256).await?;
    let mut states = subscribe(session, keys.robot_state(config.robot), 256).await?;
    // Clock refresh runs beside the command loop so that a slow exchange never delays a command.
    let (clock_tx, clock_rx) = tokio::sync::watch::channel(filter.estimate());
    let refresher = {
        let (session, keys, shutdown) = (session.clone(), keys.clone(), shutdown.clone());
        tokio::spawn(async move {
            let mut refresh = tokio::time::interval(Duration::from_secs(1));
            refresh.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
            loop {
                tokio::select! {
                    _ = shutdown.wait() => break,
                    _ = refresh.tick() => match clock_exchange(&session, &keys).await {
                        Ok(sample) => {
                            filter.add(sample);
                            clock_tx.send_replace(filter.estimate());
                        }
                        Err(err) => tracing::debug!(error = %err, "clock exchange failed"),
                    },
                }
            }
        })
    };
    let mut report = GatewayReport::default();
    let mut latest_state: Option<v1::RobotState> = None;
    let mut seq = wall_nanos();
    let mut last_target: Option<(String, u64)> = None;
    loop {
        tokio::select! {
            _ = shutdown.wait() => break,
            Some(sample) = states.rx.recv() => {
                if let Ok(state) = sample.decode::<v1::RobotState>() {
                    latest_state = Some(state);
                }
            }
            Some(sample) = ticks.rx.recv() => {
                let Ok(tick) = sample.decode::<v1::Tick>() else { continue };
                report.ticks_seen += 1;
                // States of a tick are published before the tick itself: take them first.
                while let Ok(s) = states.rx.try_recv() {
                    if let Ok(state) = s.decode::<v1::RobotState>() {
                        latest_state = Some(state);
                    }
                }
                let estimate = *clock_rx.borrow();
                let wanted = tick.seq + 1 + lead_ticks(&tick, estimate.map_or(0, |e| e.delay_nanos));
                let target_tick = next_target(&mut last_target, &tick, wanted);
                let body = source.command(target_tick, latest_state.as_ref().filter(|s| s.tick == tick.seq));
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
                    claim_token: token,
                };
                publisher.put(&command).await?;
                report.commands_sent += 1;
            }
        }
    }
    refresher.abort();
    if let Some(estimate) = *clock_rx.borrow() {
        report.clock_offset_nanos = estimate.offset_nanos;
        report.clock_delay_nanos = estimate.delay_nanos;
    }
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tick(mode: v1::TickMode) -> v1::Tick {
        v1::Tick {
            period_nanos: 20_000_000,
            mode: mode as i32,
            ..Default::default()
        }
    }

    #[test]
    fn commands_lead_by_the_round_trip_only_in_realtime() {
        let realtime = tick(v1::TickMode::Realtime);
        assert_eq!(
            lead_ticks(&realtime, 300_000),
            0,
            "LAN: aim at the next tick"
        );
        assert_eq!(lead_ticks(&realtime, 80_000_000), 4, "80 ms WAN round trip");
        assert_eq!(lead_ticks(&realtime, 70_000_000), 4);
        assert_eq!(lead_ticks(&realtime, 89_000_000), 4);
        assert_eq!(lead_ticks(&realtime, -5), 0);
        assert_eq!(lead_ticks(&tick(v1::TickMode::Lockstep), 80_000_000), 0);
        assert_eq!(lead_ticks(&tick(v1::TickMode::Batch), 80_000_000), 0);
    }

    #[test]
    fn targets_stay_contiguous_when_the_lead_wobbles() {
        let mut last = None;
        let mut t = tick(v1::TickMode::Realtime);
        t.episode_id = "a".into();
        let mut targets = Vec::new();
        for (seq, lead) in [(0, 4), (1, 5), (2, 4), (3, 4), (4, 5), (5, 4)] {
            t.seq = seq;
            targets.push(next_target(&mut last, &t, seq + 1 + lead));
        }
        assert_eq!(targets, vec![5, 7, 8, 9, 10, 11]);
        // A new episode starts over.
        t.episode_id = "b".into();
        t.seq = 0;
        assert_eq!(next_target(&mut last, &t, 1), 1);
    }
}
