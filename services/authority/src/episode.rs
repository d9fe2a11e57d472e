//! The tick loop: episodes, pacing, and publication of everything the world does.
//!
//! Per tick: select each robot's command ([`Inbox::select`]), apply it (or hold), step the
//! world, impose the states that fresh commands carried (kinematic replay:
//! docs/decisions/0040-kinematic-state-replay.md), publish.
//!
//! Commands come in on one bounded queue per robot ([`COMMAND_QUEUE_DEPTH`]), so a flood on one
//! robot's key fills only that robot's queue (the rest is dropped and counted by the
//! subscription), and the loop takes them round robin, [`COMMAND_BURST`] per robot at a time:
//! however much one gateway sends, every other robot's commands are taken within one round.

use crate::collection::CollectionClock;
use crate::control::{ControlRequest, Shared};
use crate::inbox::{Inbox, Offered, history_copy};
use crate::names::{check_name, check_start};
use crate::{AuthorityConfig, AuthorityError, mode_of};
use mate_keyspace::{Key, Keys};
use mate_mesh::{Publisher, Received, Shutdown, Subscription, subscribe, wall_nanos};
use mate_proto::v1;
use mate_world::World;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::task::Poll;
use std::time::Duration;
use tokio::sync::mpsc;
use tokio::time::Instant;

/// Depth of each robot's command queue: 3 lanes at 50 Hz over a 1 s stall of the loop, and room.
pub(crate) const COMMAND_QUEUE_DEPTH: usize = 512;

/// Commands taken from one robot's queue before the next robot's turn.
pub(crate) const COMMAND_BURST: usize = 16;

struct Running {
    episode_id: String,
    /// The world's seed, published in every tick.
    seed: u64,
    mode: v1::TickMode,
    planned_ticks: u64,
    tick: u64,
    started: Instant,
    /// `started` on the authority's wall clock (UNIX ns): where realtime slots are counted from.
    started_wall_nanos: u64,
    /// Where this attempt's reset is counted from (`collection`), UNIX ns.
    reset_from_wall_nanos: u64,
    stop: Option<(v1::EpisodeOutcome, String)>,
}

impl Running {
    /// The realtime slot of `tick` on the authority's wall clock (UNIX ns): a fixed grid from
    /// the episode's start, `Tick::slot_wall_nanos`.
    fn slot_wall_nanos(&self, tick: u64, period_nanos: u64) -> u64 {
        self.started_wall_nanos
            .saturating_add(tick.saturating_mul(period_nanos))
    }
}

/// What one robot's command did at one tick, as its state reports it.
struct Applied {
    status: v1::CommandStatus,
    seq: u64,
    age_nanos: i64,
    lead_nanos: i64,
    /// The state of this tick was imposed (kinematic replay).
    imposed: bool,
}

pub(crate) struct Ticker {
    config: AuthorityConfig,
    world: Box<dyn World>,
    task: String,
    shared: Arc<Shared>,
    control_rx: mpsc::Receiver<ControlRequest>,
    /// One command queue per robot of the world, in robot order.
    commands: Vec<Subscription>,
    /// The robot whose queue is looked at first next time (round robin).
    next_queue: usize,
    inbox: Inbox,
    tick_pub: Publisher<v1::Tick>,
    world_pub: Publisher<v1::WorldState>,
    event_pub: Publisher<v1::Event>,
    robot_pubs: Vec<Publisher<v1::RobotState>>,
    episode: Option<Running>,
    episode_counter: u64,
    collection: CollectionClock,
}

