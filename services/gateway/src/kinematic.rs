//! Kinematic state replay: a recorded robot's states imposed tick by tick (the partner of an
//! evaluation that moves exactly as it did, whatever the evaluated robot does).
//!
//! [`Kinematic`] reads robot `r`'s `mate.v1.RobotState`s from an episode file. For target tick
//! `n` it answers with the command the recording applied at `n` (`RobotState.applied_command`:
//! the robot moves through the step as it did, and its hands close as they did, so the grasp
//! assist works from its hand poses) and with the recorded state of `n` to impose
//! (`Command.imposed_state`): the authority steps the world, then puts the robot there, so the
//! state it publishes for `n` is the recorded one. The authority validates and clamps the state
//! as it does commands (docs/decisions/0040-kinematic-state-replay.md).
//!
//! A tick the recording has no state for imposes nothing and repeats the previous command (the
//! authority's zero-order hold); past the end of the recording the robot is no longer imposed:
//! it holds its last command with the base stopped, as [`crate::replay::Replay`] does.

use mate_proto::domain::{BodyCommand, KinematicState};
use mate_proto::v1;
use std::collections::BTreeMap;
use std::path::Path;

use crate::operator::OperatorSource;
use crate::replay::{ReplayError, for_each_message, read_episode};

/// One recorded tick: the command applied at it and the state it ended in.
#[derive(Debug, Clone, PartialEq)]
struct Recorded {
    command: BodyCommand,
    state: KinematicState,
}

/// Plays a recorded robot's states by tick (see the module documentation).
#[derive(Debug, Clone)]
pub struct Kinematic {
    by_tick: BTreeMap<u64, Recorded>,
}

impl Kinematic {
    /// Loads robot `robot`'s states from the episode file `path` (a file cut short by a crash is
    /// read up to where it ends). Only states that validate are kept, as the authority would
    /// refuse the others.
    pub fn from_file(path: &Path, robot: u32) -> Result<Self, ReplayError> {
        let bytes = read_episode(path)?;
        let by_tick = Self::read(&bytes, robot).map_err(|source| ReplayError::NotMcap {
            path: path.to_owned(),
            source,
        })?;
        if by_tick.is_empty() {
            return Err(ReplayError::NoStates {
                path: path.to_owned(),
                robot,
            });
        }
        Ok(Self { by_tick })
    }

    fn read(bytes: &[u8], robot: u32) -> Result<BTreeMap<u64, Recorded>, mcap::McapError> {
        let mut by_tick = BTreeMap::new();
        for_each_message(bytes, "mate.v1.RobotState", |data| {
            let Ok(state) = mate_codec::decode_untagged::<v1::RobotState>(data) else {
                return;
            };
            if state.robot_index != robot {
                return;
            }
            if let Some(recorded) = Self::recorded(&state) {
                by_tick.insert(state.tick, recorded);
            }
        })?;
        Ok(by_tick)
    }

    fn recorded(state: &v1::RobotState) -> Option<Recorded> {
        let command = BodyCommand::try_from(state.applied_command.as_ref()?).ok()?;
        let state = KinematicState::try_from(state).ok()?;
        Some(Recorded { command, state })
    }

    /// States loaded.
    pub fn len(&self) -> usize {
        self.by_tick.len()
    }

    /// Whether nothing was loaded (never true for a built replay).
    pub fn is_empty(&self) -> bool {
        self.by_tick.is_empty()
    }

    /// The last tick the recording has a state for.
    pub fn last_tick(&self) -> u64 {
        self.by_tick.keys().next_back().copied().unwrap_or(0)
    }
}

impl OperatorSource for Kinematic {
    fn command(&mut self, target_tick: u64, _state: Option<&v1::RobotState>) -> BodyCommand {
        match self.by_tick.range(..=target_tick).next_back() {
            Some((&tick, recorded)) => {
                let mut cmd = recorded.command.clone();
                if tick < target_tick && target_tick > self.last_tick() {
                    cmd.base_vx_mps = 0.0;
                    cmd.base_vy_mps = 0.0;
                    cmd.base_yaw_rate_radps = 0.0;
                }
                cmd
            }
            None => self
                .by_tick
                .values()
                .next()
                .map(|r| r.command.clone())
                .unwrap_or_default(),
        }
    }

