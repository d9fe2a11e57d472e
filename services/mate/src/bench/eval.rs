//! `mate bench --eval`: what the policy protocol costs, each figure beside a baseline measured
//! in the same run.
//!
//! - **Round trip** (observation → action → applied): a lockstep episode of open-floor on the
//!   embedded mesh (authority, recorder and robot 0's policy gateway, no camera, on one session
//!   listening on loopback TCP), the policy a trivial client on a second session connected to it
//!   over loopback TCP (where an external policy process sits) answering every observation at
//!   once with the standing posture. Per target tick `m` the figure runs from the gateway
//!   publishing the observation whose `target_tick` is `m` (the wall clock when a subscriber on
//!   the gateway's own session receives it, a local delivery) to the authority applying the
//!   command for `m` (its apply instant: the command's `sent_wall_nanos + clock_offset_nanos`,
//!   the send time on the authority's clock, plus the `command_age_nanos` that the `RobotState`
//!   of tick `m` reports; the authority's clock is this process's clock). Between them: the
//!   observation's hop to the policy (TCP), the answer's hop back (TCP), the gateway's checks,
//!   and the command's hop to the authority (local). Its three parts are printed too: published
//!   → received by the policy (its subscriber callback), received → the answer's put (the
//!   policy task's wake-up on the shared runtime), and the answer's put → applied. The re-ask of a lost observation
//!   (after `PolicyConfig::reask_secs`) would show in p99; the report counts them.
//! - **Raw Zenoh** on the same two sessions with the protocol publishers' QoS (reliable,
//!   blocking, default priority, not express), 512 B payloads, one in flight: one-way put →
//!   subscriber callback, and ping-pong put → subscriber → put → subscriber, the responder
//!   answering from a task as the policy does; the ping-pong is the fair baseline of a
//!   request/answer round trip.
//! - **Lockstep trial throughput**: `mate eval` trials ([`crate::evaluate::run_trial`]) of
//!   bottle-handoff without images, the scripted pilot as the policy, in sim seconds per wall
//!   second over the whole trial (mesh start, episode, stop), against the same task, seeds and
//!   ticks driven by plain scripted gateways (a `mate demo` episode, the same start and stop)
//!   interleaved in the same run.
//!
//! Round-trip figures are medians over `repeats` runs of each run's p50 and p99.

use super::{median, percentile, tempdir};
use crate::evaluate::{PolicyChoice, TrialSetup, robots_of, run_trial};
use crate::inproc::{InProcessMesh, MeshPlan};
use crate::orchestrate::{EpisodeRequest, run_episode};
use anyhow::Context;
use mate_gateway::GatewayConfig;
use mate_gateway::operator::Operator;
use mate_gateway::policy::{PolicyConfig, PolicyCounters};
use mate_keyspace::Keys;
use mate_mesh::{MeshConfig, Publisher, Received, Session, Shutdown, subscribe, wall_nanos};
use mate_proto::v1;
use serde::Serialize;
use std::collections::HashMap;
use std::fmt;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};
use tokio::sync::mpsc;

/// The round trip's task and policy robot.
const ROUND_TRIP_TASK: &str = "open-floor";
const ROUND_TRIP_ROBOT: u32 = 0;
/// The trials' task.
const TRIAL_TASK: &str = "bottle-handoff";
/// Bytes of each raw Zenoh sample (an observation without image is ~250 B, an action ~330 B).
const RAW_PAYLOAD_BYTES: usize = 512;
/// What the round-trip figure measures, as printed.
pub const ROUND_TRIP_DEFINITION: &str = "per target tick m: the gateway publishes the \
observation for m (seen by a subscriber on its own session) -> the authority applies the \
command for m (the command's send time on the authority's clock + the age RobotState(m) \
reports)";

/// `mate bench --eval` settings.
#[derive(Debug, Clone)]
pub struct EvalBenchOptions {
    /// Ticks of the round-trip episode and of each trial.
    pub ticks: u64,
    /// Round-trip runs (medians reported).
    pub repeats: usize,
    /// Trials of each kind (policy, scripted gateways); trial `i` runs seed `1 + i`.
    pub trials: usize,
    /// Samples of each raw Zenoh figure per run.
    pub raw_samples: usize,
}

