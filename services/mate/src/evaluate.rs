//! `mate eval`'s trials on the embedded mesh: per trial a fresh in-process mesh (authority,
//! recorder, renderer), the evaluated robot behind a policy gateway (the policy protocol,
//! `mate_gateway::policy`), the partner scripted or replaying a recorded episode's commands, and
//! the policy itself: one of the built-in clients below, or an external program (a Python
//! `mate-policy`) started per trial with the mesh's endpoint.
//!
//! A stage-conditioned trial (`Trial::start_tick`) replays its partner episode for every robot,
//! the evaluated one included, up to the stage's entry tick, then hands the evaluated robot to
//! the policy; the trial checks that its world at that tick is the recording's, byte for byte.
//!
//! Built-in policies, each a real client of the protocol over Zenoh:
//! - `zero`: every action all zeros (the lower bound);
//! - `hold`: hold the current posture at the standing height;
//! - `scripted`: the task's scripted pilot answering observations (the harness's upper bound: it
//!   must succeed as often as `mate demo` does on the same seeds). It reads the robot's full
//!   state and the world state, privileged information no learned policy gets.

use crate::inproc::{InProcessMesh, MeshPlan};
use crate::orchestrate::{EpisodeRequest, EpisodeResult, run_episode};
use anyhow::Context;
use mate_eval::{Trial, TrialResult};
use mate_gateway::GatewayConfig;
use mate_gateway::operator::{Claimed, Operator, OperatorSource};
use mate_gateway::policy::{PolicyConfig, PolicyCounters, PolicySource};
use mate_gateway::replay::Replay;
use mate_keyspace::Keys;
use mate_mesh::{MeshConfig, Publisher, Shutdown, subscribe};
use mate_proto::domain::BodyCommand;
use mate_proto::v1;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Duration;

/// The policy evaluated.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum PolicyChoice {
    /// All-zero actions.
    Zero,
    /// Hold the current posture.
    Hold,
    /// The task's scripted pilot over the protocol.
    Scripted,
    /// An external program; `{endpoint}`, `{session}` and `{robot}` in its arguments are
    /// replaced by the mesh's TCP endpoint, the session id and the evaluated robot.
    Command(Vec<String>),
}

impl PolicyChoice {
    /// `zero`, `hold`, `scripted`, or `cmd:<program> <args…>`.
    pub fn parse(text: &str) -> anyhow::Result<Self> {
        Ok(match text {
            "zero" => Self::Zero,
            "hold" => Self::Hold,
            "scripted" => Self::Scripted,
            _ => match text.strip_prefix("cmd:") {
                Some(cmd) if !cmd.trim().is_empty() => {
                    Self::Command(cmd.split_whitespace().map(str::to_owned).collect())
                }
                _ => anyhow::bail!(
                    "unknown policy `{text}`: use zero, hold, scripted, or cmd:<program> <args> (e.g. cmd:mate-policy my_policy.py:Policy --robot {{robot}} --session {{session}} --connect {{endpoint}})"
                ),
            },
        })
    }

    /// A short name for reports.
    pub fn name(&self) -> String {
        match self {
            Self::Zero => "zero".into(),
            Self::Hold => "hold".into(),
            Self::Scripted => "scripted".into(),
            Self::Command(args) => args.first().cloned().unwrap_or_default(),
        }
    }
}

/// What every trial shares.
#[derive(Debug, Clone)]
pub struct TrialSetup {
    /// Task (scene).
    pub task: String,
    /// The evaluated robot.
    pub robot: u32,
    /// Its role.
    pub role: String,
    /// The partner robots (scripted, or replaying the trial's partner episode).
    pub partners: Vec<u32>,
    /// Ticks per trial.
    pub ticks: u64,
    /// The policy.
    pub policy: PolicyChoice,
    /// How the gateway serves it.
    pub policy_config: PolicyConfig,
    /// Where the trials' recordings go.
    pub out: PathBuf,
    /// How a recorded partner is replayed.
    pub partner_replay: PartnerReplay,
}