impl Ticker {
    pub async fn declare(
        session: &mate_mesh::Session,
        keys: &Keys,
        config: &AuthorityConfig,
        world: Box<dyn World>,
        shared: Arc<Shared>,
        control_rx: mpsc::Receiver<ControlRequest>,
    ) -> Result<Self, AuthorityError> {
        let mut robot_pubs = Vec::new();
        let mut commands = Vec::new();
        for r in 0..world.robot_count() as u32 {
            commands.push(subscribe(session, keys.robot_cmd(r), COMMAND_QUEUE_DEPTH).await?);
            robot_pubs.push(
                Publisher::declare(session, keys.robot_state(r))
                    .await?
                    .with_history(shared.history.clone()),
            );
        }
        let stale_limit_ticks = (config.stale_limit_secs / config.period_secs).floor() as u64;
        let history = shared.history.clone();
        Ok(Self {
            task: config.task.clone(),
            config: config.clone(),
            inbox: Inbox::new(world.robot_count(), stale_limit_ticks),
            world,
            shared,
            control_rx,
            commands,
            next_queue: 0,
            tick_pub: Publisher::declare(session, keys.tick())
                .await?
                .with_history(history.clone()),
            world_pub: Publisher::declare(session, keys.world_state())
                .await?
                .with_history(history.clone()),
            event_pub: Publisher::declare(session, keys.world_events())
                .await?
                .with_history(history.clone()),
            robot_pubs,
            episode: None,
            episode_counter: 0,
            collection: CollectionClock::default(),
        })
    }

    /// Ticks episodes and serves control requests until `shutdown`, beating `health` on every
    /// turn (each tick, each request, and at least every [`mate_mesh::health::BEAT_EVERY`]).
    pub async fn run(
        &mut self,
        shutdown: Shutdown,
        health: mate_mesh::health::Health,
    ) -> Result<(), AuthorityError> {
        loop {
            health.beat();
            if self.episode.is_some() {
                self.tick_once(&shutdown).await?;
                continue;
            }
            tokio::select! {
                _ = shutdown.wait() => return Ok(()),
                _ = tokio::time::sleep(mate_mesh::health::BEAT_EVERY) => {}
                Some(request) = self.control_rx.recv() => self.on_control(request).await?,
                Some(sample) = next_command(&mut self.commands, self.next_queue) => {
                    self.offer(sample);
                    self.drain_commands();
                }
            }
        }
    }

    /// Takes what waits in the robots' queues, round robin, [`COMMAND_BURST`] per robot per
    /// round, until they are empty or each robot had a queue's depth: a queue refilled as fast
    /// as it is read cannot hold the loop here.
    fn drain_commands(&mut self) {
        let queues = self.commands.len();
        if queues == 0 {
            return;
        }
        for _ in 0..COMMAND_QUEUE_DEPTH.div_ceil(COMMAND_BURST) {
            let mut took = false;
            for i in 0..queues {
                let r = (self.next_queue + i) % queues;
                for _ in 0..COMMAND_BURST {
                    let Ok(sample) = self.commands[r].rx.try_recv() else {
                        break;
                    };
                    took = true;
                    self.offer(sample);
                }
            }
            self.next_queue = (self.next_queue + 1) % queues;
            if !took {
                return;
            }
        }
    }

    fn offer(&mut self, sample: Received) {
        let next_tick = self.episode.as_ref().map_or(1, |e| e.tick + 1);
        let key_robot = match mate_keyspace::parse(&sample.key) {
            Ok(parsed) => match parsed.key {
                Key::RobotCmd(r) => Some(r),
                _ => None,
            },
            Err(_) => None,
        };
        let decoded = sample.decode::<v1::Command>().ok();
        let mut claims = self.shared.claims();
        let offered = self.inbox.offer_at(
            key_robot,
            decoded.as_ref(),
            &claims,
            next_tick,
            wall_nanos() as i64,
        );
        if let (Ok(_), Some(robot)) = (offered, key_robot) {
            // A command of the claim is a sign of its gateway.
            claims.renew(robot, std::time::Instant::now());
        }
        drop(claims);
        match offered {
            // Accepted commands join the history so a recorder can repair them like states:
            // re-encoded from what validated, without padding or claim token.
            Ok(Offered::Accepted) if self.episode.is_some() => {
                if let Some(copy) = decoded.as_ref().and_then(history_copy) {
                    let schema = "mate.v1.Command";
                    let payload = mate_codec::encode(&copy);
                    let tick = mate_codec::tick_of(schema, &payload).unwrap_or(0);
                    self.shared
                        .history
                        .record(&sample.key, schema, &payload, tick);
                }
            }
            Ok(_) => {}
            Err(why) => {
                tracing::debug!(key = %sample.key, reason = why.label(), "command rejected")
            }
        }
    }