/// p50 and p99 (µs) of one figure: medians over the runs of each run's percentile.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Percentiles {
    /// p50 (µs).
    pub p50_us: f64,
    /// p99 (µs).
    pub p99_us: f64,
}

impl Percentiles {
    fn of(values: &mut [f64]) -> Self {
        Self {
            p50_us: percentile(values, 0.5),
            p99_us: percentile(values, 0.99),
        }
    }

    fn median_of(runs: &[Self]) -> Self {
        Self {
            p50_us: median(&mut runs.iter().map(|p| p.p50_us).collect::<Vec<_>>()),
            p99_us: median(&mut runs.iter().map(|p| p.p99_us).collect::<Vec<_>>()),
        }
    }
}

/// One lockstep trial or episode and its real-time factor.
#[derive(Debug, Clone, Serialize)]
pub struct TrialFigure {
    /// The world's seed.
    pub seed: u64,
    /// How it ended (`success`, `completed`, …).
    pub outcome: String,
    /// Simulated time (s): last tick × period.
    pub sim_secs: f64,
    /// Wall time of the whole run, mesh start to stop (s).
    pub wall_secs: f64,
    /// `sim_secs / wall_secs`.
    pub x_real_time: f64,
}

/// Every figure of `mate bench --eval`.
#[derive(Debug, Clone, Serialize)]
pub struct EvalBenchReport {
    /// Round-trip runs (medians over them).
    pub repeats: usize,
    /// Ticks of the round-trip episode and of each trial.
    pub ticks: u64,
    /// The round trip's task (the policy drives robot 0, the other robots are unclaimed).
    pub round_trip_task: String,
    /// What the round trip measures.
    pub round_trip_definition: String,
    /// Observation published → command applied (µs).
    pub round_trip: Percentiles,
    /// Observation published → received by the policy, in its subscriber callback (µs).
    pub observation_to_policy: Percentiles,
    /// Received by the policy → its answer put: the policy task's wake-up and answer (µs).
    pub policy_reaction: Percentiles,
    /// The policy's answer put → command applied (µs).
    pub answer_to_applied: Percentiles,
    /// Round-trip samples of the run with the fewest (one per applied target tick; equals
    /// `ticks` when every tick was driven by the policy).
    pub round_trip_samples: usize,
    /// Observations published again because their answer was late, summed over the runs.
    pub reasked: u64,
    /// Ticks/s of the round-trip episodes (start to closed file), median.
    pub round_trip_ticks_per_sec: f64,
    /// Raw Zenoh one-way put → subscriber, 512 B, loopback TCP (µs).
    pub raw_one_way: Percentiles,
    /// Raw Zenoh ping-pong put → subscriber → put → subscriber, 512 B, loopback TCP (µs).
    pub raw_ping_pong: Percentiles,
    /// Raw samples per figure per run.
    pub raw_samples: usize,
    /// Round trip p50 / raw ping-pong p50.
    pub ratio_vs_ping_pong: f64,
    /// Round trip p50 / raw one-way p50.
    pub ratio_vs_one_way: f64,
    /// The trials' task.
    pub trial_task: String,
    /// Lockstep `mate eval` trials, the scripted pilot through the policy protocol, no images.
    pub policy_trials: Vec<TrialFigure>,
    /// The same task, seeds and ticks driven by scripted gateways (`mate demo` episodes).
    pub scripted_trials: Vec<TrialFigure>,
    /// Median real-time factor of the policy trials.
    pub policy_x_real_time: f64,
    /// Median real-time factor of the scripted-gateway episodes.
    pub scripted_x_real_time: f64,
    /// `policy_x_real_time / scripted_x_real_time`.
    pub ratio_policy_vs_scripted: f64,
}

fn line(f: &mut fmt::Formatter<'_>, what: &str, p: &Percentiles) -> fmt::Result {
    writeln!(
        f,
        "  {what:<46} p50 {:>8.1} us   p99 {:>8.1} us",
        p.p50_us, p.p99_us
    )
}

