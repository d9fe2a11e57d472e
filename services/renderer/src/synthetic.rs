//! Synthetic episode files for the re-render tests and benchmarks: a task scene's world stepped
//! with every robot holding still, every body shifted along x a little more each tick so that
//! every frame differs, written as the recorder writes an episode (start event, world states)
//! at the default tick period ([`mate_proto::DEFAULT_PERIOD_NANOS`]).

use mate_proto::{DEFAULT_PERIOD_NANOS, v1};
use std::path::{Path, PathBuf};

/// Why a synthetic episode cannot be written.
#[derive(Debug, thiserror::Error)]
pub enum SyntheticError {
    /// The task's world cannot be built.
    #[error("cannot build the world of `{task}`")]
    World {
        /// The task (scene name).
        task: String,
        /// The world's error (boxed: it is large, and rare).
        #[source]
        source: Box<mate_world::WorldError>,
    },
    /// The file cannot be created or written.
    #[error("cannot write the synthetic episode {path}")]
    File {
        /// The file.
        path: PathBuf,
        /// The episode file's error.
        #[source]
        source: mate_recorder::FileError,
    },
}

/// Writes episode `episode_id` of `task` (seed `seed`) with world states of ticks `0..ticks`
/// to `path`.
pub fn write_episode(
    path: &Path,
    episode_id: &str,
    task: &str,
    seed: u64,
    ticks: u64,
) -> Result<(), SyntheticError> {
    let mut world = mate_world::open_world(task, seed).map_err(|source| SyntheticError::World {
        task: task.to_owned(),
        source: Box::new(source),
    })?;
    let file_error = |source| SyntheticError::File {
        path: path.to_owned(),
        source,
    };
    let mut file = mate_recorder::EpisodeFile::create(path, mate_recorder::CHUNK_SIZE_BYTES)
        .map_err(file_error)?;
    let started = v1::Event {
        tick: 0,
        kind: Some(v1::event::Kind::EpisodeStarted(v1::EpisodeStarted {
            episode_id: episode_id.into(),
            task: task.into(),
            seed,
            period_nanos: DEFAULT_PERIOD_NANOS,
            planned_ticks: ticks,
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
    )
    .map_err(file_error)?;
    for tick in 0..ticks {
        if tick > 0 {
            world.step(DEFAULT_PERIOD_NANOS as f64 / 1e9);
        }
        let mut state = world.world_state();
        state.tick = tick;
        state.sim_time_nanos = tick * DEFAULT_PERIOD_NANOS;
        for body in &mut state.bodies {
            if let Some(p) = body
                .world_from_body
                .as_mut()
                .and_then(|p| p.position_m.as_mut())
            {
                p.x += 0.004 * tick as f64;
            }
        }
        let t = tick * DEFAULT_PERIOD_NANOS;
        file.write(
            "/world/state",
            "",
            "mate.v1.WorldState",
            &mate_codec::encode(&state),
            t,
            t,
        )
        .map_err(file_error)?;
    }
    file.finish(Vec::new(), Vec::new()).map_err(file_error)?;
    Ok(())
}