    async fn on_control(
        &mut self,
        (request, answer): ControlRequest,
    ) -> Result<(), AuthorityError> {
        use v1::episode_control::Action;
        let reply = match request.action {
            Some(Action::Start(start)) => match self.start(start).await {
                Ok(id) => v1::EpisodeControlReply {
                    ok: true,
                    episode_id: id,
                    reason: String::new(),
                },
                Err(reason) => v1::EpisodeControlReply {
                    ok: false,
                    reason,
                    episode_id: String::new(),
                },
            },
            Some(Action::Stop(stop)) => match &mut self.episode {
                Some(ep) => {
                    let reason = if stop.reason.is_empty() {
                        "stopped on request".to_owned()
                    } else {
                        stop.reason
                    };
                    ep.stop = Some((v1::EpisodeOutcome::Stopped, reason));
                    v1::EpisodeControlReply {
                        ok: true,
                        episode_id: ep.episode_id.clone(),
                        reason: String::new(),
                    }
                }
                None => v1::EpisodeControlReply {
                    ok: false,
                    reason: "no episode is running".into(),
                    episode_id: String::new(),
                },
            },
            Some(Action::Reset(reset)) => {
                if self.episode.is_some() {
                    v1::EpisodeControlReply {
                        ok: false,
                        reason: "an episode is running: stop it first".into(),
                        episode_id: String::new(),
                    }
                } else {
                    self.world.reset(reset.seed);
                    v1::EpisodeControlReply {
                        ok: true,
                        reason: String::new(),
                        episode_id: String::new(),
                    }
                }
            }
            None => v1::EpisodeControlReply {
                ok: false,
                reason: "empty EpisodeControl".into(),
                episode_id: String::new(),
            },
        };
        // The asker may have timed out; nothing to do then.
        let _ = answer.send(reply);
        Ok(())
    }