impl fmt::Display for EvalBenchReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "mate bench --eval: medians of {} runs, {} ticks per episode, this machine",
            self.repeats, self.ticks
        )?;
        writeln!(
            f,
            "policy round trip (lockstep {}, robot 0 behind a policy gateway, the policy on a second session over loopback TCP)",
            self.round_trip_task
        )?;
        writeln!(f, "  ({})", self.round_trip_definition)?;
        line(
            f,
            "observation published -> command applied",
            &self.round_trip,
        )?;
        writeln!(
            f,
            "    = {:.1}x raw ping-pong p50, {:.1}x raw one-way p50; {} samples, {} re-asked, {:.0} ticks/s",
            self.ratio_vs_ping_pong,
            self.ratio_vs_one_way,
            self.round_trip_samples,
            self.reasked,
            self.round_trip_ticks_per_sec
        )?;
        line(
            f,
            "  published -> received by the policy",
            &self.observation_to_policy,
        )?;
        line(
            f,
            "  received -> answer put (policy task)",
            &self.policy_reaction,
        )?;
        line(f, "  answer put -> applied", &self.answer_to_applied)?;
        line(
            f,
            &format!("raw zenoh put -> subscriber, {RAW_PAYLOAD_BYTES} B"),
            &self.raw_one_way,
        )?;
        line(
            f,
            &format!("raw zenoh ping-pong, {RAW_PAYLOAD_BYTES} B"),
            &self.raw_ping_pong,
        )?;
        writeln!(
            f,
            "lockstep trials ({}, no images, {} ticks), sim s / wall s, whole run",
            self.trial_task, self.ticks
        )?;
        if self.policy_trials.is_empty() {
            return writeln!(f, "  none run (--trials 0)");
        }
        let trials = |list: &[TrialFigure]| {
            list.iter()
                .map(|t| format!("seed {} {:.2}x ({})", t.seed, t.x_real_time, t.outcome))
                .collect::<Vec<_>>()
                .join(", ")
        };
        writeln!(
            f,
            "  scripted pilot through the policy protocol   {:>6.2}x real time   [{}]",
            self.policy_x_real_time,
            trials(&self.policy_trials)
        )?;
        writeln!(
            f,
            "  scripted gateways (mate demo episode)        {:>6.2}x real time   [{}]",
            self.scripted_x_real_time,
            trials(&self.scripted_trials)
        )?;
        writeln!(
            f,
            "  policy / scripted gateways                   {:>6.2}",
            self.ratio_policy_vs_scripted
        )
    }
}

/// Measurements [`run`] makes for `options` (what `on_step` counts to).
pub fn steps(options: &EvalBenchOptions) -> u64 {
    // Per repeat: raw one-way, raw ping-pong, the round-trip episode; per trial index: the
    // policy trial and the scripted episode.
    3 * options.repeats.max(1) as u64 + 2 * options.trials as u64
}

/// Runs every measurement, calling `on_step(done)` after each (of [`steps`]).
pub async fn run(
    options: &EvalBenchOptions,
    on_step: &(dyn Fn(u64) + Sync),
) -> anyhow::Result<EvalBenchReport> {
    let mut done = 0;
    let mut step = || {
        done += 1;
        on_step(done);
    };
    let (mut one_way, mut ping_pong, mut trips) = (Vec::new(), Vec::new(), Vec::new());
    for _ in 0..options.repeats.max(1) {
        let (a, b) = session_pair().await?;
        one_way.push(raw_one_way(&a, &b, options.raw_samples).await?);
        step();
        ping_pong.push(raw_ping_pong(&a, &b, options.raw_samples).await?);
        step();
        let trip = round_trip(&a, &b, options.ticks).await;
        let _ = a.close().await;
        let _ = b.close().await;
        trips.push(trip?);
        step();
    }
    let (mut policy_trials, mut scripted_trials) = (Vec::new(), Vec::new());
    for i in 0..options.trials {
        let seed = 1 + i as u64;
        policy_trials.push(policy_trial(seed, options.ticks).await?);
        step();
        scripted_trials.push(scripted_episode(seed, options.ticks).await?);
        step();
    }
    let round_trip =
        Percentiles::median_of(&trips.iter().map(|t| t.round_trip).collect::<Vec<_>>());
    let raw_one_way = Percentiles::median_of(&one_way);
    let raw_ping_pong = Percentiles::median_of(&ping_pong);
    let x =
        |list: &[TrialFigure]| median(&mut list.iter().map(|t| t.x_real_time).collect::<Vec<_>>());
    let (policy_x, scripted_x) = (x(&policy_trials), x(&scripted_trials));
    Ok(EvalBenchReport {
        repeats: options.repeats.max(1),
        ticks: options.ticks,
        round_trip_task: ROUND_TRIP_TASK.into(),
        round_trip_definition: ROUND_TRIP_DEFINITION.into(),
        round_trip,
        observation_to_policy: Percentiles::median_of(
            &trips.iter().map(|t| t.to_policy).collect::<Vec<_>>(),
        ),
        policy_reaction: Percentiles::median_of(
            &trips.iter().map(|t| t.reaction).collect::<Vec<_>>(),
        ),
        answer_to_applied: Percentiles::median_of(
            &trips.iter().map(|t| t.to_applied).collect::<Vec<_>>(),
        ),
        round_trip_samples: trips.iter().map(|t| t.samples).min().unwrap_or(0),
        reasked: trips.iter().map(|t| t.reasked).sum(),
        round_trip_ticks_per_sec: median(
            &mut trips.iter().map(|t| t.ticks_per_sec).collect::<Vec<_>>(),
        ),
        raw_one_way,
        raw_ping_pong,
        raw_samples: options.raw_samples,
        ratio_vs_ping_pong: round_trip.p50_us / raw_ping_pong.p50_us,
        ratio_vs_one_way: round_trip.p50_us / raw_one_way.p50_us,
        trial_task: TRIAL_TASK.into(),
        policy_trials,
        scripted_trials,
        policy_x_real_time: policy_x,
        scripted_x_real_time: scripted_x,
        ratio_policy_vs_scripted: policy_x / scripted_x,
    })
}