/// How a partner robot follows its recorded episode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum, serde::Serialize)]
pub enum PartnerReplay {
    /// Its recorded commands, through the physics (closed loop: it reacts to nothing, but the
    /// world answers its motions).
    #[default]
    Commands,
    /// Its recorded states imposed tick by tick (`Command.imposed_state`): it moves exactly as
    /// recorded, whatever the evaluated robot does.
    Kinematic,
}

const SESSION: &str = "eval";
/// How much longer than the policy timeout the authority waits for a lockstep tick's commands.
const AUTHORITY_WAIT_MARGIN_SECS: f64 = 2.0;

/// Runs one trial and says what happened.
pub async fn run_trial(setup: &TrialSetup, trial: &Trial) -> anyhow::Result<TrialResult> {
    // A replayed partner acted in the world of its recording's seed: the trial runs that world.
    let mut trial = trial.clone();
    if let Some(partner) = &trial.partner {
        trial.seed = recorded_seed(partner)?;
    }
    let trial = &trial;
    let endpoint = crate::inproc::loopback_endpoint()?;
    let session = MeshConfig::loopback(&[&endpoint], &[]).open().await?;
    let keys = Keys::new(SESSION)?;
    // Partners replaying an episode get their own gateways; scripted ones come with the mesh.
    let scripted_partners = if trial.partner.is_some() {
        Vec::new()
    } else {
        setup.partners.clone()
    };
    let plan = MeshPlan {
        session: SESSION.into(),
        task: setup.task.clone(),
        out_dir: Some(setup.out.clone()),
        gateways: scripted_partners,
        seed: trial.seed,
        renderers: usize::from(setup.policy_config.camera.is_some()),
        eais: false,
    };
    // In lockstep the world waits for the policy: the authority's wait for a tick's commands
    // outlasts the gateway's wait for the policy's answer, so a slow policy (a model loading, a
    // CPU inference) is waited for, and a silent one ends the trial as "policy timeout" (the
    // gateway's stop) instead of ticking on without it.
    let mesh = InProcessMesh::start_with(&session, &plan, |authority| {
        authority.lockstep_timeout_secs =
            setup.policy_config.timeout_secs + AUTHORITY_WAIT_MARGIN_SECS;
    });
    let shutdown = Shutdown::new();
    let mut gateways = Vec::new();
    if let Some(partner_file) = &trial.partner {
        for &robot in &setup.partners {
            let config = GatewayConfig {
                session: SESSION.into(),
                robot,
                device_id: format!("replay-{robot}"),
                seed: trial.seed,
                ..GatewayConfig::default()
            };
            let operator = match setup.partner_replay {
                PartnerReplay::Commands => Operator::Replay(partner_file.clone()),
                PartnerReplay::Kinematic => Operator::Kinematic(partner_file.clone()),
            };
            gateways.push(tokio::spawn(mate_gateway::run(
                config,
                operator,
                session.clone(),
                shutdown.clone(),
            )));
        }
    }
    let counters = Arc::new(PolicyCounters::default());
    let operator = match (trial.start_tick, &trial.partner) {
        (Some(handover_tick), Some(recording)) => {
            handover_operator(setup, &session, &keys, recording, handover_tick, &counters).await?
        }
        (Some(_), None) => anyhow::bail!("a stage-conditioned trial needs a partner episode"),
        (None, _) => Operator::Policy(setup.policy_config.clone(), counters.clone()),
    };
    gateways.push(tokio::spawn(mate_gateway::run(
        GatewayConfig {
            session: SESSION.into(),
            robot: setup.robot,
            device_id: format!("policy-{}", setup.robot),
            seed: trial.seed,
            ..GatewayConfig::default()
        },
        operator,
        session.clone(),
        shutdown.clone(),
    )));
    let mut child = None;
    let client = match &setup.policy {
        PolicyChoice::Command(args) => {
            child = Some(spawn_policy(args, &endpoint, setup.robot)?);
            None
        }
        builtin => Some(tokio::spawn(log_error(builtin_client(
            session.clone(),
            keys.clone(),
            setup.robot,
            builtin.clone(),
            trial.seed,
            trial.partner.clone().zip(trial.start_tick),
            shutdown.clone(),
        )))),
    };
    let mut events = subscribe(&session, keys.world_events(), 4096).await?;
    let request = EpisodeRequest {
        task: String::new(),
        seed: trial.seed,
        ticks: setup.ticks,
        mode: v1::TickMode::Lockstep,
        gateways: 1 + setup.partners.len(),
        wait_manifest: false,
        tags: evaluation_tags(setup, trial),
    };
    let result = run_episode(&session, &keys, &request).await;
    shutdown.trigger();
    for g in gateways {
        match g.await {
            Ok(Ok(_)) => {}
            Ok(Err(e)) => {
                tracing::warn!(error = %mate_mesh::error_chain(&e), "a trial gateway failed")
            }
            Err(e) => tracing::warn!(error = %e, "a trial gateway panicked"),
        }
    }
    if let Some(client) = client {
        client.abort();
    }
    if let Some(mut child) = child {
        let _ = child.kill();
        let _ = child.wait();
    }
    mesh.stop().await?;
    let _ = session.close().await;
    let result = result.with_context(|| format!("trial {} (seed {})", trial.index, trial.seed))?;
    let handover_tick = trial.start_tick.unwrap_or(0);
    let mut stages = Vec::new();
    while let Ok(received) = events.rx.try_recv() {
        if let Ok(event) = received.decode::<v1::Event>()
            && event.episode_id == result.started.episode_id
            && event.tick > handover_tick
            && let Some(v1::event::Kind::Stage(stage)) = event.kind
            && stage.role == setup.role
        {
            stages.push(stage.name);
        }
    }
    let handover_identical = match (trial.start_tick, &trial.partner) {
        (Some(tick), Some(recording)) => Some(same_world_at(
            recording,
            &setup
                .out
                .join(format!("{}.mcap", result.started.episode_id)),
            tick,
        )?),
        _ => None,
    };
    tracing::info!(
        trial = trial.index,
        observations = counters.observations.load(Ordering::Relaxed),
        rejected = counters.rejected(),
        timeouts = counters.timeouts.load(Ordering::Relaxed),
        "trial done"
    );
    let mut trial_result = to_trial_result(trial, &result, stages);
    trial_result.handover_identical = handover_identical;
    Ok(trial_result)
}