    async fn start(&mut self, start: v1::EpisodeStart) -> Result<String, String> {
        if let Some(ep) = &self.episode {
            return Err(format!("episode {} is running", ep.episode_id));
        }
        let reset_from_wall_nanos = self.collection.reset_from(wall_nanos());
        // The configured task may be a path (the operator's own file); one asked for over the
        // network is a name under `sim-scenes/`, never a path; the ticks are bounded.
        check_start(&start, &self.task)?;
        let task = if start.task.is_empty() || start.task == self.task {
            self.task.clone()
        } else {
            start.task.clone()
        };
        if task != self.task {
            let world = mate_world::open_world(&task, start.seed)
                .map_err(|e| mate_mesh::error_chain(&e))?;
            if world.robot_count() != self.world.robot_count() {
                return Err(format!(
                    "task {task} has {} robots; this authority was started with {} (restart it with --task {task})",
                    world.robot_count(),
                    self.world.robot_count()
                ));
            }
            self.world = world;
            self.task = task.clone();
            self.shared.set_scene(self.world.scene());
        }
        self.world.reset(start.seed);
        self.episode_counter += 1;
        let episode_id = if start.episode_id.is_empty() {
            // Named after the scene, not the task (a configured task may be a path), and only
            // of the characters a name may hold.
            let scene: String = self
                .world
                .scene()
                .scene
                .name
                .chars()
                .take(24)
                .map(|c| {
                    if c.is_ascii_alphanumeric() || c == '_' {
                        c
                    } else {
                        '-'
                    }
                })
                .collect();
            let made = format!(
                "{scene}-s{}-{}-{}",
                start.seed,
                wall_nanos() / 1_000_000,
                self.episode_counter
            );
            check_name("episode id", &made).map_err(|e| e.to_string())?;
            made
        } else {
            start.episode_id.clone()
        };
        let planned_ticks = if start.ticks > 0 {
            start.ticks
        } else {
            (self.world.scene().scene.duration_secs / self.config.period_secs).ceil() as u64
        };
        let mode = mode_of(start.mode);
        self.inbox.start_episode();
        let robots = {
            let claims = self.shared.claims();
            let roles = self.world.scene().roles();
            (0..self.world.robot_count() as u32)
                .map(|r| v1::RobotAssignment {
                    robot_index: r,
                    device_id: claims
                        .get(r)
                        .map(|c| c.device_id.clone())
                        .unwrap_or_default(),
                    role: roles.get(r as usize).cloned().unwrap_or_default(),
                })
                .collect()
        };
        let started = v1::EpisodeStarted {
            episode_id: episode_id.clone(),
            task: task.clone(),
            seed: start.seed,
            mode: mode as i32,
            period_nanos: self.shared.period_nanos,
            planned_ticks,
            robots,
            scene_sha256: mate_scene::scene_sha256(self.world.scene()),
            start_wall_nanos: wall_nanos(),
            tags: start.tags.clone(),
        };
        self.episode = Some(Running {
            episode_id: episode_id.clone(),
            seed: start.seed,
            mode,
            planned_ticks,
            tick: 0,
            started: Instant::now(),
            started_wall_nanos: wall_nanos(),
            reset_from_wall_nanos,
            stop: None,
        });
        tracing::info!(episode = %episode_id, ?mode, planned_ticks, "episode started");
        self.shared.history.begin(started.clone());
        if let Err(err) = self
            .publish_event(0, v1::event::Kind::EpisodeStarted(started))
            .await
        {
            return Err(format!("cannot publish the start event: {err}"));
        }
        if let Err(err) = self.publish_tick(0, &[]).await {
            return Err(format!("cannot publish tick 0: {err}"));
        }
        Ok(episode_id)
    }