/// Two sessions of the embedded mesh's kind: `a` listens on loopback TCP, `b` connects to it.
async fn session_pair() -> anyhow::Result<(Session, Session)> {
    let endpoint = crate::inproc::loopback_endpoint()?;
    let a = MeshConfig::loopback(&[&endpoint], &[]).open().await?;
    let b = MeshConfig::loopback(&[], &[&endpoint]).open().await?;
    // Let the link come up.
    tokio::time::sleep(Duration::from_millis(300)).await;
    Ok((a, b))
}

/// A subscription whose callback stamps each sample with the wall clock at its arrival.
struct Stamped {
    rx: mpsc::Receiver<(u64, Received)>,
    _subscriber: zenoh::pubsub::Subscriber<()>,
}

async fn subscribe_stamped(
    session: &Session,
    key: String,
    capacity: usize,
) -> anyhow::Result<Stamped> {
    let (tx, rx) = mpsc::channel(capacity);
    let subscriber = session
        .declare_subscriber(key)
        .callback(move |sample| {
            let at = wall_nanos();
            let item = Received {
                key: sample.key_expr().as_str().to_owned(),
                payload: sample.payload().to_bytes().into_owned(),
                encoding: sample.encoding().clone(),
            };
            // A full channel loses the sample; the figure's sample count shows it.
            let _ = tx.try_send((at, item));
        })
        .await
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    Ok(Stamped {
        rx,
        _subscriber: subscriber,
    })
}

/// A raw publisher with the protocol publishers' QoS (`mate_mesh::Publisher` on the bulk lane).
async fn raw_publisher(
    session: &Session,
    key: String,
) -> anyhow::Result<zenoh::pubsub::Publisher<'static>> {
    session
        .declare_publisher(key)
        .reliability(zenoh::qos::Reliability::Reliable)
        .congestion_control(zenoh::qos::CongestionControl::Block)
        .await
        .map_err(|e| anyhow::anyhow!("{e}"))
}

/// The raw figures' keys: the protocol's own key shapes, in a session of their own.
fn raw_keys() -> anyhow::Result<Keys> {
    Ok(Keys::new("bench-raw")?)
}

fn stamped_payload() -> Vec<u8> {
    let mut payload = vec![0u8; RAW_PAYLOAD_BYTES];
    payload[..8].copy_from_slice(&wall_nanos().to_le_bytes());
    payload
}

fn sent_at(payload: &[u8]) -> u64 {
    let mut sent = [0u8; 8];
    if let Some(bytes) = payload.get(..8) {
        sent.copy_from_slice(bytes);
    }
    u64::from_le_bytes(sent)
}

async fn next_stamped(rx: &mut mpsc::Receiver<(u64, Received)>) -> anyhow::Result<(u64, Received)> {
    tokio::time::timeout(Duration::from_secs(2), rx.recv())
        .await
        .context("a raw sample was lost")?
        .context("the raw subscription closed")
}