/// What a trial's manifest is tagged with: `evaluation`, the policy, the evaluated role, the
/// trial's number, and for stage-conditioned trials the start tick.
fn evaluation_tags(setup: &TrialSetup, trial: &Trial) -> Vec<String> {
    let label = |text: &str| -> String {
        let name: String = text
            .rsplit('/')
            .next()
            .unwrap_or_default()
            .chars()
            .map(|c| {
                if c.is_ascii_alphanumeric() || "-_.".contains(c) {
                    c
                } else {
                    '-'
                }
            })
            .take(48)
            .collect();
        if name.is_empty() {
            "unnamed".into()
        } else {
            name
        }
    };
    let mut tags = vec![
        "evaluation".to_owned(),
        format!("eval-policy={}", label(&setup.policy.name())),
        format!("eval-role={}", label(&setup.role)),
        format!("eval-trial={}", trial.index),
    ];
    if let Some(tick) = trial.start_tick {
        tags.push(format!("eval-start-tick={tick}"));
    }
    tags
}

/// The evaluated robot of a stage-conditioned trial: its own recorded commands up to
/// `handover_tick`, the policy after (declared now, so its first observation is the state of
/// the handover tick).
async fn handover_operator(
    setup: &TrialSetup,
    session: &mate_mesh::Session,
    keys: &Keys,
    recording: &Path,
    handover_tick: u64,
    counters: &Arc<PolicyCounters>,
) -> anyhow::Result<Operator> {
    let replay = Replay::from_file(recording, setup.robot)?;
    let scene: v1::SceneDescription = mate_mesh::query(
        session,
        &keys.control_scene(),
        &v1::SceneDescription::default(),
        Duration::from_secs(10),
    )
    .await
    .context("the trial's authority did not describe its scene")?;
    let policy = PolicySource::declare(
        session,
        keys,
        setup.robot,
        &scene,
        &setup.role,
        setup.policy_config.clone(),
        counters.clone(),
    )
    .await?;
    let handover = Handover {
        replay,
        policy,
        handover_tick,
    };
    Ok(Operator::Build(Box::new(move |_| Ok(Box::new(handover)))))
}