    fn imposed_state(&mut self, target_tick: u64) -> Option<KinematicState> {
        self.by_tick.get(&target_tick).map(|r| r.state.clone())
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use mate_proto::domain::{pose, vec3};
    use mate_proto::{BODY_JOINTS, HAND_JOINTS};

    fn state(tick: u64, robot: u32, x_m: f64) -> v1::RobotState {
        v1::RobotState {
            tick,
            robot_index: robot,
            world_from_base: Some(pose([x_m, 0.0, 0.75], [0.0, 0.0, 0.0, 1.0])),
            base_linear_velocity_mps: Some(vec3(0.2, 0.0, 0.0)),
            base_angular_velocity_radps: Some(vec3(0.0, 0.0, 0.0)),
            body_joint_position_rad: vec![0.0; BODY_JOINTS],
            body_joint_velocity_radps: vec![0.0; BODY_JOINTS],
            hand_joint_position_rad: vec![0.0; HAND_JOINTS],
            applied_command: Some(v1::WholeBodyCommand::from(&BodyCommand {
                base_vx_mps: 0.2,
                base_height_m: 0.75,
                ..BodyCommand::default()
            })),
            ..Default::default()
        }
    }

    /// An episode file with robot 0's and robot 1's states at `ticks`, written as the recorder
    /// writes them (one channel per key, schema `mate.v1.RobotState`).
    fn episode(ticks: &[u64]) -> Vec<u8> {
        let mut out = std::io::Cursor::new(Vec::new());
        let mut writer = mcap::Writer::new(&mut out).unwrap();
        let schema = writer
            .add_schema(
                "mate.v1.RobotState",
                "protobuf",
                mate_proto::FILE_DESCRIPTOR_SET,
            )
            .unwrap();
        for robot in [0u32, 1] {
            let channel = writer
                .add_channel(
                    schema,
                    &format!("mate/v1/s/robot/{robot}/state"),
                    "protobuf",
                    &BTreeMap::new(),
                )
                .unwrap();
            for &t in ticks {
                let payload = mate_codec::encode(&state(t, robot, t as f64 + f64::from(robot)));
                writer
                    .write_to_known_channel(
                        &mcap::records::MessageHeader {
                            channel_id: channel,
                            sequence: t as u32,
                            log_time: t,
                            publish_time: t,
                        },
                        &payload,
                    )
                    .unwrap();
            }
        }
        writer.finish().unwrap();
        drop(writer);
        out.into_inner()
    }

    #[test]
    fn each_tick_imposes_its_recorded_state_with_its_applied_command() {
        let by_tick = Kinematic::read(&episode(&[0, 1, 2, 4]), 1).unwrap();
        let mut k = Kinematic { by_tick };
        assert_eq!(k.len(), 4);
        let at = |k: &mut Kinematic, t: u64| k.imposed_state(t).map(|s| s.base_position_m[0]);
        // Robot 1's states, not robot 0's.
        assert_eq!(at(&mut k, 2), Some(3.0));
        assert_eq!(k.command(2, None).base_vx_mps, 0.2);
        // A gap imposes nothing and holds the previous command.
        assert_eq!(at(&mut k, 3), None);
        assert_eq!(k.command(3, None).base_vx_mps, 0.2);
        assert_eq!(at(&mut k, 4), Some(5.0));
        // Past the end: nothing imposed, the base stopped.
        assert_eq!(at(&mut k, 5), None);
        assert_eq!(k.command(5, None).base_vx_mps, 0.0);
    }

    #[test]
    fn states_that_do_not_validate_are_left_out() {
        let mut bad = state(1, 0, 0.0);
        bad.body_joint_position_rad[3] = f64::NAN;
        assert_eq!(Kinematic::recorded(&bad), None);
        let mut no_command = state(1, 0, 0.0);
        no_command.applied_command = None;
        assert_eq!(Kinematic::recorded(&no_command), None);
        assert!(Kinematic::recorded(&state(1, 0, 0.0)).is_some());
    }

    #[test]
    fn a_file_that_is_not_mcap_or_has_no_states_is_refused() {
        let dir = std::env::temp_dir().join(format!("mate-kinematic-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let junk = dir.join("junk.mcap");
        std::fs::write(&junk, b"not an mcap").unwrap();
        assert!(Kinematic::from_file(&junk, 0).is_err());
        let file = dir.join("other-robot.mcap");
        std::fs::write(&file, episode(&[1, 2])).unwrap();
        assert!(matches!(
            Kinematic::from_file(&file, 7),
            Err(ReplayError::NoStates { robot: 7, .. })
        ));
        assert_eq!(Kinematic::from_file(&file, 0).unwrap().last_tick(), 2);
        let _ = std::fs::remove_dir_all(dir);
    }
}