/// One-way put (on `a`) → subscriber callback (on `b`), one sample in flight.
async fn raw_one_way(a: &Session, b: &Session, samples: usize) -> anyhow::Result<Percentiles> {
    let keys = raw_keys()?;
    let mut sub = subscribe_stamped(b, keys.policy_observation(1), 4).await?;
    let publisher = raw_publisher(a, keys.policy_observation(1)).await?;
    tokio::time::sleep(Duration::from_millis(200)).await;
    let mut lat = Vec::with_capacity(samples);
    for _ in 0..samples {
        publisher
            .put(stamped_payload())
            .await
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        let (at, received) = next_stamped(&mut sub.rx).await?;
        lat.push(at.saturating_sub(sent_at(&received.payload)) as f64 / 1e3);
    }
    Ok(Percentiles::of(&mut lat))
}

/// Ping-pong: put on `a` → subscriber on `b` → a task there puts it back → subscriber on `a`.
async fn raw_ping_pong(a: &Session, b: &Session, samples: usize) -> anyhow::Result<Percentiles> {
    let keys = raw_keys()?;
    let mut pings = subscribe_stamped(b, keys.policy_observation(0), 4).await?;
    let pong_publisher = raw_publisher(b, keys.policy_action(0)).await?;
    let responder = tokio::spawn(async move {
        while let Some((_, ping)) = pings.rx.recv().await {
            if pong_publisher.put(ping.payload).await.is_err() {
                break;
            }
        }
    });
    let mut pongs = subscribe_stamped(a, keys.policy_action(0), 4).await?;
    let ping_publisher = raw_publisher(a, keys.policy_observation(0)).await?;
    tokio::time::sleep(Duration::from_millis(200)).await;
    let mut lat = Vec::with_capacity(samples);
    let measured = async {
        for _ in 0..samples {
            ping_publisher
                .put(stamped_payload())
                .await
                .map_err(|e| anyhow::anyhow!("{e}"))?;
            let (at, received) = next_stamped(&mut pongs.rx).await?;
            lat.push(at.saturating_sub(sent_at(&received.payload)) as f64 / 1e3);
        }
        anyhow::Ok(())
    }
    .await;
    responder.abort();
    measured?;
    Ok(Percentiles::of(&mut lat))
}

/// One round-trip run's figures.
struct RoundTrip {
    round_trip: Percentiles,
    to_policy: Percentiles,
    reaction: Percentiles,
    to_applied: Percentiles,
    samples: usize,
    reasked: u64,
    ticks_per_sec: f64,
}

/// When the policy received an observation and put its answer (wall ns).
struct Answered {
    target_tick: u64,
    received_at: u64,
    answered_at: u64,
}

/// The standing posture as a 78-D action (the gateway's own hold before a policy answers).
fn standing_action() -> anyhow::Result<Vec<f32>> {
    let model = mate_kinematics::RobotModel::builtin_g1()?;
    let stand = mate_proto::domain::BodyCommand {
        body_target_rad: model.default_body(),
        hand_target_rad: model.default_hands(),
        base_height_m: model.standing_base_height_m(),
        ..mate_proto::domain::BodyCommand::default()
    };
    Ok(mate_proto::layout::action78(&stand)
        .iter()
        .map(|&v| v as f32)
        .collect())
}

/// The trivial policy: every observation answered at once with the standing posture; when
/// each was received and answered goes to `answered`.
async fn stand_policy(
    session: Session,
    keys: Keys,
    robot: u32,
    answered: mpsc::Sender<Answered>,
    shutdown: Shutdown,
) -> anyhow::Result<()> {
    let mut observations = subscribe_stamped(&session, keys.policy_observation(robot), 64).await?;
    let answers =
        Publisher::<v1::PolicyAction>::declare(&session, keys.policy_action(robot)).await?;
    let action = standing_action()?;
    loop {
        let (received_at, received) = tokio::select! {
            _ = shutdown.wait() => return Ok(()),
            Some(r) = observations.rx.recv() => r,
        };
        let Ok(obs) = received.decode::<v1::PolicyObservation>() else {
            continue;
        };
        let answered_at = wall_nanos();
        answers
            .put(&v1::PolicyAction {
                episode_id: obs.episode_id,
                robot_index: robot,
                observation_seq: obs.seq,
                start_tick: obs.target_tick,
                steps: 1,
                action: action.clone(),
            })
            .await?;
        let _ = answered.try_send(Answered {
            target_tick: obs.target_tick,
            received_at,
            answered_at,
        });
    }
}