/// Replays a robot's recorded commands for target ticks up to `handover_tick`, then asks the
/// policy.
struct Handover {
    replay: Replay,
    policy: PolicySource,
    handover_tick: u64,
}

impl OperatorSource for Handover {
    fn command(&mut self, target_tick: u64, state: Option<&v1::RobotState>) -> BodyCommand {
        if target_tick <= self.handover_tick {
            self.replay.command(target_tick, state)
        } else {
            self.policy.command(target_tick, state)
        }
    }

    fn prepare<'a>(
        &'a mut self,
        target_tick: u64,
        state: Option<&'a v1::RobotState>,
        tick: &'a v1::Tick,
    ) -> Option<mate_gateway::operator::Preparing<'a>> {
        if target_tick <= self.handover_tick {
            None
        } else {
            self.policy.prepare(target_tick, state, tick)
        }
    }
}

/// The recorded messages of schema `schema` in the episode file `path`, raw (a file cut short
/// is read up to where it is readable).
fn recorded(path: &Path, schema: &str) -> anyhow::Result<Vec<Vec<u8>>> {
    let bytes = mate_gateway::replay::read_episode(path)?;
    let mut messages = Vec::new();
    mate_gateway::replay::for_each_message(&bytes, schema, |data| messages.push(data.to_vec()))
        .with_context(|| format!("{} is not an MCAP file", path.display()))?;
    Ok(messages)
}

/// The ticks at which `role`'s stages were first reached in the episode file `path`.
pub fn recorded_stage_ticks(path: &Path, role: &str) -> anyhow::Result<BTreeMap<String, u64>> {
    let mut ticks = BTreeMap::new();
    for data in recorded(path, "mate.v1.Event")? {
        if let Ok(event) = mate_codec::decode_untagged::<v1::Event>(&data)
            && let Some(v1::event::Kind::Stage(stage)) = event.kind
            && stage.role == role
        {
            ticks.entry(stage.name).or_insert(event.tick);
        }
    }
    Ok(ticks)
}

/// The recorded world state of `tick` in `path`, as its bytes.
fn world_state_at(path: &Path, tick: u64) -> anyhow::Result<Option<Vec<u8>>> {
    Ok(recorded(path, "mate.v1.WorldState")?
        .into_iter()
        .find(|data| {
            mate_codec::decode_untagged::<v1::WorldState>(data).is_ok_and(|w| w.tick == tick)
        }))
}

/// Whether both files recorded the same world state at `tick`, byte for byte.
fn same_world_at(recording: &Path, trial: &Path, tick: u64) -> anyhow::Result<bool> {
    let original = world_state_at(recording, tick)?
        .with_context(|| format!("{} has no world state of tick {tick}", recording.display()))?;
    Ok(world_state_at(trial, tick)?.is_some_and(|w| w == original))
}