    /// One step: gather commands for the next tick, apply, step, publish; ends the episode when
    /// its planned ticks are done or a stop was asked for.
    async fn tick_once(&mut self, shutdown: &Shutdown) -> Result<(), AuthorityError> {
        let Some(ep) = self.episode.as_ref() else {
            return Ok(());
        };
        let next = ep.tick + 1;
        let (mode, started) = (ep.mode, ep.started);
        let period = self.config.period();
        let deadline = match mode {
            v1::TickMode::Realtime => started + period.mul_f64(next as f64),
            v1::TickMode::Batch => Instant::now(),
            _ => Instant::now() + Duration::from_secs_f64(self.config.lockstep_timeout_secs),
        };
        loop {
            self.drain_commands();
            if self.episode.as_ref().is_some_and(|e| e.stop.is_some()) {
                break;
            }
            let ready = match mode {
                v1::TickMode::Batch => true,
                v1::TickMode::Lockstep => {
                    let claims = self.shared.claims();
                    claims.robots().all(|r| self.inbox.ready_for(r, next))
                }
                _ => false,
            };
            if ready {
                break;
            }
            tokio::select! {
                biased;
                _ = shutdown.wait() => {
                    if let Some(ep) = &mut self.episode {
                        ep.stop = Some((v1::EpisodeOutcome::Stopped, "authority shutting down".into()));
                    }
                    break;
                }
                Some(sample) = next_command(&mut self.commands, self.next_queue) => self.offer(sample),
                Some(request) = self.control_rx.recv() => self.on_control(request).await?,
                _ = tokio::time::sleep_until(deadline) => break,
            }
        }
        if let Some((outcome, reason)) = self.episode.as_mut().and_then(|e| e.stop.take()) {
            return self.end(outcome, reason).await;
        }
        let mut events = Vec::new();
        let now = wall_nanos();
        let mut statuses = Vec::with_capacity(self.world.robot_count());
        // States to impose once the world has stepped to `next` (kinematic replay).
        let mut imposed = Vec::new();
        for r in 0..self.world.robot_count() as u32 {
            let claim = self.shared.claims().get(r).map(|c| c.token);
            // A claim that ended or changed since its commands came takes them with it.
            self.inbox.bind(r, claim);
            let selection = self.inbox.select(r, next, claim.is_some());
            let mut age_nanos = 0;
            // How early the applied command arrived before its target's slot.
            let lead_nanos = match (mode, selection.arrival, self.episode.as_ref()) {
                (v1::TickMode::Realtime, Some((target, arrived)), Some(ep)) if arrived > 0 => {
                    ep.slot_wall_nanos(target, self.shared.period_nanos) as i64 - arrived
                }
                _ => 0,
            };
            match (&selection.command, selection.status) {
                (Some(command), _) => {
                    // Clamp counts are visible in the applied command recorded with the state.
                    let _clamped = self.world.apply(r as usize, command)?;
                    if let Some(sent) = selection.sent_authority_nanos {
                        age_nanos = (i128::from(now) - sent)
                            .clamp(i128::from(i64::MIN), i128::from(i64::MAX))
                            as i64;
                        self.inbox.record_age(r, age_nanos);
                    }
                }
                (None, v1::CommandStatus::SafeHold) => self.world.hold(r as usize)?,
                (None, _) => {}
            }
            if let Some(entered) = selection.hold_change {
                let reason = if entered {
                    "no fresh command within the stale limit, or operator disabled"
                } else {
                    "fresh enable"
                };
                tracing::warn!(robot = r, entered, "safe hold");
                events.push(v1::event::Kind::SafeHold(v1::SafeHold {
                    robot_index: r,
                    entered,
                    reason: reason.into(),
                }));
            }
            statuses.push(Applied {
                status: selection.status,
                seq: selection.seq,
                age_nanos,
                lead_nanos,
                imposed: selection.imposed.is_some(),
            });
            if let Some(state) = selection.imposed {
                imposed.push((r as usize, state));
            }
        }
        self.world.step(self.config.period_secs);
        // A kinematically replayed robot moved through the step under its command (so the
        // others met it where the recording had it going), and is then put where the recording
        // has it at this tick: its published state is the imposed one. Clamp counts are visible
        // in the published state, as a command's are in its applied command.
        for (r, state) in &imposed {
            let _clamped = self.world.impose(*r, state)?;
        }
        events.extend(self.world.take_events());
        if let Some(ep) = &mut self.episode {
            ep.tick = next;
        }
        for event in events {
            self.publish_event(next, event).await?;
        }
        self.publish_tick(next, &statuses).await?;
        // The world ends the episode when the task succeeded or failed (timeout, fall, drop,
        // lost contact): the tick that decided it is out before the end event.
        if let Some((outcome, reason)) = self.world.outcome() {
            return self.end(outcome, reason).await;
        }
        let done = self
            .episode
            .as_ref()
            .is_some_and(|e| e.tick >= e.planned_ticks);
        if done {
            self.end(v1::EpisodeOutcome::Completed, "planned ticks done".into())
                .await?;
        }
        Ok(())
    }

    fn sim_time_nanos(&self, tick: u64) -> u64 {
        tick * self.shared.period_nanos
    }

    async fn publish_event(&self, tick: u64, kind: v1::event::Kind) -> Result<(), AuthorityError> {
        let episode_id = self
            .episode
            .as_ref()
            .map(|e| e.episode_id.clone())
            .unwrap_or_default();
        if let v1::event::Kind::EpisodeEnded(ended) = &kind {
            self.shared.history.end(ended.clone());
        }
        let event = v1::Event {
            tick,
            sim_time_nanos: self.sim_time_nanos(tick),
            episode_id,
            kind: Some(kind),
        };
        Ok(self.event_pub.put(&event).await?)
    }