/// One lockstep episode of [`ROUND_TRIP_TASK`] with robot 0 behind a policy gateway on `a` and
/// the trivial policy on `b`.
async fn round_trip(a: &Session, b: &Session, ticks: u64) -> anyhow::Result<RoundTrip> {
    const SESSION: &str = "bench-eval";
    let keys = Keys::new(SESSION)?;
    let robot = ROUND_TRIP_ROBOT;
    // Every tick's samples wait in these until the episode is over.
    let capacity = 2 * ticks as usize + 256;
    let mut published = subscribe_stamped(a, keys.policy_observation(robot), capacity).await?;
    let mut commands = subscribe(a, keys.robot_cmd(robot), capacity).await?;
    let mut states = subscribe(a, keys.robot_state(robot), capacity).await?;
    let shutdown = Shutdown::new();
    let (answered_tx, mut answered_rx) = mpsc::channel(capacity);
    let client = tokio::spawn(stand_policy(
        b.clone(),
        keys.clone(),
        robot,
        answered_tx,
        shutdown.clone(),
    ));
    let out = tempdir()?;
    let plan = MeshPlan {
        session: SESSION.into(),
        task: ROUND_TRIP_TASK.into(),
        out_dir: Some(out.clone()),
        gateways: vec![],
        seed: 1,
        renderers: 0,
        eais: false,
    };
    let mesh = InProcessMesh::start(a, &plan);
    let counters = Arc::new(PolicyCounters::default());
    let gateway = tokio::spawn(mate_gateway::run(
        GatewayConfig {
            session: SESSION.into(),
            robot,
            device_id: format!("policy-{robot}"),
            seed: 1,
            ..GatewayConfig::default()
        },
        Operator::Policy(
            PolicyConfig {
                camera: None,
                ..PolicyConfig::default()
            },
            counters.clone(),
        ),
        a.clone(),
        shutdown.clone(),
    ));
    let request = EpisodeRequest {
        task: String::new(),
        seed: 1,
        ticks,
        mode: v1::TickMode::Lockstep,
        gateways: 1,
        wait_manifest: false,
        tags: Vec::new(),
    };
    let result = run_episode(a, &keys, &request).await;
    shutdown.trigger();
    let gateway = gateway.await;
    let client = client.await;
    let stopped = mesh.stop().await;
    let _ = std::fs::remove_dir_all(&out);
    let result = result.context("the round-trip episode")?;
    gateway
        .context("the policy gateway panicked")?
        .context("the policy gateway")?;
    client
        .context("the policy panicked")?
        .context("the policy")?;
    stopped?;

    // Observation published, by target tick (the first publication: a re-ask repeats it).
    let mut published_at: HashMap<u64, u64> = HashMap::new();
    while let Ok((at, received)) = published.rx.try_recv() {
        if let Ok(obs) = received.decode::<v1::PolicyObservation>() {
            published_at.entry(obs.target_tick).or_insert(at);
        }
    }
    let mut answered: HashMap<u64, Answered> = HashMap::new();
    while let Ok(answer) = answered_rx.try_recv() {
        answered.entry(answer.target_tick).or_insert(answer);
    }
    // Each command's send time on the authority's clock, by seq.
    let mut sent_authority_nanos: HashMap<u64, i128> = HashMap::new();
    while let Ok(received) = commands.rx.try_recv() {
        if let Ok(cmd) = received.decode::<v1::Command>() {
            sent_authority_nanos
                .entry(cmd.seq)
                .or_insert(i128::from(cmd.sent_wall_nanos) + i128::from(cmd.clock_offset_nanos));
        }
    }
    let (mut trip, mut to_policy, mut reaction, mut to_applied) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    while let Ok(received) = states.rx.try_recv() {
        let Ok(state) = received.decode::<v1::RobotState>() else {
            continue;
        };
        let fresh = state.command_status == v1::CommandStatus::Fresh as i32;
        let (Some(sent), Some(&published), Some(answer)) = (
            sent_authority_nanos.get(&state.applied_command_seq),
            published_at.get(&state.tick),
            answered.get(&state.tick),
        ) else {
            continue;
        };
        if !fresh || state.tick == 0 || state.tick > ticks {
            continue;
        }
        let applied = sent + i128::from(state.command_age_nanos);
        let us = |from: u64, to: i128| (to - i128::from(from)) as f64 / 1e3;
        trip.push(us(published, applied));
        to_policy.push(us(published, i128::from(answer.received_at)));
        reaction.push(us(answer.received_at, i128::from(answer.answered_at)));
        to_applied.push(us(answer.answered_at, applied));
    }
    anyhow::ensure!(
        !trip.is_empty(),
        "no tick of the round-trip episode was driven by the policy ({} observations, {} answers accepted)",
        counters.observations.load(Ordering::Relaxed),
        counters.accepted.load(Ordering::Relaxed)
    );
    Ok(RoundTrip {
        samples: trip.len(),
        round_trip: Percentiles::of(&mut trip),
        to_policy: Percentiles::of(&mut to_policy),
        reaction: Percentiles::of(&mut reaction),
        to_applied: Percentiles::of(&mut to_applied),
        reasked: counters.reasked.load(Ordering::Relaxed),
        ticks_per_sec: result.ended.last_tick as f64 / result.wall.as_secs_f64(),
    })
}