/// The partner episodes of `files` that can start a trial of `stage` of `role`, each with its
/// entry tick ([`mate_scene::StageEntry`]); episodes that never reached what the entry needs
/// are left out.
pub fn stage_starts(
    task: &str,
    role: &str,
    stage: &str,
    files: &[PathBuf],
) -> anyhow::Result<Vec<(PathBuf, u64)>> {
    let scene = mate_scene::load_scene(task)?;
    let declared = scene
        .stages
        .iter()
        .find(|s| s.name == stage && s.role.as_deref() == Some(role))
        .with_context(|| {
            format!(
                "role `{role}` of {task} has no stage `{stage}`: its stages are {}",
                scene
                    .stages
                    .iter()
                    .filter(|s| s.role.as_deref() == Some(role))
                    .map(|s| s.name.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            )
        })?;
    let entry = declared.entry.as_ref().with_context(|| {
        format!("stage `{stage}` of {task} declares no entry: it is evaluated over the full horizon only")
    })?;
    let mut starts = Vec::new();
    for file in files {
        let ticks = recorded_stage_ticks(file, role)?;
        match entry.tick(
            stage,
            |s| ticks.get(s).copied(),
            mate_proto::DEFAULT_PERIOD_SECS,
        ) {
            Some(tick) => starts.push((file.clone(), tick)),
            None => {
                tracing::warn!(file = %file.display(), stage, "the episode never reached the stage's entry; not used")
            }
        }
    }
    Ok(starts)
}

/// The seed of a recorded episode (its manifest's `seed`).
fn recorded_seed(path: &Path) -> anyhow::Result<u64> {
    let inspection = mate_recorder::inspect::inspect(path)
        .with_context(|| format!("partner episode {}", path.display()))?;
    inspection
        .metadata
        .get("mate.episode")
        .and_then(|m| m.get("seed"))
        .and_then(|s| s.parse().ok())
        .with_context(|| {
            format!(
                "partner episode {} has no seed in its manifest",
                path.display()
            )
        })
}

fn to_trial_result(trial: &Trial, result: &EpisodeResult, stages: Vec<String>) -> TrialResult {
    TrialResult {
        trial: trial.clone(),
        outcome: mate_proto::domain::outcome_name(result.ended.outcome).into(),
        reason: result.ended.reason.clone(),
        stages_reached: stages,
        sim_secs: result
            .ended
            .last_tick
            .saturating_sub(trial.start_tick.unwrap_or(0)) as f64
            * result.started.period_nanos as f64
            / 1e9,
        episode: result.started.episode_id.clone(),
        handover_identical: None,
    }
}

fn spawn_policy(
    args: &[String],
    endpoint: &str,
    robot: u32,
) -> anyhow::Result<std::process::Child> {
    let args: Vec<String> = args
        .iter()
        .map(|a| {
            a.replace("{endpoint}", endpoint)
                .replace("{session}", SESSION)
                .replace("{robot}", &robot.to_string())
        })
        .collect();
    let (program, rest) = args.split_first().context("an empty policy command")?;
    std::process::Command::new(program)
        .args(rest)
        .spawn()
        .with_context(|| format!("cannot start the policy `{}`", args.join(" ")))
}

/// Runs the built-in policy client, logging why it stopped if it failed (the trial then ends
/// as a policy timeout, which the report shows).
async fn log_error(client: impl std::future::Future<Output = anyhow::Result<()>>) {
    if let Err(e) = client.await {
        tracing::error!(error = format!("{e:#}"), "the built-in policy stopped");
    }
}

/// A built-in policy answering robot `robot`'s observations until `shutdown`.
async fn builtin_client(
    session: mate_mesh::Session,
    keys: Keys,
    robot: u32,
    policy: PolicyChoice,
    seed: u64,
    handover: Option<(PathBuf, u64)>,
    shutdown: Shutdown,
) -> anyhow::Result<()> {
    let mut observations = subscribe(&session, keys.policy_observation(robot), 64).await?;
    let answers =
        Publisher::<v1::PolicyAction>::declare(&session, keys.policy_action(robot)).await?;
    // The scripted pilot reads the robot's full state and the world state beside each
    // observation: subscribed now, so those of the first observation's tick are not missed.
    let mut feeds = match policy {
        PolicyChoice::Scripted => Some(WorldFeeds::subscribe(&session, &keys, robot).await?),
        _ => None,
    };
    // Built at the first observation: the authority (whose scene the pilot needs) is up by then.
    let mut pilot: Option<ScriptedPolicy> = None;
    loop {
        let received = tokio::select! {
            _ = shutdown.wait() => return Ok(()),
            Some(r) = observations.rx.recv() => r,
        };
        let Ok(obs) = received.decode::<v1::PolicyObservation>() else {
            continue;
        };
        if let Some(feeds) = feeds.take() {
            let mut scripted = ScriptedPolicy::new(&session, &keys, robot, seed, feeds).await?;
            if let Some((recording, tick)) = &handover {
                scripted.catch_up(recording, robot, *tick)?;
            }
            pilot = Some(scripted);
        }
        let action: Vec<f32> = match (&policy, pilot.as_mut()) {
            (PolicyChoice::Zero, _) => vec![0.0; mate_proto::layout::ACTION_DIM],
            (PolicyChoice::Scripted, Some(p)) => p.act(&obs).await,
            _ => hold(&obs),
        };
        answers
            .put(&v1::PolicyAction {
                episode_id: obs.episode_id.clone(),
                robot_index: robot,
                observation_seq: obs.seq,
                start_tick: obs.target_tick,
                steps: 1,
                action,
            })
            .await?;
    }
}

/// Holds every joint where the observation says it is, at the standing height.
fn hold(obs: &v1::PolicyObservation) -> Vec<f32> {
    use mate_proto::layout::*;
    let mut a = vec![0.0f32; ACTION_DIM];
    if obs.state.len() == STATE_DIM {
        a[MOTION_BODY_TARGET].copy_from_slice(&obs.state[STATE_BODY]);
        a[ACTION_LEFT_HAND.start..ACTION_RIGHT_HAND.end]
            .copy_from_slice(&obs.state[STATE_LEFT_HAND.start..STATE_RIGHT_HAND.end]);
    }
    a[MOTION_BASE_HEIGHT] = mate_kinematics::RobotModel::builtin_g1()
        .map_or(0.778, |m| m.standing_base_height_m()) as f32;
    a
}

/// The robot's full state and the world state, as the authority publishes them each tick.
struct WorldFeeds {
    states: mate_mesh::Subscription,
    worlds: mate_mesh::Subscription,
}

impl WorldFeeds {
    async fn subscribe(
        session: &mate_mesh::Session,
        keys: &Keys,
        robot: u32,
    ) -> anyhow::Result<Self> {
        Ok(Self {
            states: subscribe(session, keys.robot_state(robot), 256).await?,
            worlds: subscribe(session, keys.world_state(), 256).await?,
        })
    }
}

/// The task's scripted pilot answering observations, with the robot's full state and the
/// world state it reads beside them.
struct ScriptedPolicy {
    source: Box<dyn OperatorSource>,
    states: mate_mesh::Subscription,
    worlds: mate_mesh::Subscription,
    state: Option<v1::RobotState>,
    world: Option<v1::WorldState>,
}

impl ScriptedPolicy {
    async fn new(
        session: &mate_mesh::Session,
        keys: &Keys,
        robot: u32,
        seed: u64,
        feeds: WorldFeeds,
    ) -> anyhow::Result<Self> {
        let scene: v1::SceneDescription = mate_mesh::query(
            session,
            &keys.control_scene(),
            &v1::SceneDescription::default(),
            Duration::from_secs(10),
        )
        .await?;
        let role = scene.roles.get(robot as usize).cloned().unwrap_or_default();
        let source = (crate::operators::scripted())(&Claimed {
            scene: &scene,
            role: &role,
            robot,
            seed,
            period_secs: mate_proto::DEFAULT_PERIOD_SECS,
        })
        .map_err(anyhow::Error::msg)?;
        Ok(Self {
            source,
            states: feeds.states,
            worlds: feeds.worlds,
            state: None,
            world: None,
        })
    }

    /// Plays the recording's ticks before `handover_tick` through the pilot, as its gateway
    /// did when the recording was made (the world and robot state of tick t, then the command
    /// for t + 1), so that a stage-conditioned trial's pilot goes on from where the recorded
    /// one was. Says how many of its commands differ from the recording's: none when the
    /// recording was made by this pilot with this seed.
    fn catch_up(&mut self, recording: &Path, robot: u32, handover_tick: u64) -> anyhow::Result<()> {
        let decoded = |schema: &str| recorded(recording, schema);
        let states: BTreeMap<u64, v1::RobotState> = decoded("mate.v1.RobotState")?
            .iter()
            .filter_map(|d| mate_codec::decode_untagged::<v1::RobotState>(d).ok())
            .filter(|s| s.robot_index == robot)
            .map(|s| (s.tick, s))
            .collect();
        let worlds: BTreeMap<u64, v1::WorldState> = decoded("mate.v1.WorldState")?
            .iter()
            .filter_map(|d| mate_codec::decode_untagged::<v1::WorldState>(d).ok())
            .map(|w| (w.tick, w))
            .collect();
        let commands: BTreeMap<u64, BodyCommand> = decoded("mate.v1.Command")?
            .iter()
            .filter_map(|d| mate_codec::decode_untagged::<v1::Command>(d).ok())
            .filter(|c| c.robot_index == robot)
            .filter_map(|c| Some((c.target_tick, BodyCommand::try_from(c.body.as_ref()?).ok()?)))
            .collect();
        let (mut played, mut differing) = (0u64, 0u64);
        for tick in 0..handover_tick {
            let (Some(state), Some(world)) = (states.get(&tick), worlds.get(&tick)) else {
                continue;
            };
            self.source.observe_world(world);
            let command = self.source.command(tick + 1, Some(state));
            played += 1;
            if commands.get(&(tick + 1)).is_some_and(|c| *c != command) {
                differing += 1;
            }
        }
        // The handover tick's own state and world are the recording's (the trial checks its
        // world byte for byte): the first observation is answered from them without waiting.
        self.state = states.get(&handover_tick).cloned();
        self.world = worlds.get(&handover_tick).cloned();
        if differing > 0 {
            tracing::warn!(
                played,
                differing,
                "the scripted policy's commands before the handover differ from the recording's (was it recorded with another pilot seed?)"
            );
        } else {
            tracing::info!(played, "the scripted policy caught up with the recording");
        }
        Ok(())
    }

    /// The pilot's command for the observation's target tick, from the state and world of the
    /// observation's tick (waited for, briefly: they were published before the tick).
    async fn act(&mut self, obs: &v1::PolicyObservation) -> Vec<f32> {
        let deadline = tokio::time::Instant::now() + Duration::from_secs(2);
        while self.state.as_ref().is_none_or(|s| s.tick < obs.tick)
            || self.world.as_ref().is_none_or(|w| w.tick < obs.tick)
        {
            let got = tokio::time::timeout_at(deadline, async {
                tokio::select! {
                    Some(s) = self.states.rx.recv() => {
                        if let Ok(s) = s.decode::<v1::RobotState>() { self.state = Some(s); }
                    }
                    Some(w) = self.worlds.rx.recv() => {
                        if let Ok(w) = w.decode::<v1::WorldState>() { self.world = Some(w); }
                    }
                }
            })
            .await;
            if got.is_err() {
                break;
            }
        }
        if let Some(world) = &self.world {
            self.source.observe_world(world);
        }
        let cmd = self.source.command(obs.target_tick, self.state.as_ref());
        mate_proto::layout::action78(&cmd)
            .iter()
            .map(|&v| v as f32)
            .collect()
    }
}

/// The trial's partner robots and the evaluated robot of `task`: the robot playing `role`
/// (default `focal`), the others partners.
pub fn robots_of(
    task: &str,
    role: Option<&str>,
) -> anyhow::Result<(u32, String, Vec<u32>, Vec<String>)> {
    let scene = mate_scene::load_scene(task)?;
    let role = role.unwrap_or("focal");
    let robot = scene
        .robots
        .iter()
        .position(|r| r.role == role)
        .with_context(|| {
            format!(
                "task {task} has no role `{role}`: its roles are {}",
                scene.roles().join(", ")
            )
        })?;
    let stages = scene.robots[robot]
        .stages
        .iter()
        .map(|s| s.name.clone())
        .collect();
    let partners = (0..scene.robots.len() as u32)
        .filter(|&r| r as usize != robot)
        .collect();
    Ok((robot as u32, role.to_owned(), partners, stages))
}

/// The default folder of a trial's recordings.
pub fn trials_dir(out: &Path) -> PathBuf {
    out.join("trials")
}
