//! The policy protocol's gateway side: a learned policy drives the gateway's robot over Zenoh.
//!
//! Per tick the gateway must answer, it publishes a [`v1::PolicyObservation`] (the 46-D state of
//! the tick, the robot's newest egocentric camera frame, the instruction) on
//! `robot/{r}/policy/obs` and takes a [`v1::PolicyAction`] back on `robot/{r}/policy/action`: one
//! 78-D action, or a chunk of consecutive actions of which it executes the first
//! [`PolicyConfig::execution_horizon`] steps before it asks again (as ACT and Diffusion Policy
//! run). In lockstep and batch the world waits for the policy: the gateway awaits the answer up
//! to [`PolicyConfig::timeout_secs`], and a policy that stays silent ends the episode ("policy
//! timeout", through the authority's `control/episode`). In realtime nothing waits: a late answer
//! is used for the ticks it still covers, and the robot holds its last command meanwhile, like
//! any late operator.
//!
//! A chunk that is wrong in any way — its length, a NaN, a value far out of range, another
//! episode, an observation never sent, ticks already past — is rejected whole, counted in
//! [`PolicyCounters`], and never reaches the world. Small overshoots of the robot's limits are
//! not errors: the world clamps every command to the limits, whoever sent it.

use crate::operator::{OperatorSource, Preparing};
use mate_keyspace::Keys;
use mate_mesh::{Latest, Publisher, Subscription};
use mate_proto::domain::BodyCommand;
use mate_proto::layout::{self, ACTION_DIM};
use mate_proto::v1;
use std::collections::VecDeque;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

/// The most steps one chunk may hold (ACT's default chunk is 100; 10 s at 50 Hz is plenty).
pub const MAX_CHUNK_STEPS: u32 = 500;
/// Answers queued before the gateway reads them; more are dropped and counted by the
/// subscription.
const ACTION_QUEUE: usize = 16;
/// How far past a joint limit a target may be before it is rejected rather than clamped (rad).
const JOINT_SLACK_RAD: f64 = 0.5;

/// How the gateway serves a policy.
#[derive(Debug, Clone, PartialEq)]
pub struct PolicyConfig {
    /// Longest wait for the answer to one observation in lockstep and batch (s); past it the
    /// episode is stopped as "policy timeout".
    pub timeout_secs: f64,
    /// Steps of a chunk executed before the gateway asks again (≥ 1; a chunk shorter than this
    /// is executed whole).
    pub execution_horizon: u32,
    /// The camera whose newest frame each observation carries (`None`: observations carry no
    /// image, for state-based policies).
    pub camera: Option<String>,
    /// While waiting (lockstep, batch), the observation is published again this often (s): a
    /// policy that joined late, restarted, or whose answer was rejected is asked again.
    pub reask_secs: f64,
}

impl Default for PolicyConfig {
    fn default() -> Self {
        Self {
            timeout_secs: 10.0,
            execution_horizon: 8,
            camera: Some("head_stereo".into()),
            reask_secs: 0.5,
        }
    }
}

/// What the policy did, for reports and tests (shared with the gateway's caller).
#[derive(Debug, Default)]
pub struct PolicyCounters {
    /// Observations published.
    pub observations: AtomicU64,
    /// Observations published again while waiting for their answer.
    pub reasked: AtomicU64,
    /// Answers accepted.
    pub accepted: AtomicU64,
    /// Steps of accepted answers executed.
    pub steps_applied: AtomicU64,
    /// Ticks answered by holding the last command (no step of the policy's for them).
    pub held_ticks: AtomicU64,
    /// Answers rejected: not one 78-D action per step, or too many steps.
    pub rejected_shape: AtomicU64,
    /// Answers rejected: a NaN or infinite value.
    pub rejected_non_finite: AtomicU64,
    /// Answers rejected: a value far outside the robot's limits.
    pub rejected_out_of_range: AtomicU64,
    /// Answers rejected: another episode or robot, an observation never sent, or ticks that
    /// have all passed.
    pub rejected_stale: AtomicU64,
    /// Answers that are not a `mate.v1.PolicyAction` at all.
    pub rejected_undecodable: AtomicU64,
    /// Observations the policy did not answer in time (lockstep and batch).
    pub timeouts: AtomicU64,
}

impl PolicyCounters {
    /// All rejected answers.
    pub fn rejected(&self) -> u64 {
        [
            &self.rejected_shape,
            &self.rejected_non_finite,
            &self.rejected_out_of_range,
            &self.rejected_stale,
            &self.rejected_undecodable,
        ]
        .iter()
        .map(|c| c.load(Ordering::Relaxed))
        .sum()
    }
}

