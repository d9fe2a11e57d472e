//! Replay operator: the commands one robot's operator sent in a recorded episode, played back
//! tick for tick (used by evaluation to re-drive a robot from a recording).

use mate_proto::domain::BodyCommand;
use mate_proto::v1;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::operator::OperatorSource;

/// Why a recording cannot be replayed.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// The file could not be read.
    #[error("cannot read {path}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// The file is not an MCAP file.
    #[error("{path} is not an MCAP file")]
    NotMcap {
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: mcap::McapError,
    },
    /// The recording holds no valid command of the robot.
    #[error("{path} holds no command of robot {robot}")]
    NoCommands {
        /// The file.
        path: PathBuf,
        /// The robot asked for.
        robot: u32,
    },
    /// The recording holds no valid state of the robot (kinematic replay).
    #[error("{path} holds no robot state of robot {robot}")]
    NoStates {
        /// The file.
        path: PathBuf,
        /// The robot asked for.
        robot: u32,
    },
}

/// The bytes of the episode file `path`.
pub fn read_episode(path: &Path) -> Result<Vec<u8>, ReplayError> {
    std::fs::read(path).map_err(|source| ReplayError::Read {
        path: path.to_owned(),
        source,
    })
}

/// Hands `each` the payload of every message of schema `schema` (a recorded schema name, as the
/// MCAP channels name them: `mate.v1.Command`, `mate.v1.RobotState`) in the episode file
/// `bytes`, in file order; a file cut short by a crash is read up to where it ends.
pub fn for_each_message(
    bytes: &[u8],
    schema: &str,
    mut each: impl FnMut(&[u8]),
) -> Result<(), mcap::McapError> {
    let stream = mcap::MessageStream::new_with_options(
        bytes,
        enumset::enum_set!(mcap::read::Options::IgnoreEndMagic),
    )?;
    for message in stream {
        let Ok(message) = message else { break };
        if message
            .channel
            .schema
            .as_ref()
            .is_some_and(|s| s.name == schema)
        {
            each(&message.data);
        }
    }
    Ok(())
}

/// Plays a recorded robot's commands by target tick; a tick the recording has no command for
/// repeats the previous one (what the authority's zero-order hold did), and past the end the
/// last command is held with the base stopped.
#[derive(Debug, Clone)]
pub struct Replay {
    by_target_tick: BTreeMap<u64, BodyCommand>,
}

impl Replay {
    /// Loads robot `robot`'s commands from the episode file `path` (a file cut short by a crash
    /// is read up to where it ends).
    pub fn from_file(path: &Path, robot: u32) -> Result<Self, ReplayError> {
        let bytes = read_episode(path)?;
        Self::from_bytes(&bytes, robot).map_err(|e| match e {
            LoadError::Mcap(source) => ReplayError::NotMcap {
                path: path.to_owned(),
                source,
            },
            LoadError::Empty => ReplayError::NoCommands {
                path: path.to_owned(),
                robot,
            },
        })
    }

    fn from_bytes(bytes: &[u8], robot: u32) -> Result<Self, LoadError> {
        let mut by_target_tick = BTreeMap::new();
        for_each_message(bytes, "mate.v1.Command", |data| {
            let Ok(command) = mate_codec::decode_untagged::<v1::Command>(data) else {
                return;
            };
            if command.robot_index != robot {
                return;
            }
            // Only commands that convert (finite, complete) are replayed, as the authority
            // would only have applied those.
            if let Some(body) = command
                .body
                .as_ref()
                .and_then(|b| BodyCommand::try_from(b).ok())
            {
                by_target_tick.insert(command.target_tick, body);
            }
        })
        .map_err(LoadError::Mcap)?;
        if by_target_tick.is_empty() {
            return Err(LoadError::Empty);
        }
        Ok(Self { by_target_tick })
    }

    /// Commands loaded.
    pub fn len(&self) -> usize {
        self.by_target_tick.len()
    }

    /// Whether nothing was loaded (never true for a built replay).
    pub fn is_empty(&self) -> bool {
        self.by_target_tick.is_empty()
    }

    /// The last target tick the recording has a command for.
    pub fn last_tick(&self) -> u64 {
        self.by_target_tick.keys().next_back().copied().unwrap_or(0)
    }
}

enum LoadError {
    Mcap(mcap::McapError),
    Empty,
}

impl OperatorSource for Replay {
    fn command(&mut self, target_tick: u64, _state: Option<&v1::RobotState>) -> BodyCommand {
        match self.by_target_tick.range(..=target_tick).next_back() {
            Some((&tick, cmd)) => {
                let mut cmd = cmd.clone();
                if tick < target_tick && target_tick > self.last_tick() {
                    cmd.base_vx_mps = 0.0;
                    cmd.base_vy_mps = 0.0;
                    cmd.base_yaw_rate_radps = 0.0;
                }
                cmd
            }
            // Before the recording's first command: the first one (the robot stands still
            // until the recorded operator moved).
            None => self
                .by_target_tick
                .values()
                .next()
                .cloned()
                .unwrap_or_default(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn holds_between_and_stops_after_the_recording() {
        let mut by_target_tick = BTreeMap::new();
        for t in [1u64, 2, 4] {
            by_target_tick.insert(
                t,
                BodyCommand {
                    base_vx_mps: t as f64,
                    ..BodyCommand::default()
                },
            );
        }
        let mut replay = Replay { by_target_tick };
        assert_eq!(replay.command(0, None).base_vx_mps, 1.0);
        assert_eq!(replay.command(2, None).base_vx_mps, 2.0);
        assert_eq!(replay.command(3, None).base_vx_mps, 2.0);
        assert_eq!(replay.command(4, None).base_vx_mps, 4.0);
        assert_eq!(replay.command(9, None).base_vx_mps, 0.0);
    }

    #[test]
    fn a_file_that_is_not_mcap_is_refused() {
        assert!(Replay::from_bytes(b"not an mcap", 0).is_err());
    }
}
