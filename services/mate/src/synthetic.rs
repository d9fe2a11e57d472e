//! Synthetic episode files for the re-render tests and benchmarks: a task scene's world stepped
//! with every robot holding still, every body shifted along x a little more each tick so that
//! every frame differs, written as the recorder writes an episode (start event, world states).

use anyhow::Context;
use mate_proto::v1;
use std::path::Path;

/// Period of a tick (ns): 50 Hz.
pub const PERIOD_NANOS: u64 = 20_000_000;

/// Writes episode `episode_id` of `task` (seed `seed`) with world states of ticks `0..ticks`
/// to `path`.
pub fn write_episode(
    path: &Path,
    episode_id: &str,
    task: &str,
    seed: u64,
    ticks: u64,
) -> anyhow::Result<()> {
    let mut world = mate_world::open_world(task, seed)?;
    let mut file = mate_recorder::EpisodeFile::create(path, 256 * 1024)
        .with_context(|| format!("cannot create {}", path.display()))?;
    let started = v1::Event {
        tick: 0,
        kind: Some(v1::event::Kind::EpisodeStarted(v1::EpisodeStarted {
            episode_id: episode_id.into(),
            task: task.into(),
            seed,
            period_nanos: PERIOD_NANOS,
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
    )?;
    for tick in 0..ticks {
        if tick > 0 {
            world.step(PERIOD_NANOS as f64 / 1e9);
        }
        let mut state = world.world_state();
        state.tick = tick;
        state.sim_time_nanos = tick * PERIOD_NANOS;
        for body in &mut state.bodies {
            if let Some(p) = body
                .world_from_body
                .as_mut()
                .and_then(|p| p.position_m.as_mut())
            {
                p.x += 0.004 * tick as f64;
            }
        }
        let t = tick * PERIOD_NANOS;
        file.write(
            "/world/state",
            "",
            "mate.v1.WorldState",
            &mate_codec::encode(&state),
            t,
            t,
        )?;
    }
    file.finish(Vec::new(), Vec::new())?;
    Ok(())
}
