//! Replay checking (`mate replay --check`): re-run a recorded episode's applied commands through a fresh world and
//! compare every recorded world state byte for byte.
//!
//! The recording is the ground truth of what the authority did: each tick's `RobotState` carries
//! the command status and the command actually applied (after clamping). Replaying applies the
//! same command for `FRESH`/`LATE`, nothing for `HELD` (zero-order hold), `hold` for
//! `SAFE_HOLD`, then steps one period, exactly as the tick loop does; a robot whose recorded
//! state says it was imposed (kinematic replay) then has that recorded state imposed again.

use mate_proto::domain::{BodyCommand, KinematicState};
use mate_proto::v1;
use std::collections::BTreeMap;
use std::path::Path;

/// Why a recording cannot be replayed.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// The file cannot be read.
    #[error("cannot read {path}")]
    Read {
        /// The file.
        path: String,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The file is not an MCAP file.
    #[error("{path} is not an MCAP file")]
    NotMcap {
        /// The file.
        path: String,
        /// The reader's error.
        #[source]
        source: mcap::McapError,
    },
    /// A recorded message does not decode.
    #[error("a recorded message does not decode")]
    Decode(#[from] mate_codec::CodecError),
    /// A recorded command is not a valid command.
    #[error("a recorded command is invalid")]
    Command(#[from] mate_proto::domain::DomainError),
    /// The world refused a recorded command or could not be built.
    #[error("the world")]
    World(#[from] mate_world::WorldError),
    /// The recording lacks what a replay needs.
    #[error("{0}")]
    Incomplete(String),
}

/// What a replay found.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ReplayReport {
    /// Episode id.
    pub episode_id: String,
    /// Task and seed replayed.
    pub task: String,
    /// Seed replayed.
    pub seed: u64,
    /// World states compared.
    pub ticks_compared: u64,
    /// First tick whose world state differs, if any.
    pub first_mismatch: Option<u64>,
}

impl ReplayReport {
    /// Whether every recorded world state was reproduced exactly.
    pub fn identical(&self) -> bool {
        self.first_mismatch.is_none() && self.ticks_compared > 0
    }
}

impl std::fmt::Display for ReplayReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.first_mismatch {
            None => write!(
                f,
                "replay of {} ({} seed {}): {} world states reproduced byte for byte",
                self.episode_id, self.task, self.seed, self.ticks_compared
            ),
            Some(t) => write!(
                f,
                "replay of {} ({} seed {}): world state differs at tick {t} (after {} identical)",
                self.episode_id, self.task, self.seed, self.ticks_compared
            ),
        }
    }
}

/// Replays `path` and compares (see the module documentation).
pub fn replay_check(path: &Path) -> Result<ReplayReport, ReplayError> {
    let shown = || path.display().to_string();
    let bytes = std::fs::read(path).map_err(|source| ReplayError::Read {
        path: shown(),
        source,
    })?;
    let stream = mcap::MessageStream::new_with_options(
        &bytes,
        enumset::enum_set!(mcap::read::Options::IgnoreEndMagic),
    )
    .map_err(|source| ReplayError::NotMcap {
        path: shown(),
        source,
    })?;
    let missing = |what: String| ReplayError::Incomplete(what);
    let mut started: Option<v1::EpisodeStarted> = None;
    let mut worlds: BTreeMap<u64, Vec<u8>> = BTreeMap::new();
    let mut states: BTreeMap<(u64, u32), v1::RobotState> = BTreeMap::new();
    for message in stream {
        let Ok(message) = message else { break };
        match message.channel.schema.as_ref().map(|s| s.name.as_str()) {
            Some("mate.v1.WorldState") => {
                let tick = mate_codec::tick_of("mate.v1.WorldState", &message.data).unwrap_or(0);
                worlds.insert(tick, message.data.into_owned());
            }
            Some("mate.v1.RobotState") => {
                let state: v1::RobotState = mate_codec::decode_untagged(&message.data)?;
                states.insert((state.tick, state.robot_index), state);
            }
            Some("mate.v1.Event") => {
                if let Ok(v1::Event {
                    kind: Some(v1::event::Kind::EpisodeStarted(s)),
                    ..
                }) = mate_codec::decode_untagged::<v1::Event>(&message.data)
                {
                    started = Some(s);
                }
            }
            _ => {}
        }
    }
    let started = started.ok_or_else(|| missing("no EpisodeStarted event in the file".into()))?;
    let Some(&last) = worlds.keys().next_back() else {
        return Err(missing("no world states in the file".into()));
    };
    let period_secs = started.period_nanos as f64 / 1e9;
    // As the authority: the world of the task, then reset to the episode's seed.
    let mut world = mate_world::open_world(&started.task, 0)?;
    world.reset(started.seed);
    let robots = world.robot_count() as u32;
    let mut report = ReplayReport {
        episode_id: started.episode_id.clone(),
        task: started.task.clone(),
        seed: started.seed,
        ticks_compared: 0,
        first_mismatch: None,
    };
    let encode_world = |world: &dyn mate_world::World, tick: u64| {
        let mut w = world.world_state();
        w.tick = tick;
        w.sim_time_nanos = tick * started.period_nanos;
        mate_codec::encode(&w)
    };
    for tick in 0..=last {
        if tick > 0 {
            for r in 0..robots {
                let state = states
                    .get(&(tick, r))
                    .ok_or_else(|| missing(format!("robot {r} has no state at tick {tick}")))?;
                match v1::CommandStatus::try_from(state.command_status) {
                    Ok(v1::CommandStatus::Fresh | v1::CommandStatus::Late) => {
                        let wire = state.applied_command.as_ref().ok_or_else(|| {
                            missing(format!("tick {tick} robot {r}: no applied command"))
                        })?;
                        world.apply(r as usize, &BodyCommand::try_from(wire)?)?;
                    }
                    Ok(v1::CommandStatus::SafeHold) => world.hold(r as usize)?,
                    _ => {}
                }
            }
            world.step(period_secs);
            // A state that was imposed (kinematic replay) is the recorded state itself: imposing
            // it again after the step puts the robot on the same bits.
            for r in 0..robots {
                if let Some(state) = states.get(&(tick, r)).filter(|s| s.imposed) {
                    world.impose(r as usize, &KinematicState::try_from(state)?)?;
                }
            }
            let _ = world.take_events();
        }
        let Some(recorded) = worlds.get(&tick) else {
            return Err(missing(format!(
                "the recording has no world state at tick {tick}: repair it first"
            )));
        };
        if encode_world(world.as_ref(), tick) != *recorded {
            report.first_mismatch = Some(tick);
            return Ok(report);
        }
        report.ticks_compared += 1;
    }
    Ok(report)
}