    /// Publishes robot states, world state, then the tick: a tick message means "everything of
    /// this tick is out".
    async fn publish_tick(&self, tick: u64, statuses: &[Applied]) -> Result<(), AuthorityError> {
        let sim_time_nanos = self.sim_time_nanos(tick);
        for (r, publisher) in self.robot_pubs.iter().enumerate() {
            let mut state = self.world.robot_state(r)?;
            state.tick = tick;
            if let Some(applied) = statuses.get(r) {
                state.command_status = applied.status as i32;
                state.applied_command_seq = applied.seq;
                state.command_age_nanos = applied.age_nanos;
                state.command_lead_nanos = applied.lead_nanos;
                state.imposed = applied.imposed;
            } else {
                state.command_status = v1::CommandStatus::SafeHold as i32;
            }
            publisher.put(&state).await?;
        }
        let mut world = self.world.world_state();
        world.tick = tick;
        world.sim_time_nanos = sim_time_nanos;
        self.world_pub
            .put_encoded(mate_codec::encode(&world))
            .await?;
        let wall = wall_nanos();
        let (episode_id, seed, mode, slot_wall_nanos) = self
            .episode
            .as_ref()
            .map(|e| {
                // Realtime steps on a fixed grid from the episode's start; the other modes step
                // when their commands are in, which is now.
                let slot = match e.mode {
                    v1::TickMode::Realtime => e.slot_wall_nanos(tick, self.shared.period_nanos),
                    _ => wall,
                };
                (e.episode_id.clone(), e.seed, e.mode as i32, slot)
            })
            .unwrap_or_default();
        self.shared.tick.store(tick, Ordering::Release);
        self.shared.tick_wall_nanos.store(wall, Ordering::Release);
        let msg = v1::Tick {
            seq: tick,
            sim_time_nanos,
            wall_time_nanos: wall,
            period_nanos: self.shared.period_nanos,
            episode_id,
            mode,
            slot_wall_nanos,
            seed,
        };
        Ok(self.tick_pub.put(&msg).await?)
    }

    async fn end(
        &mut self,
        outcome: v1::EpisodeOutcome,
        reason: String,
    ) -> Result<(), AuthorityError> {
        let Some(ep) = self.episode.as_ref() else {
            return Ok(());
        };
        let command_stats = (0..self.world.robot_count() as u32)
            .map(|r| {
                self.inbox
                    .counters(r)
                    .map(|c| c.to_wire())
                    .unwrap_or_default()
            })
            .collect();
        let end_wall_nanos = wall_nanos();
        let attempt = self.collection.close(
            ep.reset_from_wall_nanos,
            ep.started_wall_nanos,
            end_wall_nanos,
            outcome == v1::EpisodeOutcome::Success,
        );
        let ended = v1::EpisodeEnded {
            episode_id: ep.episode_id.clone(),
            outcome: outcome as i32,
            reason,
            last_tick: ep.tick,
            command_stats,
            end_wall_nanos,
            reset_nanos: attempt.reset_nanos,
            collection_nanos: attempt.collection_nanos,
            session_successes: attempt.session_successes,
            session_success_collection_nanos: attempt.session_success_collection_nanos,
        };
        let tick = ep.tick;
        tracing::info!(episode = %ended.episode_id, last_tick = tick, ?outcome, rejected = ?self.inbox.rejections(), "episode ended");
        self.publish_event(tick, v1::event::Kind::EpisodeEnded(ended))
            .await?;
        self.episode = None;
        Ok(())
    }
}

/// The next command on any robot's queue, looking first at robot `first`'s; `None` once every
/// queue is closed.
async fn next_command(queues: &mut [Subscription], first: usize) -> Option<Received> {
    std::future::poll_fn(|cx| {
        let count = queues.len();
        let mut closed = 0;
        for i in 0..count {
            match queues[(first + i) % count].rx.poll_recv(cx) {
                Poll::Ready(Some(sample)) => return Poll::Ready(Some(sample)),
                Poll::Ready(None) => closed += 1,
                Poll::Pending => {}
            }
        }
        if closed == count {
            Poll::Ready(None)
        } else {
            Poll::Pending
        }
    })
    .await
}