fn figure(seed: u64, outcome: &str, sim_secs: f64, wall: Duration) -> TrialFigure {
    let wall_secs = wall.as_secs_f64();
    TrialFigure {
        seed,
        outcome: outcome.to_owned(),
        sim_secs,
        wall_secs,
        x_real_time: sim_secs / wall_secs,
    }
}

/// One `mate eval` trial of [`TRIAL_TASK`]: the scripted pilot through the policy protocol, no
/// images, lockstep.
async fn policy_trial(seed: u64, ticks: u64) -> anyhow::Result<TrialFigure> {
    let (robot, role, partners, _) = robots_of(TRIAL_TASK, None)?;
    let out = tempdir()?;
    let setup = TrialSetup {
        task: TRIAL_TASK.into(),
        robot,
        role,
        partners,
        ticks,
        policy: PolicyChoice::Scripted,
        policy_config: PolicyConfig {
            camera: None,
            ..PolicyConfig::default()
        },
        out: out.clone(),
        partner_replay: Default::default(),
    };
    let trial = mate_eval::Trial {
        index: 0,
        seed,
        partner: None,
        start_tick: None,
    };
    let began = Instant::now();
    let result = run_trial(&setup, &trial).await;
    let wall = began.elapsed();
    let _ = std::fs::remove_dir_all(&out);
    let result = result?;
    Ok(figure(seed, &result.outcome, result.sim_secs, wall))
}

/// The same task, seed and ticks as a `mate demo` episode: every robot behind a scripted
/// gateway, on a mesh started and stopped as a trial's is.
async fn scripted_episode(seed: u64, ticks: u64) -> anyhow::Result<TrialFigure> {
    const SESSION: &str = "bench-demo";
    let robots = mate_scene::load_scene(TRIAL_TASK)?.robots.len();
    let out = tempdir()?;
    let began = Instant::now();
    let endpoint = crate::inproc::loopback_endpoint()?;
    let session = MeshConfig::loopback(&[&endpoint], &[]).open().await?;
    let plan = MeshPlan {
        session: SESSION.into(),
        task: TRIAL_TASK.into(),
        out_dir: Some(out.clone()),
        gateways: (0..robots as u32).collect(),
        seed,
        renderers: 0,
        eais: false,
    };
    let mesh = InProcessMesh::start(&session, &plan);
    let request = EpisodeRequest {
        task: String::new(),
        seed,
        ticks,
        mode: v1::TickMode::Lockstep,
        gateways: robots,
        wait_manifest: false,
        tags: Vec::new(),
    };
    let result = run_episode(&session, &Keys::new(SESSION)?, &request).await;
    let stopped = mesh.stop().await;
    let _ = session.close().await;
    let wall = began.elapsed();
    let _ = std::fs::remove_dir_all(&out);
    let result = result?;
    stopped?;
    let sim_secs = result.ended.last_tick as f64 * result.started.period_nanos as f64 / 1e9;
    Ok(figure(
        seed,
        mate_proto::domain::outcome_name(result.ended.outcome),
        sim_secs,
        wall,
    ))
}