/// Why an answer was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Refusal {
    /// Length or steps wrong.
    Shape,
    /// A NaN or infinity.
    NonFinite,
    /// Far outside the limits.
    OutOfRange,
    /// Another episode or robot, an unknown observation, or nothing left to execute.
    Stale,
}

/// The robot's limits an answer is checked against.
#[derive(Debug, Clone)]
pub struct ActionLimits {
    body_lower_rad: [f64; mate_proto::BODY_JOINTS],
    body_upper_rad: [f64; mate_proto::BODY_JOINTS],
    body_speed_radps: [f64; mate_proto::BODY_JOINTS],
    hand_lower_rad: [f64; mate_proto::HAND_JOINTS],
    hand_upper_rad: [f64; mate_proto::HAND_JOINTS],
}

impl ActionLimits {
    /// The limits of the robot file's model.
    pub fn of(model: &mate_kinematics::RobotModel) -> Self {
        let hand = |i: usize| model.hand_joint(i);
        Self {
            body_lower_rad: model.body_lower_rad(),
            body_upper_rad: model.body_upper_rad(),
            body_speed_radps: model.body_velocity_rad_per_sec(),
            hand_lower_rad: std::array::from_fn(|i| hand(i).map_or(-1.0, |j| j.lower_rad)),
            hand_upper_rad: std::array::from_fn(|i| hand(i).map_or(1.0, |j| j.upper_rad)),
        }
    }

    /// One 78-D step as a command, or why not: every value finite, none far outside the
    /// robot's limits (base speeds within 3 m/s and 6 rad/s, the pelvis height within 0–1.5 m,
    /// torso tilts within 1 rad, joint targets within their limits ± [`JOINT_SLACK_RAD`], joint
    /// speeds within twice their rated speed).
    pub fn check(&self, step: &[f32]) -> Result<BodyCommand, Refusal> {
        let values: [f64; ACTION_DIM] = std::array::from_fn(|i| f64::from(step[i]));
        let cmd = layout::command_from_action78(&values).map_err(|_| Refusal::NonFinite)?;
        let within = |v: f64, lo: f64, hi: f64| (lo..=hi).contains(&v);
        let base_ok = within(cmd.base_vx_mps, -3.0, 3.0)
            && within(cmd.base_vy_mps, -3.0, 3.0)
            && within(cmd.base_yaw_rate_radps, -6.0, 6.0)
            && within(cmd.base_height_m, 0.0, 1.5)
            && within(cmd.torso_roll_rad, -1.0, 1.0)
            && within(cmd.torso_pitch_rad, -1.0, 1.0);
        let body_ok = (0..mate_proto::BODY_JOINTS).all(|j| {
            within(
                cmd.body_target_rad[j],
                self.body_lower_rad[j] - JOINT_SLACK_RAD,
                self.body_upper_rad[j] + JOINT_SLACK_RAD,
            ) && cmd.body_velocity_radps[j].abs() <= 2.0 * self.body_speed_radps[j]
        });
        let hands_ok = (0..mate_proto::HAND_JOINTS).all(|j| {
            within(
                cmd.hand_target_rad[j],
                self.hand_lower_rad[j] - JOINT_SLACK_RAD,
                self.hand_upper_rad[j] + JOINT_SLACK_RAD,
            )
        });
        if base_ok && body_ok && hands_ok {
            Ok(cmd)
        } else {
            Err(Refusal::OutOfRange)
        }
    }
}

/// The robot's side of the policy protocol, as an [`OperatorSource`].
pub struct PolicySource {
    config: PolicyConfig,
    robot: u32,
    task: String,
    role: String,
    instruction: String,
    limits: ActionLimits,
    observations: Publisher<v1::PolicyObservation>,
    actions: Subscription,
    camera: Option<Latest>,
    session: mate_mesh::Session,
    keys: Keys,
    counters: Arc<PolicyCounters>,
    /// The episode being driven ("" before the first tick).
    episode_id: String,
    /// Observations sent in this episode (the next one's seq).
    sent: u64,
    /// The newest observation sent, if any (asked again while waiting).
    asked: Option<v1::PolicyObservation>,
    /// Steps to execute, by target tick, in tick order.
    plan: VecDeque<(u64, BodyCommand)>,
    /// The command held when the policy has no step for a tick.
    last: BodyCommand,
    /// Whether this episode was already stopped for a timeout.
    stopped: bool,
}

