//! Episode files for the export's tests, examples and benchmark, written as the recorder writes
//! an episode (start event with the scene's roles, then per tick the robots' states with their
//! applied commands and the world state, at the default period) from a task's real world
//! stepped under a deterministic command: every robot's arms and hands swing, its base creeps
//! forward, and every fifth tick holds the previous command (status `held`), so every column of
//! the export varies.

use mate_proto::domain::BodyCommand;
use mate_proto::{DEFAULT_PERIOD_NANOS, layout, v1};
use std::ops::Range;
use std::path::Path;

/// Why a fixture cannot be written.
#[derive(Debug, thiserror::Error)]
pub enum FixtureError {
    /// The task's world cannot be built or driven.
    #[error("world of `{task}`")]
    World {
        /// The task.
        task: String,
        /// The world's error.
        #[source]
        source: Box<mate_world::WorldError>,
    },
    /// The file cannot be written.
    #[error("episode file")]
    File(#[from] mate_recorder::FileError),
}

/// The command of robot `r` for tick `t`.
pub fn command(r: usize, t: u64) -> BodyCommand {
    let phase = t as f64 * 0.05 + r as f64;
    let mut c = BodyCommand {
        base_vx_mps: 0.05,
        base_height_m: 0.75,
        ..BodyCommand::default()
    };
    for j in layout::LEFT_ARM.chain(layout::RIGHT_ARM) {
        c.body_target_rad[j] = 0.3 * (phase + j as f64 * 0.1).sin();
        c.body_velocity_radps[j] = 0.015 * (phase + j as f64 * 0.1).cos();
    }
    for (j, h) in c.hand_target_rad.iter_mut().enumerate() {
        *h = 0.2 * (phase + j as f64).sin().abs();
    }
    c
}

fn wire(c: &BodyCommand) -> v1::WholeBodyCommand {
    v1::WholeBodyCommand {
        base_vx_mps: c.base_vx_mps,
        base_vy_mps: c.base_vy_mps,
        base_yaw_rate_radps: c.base_yaw_rate_radps,
        base_height_m: c.base_height_m,
        torso_roll_rad: c.torso_roll_rad,
        torso_pitch_rad: c.torso_pitch_rad,
        body_joint_target_rad: c.body_target_rad.to_vec(),
        body_joint_velocity_radps: c.body_velocity_radps.to_vec(),
        hand_joint_target_rad: c.hand_target_rad.to_vec(),
    }
}

/// Writes episode `episode_id` of `task` with ticks `0..ticks` simulated, of which the states of
/// `written` go into `path` (the start event only when `written` starts at 0, as a resumed
/// recorder's file lacks it). `skip` ticks are left out (a gap).
pub fn write_episode(
    path: &Path,
    episode_id: &str,
    task: &str,
    seed: u64,
    ticks: u64,
    written: Range<u64>,
    skip: Option<u64>,
) -> Result<(), FixtureError> {
    let world_err = |source| FixtureError::World {
        task: task.to_owned(),
        source: Box::new(source),
    };
    let mut world = mate_world::open_world(task, seed).map_err(world_err)?;
    let mut file = mate_recorder::EpisodeFile::create(path, mate_recorder::CHUNK_SIZE_BYTES)?;
    let robots = world.robot_count();
    if written.start == 0 {
        let started = v1::Event {
            tick: 0,
            kind: Some(v1::event::Kind::EpisodeStarted(v1::EpisodeStarted {
                episode_id: episode_id.into(),
                task: task.into(),
                seed,
                period_nanos: DEFAULT_PERIOD_NANOS,
                planned_ticks: ticks - 1,
                robots: world
                    .scene()
                    .robots
                    .iter()
                    .enumerate()
                    .map(|(i, r)| v1::RobotAssignment {
                        robot_index: i as u32,
                        device_id: format!("fixture-{i}"),
                        role: r.role.clone(),
                    })
                    .collect(),
                ..Default::default()
            })),
            ..Default::default()
        };
        file.write(
            "/world/events",
            "",
            "mate.v1.Event",
            &mate_codec::encode(&started),
            0,
            0,
        )?;
    }
    let mut applied: Vec<Option<BodyCommand>> = vec![None; robots];
    for tick in 0..ticks {
        let mut status = v1::CommandStatus::Unspecified;
        if tick > 0 {
            status = if tick % 5 == 0 {
                v1::CommandStatus::Held
            } else {
                v1::CommandStatus::Fresh
            };
            for (r, slot) in applied.iter_mut().enumerate() {
                if status == v1::CommandStatus::Fresh || slot.is_none() {
                    *slot = Some(command(r, tick));
                }
                if let Some(c) = slot {
                    world.apply(r, c).map_err(world_err)?;
                }
            }
            world.step(DEFAULT_PERIOD_NANOS as f64 / 1e9);
        }
        if !written.contains(&tick) || skip == Some(tick) {
            continue;
        }
        let log_time = tick * DEFAULT_PERIOD_NANOS;
        for (r, c) in applied.iter().enumerate() {
            let mut state = world.robot_state(r).map_err(world_err)?;
            state.tick = tick;
            state.robot_index = r as u32;
            state.command_status = status as i32;
            state.applied_command = c.as_ref().map(wire);
            state.applied_command_seq = if c.is_some() { tick } else { 0 };
            file.write(
                &format!("/robot/{r}/state"),
                "",
                "mate.v1.RobotState",
                &mate_codec::encode(&state),
                log_time,
                log_time,
            )?;
        }
        let mut w = world.world_state();
        w.tick = tick;
        w.sim_time_nanos = log_time;
        file.write(
            "/world/state",
            "",
            "mate.v1.WorldState",
            &mate_codec::encode(&w),
            log_time,
            log_time,
        )?;
    }
    file.finish(Vec::new(), Vec::new())?;
    Ok(())
}