impl PolicySource {
    /// Declares the protocol's publisher and subscriptions for robot `robot`, playing `role`
    /// in `scene`; `counters` is shared with the caller.
    pub async fn declare(
        session: &mate_mesh::Session,
        keys: &Keys,
        robot: u32,
        scene: &v1::SceneDescription,
        role: &str,
        config: PolicyConfig,
        counters: Arc<PolicyCounters>,
    ) -> Result<Self, crate::GatewayError> {
        let model = mate_kinematics::RobotModel::builtin_g1()
            .map_err(crate::retarget::RetargetError::from)?;
        let instruction = mate_scene::Scene::from_toml_str(
            &scene.scene_toml,
            std::path::Path::new(&format!("{}.toml", scene.task)),
        )
        .ok()
        .and_then(|s| s.robots.get(robot as usize).map(|r| r.instruction.clone()))
        .unwrap_or_default();
        let camera = match &config.camera {
            Some(name) => Some(
                mate_mesh::subscribe_latest(
                    session,
                    keys.camera(robot, name)
                        .map_err(mate_mesh::MeshError::from)?,
                )
                .await?,
            ),
            None => None,
        };
        let last = BodyCommand {
            body_target_rad: model.default_body(),
            hand_target_rad: model.default_hands(),
            base_height_m: model.standing_base_height_m(),
            ..BodyCommand::default()
        };
        Ok(Self {
            limits: ActionLimits::of(&model),
            observations: Publisher::declare(session, keys.policy_observation(robot)).await?,
            actions: mate_mesh::subscribe(session, keys.policy_action(robot), ACTION_QUEUE).await?,
            camera,
            session: session.clone(),
            keys: keys.clone(),
            robot,
            task: scene.task.clone(),
            role: role.to_owned(),
            instruction,
            config,
            counters,
            episode_id: String::new(),
            sent: 0,
            asked: None,
            plan: VecDeque::new(),
            last,
            stopped: false,
        })
    }

    /// Checks an answer and, if it is good, makes its steps (up to the execution horizon, from
    /// `next_tick` on) the plan.
    fn accept(&mut self, answer: &v1::PolicyAction, next_tick: u64) -> Result<(), Refusal> {
        if answer.episode_id != self.episode_id
            || answer.robot_index != self.robot
            || answer.observation_seq >= self.sent
        {
            return Err(Refusal::Stale);
        }
        if answer.steps == 0
            || answer.steps > MAX_CHUNK_STEPS
            || answer.action.len() != answer.steps as usize * ACTION_DIM
        {
            return Err(Refusal::Shape);
        }
        let steps: Vec<BodyCommand> = answer
            .action
            .chunks_exact(ACTION_DIM)
            .map(|step| self.limits.check(step))
            .collect::<Result<_, _>>()?;
        let horizon = u64::from(self.config.execution_horizon.max(1));
        let end_tick = answer
            .start_tick
            .saturating_add(u64::from(answer.steps).min(horizon));
        if end_tick <= next_tick {
            return Err(Refusal::Stale);
        }
        self.plan = steps
            .into_iter()
            .enumerate()
            .map(|(i, cmd)| (answer.start_tick + i as u64, cmd))
            .filter(|(t, _)| *t >= next_tick && *t < end_tick)
            .collect();
        Ok(())
    }

    /// Reads every queued answer.
    fn drain(&mut self, next_tick: u64) {
        while let Ok(received) = self.actions.rx.try_recv() {
            self.take(&received, next_tick);
        }
    }

    fn take(&mut self, received: &mate_mesh::Received, next_tick: u64) -> bool {
        let Ok(answer) = received.decode::<v1::PolicyAction>() else {
            self.counters
                .rejected_undecodable
                .fetch_add(1, Ordering::Relaxed);
            return false;
        };
        match self.accept(&answer, next_tick) {
            Ok(()) => {
                self.counters.accepted.fetch_add(1, Ordering::Relaxed);
                true
            }
            Err(refusal) => {
                let counter = match refusal {
                    Refusal::Shape => &self.counters.rejected_shape,
                    Refusal::NonFinite => &self.counters.rejected_non_finite,
                    Refusal::OutOfRange => &self.counters.rejected_out_of_range,
                    Refusal::Stale => &self.counters.rejected_stale,
                };
                counter.fetch_add(1, Ordering::Relaxed);
                tracing::debug!(robot = self.robot, ?refusal, "policy answer rejected");
                false
            }
        }
    }

    fn covers(&self, target_tick: u64) -> bool {
        self.plan.iter().any(|(t, _)| *t == target_tick)
    }

    fn observation(&self, target_tick: u64, state: &v1::RobotState) -> v1::PolicyObservation {
        let state46 = layout::state46_of(state).unwrap_or([0.0; layout::STATE_DIM]);
        let image = self
            .camera
            .as_ref()
            .and_then(|c| {
                c.rx.borrow()
                    .as_ref()
                    .map(|r| r.decode::<v1::CameraFrame>())
            })
            .and_then(Result::ok);
        v1::PolicyObservation {
            episode_id: self.episode_id.clone(),
            robot_index: self.robot,
            tick: state.tick,
            target_tick,
            instruction: self.instruction.clone(),
            role: self.role.clone(),
            task: self.task.clone(),
            state: state46.iter().map(|&v| v as f32).collect(),
            image,
            seq: self.sent,
        }
    }

    async fn stop_episode(&mut self, target_tick: u64) {
        if self.stopped {
            return;
        }
        self.stopped = true;
        let reason = format!(
            "policy timeout: robot {}'s policy gave no action for tick {target_tick} within {} s",
            self.robot, self.config.timeout_secs
        );
        tracing::warn!(robot = self.robot, %reason, "stopping the episode");
        let request = v1::EpisodeControl {
            action: Some(v1::episode_control::Action::Stop(v1::EpisodeStop {
                reason,
            })),
        };
        let asked: Result<v1::EpisodeControlReply, _> = mate_mesh::query(
            &self.session,
            &self.keys.control_episode(),
            &request,
            Duration::from_secs(5),
        )
        .await;
        if let Err(err) = asked {
            tracing::warn!(error = %err, "the authority did not take the stop");
        }
    }

    async fn ask(&mut self, target_tick: u64, state: Option<&v1::RobotState>, wait: bool) {
        self.drain(target_tick);
        if self.covers(target_tick) || self.stopped {
            return;
        }
        let Some(state) = state else {
            return;
        };
        // One observation per target tick: a realtime gateway asked again for a tick it already
        // asked about waits for that answer.
        if self
            .asked
            .as_ref()
            .is_none_or(|o| o.target_tick != target_tick)
        {
            let observation = self.observation(target_tick, state);
            if let Err(err) = self.observations.put(&observation).await {
                tracing::warn!(error = %err, "cannot publish the observation");
                return;
            }
            self.sent += 1;
            self.asked = Some(observation);
            self.counters.observations.fetch_add(1, Ordering::Relaxed);
        }
        if !wait {
            return;
        }
        let now = tokio::time::Instant::now();
        let deadline = now + Duration::from_secs_f64(self.config.timeout_secs.max(0.0));
        let reask = Duration::from_secs_f64(self.config.reask_secs.max(0.01));
        let mut next_ask = now + reask;
        loop {
            match tokio::time::timeout_at(deadline.min(next_ask), self.actions.rx.recv()).await {
                Ok(Some(received)) => {
                    if self.take(&received, target_tick) && self.covers(target_tick) {
                        return;
                    }
                }
                Ok(None) => return,
                Err(_) if tokio::time::Instant::now() >= deadline => {
                    self.counters.timeouts.fetch_add(1, Ordering::Relaxed);
                    self.stop_episode(target_tick).await;
                    return;
                }
                Err(_) => {
                    next_ask += reask;
                    if let Some(observation) = &self.asked {
                        if let Err(err) = self.observations.put(observation).await {
                            tracing::warn!(error = %err, "cannot publish the observation again");
                        }
                        self.counters.reasked.fetch_add(1, Ordering::Relaxed);
                    }
                }
            }
        }
    }
}

impl OperatorSource for PolicySource {
    fn command(&mut self, target_tick: u64, _state: Option<&v1::RobotState>) -> BodyCommand {
        while self.plan.front().is_some_and(|(t, _)| *t < target_tick) {
            self.plan.pop_front();
        }
        match self.plan.front() {
            Some((t, cmd)) if *t == target_tick => {
                self.last = cmd.clone();
                self.plan.pop_front();
                self.counters.steps_applied.fetch_add(1, Ordering::Relaxed);
            }
            _ => {
                self.counters.held_ticks.fetch_add(1, Ordering::Relaxed);
            }
        }
        self.last.clone()
    }

    fn prepare<'a>(
        &'a mut self,
        target_tick: u64,
        state: Option<&'a v1::RobotState>,
        tick: &'a v1::Tick,
    ) -> Option<Preparing<'a>> {
        if tick.episode_id != self.episode_id {
            // A new episode: nothing of the last one's plan or questions carries over (the policy
            // sees the new episode id and resets itself).
            self.episode_id = tick.episode_id.clone();
            self.sent = 0;
            self.asked = None;
            self.plan.clear();
            self.stopped = false;
        }
        let wait = tick.mode != v1::TickMode::Realtime as i32;
        Some(Box::pin(self.ask(target_tick, state, wait)))
    }
}

#[cfg(test)]
#[path = "policy_tests.rs"]
mod tests;
